"""Variant choice: LLVM >= 18 found by itself, and a one-line fallback (never a crash) without it."""

import os
import subprocess
import sys
from pathlib import Path

from deckmark.render.variant import MIN_LLVM_MAJOR, _llvm_major, find_llvm

ROOT = Path(__file__).resolve().parents[1]


def test_llvm_versions_are_read_from_library_names():
    assert _llvm_major("/x/libLLVM-19.so") == 19
    assert _llvm_major("/x/libLLVM.so.19.1") == 19
    assert _llvm_major("/usr/lib/llvm-15/lib/libLLVM-15.so.1") == 15
    found = find_llvm()
    assert found is None or (_llvm_major(found) or MIN_LLVM_MAJOR) >= MIN_LLVM_MAJOR


def _run(code: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("DECKMARK_RENDER_VARIANT", "DRJIT_LIBLLVM_PATH")}
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)


def test_an_old_llvm_already_loaded_falls_back_to_scalar_with_one_warning(tmp_path):
    # Importing Dr.Jit before deckmark.render, with no DRJIT_LIBLLVM_PATH, loads the system's
    # default LLVM (15 on Debian 12), which would abort at the first kernel.
    code = f"""
import os
os.environ.pop("DRJIT_LIBLLVM_PATH", None)
import drjit
from deckmark.render.variant import ensure_variant, loaded_llvm_ok
ok = loaded_llvm_ok()
v = ensure_variant()
print("variant", v, ok)
from deckmark.render.frame import render_frame
rec = render_frame({{"marker": None, "camera": {{"width_px": 32, "height_px": 24}}, "render": {{"spp": 1}}}}, {str(tmp_path)!r})
print("rendered", rec.png_path.is_file())
"""
    res = _run(code)
    assert res.returncode == 0, res.stderr
    out = dict(line.split(" ", 1) for line in res.stdout.splitlines())
    variant, ok = out["variant"].split()
    if ok == "True":      # the default LLVM here is new enough: nothing to fall back from
        assert variant.startswith(("llvm", "cuda"))
    else:
        assert variant == "scalar_rgb"
        warnings = [line for line in res.stderr.splitlines() if "warning" in line]
        assert len(warnings) == 1 and "scalar_rgb" in warnings[0]
    assert out["rendered"] == "True"


def test_importing_deckmark_render_first_gives_the_llvm_variant():
    res = _run("import deckmark.render\nfrom deckmark.render.variant import ensure_variant\nprint(ensure_variant())")
    assert res.returncode == 0, res.stderr
    if find_llvm() is not None:
        assert res.stdout.strip() in ("llvm_ad_mono", "cuda_ad_mono")
        assert "warning" not in res.stderr
