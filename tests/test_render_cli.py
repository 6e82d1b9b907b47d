"""The `deckmark render` command: frames, resume, contact sheet, one-line errors."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(*args):
    return subprocess.run([sys.executable, "-m", "deckmark", "render", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


def test_render_cli_writes_frames_resumes_and_previews(tmp_path):
    args = [str(ROOT / "scenarios/render/thesis-faceon.yaml"), "-o", str(tmp_path), "--spp", "2", "--width", "160",
            "--height", "120", "--quiet", "--sweep", "pose.range_m=1.0,1.5", "--preview", str(tmp_path / "sheet.png")]
    first = _run(*args)
    assert first.returncode == 0, first.stderr
    lines = [json.loads(line) for line in first.stdout.splitlines() if line.startswith("{")]
    assert len(lines) == 2 and all(rec["rendered"] for rec in lines)
    assert [rec["range_m"] for rec in lines] == [1.0, 1.5]
    for rec in lines:
        fid = rec["frame_id"]
        for ext in ("png", "exr", "json"):
            assert (tmp_path / "frames" / f"{fid}.{ext}").is_file()
    assert (tmp_path / "sheet.png").stat().st_size > 1000
    again = _run(*args)
    assert again.returncode == 0
    assert [json.loads(line)["rendered"] for line in again.stdout.splitlines() if line.startswith("{")] == [False, False]


def test_render_cli_bad_input_is_one_line_and_writes_nothing(tmp_path):
    scene = tmp_path / "bad.yaml"
    scene.write_text("marker: {array: thesis_48h12_24in}\npose: {range_m: 2ft, tilt_deg: 3}\n")
    res = _run(str(scene), "-o", str(tmp_path / "out"))
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0
    assert "field 'pose.tilt_deg'" in res.stderr and "unknown field" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists()
    res = _run(str(ROOT / "scenarios/render/thesis-hover.yaml"), "-o", str(tmp_path / "out"), "--set", "marker.array=nope")
    assert res.returncode == 2 and "field 'marker.array'" in res.stderr
    listed = tmp_path / "list.yaml"
    listed.write_text("- 1\n")
    hover = str(ROOT / "scenarios/render/thesis-hover.yaml")
    for args, words in (([str(listed), "--sweep", "pose.range_m=1,2"], f"{listed}: expected a mapping"),
                        ([hover, "--set", "pose.range_m=[1"], "--set, field 'pose.range_m': expected a YAML value"),
                        ([hover, "--sweep", "=1,2"], "--sweep: expected FIELD=V1,V2"),
                        ([hover, "--sweep", "pose.range_m=2m,-1m"], f"{hover}, field 'pose.range_m'")):
        res = _run(*args, "-o", str(tmp_path / "out"))
        assert res.returncode == 2 and res.stderr.strip().count("\n") == 0, res.stderr
        assert words in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists()
    (tmp_path / "file").write_text("")
    res = _run(hover, "-o", str(tmp_path / "file" / "out"), "--spp", "1")   # found before rendering
    assert res.returncode == 2 and "field 'out_dir': cannot create the frames folder" in res.stderr, res.stderr


def test_render_cli_spp_auto_and_a_bad_spp(tmp_path):
    # --spp auto: one pilot choice for the two ranges (one scene class), in the truth of both
    args = [str(ROOT / "scenarios/render/thesis-faceon.yaml"), "-o", str(tmp_path), "--spp", "auto",
            "--target-noise-ratio", "0.8", "--width", "160", "--height", "120", "--quiet",
            "--sweep", "pose.range_m=1.0,1.5"]
    res = _run(*args)
    assert res.returncode == 0, res.stderr
    truths = [json.loads(p.read_text())["render"] for p in (tmp_path / "frames").glob("*.json")]
    assert len(truths) == 2 and len({t["spp"] for t in truths}) == 1
    assert all(t["spp_auto"]["target_noise_ratio"] == 0.8 and t["spp_auto"]["noise_ratio"] <= 0.8 for t in truths)
    assert len(list((tmp_path / "spp_auto").glob("*.json"))) == 1
    bad = _run(args[0], "-o", str(tmp_path), "--spp", "lots")
    assert bad.returncode == 2 and "--spp" in bad.stderr and "'auto'" in bad.stderr
