"""Bad input that used to hang, eat memory, crash or pass silently: each gives one clear error line,
fast, and writes nothing; the loaders, fuzzed, give a result or one DeckmarkError."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from deckmark import limits
from deckmark.errors import DeckmarkError

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "scenarios" / "tiny-test.yaml"
DECKMARK = [sys.executable, "-m", "deckmark"]

ALIAS_BOMB = "lol: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"l{i}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 9)}]\n" for i in range(9))


def _tiny(**changes) -> dict:
    data = yaml.safe_load(TINY.read_text())
    data.update(changes)
    return data


def _files(tmp: Path) -> dict[str, Path]:
    """The bad input files, written into ``tmp``."""
    out = {}

    def put(name: str, content: str | bytes) -> None:
        p = tmp / name
        p.write_bytes(content if isinstance(content, bytes) else content.encode())
        out[name] = p

    put("binary.json", bytes(range(256)) * 3)
    put("binary.yaml", b"\xff\xfe\xfa" + bytes(range(128, 256)))
    put("deep.json", "[" * 100_000 + "]" * 100_000)
    put("deep.yaml", "a: " + "[" * 3000 + "]" * 3000 + "\n")
    put("bomb.yaml", yaml.safe_dump(_tiny()) + "reference:\n" + "".join("  " + line + "\n" for line in
                                                                         ALIAS_BOMB.splitlines()))
    put("frames.yaml", yaml.safe_dump(_tiny(frames=10**12)))
    put("budget.yaml", yaml.safe_dump(_tiny(armcost={"enabled": True, "budget": "48hz,lots"})))
    put("a_file", "not a folder")
    put("seed.yaml", yaml.safe_dump(_tiny(seed=10**30)))
    put("seed_negative.yaml", yaml.safe_dump(_tiny(seed=-1)))
    put("grid.yaml", yaml.safe_dump(_tiny(sweep={"grid": {"pose.range_m": list(range(1, 1001)),
                                                          "sun.elevation_deg": list(range(1, 1001))}})))
    scene = {"camera": {"preset": "jevois-ar0135-125deg"}, "marker": {"array": str(
        ROOT / "scenarios" / "markers" / "tag36h11_24in.array.json")}}
    put("wide.yaml", yaml.safe_dump({**scene, "camera": {"preset": "jevois-ar0135-125deg", "width_px": 100000}}))
    put("far.yaml", yaml.safe_dump({**scene, "pose": {"range_m": 1e300}}))
    # tag16h5's layout (16 data bits); 0x0 and 0xffff are 16 bits apart, but 0x0 turned is itself
    fam = {"name": "dup", "layout": "classic_8", "nbits": 16, "h": 1, "codes": ["0x1f"] * 5}
    put("dup_codes.json", json.dumps(fam))
    put("h_too_big.json", json.dumps({**fam, "codes": ["0x0", "0xffff"], "h": 9}))
    put("no_codes.json", json.dumps({**fam, "codes": []}))
    return out


# (what, argv with {name} for the files above, words the one error line must hold)
CASES = [
    ("frames on the command line", ["bench", str(TINY), "-o", "{out}", "--frames", "1000000000"], "100,000"),
    ("frames in the scenario", ["bench", "{frames.yaml}", "-o", "{out}"], "less than or equal to 100000"),
    ("a seed past 32 bits", ["bench", "{seed.yaml}", "-o", "{out}"], "4294967295"),
    ("a negative seed", ["bench", "{seed_negative.yaml}", "-o", "{out}"], "greater than or equal to 0"),
    ("a grid of a million points", ["bench", "{grid.yaml}", "-o", "{out}"], "1,000,000 frames per layout"),
    ("an alias bomb in reference", ["bench", "{bomb.yaml}", "-o", "{out}"], "aliases expand"),
    ("bench spp", ["bench", str(TINY), "-o", "{out}", "--spp", "100000000"], "from 1 to 4096"),
    ("a bad ARM budget, before any frame", ["bench", "{budget.yaml}", "-o", "{out}"], "armcost.budget"),
    ("an output folder that is a file", ["bench", str(TINY), "-o", "{a_file}"], "is a file"),
    ("a scheduler address that is not one", ["bench", str(TINY), "-o", "{out}", "--scheduler", "notanaddress"],
     "expected a Dask scheduler address"),
    ("a binary scenario", ["bench", "{binary.yaml}", "-o", "{out}"], "not UTF-8"),
    ("a deep scenario", ["bench", "{deep.yaml}", "-o", "{out}"], "nested"),
    ("a family id range of a billion", ["families", "show", "tagCustom48h12[0-999999999]"], "65,536"),
    ("recursive ids of a billion", ["markers", "array", "recursive", "--family", "tagCustom48h12", "--ids",
                                    "0-999999999", "--size", "24in", "-o", "{out}/a"], "65,536"),
    ("100 recursive levels", ["markers", "array", "recursive", "--family", "tagCustom48h12", "--ids", "0-99",
                              "--size", "24in", "-o", "{out}/a"], "at most 4 levels"),
    ("a binary family", ["families", "show", "{binary.json}"], "not UTF-8"),
    ("a deep family", ["families", "show", "{deep.json}"], "nested too deep"),
    ("repeated codes", ["families", "show", "{dup_codes.json}"], "repeats codes[0]"),
    ("h beyond the codes' distance", ["families", "show", "{h_too_big.json}"], "only"),
    ("a family without codes", ["families", "show", "{no_codes.json}"], "at least one code"),
    ("a binary detector config", ["armcost", "run", str(ROOT / "scenarios" / "tiny-test.yaml"), "--config",
                                  "{binary.json}"], "not UTF-8"),
    ("a huge render", ["render", "{wide.yaml}", "-o", "{out}"], "less than or equal to 8192"),
    ("render size on the command line", ["render", "{far.yaml}", "-o", "{out}", "--width", "16384"], "1<=x<=8192"),
    ("a range of 1e300 m", ["render", "{far.yaml}", "-o", "{out}"], "less than or equal to 10000"),
]


@pytest.mark.parametrize("what, argv, words", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gives_one_clear_line_fast_and_writes_nothing(tmp_path, what, argv, words):
    files = _files(tmp_path)
    out = tmp_path / "out"
    args = []
    for a in argv:
        for name, path in {"out": out, **files}.items():
            a = a.replace("{" + name + "}", str(path))
        args.append(a)
    t0 = time.monotonic()
    proc = subprocess.run(DECKMARK + args, cwd=ROOT, capture_output=True, text=True, timeout=60)
    elapsed = time.monotonic() - t0
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert words in proc.stderr and len(lines) <= 3, proc.stderr
    assert elapsed < 30, f"{what} took {elapsed:.0f} s"
    assert not out.exists()


# -- the loaders, fuzzed: a result or one DeckmarkError, never another exception -------------

_json_values = st.recursive(st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=8),
                            lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=12), inner,
                                                                                        max_size=5),
                            max_leaves=25)


def _keys_of(model_fields: list[str]):
    return st.dictionaries(st.sampled_from(model_fields), _json_values, max_size=6)


FUZZ = settings(max_examples=150, deadline=2000, suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(st.text(max_size=300) | st.binary(max_size=300))
def test_document_loader_gives_content_or_one_error(text):
    try:
        limits.load_document(text, source="fuzz", what="fuzz")
    except DeckmarkError:
        pass


@FUZZ
@given(_keys_of(["name", "seed", "scene", "layouts", "sweep", "negatives", "detectors", "frames", "spp",
                 "armcost", "summary", "part_frames", "overrides", "reference", "pose_methods"]))
def test_scenario_loader_gives_a_scenario_or_one_error(data):
    from deckmark.scenario import load_scenario

    try:
        load_scenario(data, source="fuzz.yaml")
    except DeckmarkError:
        pass


@FUZZ
@given(_keys_of(["name", "seed", "camera", "sensor", "deck", "marker", "pose", "motion", "sun", "shadow",
                 "spray", "haze", "render"]))
def test_scene_loader_gives_a_scene_or_one_error(data):
    from deckmark.render.load import load_scene

    try:
        load_scene(data, source="fuzz.yaml")
    except DeckmarkError:
        pass


@FUZZ
@given(_keys_of(["format", "name", "layout", "nbits", "h", "codes", "ids", "ncodes", "generator"]))
def test_family_loader_gives_a_family_or_one_error(data):
    from deckmark.families.family import Family

    try:
        Family.from_dict(data, source="fuzz.json")
    except DeckmarkError:
        pass


@FUZZ
@given(_keys_of(["name", "tags", "units", "frame", "format", "description", "size_m"]))
def test_array_spec_loader_gives_a_spec_or_one_error(data):
    from deckmark.markers.spec import spec_from_dict

    try:
        spec_from_dict(data, source="fuzz.array.json")
    except DeckmarkError:
        pass


@FUZZ
@given(st.text(alphabet="0123456789-, x[]", max_size=40))
def test_id_ranges_give_ids_or_one_error_without_expanding(text):
    from deckmark.families.family import parse_ids

    t0 = time.monotonic()
    try:
        ids = parse_ids(text)
        assert len(ids) <= limits.MAX_IDS
    except DeckmarkError:
        pass
    assert time.monotonic() - t0 < 1.0
