"""Caches verify what they vouch for: a damaged part or frame is reported once, redone, and the
rerun equals a clean run (real renders of the tiny scenario, real Parquet, real PNG/EXR)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from deckmark import store
from deckmark.bench.sweep import run_scenario
from run_tables import assert_same_run

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "scenarios" / "tiny-test.yaml"


def test_manifest_catches_truncation_replacement_and_absence(tmp_path):
    for name, data in (("a.bin", b"x" * 1000), ("b.bin", b"y" * 10)):
        (tmp_path / name).write_bytes(data)
    store.write_manifest(tmp_path, ["a.bin", "b.bin"])
    assert store.verify_manifest(tmp_path, ["a.bin", "b.bin"]) == []
    (tmp_path / "a.bin").write_bytes(b"x" * 999)
    assert store.verify_manifest(tmp_path, ["a.bin"]) == ["a.bin has 999 bytes, its record says 1000"]
    (tmp_path / "a.bin").write_bytes(b"z" * 1000)  # same size, other content
    assert "SHA-256 differs" in store.verify_manifest(tmp_path, ["a.bin"])[0]
    (tmp_path / "b.bin").unlink()
    assert "cannot be read" in store.verify_manifest(tmp_path, ["b.bin"])[0]
    (tmp_path / store.MANIFEST_NAME).unlink()
    assert store.verify_manifest(tmp_path, ["a.bin"]) == ["manifest.json is missing"]


def test_seal_round_trips_and_refuses_a_changed_record():
    record = {"frames": [1, 2, 3], "status": "ok"}
    sealed = store.seal(record)
    assert store.unseal(sealed) == record
    sealed["content"]["frames"][0] = 9
    with pytest.raises(ValueError, match="seal"):
        store.unseal(sealed)
    with pytest.raises(ValueError):
        store.unseal(record)
    # sealed under its key: the same valid record under another key's name fails
    keyed = store.seal(record, name="a1")
    assert store.unseal(keyed, name="a1") == record
    with pytest.raises(ValueError, match="seal"):
        store.unseal(keyed, name="b2")




@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    out = tmp_path_factory.mktemp("clean")
    run_scenario(TINY, out, progress=False)
    return out


def test_damaged_parts_and_frames_are_redone_and_the_rerun_equals_a_clean_run(clean, tmp_path, capfd):
    out = tmp_path / "run"
    shutil.copytree(clean, out)
    parts = sorted(p for p in (out / "parts").iterdir() if not p.name.startswith("."))
    frames = sorted((out / "frames").glob("*.json"))
    pngs = sorted((out / "frames").glob("*.png"))
    # a part's table cut short; another part's manifest lost; a frame's truth cut short; a
    # frame's PNG replaced by another valid frame's (the case that silently moved recall
    # before); a frame's EXR cut short
    victim = parts[0] / "results.parquet"
    victim.write_bytes(victim.read_bytes()[:100])
    (parts[1] / store.MANIFEST_NAME).unlink()
    frames[0].write_text(frames[0].read_text()[:50])
    shutil.copyfile(pngs[2], pngs[1])
    exr = pngs[3].with_suffix(".exr")
    exr.write_bytes(exr.read_bytes()[:200])
    capfd.readouterr()
    result = run_scenario(TINY, out, progress=False)
    err = capfd.readouterr().err
    assert err.count("failed its check") >= 5, err
    assert f"parts/{parts[0].name}" in err and "results.parquet has 100 bytes" in err
    assert "manifest.json is missing" in err and f"{pngs[1].name} has" in err
    # the frames whose files failed were rendered again (the others were not), and the parts
    # that failed were set aside, not deleted
    assert result.frames_rendered == 3
    assert len(list((out / "parts" / ".failed").glob("*/*"))) == 2
    assert_same_run(out, clean, summary=False)
    # a second rerun finds everything sound: nothing redone, nothing reported
    again = run_scenario(TINY, out, progress=False)
    assert again.frames_rendered == 0 and again.parts_written == 0
    assert "failed its check" not in capfd.readouterr().err


def test_two_runs_on_one_folder_render_every_frame_once(tmp_path):
    import re
    import subprocess
    import sys

    out = tmp_path / "shared"
    cmd = [sys.executable, "-m", "deckmark", "bench", str(TINY), "-o", str(out), "--no-progress"]
    procs = [subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outputs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [e[-2000:] for _, e in outputs]
    rendered = [int(re.search(r"(\d+) frames rendered", o).group(1)) for o, _ in outputs]
    scored = [int(re.search(r"(\d+) parts scored", o).group(1)) for o, _ in outputs]
    # 6 frames and 6 parts between them, each made by one run only
    assert sum(rendered) == 6 and sum(scored) == 6, (rendered, scored)
    assert len(list((out / "frames").glob("*.png"))) == 6


def test_damaged_merged_tables_are_made_again_from_the_parts(clean, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(clean, out)
    (out / "results.parquet").write_bytes((out / "results.parquet").read_bytes()[:100])
    (out / "frames.parquet").write_bytes(b"PAR1" + bytes(500) + b"PAR1")
    (out / "poses.parquet").unlink()
    (out / "summary.csv").write_text("")
    (out / "run.json").write_text("{")
    result = run_scenario(TINY, out, progress=False)
    assert result.frames_rendered == 0 and result.parts_written == 0
    assert_same_run(out, clean)


@pytest.mark.parametrize("damage", ["truncated", "edited", "another-entry"])
def test_a_damaged_emulated_arm_cost_entry_is_redone(damage, capfd):
    import json
    import time

    import numpy as np

    from deckmark.bench.armcost.cost import frame_costs
    from deckmark.bench.armcost.toolchain import cache_dir, find_tools
    from deckmark.errors import MissingToolError

    try:
        find_tools()
    except MissingToolError as exc:
        pytest.skip(f"ARM cross tools not installed (scripts/setup.d/30-armcost.sh installs them): {exc}")
    results = cache_dir() / "results"
    # images of their own (random, seeded by the clock), so the entries are this test's alone
    rng = np.random.default_rng(time.time_ns())
    images = [(rng.random((120, 160)) * 255).astype(np.uint8) for _ in range(2)]
    config = {"family": "tag16h5", "bits_corrected": 0}
    before = set(results.glob("*.json")) if results.is_dir() else set()
    first = frame_costs([images[0]], config)
    frame_costs([images[1]], config)
    ours = sorted(set(results.glob("*.json")) - before, key=lambda p: p.stat().st_mtime_ns)
    assert len(ours) == 2
    try:
        entry, other = ours
        if damage == "truncated":
            entry.write_text(entry.read_text()[:40])
        elif damage == "edited":  # still valid JSON, one count changed
            data = json.loads(entry.read_text())
            data["content"]["heap_peak_bytes"] += 1
            entry.write_text(json.dumps(data))
        else:  # a valid, sealed entry under this entry's name
            entry.write_bytes(other.read_bytes())
        capfd.readouterr()
        again = frame_costs([images[0]], config)
        err = capfd.readouterr().err
        assert err.count("failed its check") == 1 and entry.name in err, err
        assert again == first
        assert store.unseal(json.loads(entry.read_text()), name=entry.stem)  # redone and sealed again
        assert frame_costs([images[0]], config) == first and "failed" not in capfd.readouterr().err
    finally:
        for p in ours:
            p.unlink(missing_ok=True)
