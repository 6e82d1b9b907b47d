"""The fault catalogue's table: bad inputs and faults for every ``deckmark`` sub-command.

Each case is the command line (with ``{d}``: the case's own folder, ``{R}``: the repository,
``{run}``: a small finished bench run shared by every case, read-only) and the files it writes
into ``{d}`` first. The expected outcome is the same for all of them (see
tests/test_fault_catalogue.py): exit status 2, one ``error:`` line holding ``words``, no
traceback, within a time and memory bound, and nothing written or changed.
"""

from __future__ import annotations

import copy
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import yaml

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "scenarios" / "tiny-test.yaml"
SPEC = ROOT / "scenarios" / "markers" / "tag36h11_24in.array.json"


@dataclass(frozen=True)
class Case:
    id: str
    kind: str                                    # for the README's count by kind
    argv: tuple[str, ...]
    words: tuple[str, ...] = ()                  # the error line holds each (placeholders filled)
    files: dict[str, Any] = field(default_factory=dict)   # name -> bytes | str | callable(folder, run)
    process: bool = False                        # run as a child process (memory, hangs)


CASES: list[Case] = []


def case(id: str, kind: str, argv: list[str], *words: str, files: dict | None = None, process: bool = False):
    CASES.append(Case(id, kind, tuple(argv), tuple(words), files or {}, process))


# -- documents to break -----------------------------------------------------------------------

def _set(data: Any, dotted: str, value: Any) -> Any:
    """``data`` with the dotted field (list indices as numbers) set; ``...`` deletes it."""
    data = copy.deepcopy(data)
    *head, last = dotted.split(".")
    node = data
    for key in head:
        node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
    if isinstance(node, list):
        node[int(last)] = value
    elif value is ...:
        node.pop(last, None)
    else:
        node[last] = value
    return data


TINY_DATA = yaml.safe_load(TINY.read_text())
SCENE_DATA = {"camera": {"preset": "jevois-ar0135-125deg", "width_px": 160, "height_px": 120},
              "marker": {"array": str(SPEC)}, "pose": {"range_m": 2.0}, "render": {"spp": 1}}
SPEC_DATA = json.loads(SPEC.read_text())
FAMILY_DATA = {"format": "deckmark.family/1", "name": "fam16", "layout": "classic_8", "nbits": 16, "h": 5,
               "codes": ["0x27c8", "0x31b6", "0x3859", "0x569c", "0x6c76", "0x7ddb"]}


def scenario(**changes) -> str:
    data = TINY_DATA
    for k, v in changes.items():
        data = _set(data, k.replace("__", "."), v)
    return yaml.safe_dump(data)


def scene(**changes) -> str:
    data = SCENE_DATA
    for k, v in changes.items():
        data = _set(data, k.replace("__", "."), v)
    return yaml.safe_dump(data)


def spec(**changes) -> str:
    data = SPEC_DATA
    for k, v in changes.items():
        data = _set(data, k.replace("__", "."), v)
    return json.dumps(data)


def family(**changes) -> str:
    data = FAMILY_DATA
    for k, v in changes.items():
        data = _set(data, k.replace("__", "."), v)
    return json.dumps(data)


ALIAS_BOMB = "lol: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"l{i}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 9)}]\n" for i in range(9))


def broken(good: str, *, json_only: bool = False) -> dict[str, Any]:
    """The ways a document file goes wrong, from a good one's text."""
    out: dict[str, Any] = {
        "empty": b"",
        "binary": bytes(range(256)) * 4,
        "latin1": good.encode("utf-8") + "# caf\xe9\n".encode("latin-1"),
        "utf16": good.encode("utf-16"),
        "truncated": good[: len(good) // 2],
        "nul": good[:20] + "\x00" + good[20:],
        "deep": "[" * 50_000 + "]" * 50_000 if json_only else "a: " + "[" * 3000 + "]" * 3000 + "\n",
        "list": "[1, 2, 3]\n",
        "scalar": "42\n",
        "directory": lambda d, run, name: (d / name).mkdir(),
    }
    if not json_only:
        out["bomb"] = ALIAS_BOMB
        out["python-tag"] = "!!python/object/apply:os.system ['true']\n"
    return out


def copy_run(damage: Callable[[Path], None]) -> Callable:
    """A file maker: a copy of the shared bench run, damaged."""
    def make(d: Path, run: Path, name: str) -> None:
        shutil.copytree(run, d / name, ignore=shutil.ignore_patterns(".claims", "dask.log"))
        damage(d / name)
    return make


def truncate(rel: str, keep: int = 100) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        p = folder / rel if "*" not in rel else sorted(folder.glob(rel))[0]
        p.write_bytes(p.read_bytes()[:keep])
    return damage


def replace_with(rel: str, data: bytes) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        p = folder / rel if "*" not in rel else sorted(folder.glob(rel))[0]
        p.write_bytes(data)
    return damage


def remove(rel: str) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        p = folder / rel
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    return damage


def first_png(d: Path, run: Path) -> Path:
    return sorted((run / "frames").glob("*.png"))[0]


# -- the cases, one sub-command at a time -----------------------------------------------------
# (the command line and the words its error line must hold)

S = "{d}/s.yaml"
OUT = "{d}/out"

# bench: every document failure of the scenario file
for kind, content in broken(TINY.read_text()).items():
    case(f"bench-scenario-{kind}", "files", ["bench", S, "-o", OUT], "s.yaml", files={"s.yaml": content})
case("bench-scenario-missing", "files", ["bench", "{d}/nope.yaml", "-o", OUT], "nope.yaml")
case("bench-scenario-oversized", "files", ["bench", S, "-o", OUT], "MiB",
     files={"s.yaml": "name: big\n" + "# " + "x" * (17 * 2**20) + "\n"})

# bench: scenario fields, wrong in type, range or unit
BAD_SCENARIO_FIELDS = {
    "frames-1e12": {"frames": 10**12}, "frames-negative": {"frames": -5}, "frames-text": {"frames": "many"},
    "frames-float": {"frames": 2.5}, "frames-nan": {"frames": float("nan")}, "frames-inf": {"frames": float("inf")},
    "seed-2^40": {"seed": 2**40}, "seed-negative": {"seed": -1}, "seed-float": {"seed": 1.5},
    "seed-text": {"seed": "abc"}, "seed-bool": {"seed": True},
    "spp-zero": {"spp": 0}, "spp-1e8": {"spp": 10**8}, "spp-text": {"spp": "lots"},
    "part_frames-zero": {"part_frames": 0}, "part_frames-negative": {"part_frames": -2},
    "name-missing": {"name": ...}, "name-list": {"name": [1, 2]},
    "unknown-field": {"framez": 3},
    "layouts-empty": {"layouts": []}, "layouts-mapping": {"layouts": {"a": 1}},
    "layouts-duplicate": {"layouts": [TINY_DATA["layouts"][0], TINY_DATA["layouts"][0]]},
    "layout-unknown-family": {"layouts.0.detector.family": "tagNope"},
    "layout-unknown-array": {"layouts.0.scene": {"marker.array": "no_such_array"}},
    "layout-bad-ids": {"layouts.0.detector.family": "tag36h11[5-2]"},
    "layout-billion-ids": {"layouts.0.detector.family": "tag36h11[0-999999999]"},
    "grid-unknown-field": {"sweep.grid": {"pose.rnage_m": [1.0]}},
    "grid-empty-values": {"sweep.grid": {"pose.range_m": []}},
    "grid-text-range": {"sweep.grid": {"pose.range_m": ["far"]}},
    "grid-range-1e300": {"sweep.grid": {"pose.range_m": [1e300]}},
    "grid-range-negative": {"sweep.grid": {"pose.range_m": [-1.0]}},
    "grid-range-nan": {"sweep.grid": {"pose.range_m": [float("nan")]}},
    "grid-million-points": {"sweep.grid": {"pose.range_m": list(range(1, 1001)),
                                           "sun.elevation_deg": [float(x) for x in range(1, 90)] * 11}},
    "grid-scalar": {"sweep.grid": {"pose.range_m": 3.0}},
    "samples-negative": {"sweep.samples": -1}, "samples-1e9": {"sweep.samples": 10**9},
    "negatives-negative": {"negatives.frames": -1}, "negatives-1e9": {"negatives.frames": 10**9},
    "negatives-text": {"negatives.frames": "some"},
    "detectors-bits-9": {"detectors.grid": {"bits_corrected": [9]}},
    "detectors-bits-negative": {"detectors.grid": {"bits_corrected": [-1]}},
    "detectors-decimate-zero": {"detectors.grid": {"quad_decimate": [0]}},
    "detectors-unknown-setting": {"detectors.grid": {"quad_decimation": [2]}},
    "detectors-nthreads-1000": {"detectors.grid": {"nthreads": [1000]}},
    "detectors-angle-rad": {"detectors.grid": {"critical_angle_rad": [0.2]}},
    "armcost-budget-words": {"armcost": {"enabled": True, "budget": "48hz,lots"}},
    "armcost-budget-negative": {"armcost": {"enabled": True, "budget": "-48hz"}},
    "armcost-frames-negative": {"armcost": {"enabled": True, "frames_per_config": -1}},
    "armcost-unknown": {"armcost": {"enabled": True, "cpus": 4}},
    "recall-threshold-2": {"summary": {"recall_threshold": 2.0}},
    "pose-method-unknown": {"pose_methods": ["telepathy"]},
    "scene-width-100000": {"scene.camera.width_px": 100000},
    "scene-width-zero": {"scene.camera.width_px": 0},
    "scene-range-1e300": {"scene.pose.range_m": 1e300},
    "scene-range-text": {"scene.pose.range_m": "3 furlongs"},
    "scene-camera-preset": {"scene.camera.preset": "no-such-camera"},
    "scene-unknown-field": {"scene.pose.rnage_m": 2.0},
    "scene-sun-elevation-200": {"scene.sun.elevation_deg": 200.0},
    "scene-clutter-negative": {"scene.deck.clutter": -5},
    "reference-bomb": {},   # written below
}
for name, changes in BAD_SCENARIO_FIELDS.items():
    if name == "reference-bomb":
        text = scenario() + "reference:\n" + "".join("  " + ln + "\n" for ln in ALIAS_BOMB.splitlines())
    else:
        text = scenario(**{k.replace(".", "__"): v for k, v in changes.items()})
    words = ("s.yaml",) if name not in ("frames-1e12",) else ("s.yaml", "100000")
    case(f"bench-field-{name}", "files", ["bench", S, "-o", OUT], *words, files={"s.yaml": text})

# bench: the command line
GOOD = str(TINY)
for name, extra, words in [
    ("frames-billion", ["--frames", "1000000000"], ("--frames", "100,000")),
    ("frames-negative", ["--frames", "-1"], ("--frames",)),
    ("frames-text", ["--frames", "ten"], ("--frames",)),
    ("negatives-negative", ["--negatives", "-3"], ("--negatives",)),
    ("negatives-billion", ["--negatives", "1000000000"], ("--negatives",)),
    ("spp-zero", ["--spp", "0"], ("--spp",)),
    ("spp-1e8", ["--spp", "100000000"], ("--spp",)),
    ("workers-zero", ["--workers", "0"], ("--workers",)),
    ("workers-negative", ["--workers", "-2"], ("--workers",)),
    ("workers-million", ["--workers", "1000000"], ("--workers",)),
    ("unknown-option", ["--framez", "3"], ("--framez",)),
    ("frame-budget-alone", ["--frame-budget", "10"], ("--frame-budget",)),
    ("until-decided-no-budget", ["--until-decided"], ("--frame-budget",)),
    ("frame-budget-negative", ["--until-decided", "--frame-budget", "-5"], ("--frame-budget",)),
    ("json-without-plan", ["--json"], ("--json",)),
    ("plan-frames-billion", ["--plan", "--frames", "1000000000"], ("--frames",)),
    ("scheduler-notanaddress", ["--scheduler", "notanaddress"], ("--scheduler",)),
    ("scheduler-http", ["--scheduler", "http://127.0.0.1:8786"], ("--scheduler",)),
    ("scheduler-empty", ["--scheduler", ""], ("--scheduler",)),
    ("scheduler-no-port", ["--scheduler", "tcp://127.0.0.1"], ("--scheduler",)),
    ("scheduler-port-99999", ["--scheduler", "tcp://127.0.0.1:99999"], ("--scheduler",)),
    ("scheduler-port-text", ["--scheduler", "tcp://127.0.0.1:abc"], ("--scheduler",)),
    ("scheduler-no-host", ["--scheduler", "tcp://:8786"], ("--scheduler",)),
    ("scheduler-spaces", ["--scheduler", "tcp://a b:8786"], ("--scheduler",)),
    ("scheduler-unknown-scheme", ["--scheduler", "gopher://127.0.0.1:8786"], ("--scheduler",)),
    ("scheduler-refused", ["--scheduler", "tcp://127.0.0.1:{refused}"], ("--scheduler",)),
    ("scheduler-not-dask", ["--scheduler", "tcp://127.0.0.1:{silent}"], ("--scheduler",)),
    ("scheduler-unresolvable", ["--scheduler", "tcp://no-such-host.invalid:8786"], ("--scheduler",)),
]:
    case(f"bench-cli-{name}", "cluster" if "scheduler" in name else "arguments",
         ["bench", GOOD, "-o", OUT, *extra], *words)
case("bench-scenario-argument-missing", "arguments", ["bench"], "SCENARIO")
case("bench-out-is-a-file", "outputs", ["bench", GOOD, "-o", "{d}/f"], "{d}/f", "is a file", files={"f": "x"})
case("bench-out-under-a-file", "outputs", ["bench", GOOD, "-o", "{d}/f/out"], "is a file", files={"f": "x"})
case("bench-frames-dir-a-file", "outputs", ["bench", GOOD, "-o", OUT, "--frames-dir", "{d}/f"], "--frames-dir",
     files={"f": "x"})
case("bench-out-read-only", "outputs", ["bench", GOOD, "-o", "{ro}/out"], "not writable")
case("bench-frames-dir-read-only", "outputs", ["bench", GOOD, "-o", OUT, "--frames-dir", "{ro}/cache"],
     "not writable")

# render: every document failure of the scene file
for kind, content in broken(yaml.safe_dump(SCENE_DATA)).items():
    if kind == "empty":
        continue  # an empty scene file is the default scene, by design
    case(f"render-scene-{kind}", "files", ["render", "{d}/sc.yaml", "-o", OUT], "sc.yaml", files={"sc.yaml": content})
case("render-scene-missing", "files", ["render", "{d}/nope.yaml", "-o", OUT], "nope.yaml")
case("render-scene-argument-missing", "arguments", ["render", "-o", OUT], "SCENES")

BAD_SCENE_FIELDS = {
    "width-100000": {"camera.width_px": 100000}, "width-zero": {"camera.width_px": 0},
    "width-negative": {"camera.width_px": -160}, "width-text": {"camera.width_px": "wide"},
    "width-float": {"camera.width_px": 160.5}, "height-nan": {"camera.height_px": float("nan")},
    "area-too-large": {"camera.width_px": 8000, "camera.height_px": 8000},
    "fx-negative": {"camera": {"width_px": 160, "height_px": 120, "fx": -100, "fy": 100, "cx": 80, "cy": 60}},
    "fx-nan": {"camera": {"width_px": 160, "height_px": 120, "fx": float("nan"), "fy": 100, "cx": 80, "cy": 60}},
    "preset-unknown": {"camera.preset": "no-such-camera"}, "camera-unknown-field": {"camera.fxx": 3},
    "range-1e300": {"pose.range_m": 1e300}, "range-negative": {"pose.range_m": -2.0},
    "range-zero": {"pose.range_m": 0.0}, "range-nan": {"pose.range_m": float("nan")},
    "range-inf": {"pose.range_m": float("inf")}, "range-unit": {"pose.range_m": "3 furlongs"},
    "range-list": {"pose.range_m": [1, 2]}, "pose-unknown-field": {"pose.rnage_m": 2.0},
    "elevation-200": {"pose.elevation_deg": 200.0},
    "sun-elevation-nan": {"sun": {"elevation_deg": float("nan"), "azimuth_deg": 0.0}},
    "sun-elevation-200": {"sun": {"elevation_deg": 200.0, "azimuth_deg": 0.0}},
    "sun-unknown-field": {"sun": {"elevation": 30.0}},
    "spray-negative": {"spray": {"density_m3": -1.0}},
    "clutter-negative": {"deck": {"clutter": -5}}, "clutter-billion": {"deck": {"clutter": 10**9}},
    "spp-zero": {"render.spp": 0}, "spp-1e8": {"render.spp": 10**8},
    "seed-negative": {"seed": -1}, "seed-2^40": {"seed": 2**40},
    "shadow-size-shape": {"shadow": {"size_m": [1.0, 2.0, 3.0], "height_m": 1.0, "cover_fraction": 0.5}},
    "shadow-cover-2": {"shadow": {"size_m": [1.0, 1.0], "height_m": 1.0, "cover_fraction": 2.0}},
    "sea-state-42": {"motion": {"sea_state": 42}},
    "marker-array-missing": {"marker.array": "/nonexistent/a.array.json"},
    "marker-array-unknown-name": {"marker.array": "no_such_ready_array"},
    "marker-unknown-field": {"marker.arrray": "tag36h11_24in"},
    "top-unknown-field": {"camra": {}},
    "haze-negative": {"haze": {"visibility_m": -10.0}},
}
for name, changes in BAD_SCENE_FIELDS.items():
    case(f"render-field-{name}", "files", ["render", "{d}/sc.yaml", "-o", OUT], "sc.yaml",
         files={"sc.yaml": scene(**{k.replace(".", "__"): v for k, v in changes.items()})})

for kind, content in broken(spec(), json_only=True).items():
    case(f"render-marker-spec-{kind}", "files", ["render", "{d}/sc.yaml", "-o", OUT], "a.array.json",
         files={"a.array.json": content, "sc.yaml": scene(marker__array="{d}/a.array.json")})

GOOD_SCENE = {"sc.yaml": scene()}
for name, extra, words in [
    ("spp-zero", ["--spp", "0"], ("--spp",)), ("spp-1e8", ["--spp", "100000000"], ("--spp",)),
    ("width-16384", ["--width", "16384", "--height", "12288"], ("--width",)),
    ("width-zero", ["--width", "0"], ("--width",)), ("height-negative", ["--height", "-1"], ("--height",)),
    ("area-too-large", ["--width", "8192", "--height", "8192"], ("pixels",)),
    ("variant-unknown", ["--variant", "cuda_ad_spectral_unknown"], ("--variant",)),
    ("set-no-equals", ["--set", "pose.range_m"], ("--set",)),
    ("set-unknown-field", ["--set", "pose.rnage_m=3m"], ("pose.rnage_m",)),
    ("set-bad-unit", ["--set", "pose.range_m=3furlongs"], ("pose.range_m",)),
    ("set-1e300", ["--set", "pose.range_m=1e300m"], ("pose.range_m",)),
    ("set-nan", ["--set", "pose.range_m=nan"], ("pose.range_m",)),
    ("set-empty-field", ["--set", "=3"], ("--set",)),
    ("sweep-empty", ["--sweep", "pose.range_m="], ("--sweep",)),
    ("sweep-unknown-field", ["--sweep", "pose.rnage_m=1,2"], ("pose.rnage_m",)),
    ("sweep-million-frames", ["--sweep", "pose.range_m=" + ",".join(str(1 + i / 1000) for i in range(1000)),
                              "--sweep", "sun.elevation_deg=" + ",".join(str(10 + i / 100) for i in range(1000))],
     ("frames",)),
    ("sweep-negative", ["--sweep", "pose.range_m=1,-2"], ("pose.range_m",)),
    ("preview-is-a-folder", ["--preview", "{d}"], ("--preview",)),
    ("preview-under-a-file", ["--preview", "{d}/f/p.png"], ("--preview",)),
]:
    case(f"render-cli-{name}", "arguments", ["render", "{d}/sc.yaml", "-o", OUT, *extra], *words,
         files={**GOOD_SCENE, "f": "x"})
case("render-out-is-a-file", "outputs", ["render", "{d}/sc.yaml", "-o", "{d}/f"], "{d}/f",
     files={**GOOD_SCENE, "f": "x"})
case("render-out-read-only", "outputs", ["render", "{d}/sc.yaml", "-o", "{ro}/out"], "Read-only",
     files=GOOD_SCENE)

# families
for kind, content in broken(family(), json_only=True).items():
    case(f"families-show-file-{kind}", "files", ["families", "show", "{d}/fam.json"], "fam.json",
         files={"fam.json": content})
for kind in ("binary", "latin1", "utf16", "deep", "empty"):
    # a family file whose name does not end in .json
    case(f"families-show-noext-{kind}", "encodings", ["families", "show", "{d}/famfile"], "famfile",
         files={"famfile": broken(family(), json_only=True)[kind]})
BAD_FAMILY_FIELDS = {
    "codes-repeated": {"codes": ["0x1f"] * 5}, "h-11-beyond-distance": {"h": 11},
    "codes-empty": {"codes": []}, "codes-not-hex": {"codes": ["0xzz"]}, "codes-negative": {"codes": [-1]},
    "code-wider-than-nbits": {"codes": ["0x1ffff"]}, "codes-mapping": {"codes": {"a": 1}},
    "nbits-mismatch": {"nbits": 36}, "nbits-text": {"nbits": "many"}, "h-negative": {"h": -1},
    "h-nan": {"h": float("nan")}, "h-text": {"h": "five"}, "layout-unknown": {"layout": "hexagon_9"},
    "layout-bad-string": {"layout": "wwwwbbbbxxxx"}, "layout-number": {"layout": 8},
    "format-unknown": {"format": "someone.else/9"}, "unknown-field": {"codez": []},
    "name-missing": {"name": ...}, "ncodes-mismatch": {"ncodes": 99}, "codes-rotation-twins": {
        "codes": ["0x27c8", "0x27c8"]},
}
for name, changes in BAD_FAMILY_FIELDS.items():
    case(f"families-field-{name}", "files", ["families", "show", "{d}/fam.json"], "fam.json",
         files={"fam.json": family(**changes)})
for name, spec_text in [("reversed", "5-2"), ("billion", "0-999999999"), ("letters", "a-b"), ("empty", ""),
                        ("unclosed", "0-3"), ("negative", "-1"), ("beyond-family", "600"),
                        ("beyond-family-range", "580-600"), ("double-subset", "0-3][1"), ("float", "1.5"),
                        ("repeated", "1,1"), ("spaces-only", "  "), ("commas", ",,"), ("huge-number", "9" * 40),
                        ("open-range", "3-"), ("many-ranges", ",".join(f"{i}-{i}" for i in range(0, 140000, 2)))]:
    text = f"tag36h11[{spec_text}" if name == "unclosed" else f"tag36h11[{spec_text}]"
    case(f"families-ids-{name}", "ids", ["families", "show", text], "tag36h11")
case("families-show-unknown", "arguments", ["families", "show", "tagNope"], "tagNope")
case("families-show-directory", "files", ["families", "show", "{d}"], "{d}")
case("families-show-id-beyond", "arguments", ["families", "show", "tag36h11", "--id", "9999"], "id 9999")
case("families-show-id-negative", "arguments", ["families", "show", "tag36h11", "--id", "-1"], "id -1")
case("families-export-format", "arguments", ["families", "export", "tag16h5", "--format", "bmp", "-o", OUT],
     "--format")
case("families-export-out-a-folder", "outputs", ["families", "export", "tag16h5", "--format", "json", "-o", "{d}"],
     "{d}")
case("families-export-out-under-a-file", "outputs",
     ["families", "export", "tag16h5", "--format", "json", "-o", "{d}/f/x.json"], "{d}/f", files={"f": "x"})
case("families-export-c-out-a-file", "outputs", ["families", "export", "tag16h5", "--format", "c", "-o", "{d}/f"],
     "{d}/f", files={"f": "x"})
case("families-export-opencv-empty-subset", "files",
     ["families", "export", "{d}/fam.json", "--format", "opencv", "-o", "{d}/out.yml"], "fam.json",
     files={"fam.json": family(codes=[])})
case("families-export-read-only", "outputs",
     ["families", "export", "tag16h5", "--format", "json", "-o", "{ro}/x.json"], "x.json")
case("families-export-unknown", "arguments", ["families", "export", "tagNope", "--format", "json", "-o", "{d}/x.json"], "tagNope")
case("families-theory-bits-17", "arguments", ["families", "theory", "tag16h5", "-k", "17"], "--bits-corrected")
case("families-theory-bits-negative", "arguments", ["families", "theory", "tag16h5", "-k", "-1"], "--bits-corrected")
case("families-theory-csv-folder", "outputs", ["families", "theory", "tag16h5", "--csv", "{d}", "--no-measure"],
     "--csv")
case("families-theory-binary-family", "encodings", ["families", "theory", "{d}/famfile"], "famfile",
     files={"famfile": bytes(range(256))})
for name, text in [("zero", "classic_0"), ("unknown-kind", "hexagon_8"), ("negative", "standard_-1"),
                   ("empty", ""), ("huge", "classic_100000"), ("text-size", "classic_eight"),
                   ("bad-string", "wwwbbbxyz")]:
    case(f"families-layout-{name}", "arguments", ["families", "layout", text], "layout")
for name, extra, word in [
    ("layout-bad", ["--layout", "hexagon_9", "--min-hamming", "5"], "--layout"),
    ("hamming-zero", ["--layout", "classic_8", "--min-hamming", "0"], "--min-hamming"),
    ("hamming-1000", ["--layout", "classic_8", "--min-hamming", "1000"], "--min-hamming"),
    ("max-codes-negative", ["--layout", "classic_8", "--min-hamming", "5", "--max-codes", "-1"], "--max-codes"),
    ("max-candidates-zero", ["--layout", "classic_8", "--min-hamming", "5", "--max-candidates", "0"],
     "--max-candidates"),
    ("seed-2^70", ["--layout", "classic_8", "--min-hamming", "5", "--seed", str(2**70)], "--seed"),
    ("complexity-negative", ["--layout", "classic_8", "--min-hamming", "5", "--min-complexity", "-3"],
     "--min-complexity"),
    ("layout-huge", ["--layout", "classic_4000", "--min-hamming", "5"], "--layout"),
]:
    case(f"families-generate-{name}", "arguments", ["families", "generate", *extra, "-o", "{d}/g.json", "--quiet"],
         word)
case("families-generate-out-folder", "outputs",
     ["families", "generate", "--layout", "classic_8", "--min-hamming", "5", "-o", "{d}", "--quiet"], "-o")

# markers
M = "{d}/m"
for name, extra, word in [
    ("family-unknown", ["tagNope", "0"], "tagNope"), ("id-negative", ["tag36h11", "-1"], "-1"),
    ("id-beyond", ["tag36h11", "587"], "587"), ("id-billion", ["tag36h11", "1000000000"], "1000000000"),
    ("id-text", ["tag36h11", "zero"], "ID"), ("size-zero", ["tag36h11", "0", "--size", "0mm"], "--size"),
    ("size-negative", ["tag36h11", "0", "--size", "-1in"], "--size"),
    ("size-unit", ["tag36h11", "0", "--size", "10furlong"], "--size"),
    ("size-no-unit", ["tag36h11", "0", "--size", "10"], "--size"),
    ("size-nan", ["tag36h11", "0", "--size", "nanmm"], "--size"),
    ("size-inf", ["tag36h11", "0", "--size", "infm"], "--size"),
    ("size-1e300", ["tag36h11", "0", "--size", "1e300m"], "too large"),
    ("size-tiny", ["tag36h11", "0", "--size", "0.1mm"], "0.1 mm"),
    ("dpi-zero", ["tag36h11", "0", "--size", "6in", "--dpi", "0", "--format", "png"], "--dpi"),
    ("dpi-negative", ["tag36h11", "0", "--size", "6in", "--dpi", "-300", "--format", "png"], "--dpi"),
    ("dpi-huge", ["tag36h11", "0", "--size", "6in", "--dpi", "1e7", "--format", "png"], "--dpi"),
    ("dpi-nan", ["tag36h11", "0", "--size", "6in", "--dpi", "nan", "--format", "png"], "--dpi"),
    ("format-unknown", ["tag36h11", "0", "--size", "6in", "--format", "bmp"], "--format"),
    ("quiet-zone-negative", ["tag36h11", "0", "--size", "6in", "--quiet-zone", "-1mm"], "--quiet-zone"),
    ("both-sizes", ["tag36h11", "0", "--size", "6in", "--size-at-border", "5in"], "--size"),
    ("binary-family", ["{d}/famfile", "0", "--size", "6in"], "famfile"),
]:
    size = [] if any(a.startswith("--size") for a in extra) else ["--size", "6in"]
    case(f"markers-tag-{name}", "arguments", ["markers", "tag", *extra, *size, "-o", M], word,
         files={"famfile": bytes(range(256))})
case("markers-tag-out-under-a-file", "outputs", ["markers", "tag", "tag36h11", "0", "--size", "6in", "-o", "{d}/f/m"],
     "{d}/f", files={"f": "x"})
case("markers-tag-out-read-only", "outputs", ["markers", "tag", "tag36h11", "0", "--size", "6in", "-o", "{ro}/m"],
     "Read-only")
REC = ["markers", "array", "recursive", "--size", "24in", "-o", M]
for name, extra, word in [
    ("ids-billion", ["--family", "tagCustom48h12", "--ids", "0-999999999"], "65,536"),
    ("ids-100-levels", ["--family", "tagCustom48h12", "--ids", "0-99"], "levels"),
    ("ids-letters", ["--family", "tagCustom48h12", "--ids", "a-b"], "--ids"),
    ("ids-reversed", ["--family", "tagCustom48h12", "--ids", "3-0"], "--ids"),
    ("ids-empty", ["--family", "tagCustom48h12", "--ids", ""], "--ids"),
    ("ids-beyond-family", ["--family", "tagCustom48h12", "--ids", "0,1,99999999"], "99999999"),
    ("family-without-hole", ["--family", "tag36h11", "--ids", "0,1"], "tag36h11"),
    ("family-unknown", ["--family", "tagNope", "--ids", "0,1"], "tagNope"),
    ("size-negative", ["--family", "tagCustom48h12", "--ids", "0,1", "--size", "-24in"], "--size"),
]:
    case(f"markers-recursive-{name}", "arguments", [*REC, *extra], word)
GRID = ["markers", "array", "grid", "--family", "tag36h11", "-o", M]
for name, extra, word in [
    ("rows-zero", ["--rows", "0", "--cols", "2", "--ids", "0-1", "--tag-size", "5cm"], "rows"),
    ("cols-negative", ["--rows", "2", "--cols", "-2", "--ids", "0-3", "--tag-size", "5cm"], "cols"),
    ("million-tags", ["--rows", "1000", "--cols", "1000", "--ids", "0-999999", "--tag-size", "5cm"], "--ids"),
    ("ids-count-mismatch", ["--rows", "2", "--cols", "2", "--ids", "0-2", "--tag-size", "5cm"], "needs 4 ids"),
    ("tag-size-negative", ["--rows", "2", "--cols", "2", "--ids", "0-3", "--tag-size", "-5cm"], "--tag-size"),
    ("gap-nan", ["--rows", "2", "--cols", "2", "--ids", "0-3", "--tag-size", "5cm", "--gap", "nancm"], "--gap"),
    ("ids-repeated", ["--rows", "2", "--cols", "2", "--ids", "0,0,1,1", "--tag-size", "5cm"], "appears twice"),
]:
    case(f"markers-grid-{name}", "arguments", [*GRID, *extra], word)
AG = ["markers", "array", "aruco-grid", "-o", M, "--marker-length", "4cm", "--separation", "1cm"]
for name, extra, word in [
    ("dictionary-unknown", ["--dictionary", "DICT_9X9_1", "--markers", "2x2"], "DICT_9X9_1"),
    ("markers-zero", ["--dictionary", "DICT_4X4_50", "--markers", "0x4"], "markers_x"),
    ("markers-letters", ["--dictionary", "DICT_4X4_50", "--markers", "axb"], "--markers"),
    ("markers-too-many", ["--dictionary", "DICT_4X4_50", "--markers", "10x10"], "'markers'"),
    ("markers-million", ["--dictionary", "DICT_4X4_50", "--markers", "1000x1000"], "'markers'"),
    ("first-id-negative", ["--dictionary", "DICT_4X4_50", "--markers", "2x2", "--first-id", "-1"], "first_id"),
    ("first-id-beyond", ["--dictionary", "DICT_4X4_50", "--markers", "2x2", "--first-id", "48"], "'markers'"),
]:
    case(f"markers-aruco-grid-{name}", "arguments", [*AG, *extra], word)
CH = ["markers", "array", "charuco", "-o", M, "--dictionary", "DICT_4X4_50"]
for name, extra, word in [
    ("squares-one", ["--squares", "1x1", "--square-length", "3cm", "--marker-length", "2cm"], "'squares'"),
    ("squares-huge", ["--squares", "1000x1000", "--square-length", "3cm", "--marker-length", "2cm"], "'squares'"),
    ("marker-larger-than-square", ["--squares", "5x4", "--square-length", "2cm", "--marker-length", "3cm"],
     "marker_length"),
    ("too-few-markers-in-dictionary", ["--squares", "12x12", "--square-length", "3cm", "--marker-length", "2cm"],
     "'squares'"),
    ("square-length-zero", ["--squares", "5x4", "--square-length", "0cm", "--marker-length", "2cm"],
     "--square-length"),
]:
    case(f"markers-charuco-{name}", "arguments", [*CH, *extra], word)
for kind, content in broken(spec(), json_only=True).items():
    case(f"markers-show-spec-{kind}", "files", ["markers", "show", "{d}/a.array.json"], "a.array.json",
         files={"a.array.json": content})
case("markers-show-missing", "files", ["markers", "show", "{d}/none.array.json"], "none.array.json")
BAD_SPEC_FIELDS = {
    "tags-empty": {"tags": []}, "tags-mapping": {"tags": {"a": 1}}, "tag-family-unknown": {"tags.0.family": "tagNope"},
    "tag-id-beyond": {"tags.0.id": 100000}, "tag-id-negative": {"tags.0.id": -1},
    "corners-shape": {"tags.0.corners_m": [[0, 0, 0]]}, "corners-nan": {"tags.0.corners_m.0": [float("nan"), 0, 0]},
    "size-negative": {"tags.0.size_at_border_m": -0.4}, "width-negative": {"width_m": -1.0},
    "width-text": {"width_m": "wide"}, "format-unknown": {"format": "someone.else"}, "version-99": {"version": 99},
    "kind-unknown": {"kind": "hexagonal"}, "unknown-field": {"widht_m": 1.0},
    "tag-duplicated": {"tags": SPEC_DATA["tags"] * 2}, "corners-not-square": {"tags.0.corners_m.0": [-0.5, 0.24384, 0]},
    "center-outside": {"tags.0.center_m": [5.0, 5.0, 0.0]},
}
for name, changes in BAD_SPEC_FIELDS.items():
    case(f"markers-show-field-{name}", "files", ["markers", "show", "{d}/a.array.json"], "a.array.json",
         files={"a.array.json": spec(**{k.replace(".", "__"): v for k, v in changes.items()})})
for name, extra, word in [("px-per-cell-zero", ["--px-per-cell", "0"], "--px-per-cell"),
                          ("px-per-cell-negative", ["--px-per-cell", "-4"], "--px-per-cell"),
                          ("px-per-cell-huge", ["--px-per-cell", "1000000"], "--px-per-cell"),
                          ("px-per-m-huge", ["--px-per-m", "1e12"], "--px-per-m"),
                          ("px-per-m-nan", ["--px-per-m", "nan"], "--px-per-m"),
                          ("out-a-folder", ["--px-per-cell", "4", "-o", "{d}"], "-o")]:
    case(f"markers-texture-{name}", "arguments",
         ["markers", "texture", str(SPEC), *(["-o", "{d}/t.png"] if "-o" not in extra else []), *extra], word)

# detect: images, families, settings
DET = ["detect", "--family", "tag36h11"]
IMAGE_FAULTS = {
    "missing": None, "empty": b"", "text": "not an image\n", "binary": bytes(range(256)) * 64,
    "truncated-png": lambda d, run, name: (d / name).write_bytes(first_png(d, run).read_bytes()[:300]),
    "png-header-only": b"\x89PNG\r\n\x1a\n",
    "exr-truncated": lambda d, run, name: (d / name).write_bytes(
        first_png(d, run).with_suffix(".exr").read_bytes()[:200]),
    "folder": lambda d, run, name: (d / name).mkdir(),
}
for name, content in IMAGE_FAULTS.items():
    files = {} if content is None else {"img.png": content}
    case(f"detect-image-{name}", "images", [*DET, "{d}/img.png"], "img.png", files=files)
    case(f"armcost-image-{name}", "images", ["armcost", "run", "-f", "tag36h11", "{d}/img.png"], "img.png",
         files=files)
case("detect-image-huge-header", "images", [*DET, "{d}/img.png"], "img.png",
     files={"img.png": lambda d, run, name: _huge_png(d / name)})
case("detect-no-images", "arguments", [*DET], "IMAGES")
PNG = "{png}"
for name, extra, word in [
    ("family-unknown", ["--family", "tagNope"], "tagNope"),
    ("family-binary", ["--family", "{d}/famfile"], "famfile"),
    ("family-ids-billion", ["--family", "tag36h11[0-999999999]"], "65,536"),
    ("bits-9", ["--bits-corrected", "9"], "bits_corrected"),
    ("bits-negative", ["--bits-corrected", "-1"], "--bits-corrected"),
    ("decimate-zero", ["--quad-decimate", "0"], "--quad-decimate"),
    ("decimate-nan", ["--quad-decimate", "nan"], "--quad-decimate"),
    ("decimate-inf", ["--quad-decimate", "inf"], "--quad-decimate"),
    ("sigma-nan", ["--quad-sigma", "nan"], "--quad-sigma"),
    ("sharpening-inf", ["--decode-sharpening", "inf"], "--decode-sharpening"),
    ("nthreads-zero", ["--nthreads", "0"], "--nthreads"),
    ("nthreads-1000", ["--nthreads", "1000"], "--nthreads"),
    ("angle-100", ["--critical-angle-deg", "100"], "--critical-angle-deg"),
    ("angle-rad-flag", ["--critical-angle-rad", "0.2"], "--critical-angle-rad"),
    ("white-black-300", ["--min-white-black-diff", "300"], "--min-white-black-diff"),
    ("nmaxima-zero", ["--max-nmaxima", "0"], "--max-nmaxima"),
    ("cluster-negative", ["--min-cluster-pixels", "-1"], "--min-cluster-pixels"),
    ("line-fit-negative", ["--max-line-fit-mse", "-1"], "--max-line-fit-mse"),
    ("array-missing", ["--array", "{d}/none.array.json"], "none.array.json"),
    ("array-binary", ["--array", "{d}/famfile"], "famfile"),
    ("camera-unknown", ["--camera", "no-such-camera"], "no-such-camera"),
    ("camera-binary", ["--camera", "{d}/famfile"], "famfile"),
    ("aruco-param-on-apriltag", ["--aruco-param", "adaptiveThreshWinSizeMin=3"], "--aruco-param"),
    ("json-a-folder", ["--json", "{d}"], "--json"),
    ("json-under-a-file", ["--json", "{d}/f/x.json"], "{d}/f"),
    ("detector-unknown", ["--detector", "magic"], "--detector"),
]:
    case(f"detect-cli-{name}", "arguments", [*DET, *extra, PNG], word, files={"famfile": bytes(range(256)), "f": "x"})
case("detect-aruco-with-apriltag-family", "arguments",
     ["detect", "--detector", "aruco", "--family", "tagCustom48h12", PNG], "tagCustom48h12")
case("detect-aruco-param-unknown", "arguments",
     ["detect", "--detector", "aruco", "--family", "DICT_4X4_50", "--aruco-param", "noSuchField=1", PNG],
     "noSuchField")
case("detect-aruco-param-no-equals", "arguments",
     ["detect", "--detector", "aruco", "--family", "DICT_4X4_50", "--aruco-param", "adaptiveThreshWinSizeMin", PNG],
     "--aruco-param")
case("detect-charuco-without-array", "arguments", ["detect", "--detector", "charuco", "--family", "DICT_4X4_50", PNG],
     "--array")
case("detect-wpilib-unsupported-family", "arguments", ["detect", "--detector", "wpilib", "--family", "tagCustom48h12",
                                                        PNG], "tagCustom48h12")

# armcost
for kind, content in broken(json.dumps({"quad_decimate": 2.0})).items():
    case(f"armcost-config-{kind}", "files", ["armcost", "run", "-f", "tag36h11", "--config", "{d}/c.yaml", PNG],
         "c.yaml", files={"c.yaml": content})
for name, content in [("unknown-field", "quad_decimation: 2\n"), ("decimate-zero", "quad_decimate: 0\n"),
                      ("bits-text", "bits_corrected: two\n"), ("angle-rad", "critical_angle_rad: 0.2\n")]:
    case(f"armcost-config-{name}", "files", ["armcost", "run", "-f", "tag36h11", "--config", "{d}/c.yaml", PNG],
         "c.yaml", files={"c.yaml": content})
for name, extra, word in [
    ("budget-words", ["--budget", "48hz,lots"], "--budget"), ("budget-negative", ["--budget", "-48hz"], "--budget"),
    ("budget-zero", ["--budget", "0hz"], "--budget"), ("budget-nan", ["--budget", "nanhz"], "--budget"),
    ("clock-words", ["--clock", "fast"], "--clock"), ("clock-negative", ["--clock", "-1ghz"], "--clock"),
    ("clock-huge", ["--clock", "1e30ghz"], "--clock"), ("cores-zero", ["--cores", "0"], "--cores"),
    ("cores-1000", ["--cores", "1000"], "--cores"), ("ipc-zero", ["--ipc", "0"], "--ipc"),
    ("ipc-nan", ["--ipc", "nan"], "--ipc"), ("nthreads-zero", ["--nthreads", "0"], "nthreads"),
    ("family-unknown", ["-f", "tagNope"], "tagNope"), ("csv-a-folder", ["--csv", "{d}"], "--csv"),
]:
    case(f"armcost-run-{name}", "arguments", ["armcost", "run", "-f", "tag36h11", *extra, PNG], word)
for name, extra, word in [("measured-zero", ["--measured-hz", "0"], "--measured-hz"),
                          ("measured-negative", ["--measured-hz", "-5"], "--measured-hz"),
                          ("measured-nan", ["--measured-hz", "nan"], "--measured-hz")]:
    case(f"armcost-calibrate-{name}", "arguments", ["armcost", "calibrate", "-f", "tag36h11", *extra, PNG], word)

# falsepos
FP = ["falsepos", "-o", OUT, "--families", "tag16h5", "--bits", "0", "--quads", "1000", "--rendered-frames", "0",
      "--no-progress"]
for name, extra, word in [
    ("quads-zero", ["--quads", "0"], "--quads"), ("quads-negative", ["--quads", "-5"], "--quads"),
    ("quads-words", ["--quads", "lots"], "--quads"), ("quads-1e30", ["--quads", "1e30"], "--quads"),
    ("quads-nan", ["--quads", "nan"], "--quads"),
    ("families-unknown", ["--families", "tagNope"], "tagNope"), ("families-empty", ["--families", ""], "--families"),
    ("families-ids-billion", ["--families", "tag36h11[0-999999999]"], "65,536"),
    ("bits-4", ["--bits", "4"], "--bits"), ("bits-negative", ["--bits", "-1"], "--bits"),
    ("bits-words", ["--bits", "a"], "--bits"), ("bits-empty", ["--bits", ""], "--bits"),
    ("image-size-zero", ["--image-size", "0x0"], "--image-size"),
    ("image-size-huge", ["--image-size", "100000x100000"], "--image-size"),
    ("image-size-words", ["--image-size", "axb"], "--image-size"),
    ("image-size-one-number", ["--image-size", "640"], "--image-size"),
    ("chunk-zero", ["--frames-per-chunk", "0"], "--frames-per-chunk"),
    ("workers-zero", ["--workers", "0"], "--workers"),
    ("decode-table-negative", ["--max-decode-table-mb", "-1"], "--max-decode-table-mb"),
    ("decode-table-nan", ["--max-decode-table-mb", "nan"], "--max-decode-table-mb"),
    ("decimate-zero", ["--quad-decimate", "0"], "--quad-decimate"),
    ("threads-zero", ["--threads", "0"], "--threads"),
    ("seed-negative", ["--seed", "-1"], "--seed"), ("seed-2^40", ["--seed", str(2**40)], "--seed"),
    ("rendered-negative", ["--rendered-frames", "-1"], "--rendered-frames"),
    ("rendered-billion", ["--rendered-frames", "1000000000"], "--rendered-frames"),
    ("spp-zero", ["--rendered-frames", "2", "--spp", "0"], "--spp"),
    ("render-size-words", ["--rendered-frames", "2", "--render-size", "big"], "--render-size"),
    ("scenario-missing", ["--rendered-frames", "2", "--scenario", "{d}/none.yaml"], "none.yaml"),
    ("scenario-binary", ["--rendered-frames", "2", "--scenario", "{d}/famfile"], "famfile"),
    ("resume-nothing", ["--resume"], "--resume"),
    ("frames-dir-a-file", ["--frames-dir", "{d}/f"], "--frames-dir"),
]:
    case(f"falsepos-{name}", "arguments", [*FP, *extra], word, files={"famfile": bytes(range(256)), "f": "x"})
case("falsepos-out-a-file", "outputs", [*FP[:1], "-o", "{d}/f", *FP[3:]], "{d}/f", files={"f": "x"})

# report: results folders, damaged or not one; options
RUN = "{d}/r"
RESULT_FAULTS = {
    "missing": None,
    "empty-folder": lambda d, run, name: (d / name).mkdir(),
    "a-file": lambda d, run, name: (d / name).write_text("x"),
    "frames-truncated": copy_run(truncate("frames.parquet")),
    "frames-junk": copy_run(replace_with("frames.parquet", b"PAR1" + b"\x00" * 500 + b"PAR1")),
    "frames-missing": copy_run(remove("frames.parquet")),
    "results-truncated": copy_run(truncate("results.parquet", 1000)),
    "results-empty": copy_run(replace_with("results.parquet", b"")),
    "results-wrong-table": copy_run(lambda f: shutil.copyfile(f / "poses.parquet", f / "results.parquet")),
    "poses-binary": copy_run(replace_with("poses.parquet", bytes(range(256)) * 8)),
    "run-json-truncated": copy_run(truncate("run.json", 30)),
    "run-json-binary": copy_run(replace_with("run.json", bytes(range(256)))),
    "run-json-list": copy_run(replace_with("run.json", b"[1, 2]")),
    "run-json-deep": copy_run(replace_with("run.json", b"[" * 50_000 + b"]" * 50_000)),
}
for name, make in RESULT_FAULTS.items():
    files = {} if make is None else {"r": make}
    for report in ("layout", "sweep", "thesis", "lens"):
        if report != "layout" and name not in ("missing", "frames-truncated", "results-wrong-table", "run-json-binary"):
            continue
        case(f"report-{report}-{name}", "caches", ["report", report, RUN, "-o", "{d}/rep.html"], "{d}/r", files=files)
case("report-no-results", "arguments", ["report", "layout", "-o", "{d}/rep.html"], "RESULTS")
for name, extra, word in [
    ("range-min-words", ["--range-min", "near"], "--range-min"),
    ("range-min-no-unit", ["--range-min", "5"], "--range-min"),
    ("range-inverted", ["--range-min", "5m", "--range-max", "1m"], "5m .. 1m"),
    ("range-negative", ["--range-min", "-5m"], "--range-min"),
    ("range-nan", ["--range-max", "nanm"], "--range-max"),
    ("min-recall-zero", ["--min-recall", "0"], "--min-recall"),
    ("min-recall-1.5", ["--min-recall", "1.5"], "--min-recall"),
    ("min-recall-nan", ["--min-recall", "nan"], "--min-recall"),
    ("budget-negative", ["--budget-hz", "-1"], "--budget-hz"),
    ("budget-inf", ["--budget-hz", "inf"], "--budget-hz"),
    ("out-a-folder", ["-o", "{d}"], "-o"),
    ("out-under-a-file", ["-o", "{d}/f/rep.html"], "{d}/f"),
    ("out-read-only", ["-o", "{ro}/rep.html"], "Read-only"),
]:
    argv = ["report", "layout", "{run}", *(["-o", "{d}/rep.html"] if "-o" not in extra else []), *extra]
    case(f"report-layout-{name}", "arguments", argv, word, files={"f": "x"})
for name, extra, word in [
    ("camera-unknown", ["--camera", "no-such-camera"], "--camera"),
    ("camera-binary", ["--camera", "{d}/famfile"], "famfile"),
    ("camera-bomb", ["--camera", "{d}/bomb.yaml"], "bomb.yaml"),
    ("cell-size-negative", ["--cell-size", "-1mm"], "--cell-size"),
    ("marker-width-zero", ["--marker-width", "0m"], "--marker-width"),
    ("sensor-width-nan", ["--sensor-width", "nanmm"], "--sensor-width"),
    ("array-unknown", ["--array", "no-such-layout"], "--array"),
    ("inner-width-words", ["--inner-width", "small"], "--inner-width"),
]:
    case(f"report-lens-{name}", "arguments", ["report", "lens", "{run}", "-o", "{d}/rep.html", *extra], word,
         files={"famfile": bytes(range(256)), "bomb.yaml": ALIAS_BOMB})
case("report-sweep-range-words", "arguments", ["report", "sweep", "{run}", "-o", "{d}/rep.html", "--range-min", "x"],
     "--range-min")

# export: the run folder and its frames, damaged; options
EXPORT_FAULTS = {
    "missing": None,
    "a-file": lambda d, run, name: (d / name).write_text("x"),
    "empty-folder": lambda d, run, name: (d / name).mkdir(),
    "truth-truncated": copy_run(truncate("frames/*.json", 50)),
    "truth-binary": copy_run(replace_with("frames/*.json", bytes(range(256)))),
    "png-truncated": copy_run(truncate("frames/*.png", 300)),
    "png-swapped": copy_run(lambda f: shutil.copyfile(sorted(f.glob("frames/*.png"))[1],
                                                      sorted(f.glob("frames/*.png"))[0])),
    "png-missing": copy_run(lambda f: sorted(f.glob("frames/*.png"))[0].unlink()),
    "frames-table-truncated": copy_run(truncate("frames.parquet")),
}
for name, make in EXPORT_FAULTS.items():
    files = {} if make is None else {"r": make}
    for fmt in ("coco", "bop"):
        if fmt == "bop" and name not in ("missing", "truth-truncated", "png-swapped"):
            continue
        case(f"export-{fmt}-{name}", "caches", ["export", fmt, RUN, "-o", OUT, "--no-progress"], "{d}/r", files=files)
for name, extra, word in [
    ("out-a-file", ["-o", "{d}/f"], "{d}/f"),
    ("out-not-empty", ["-o", "{d}/full"], "{d}/full"),
    ("arrays-missing", ["-o", OUT, "--arrays", "{d}/none"], "--arrays"),
    ("frames-dir-a-file", ["-o", OUT, "--frames-dir", "{d}/f"], "--frames-dir"),
    ("bop-scale-zero", ["-o", OUT, "--pinhole-scale", "0"], "--pinhole-scale"),
    ("bop-scale-nan", ["-o", OUT, "--pinhole-scale", "nan"], "--pinhole-scale"),
    ("bop-scale-negative", ["-o", OUT, "--pinhole-scale", "-1"], "--pinhole-scale"),
    ("bop-split-traversal", ["-o", OUT, "--split", "../escape"], "--split"),
    ("bop-split-empty", ["-o", OUT, "--split", ""], "--split"),
    ("bop-split-slash", ["-o", OUT, "--split", "a/b"], "--split"),
]:
    fmt = "bop" if name.startswith("bop") else "coco"
    case(f"export-{fmt}-{name}", "arguments", ["export", fmt, "{run}", *extra, "--no-progress"], word,
         files={"f": "x", "full": lambda d, run, n: ((d / n).mkdir(), (d / n / "keep.txt").write_text("mine"))})

# the top level
case("top-unknown-command", "arguments", ["frobnicate"], "frobnicate")
case("top-unknown-option", "arguments", ["--frobnicate"], "--frobnicate")

# the ones that hung or ate memory, in a process of their own with its peak memory measured
BOMB_SCENARIO = scenario() + "reference:\n" + "".join("  " + ln + "\n" for ln in ALIAS_BOMB.splitlines())
for name, argv, word in [
    ("bench-frames-billion", ["bench", GOOD, "-o", OUT, "--frames", "1000000000"], "--frames"),
    ("families-ids-billion", ["families", "show", "tagCustom48h12[0-999999999]"], "65,536"),
    ("markers-recursive-ids-billion", ["markers", "array", "recursive", "--family", "tagCustom48h12", "--ids",
                                       "0-999999999", "--size", "24in", "-o", M], "65,536"),
    ("render-16384x12288", ["render", "{d}/sc.yaml", "-o", OUT, "--width", "16384", "--height", "12288"], "--width"),
    ("bench-alias-bomb", ["bench", S, "-o", OUT], "aliases"),
]:
    case(f"process-{name}", "process", argv, word, process=True, files={**GOOD_SCENE, "s.yaml": BOMB_SCENARIO})


def _huge_png(path: Path) -> None:
    """A valid PNG header claiming 100000 x 100000 pixels (a decompression bomb's first bytes)."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", 100_000, 100_000, 8, 0, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 1000)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b""))
