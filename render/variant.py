"""Which Mitsuba variant this process renders with, chosen once.

Order of preference: ``cuda_ad_*`` when an NVIDIA driver is present, ``llvm_ad_*`` when an
LLVM >= 18 shared library is found, otherwise ``scalar_rgb`` with one warning line. Dr.Jit's
LLVM backend aborts the whole process at its first kernel with Debian 12's default LLVM 15
("Cannot select: fminimum"), so an LLVM older than 18 is never handed to it.

LLVM is looked for, in order: ``$DRJIT_LIBLLVM_PATH``; the folder
``scripts/setup.d/20-llvm.sh`` unpacks Debian's libllvm19 into (``<repo>/.cache/llvm``);
the system's library folders.
"""

from __future__ import annotations

import ctypes.util
import glob
import os
import re
import shutil
import sys
import threading
from pathlib import Path

from deckmark.errors import DeckmarkError

_REPO_ROOT = Path(__file__).resolve().parents[1]
MIN_LLVM_MAJOR = 18
KNOWN_VARIANTS = ("cuda_ad_mono", "cuda_ad_rgb", "llvm_ad_mono", "llvm_ad_rgb", "scalar_rgb")

_chosen: str | None = None
_choosing = threading.Lock()


def _llvm_major(path: str) -> int | None:
    name = os.path.basename(os.path.realpath(path))
    for pattern in (r"libLLVM-(\d+)", r"libLLVM\.so\.(\d+)", r"libLLVM(\d+)"):
        match = re.search(pattern, name)
        if match:
            return int(match.group(1))
    match = re.search(r"llvm-(\d+)", path)
    return int(match.group(1)) if match else None


def find_llvm() -> str | None:
    """Path of an LLVM >= 18 shared library usable by Dr.Jit, or None."""
    env = os.environ.get("DRJIT_LIBLLVM_PATH")
    if env and os.path.exists(env):
        major = _llvm_major(env)
        if major is None or major >= MIN_LLVM_MAJOR:
            return env
    candidates: list[str] = []
    for root in (_REPO_ROOT / ".cache" / "llvm", Path(os.environ.get("DECKMARK_LLVM_DIR", "/nonexistent"))):
        candidates += glob.glob(str(root / "usr" / "lib" / "*" / "libLLVM*.so*"))
        candidates += glob.glob(str(root / "lib" / "libLLVM*.so*"))
    candidates += glob.glob("/usr/lib/*/libLLVM*.so*") + glob.glob("/usr/lib/llvm-*/lib/libLLVM*.so*")
    candidates += glob.glob("/usr/local/lib/libLLVM*.so*")
    best: tuple[int, str] | None = None
    for path in candidates:
        major = _llvm_major(path)
        if major is not None and major >= MIN_LLVM_MAJOR and (best is None or major > best[0]):
            best = (major, path)
    return best[1] if best else None


def has_cuda() -> bool:
    """Whether an NVIDIA driver library is present (a GPU is then assumed)."""
    if os.environ.get("DECKMARK_NO_CUDA"):
        return False
    return bool(ctypes.util.find_library("cuda")) or bool(glob.glob("/usr/lib/*/libcuda.so*")) \
        or shutil.which("nvidia-smi") is not None and bool(glob.glob("/dev/nvidia0"))


def prepare_llvm() -> str | None:
    """Point Dr.Jit at an LLVM >= 18 (``DRJIT_LIBLLVM_PATH``) if it has not loaded one yet.

    Dr.Jit loads LLVM when it is first imported, so this must run before ``import drjit`` or
    ``import mitsuba``; ``import deckmark.render`` runs it. Returns the library's path.
    """
    if "drjit" in sys.modules:
        return os.environ.get("DRJIT_LIBLLVM_PATH")
    llvm = find_llvm()
    if llvm is not None:
        os.environ["DRJIT_LIBLLVM_PATH"] = llvm
    return llvm


def loaded_llvm_ok() -> bool:
    """Whether the LLVM that Dr.Jit loaded (or will load) is new enough for its LLVM backend."""
    if "drjit" not in sys.modules:
        return find_llvm() is not None
    import drjit as dr

    try:
        version = dr.detail.llvm_version()
    except Exception:
        return False
    return bool(version) and version[0] >= MIN_LLVM_MAJOR


def choose_variant(mono: bool = True) -> str:
    """The best variant available here (without setting it)."""
    color = "mono" if mono else "rgb"
    if has_cuda():
        return f"cuda_ad_{color}"
    if loaded_llvm_ok():
        return f"llvm_ad_{color}"
    return "scalar_rgb"


def ensure_variant(variant: str | None = None) -> str:
    """Set the Mitsuba variant once per process and return it.

    Parameters
    ----------
    variant : str, optional
        A variant name to ask for (default: ``$DECKMARK_RENDER_VARIANT``, else the best
        available); the first call decides. A later call asking for a
        different variant gets a DeckmarkError (Mitsuba keeps one variant per process here, so
        that plugins and scene dictionaries built earlier stay valid).
    """
    if _chosen is None:
        with _choosing:    # threads of one process (the bench's Dask worker) set it once, not at once
            return _set_variant(variant)
    return _set_variant(variant)


def _set_variant(variant: str | None) -> str:
    global _chosen
    if _chosen is not None:
        if variant is not None and variant != _chosen:
            raise DeckmarkError(f"this process already renders with {_chosen!r}; start a new process "
                                f"for {variant!r}", field="variant")
        return _chosen
    if variant is not None and variant not in KNOWN_VARIANTS:
        raise DeckmarkError(f"unknown variant {variant!r}; expected one of {list(KNOWN_VARIANTS)}",
                            field="variant")
    prepare_llvm()
    if variant is None and os.environ.get("DECKMARK_RENDER_VARIANT"):
        variant = os.environ["DECKMARK_RENDER_VARIANT"]
        if variant not in KNOWN_VARIANTS:
            raise DeckmarkError(f"unknown variant {variant!r}; expected one of {list(KNOWN_VARIANTS)}",
                                source="DECKMARK_RENDER_VARIANT")
    wanted = variant or choose_variant()
    if wanted.startswith("llvm") and not loaded_llvm_ok():
        why = ("Dr.Jit was imported before deckmark.render and loaded an older LLVM" if "drjit" in sys.modules
               else "none found")
        raise DeckmarkError(f"{wanted} needs LLVM >= {MIN_LLVM_MAJOR} ({why}); run scripts/setup.d/20-llvm.sh, "
                            "set DRJIT_LIBLLVM_PATH, or import deckmark.render before drjit/mitsuba", field="variant")
    if wanted.startswith("scalar") and variant is None:
        why = ("Dr.Jit was imported before deckmark.render and loaded an LLVM older than 18" if "drjit" in sys.modules
               and find_llvm() else f"no LLVM >= {MIN_LLVM_MAJOR} found (run scripts/setup.d/20-llvm.sh)")
        print(f"deckmark.render: warning: {why}; rendering with the slow scalar_rgb variant", file=sys.stderr)
    import mitsuba as mi

    if wanted not in mi.variants():
        raise DeckmarkError(f"this Mitsuba build lacks {wanted!r}; it has {mi.variants()}", field="variant")
    try:
        mi.set_variant(wanted)
    except Exception as exc:  # a backend that fails to start: fall back rather than crash
        if wanted == "scalar_rgb":
            raise
        print(f"deckmark.render: warning: {wanted} failed to start ({exc}); rendering with scalar_rgb",
              file=sys.stderr)
        wanted = "scalar_rgb"
        mi.set_variant(wanted)
    _chosen = wanted
    _register_plugins()
    return wanted


_plugins_for: str | None = None


def _register_plugins() -> None:
    """deckmark's own Mitsuba plugins for the active variant, once per variant: the camera
    (``camera_sensor.PLUGIN_NAME``), the path tracer ``deckpath`` (``integrator.NAME``) and the
    distance wrapper ``deckdistance`` (``integrator.DISTANCE_NAME``)."""
    global _plugins_for
    import mitsuba as mi

    from . import camera_sensor, integrator

    if _plugins_for == mi.variant():
        return
    camera, tracer = camera_sensor.plugin_class(), integrator.plugin_class()
    distance = integrator.distance_plugin_class()
    mi.register_sensor(camera_sensor.PLUGIN_NAME, lambda props: camera(props))
    mi.register_integrator(integrator.NAME, lambda props: tracer(props))
    mi.register_integrator(integrator.DISTANCE_NAME, lambda props: distance(props))
    _plugins_for = mi.variant()

