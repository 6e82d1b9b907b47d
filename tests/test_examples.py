"""Every script in examples/ runs, as a user would run it, and prints and writes what it says.

Each runs as a subprocess of the project's Python in a temporary working folder (so its out/
lands there), and its output is read back: the figures it prints must be within sane ranges,
and the files it writes must be there and readable.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def run_example(name: str, cwd: Path, *args: str) -> str:
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, f"{name} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def numbers(pattern: str, text: str) -> list[tuple[float, ...]]:
    return [tuple(float(g) for g in m.groups()) for m in re.finditer(pattern, text)]


def test_every_example_is_tested_and_listed():
    scripts = sorted(p.name for p in EXAMPLES.glob("*.py"))
    tested = {n.removeprefix("test_").replace("_example", "") + ".py" for n in globals() if n.startswith("test_")}
    assert scripts and set(scripts) <= tested, set(scripts) - tested
    listing = (EXAMPLES / "README.md").read_text()
    assert all(f"`{s}`" in listing for s in scripts)


def test_render_and_detect_example(tmp_path):
    out = run_example("render_and_detect.py", tmp_path)
    [(corner_err,)] = numbers(r"tag36h11 id 0: hamming \d+, side_px [\d.]+, corner_err_px ([\d.]+)", out)
    assert corner_err < 1.0, out
    [(range_m, trans_err, rot_err)] = numbers(r"range_m ([\d.]+), trans_err_m ([\d.]+), rot_err_deg ([\d.]+)", out)
    assert abs(range_m - 1.5) < 0.05 and trans_err < 0.05 and rot_err < 2.0, out
    assert len(list((tmp_path / "out/examples/frames").glob("*.png"))) == 1
    # the frame is kept: a second run reads it and prints the same figures
    assert run_example("render_and_detect.py", tmp_path) == out


@pytest.fixture(scope="module")
def tiny_bench(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("tiny-bench")
    return cwd, run_example("bench_recall.py", cwd)


def test_bench_recall_example(tiny_bench):
    cwd, out = tiny_bench
    assert re.search(r"^6 frames rendered, 6 parts scored, 0 found done$", out, re.M), out
    rows = re.findall(r"tag36h11  bits_corrected (\d)  range_bin_m\s+([\d.]+)  recall ([\d.]+) "
                      r"\[([\d.]+), ([\d.]+)\]  n (\d+)", out)
    assert sorted((int(b), float(r)) for b, r, *_ in rows) == [(0, 1.0), (0, 8.0), (2, 1.0), (2, 8.0)], out
    recall = {}
    for bits, range_m, rec, lo, hi, n in rows:
        rec, lo, hi = float(rec), float(lo), float(hi)
        assert 0.0 <= lo <= rec <= hi <= 1.0 and int(n) == 2
        # an exact interval on 2 frames is wide: never narrower than 0.84
        assert hi - lo > 0.8
        recall[(int(bits), float(range_m))] = rec
    for bits in (0, 2):  # a cell of 6 px at 1 m, under one pixel at 8 m
        assert recall[(bits, 1.0)] >= recall[(bits, 8.0)]
    page = cwd / "out/tiny-test/report-sweep.html"
    assert page.stat().st_size > 10_000 and "</html>" in page.read_text()


def test_plot_recall_example(tiny_bench):
    import matplotlib.image

    cwd, _ = tiny_bench
    out = run_example("plot_recall.py", cwd)  # no RUN given: it benches out/tiny-test, which resumes
    assert re.search(r"wrote out/tiny-test/recall_vs_range\.png: 4 range bins over 8 frames", out), out
    png = cwd / "out/tiny-test/recall_vs_range.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert matplotlib.image.imread(png).shape[:2] == (400, 600)
    other = cwd / "elsewhere.png"
    run_example("plot_recall.py", cwd, "out/tiny-test", str(other))
    assert other.stat().st_size > 5_000


def test_compare_settings_example(tmp_path):
    out = run_example("compare_settings.py", tmp_path)
    [(range_m, px_per_cell)] = numbers(r"range_m ([\d.]+), px_per_cell ([\d.]+)", out)
    assert range_m == 4.0 and 1.5 < px_per_cell < 3.0, out
    lines = re.findall(r"quad_decimate (\d): found \[([\d, ]*)\], nquads (\d+), host_time_ms ([\d.]+), "
                       r"corner_err_px ([\d.]+|-)  \(config ([0-9a-f]{8})\)", out)
    assert [d for d, *_ in lines] == ["2", "1"], out
    by = {d: rest for d, *rest in lines}
    found, _, time_ms, err, _ = by["1"]
    assert found == "0" and float(err) < 1.0 and 0 < float(time_ms) < 1000, out
    assert by["1"][-1] != by["2"][-1]  # two configurations, two config ids


def test_family_theory_example(tmp_path):
    out = run_example("family_theory.py", tmp_path)
    assert "tagCustom48h12[0,1,2,3]: 4 codes of 48 bits, minimum Hamming distance 12" in out, out
    rows = numbers(r"(?m)^\s*(\d)\s+([\d.e+-]+)\s+([\d.e+-]+)\s+(\d+)\s+([\d.]+)\s+ok$", out)
    assert [int(r[0]) for r in rows] == [0, 1, 2, 3], out
    for k, pct, pct4, table_bytes, _ in rows:
        # Table 3.1's formula, computed here: 4 codes, words within k bits of each
        expected = 100.0 * 4 * sum(math.comb(48, i) for i in range(int(k) + 1)) / 2.0 ** 48
        assert pct == pytest.approx(expected, rel=1e-5) and pct4 == pytest.approx(4 * expected, rel=1e-5)
    assert int(rows[2][3]) == 442_560  # the thesis's "432 Kb" (section 3.6)
    other = run_example("family_theory.py", tmp_path, "tag36h11")
    assert "tag36h11: 587 codes of 36 bits, minimum Hamming distance 11" in other


@pytest.mark.slow
def test_readme_python_api_snippet(tmp_path):
    """The README's Python API example runs as printed (a 640x480 render and the tiny bench)."""
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## Python API"):]
    code = section[section.index("```python\n") + len("```python\n"):section.index("```\n", 10)]
    assert len(code.strip().splitlines()) <= 12
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"(?m)^2\s+2\s+1\.672618e-09\s+0\.442560$", proc.stdout), proc.stdout
    assert proc.stdout.strip().endswith("out/tiny-test/report-sweep.html")
    assert (tmp_path / "out/tiny-test/report-sweep.html").is_file()
    assert len(list((tmp_path / "out/api/frames").glob("*.exr"))) == 1
