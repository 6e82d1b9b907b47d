"""Caches verify what they vouch for: a damaged part or frame is reported once, redone, and the
rerun equals a clean run (real renders of the tiny scenario, real Parquet, real PNG/EXR)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest

from deckmark import store
from deckmark.bench.sweep import run_scenario

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "scenarios" / "tiny-test.yaml"
TIMINGS = {"host_time_s", "host_time_median_s"}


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


def _compare(a: Path, b: Path) -> None:
    for name in ("results", "frames", "poses"):
        x, y = pd.read_parquet(a / f"{name}.parquet"), pd.read_parquet(b / f"{name}.parquet")
        drop = [c for c in x.columns if c in TIMINGS]
        pd.testing.assert_frame_equal(x.drop(columns=drop), y.drop(columns=drop))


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
    _compare(out, clean)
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
