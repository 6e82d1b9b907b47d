"""The compiled per-frame readout of libapriltag's detections (``apriltag_frame.c``).

:class:`~deckmark.bench.detect.apriltag.AprilTagDetector` still calls libapriltag
through ctypes; this small C file only makes the call and copies the detections out, so
that Python makes one call per frame and reads a few numbers per detection. Copied from
Python, the detections cost 10-100 microseconds a frame, most of it because the caches are
cold right after the detector has run: every Python object made or touched then costs a
trip to memory (``bench/speed/detect_speed.py`` measures both readouts).

The C file does not link against libapriltag: it receives the addresses of
``apriltag_detector_detect`` and ``apriltag_detections_destroy`` in a context
(:class:`frame_ctx`), and the struct layouts it was compiled with are compared with the
ctypes declarations before the first frame.

It is compiled once with the system C compiler (``cc -O2 -shared -fPIC``) into
``.cache/native/`` (``DECKMARK_NATIVE_CACHE`` overrides it); ``scripts/setup.sh`` does it
ahead of time. Which readout a detector uses: ``DECKMARK_APRILTAG_READOUT`` = ``auto``
(the default: compiled if it builds, else the Python readout with one warning), ``c``
(compiled or an error) or ``python``. Both give the same records, bit for bit
(``tests/test_detect_apriltag.py``).

Run ``python -m deckmark.bench.detect.apriltag_frame`` to build it and print where it is.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import threading
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np

from deckmark.errors import DeckmarkError, MissingToolError

from .interface import Detection

READOUT_ENV = "DECKMARK_APRILTAG_READOUT"
READOUTS = ("auto", "c", "python")
CACHE_ENV = "DECKMARK_NATIVE_CACHE"
SOURCE = Path(__file__).with_name("apriltag_frame.c")
CFLAGS = ("-O2", "-std=c99", "-shared", "-fPIC")
# as in apriltag_frame.c
ROW_WORDS = 23
MAX_FAMILIES = 64
_ROW_BYTES = 8 * ROW_WORDS
# word offsets in a row (deckmark_row): slot, code index, hamming (int64), then doubles
_SLOT, _CODE, _HAMMING, _MARGIN, _CENTRE, _CORNERS, _H = 0, 1, 2, 3, 4, 6, 14
# Rows (a header per frame, then a row per detection) are written into pools of this many and
# never reused: each Detection's arrays are views of its own row, made with the pool, and a
# pool (256 x 184 B = 47 KB, and its 768 views) is freed with its last record.
POOL_ROWS = 256
_WHAT = "the compiled AprilTag readout"


class frame_ctx(ctypes.Structure):
    """``deckmark_frame_ctx`` (apriltag_frame.c)."""

    _fields_ = [("detect", ctypes.c_void_p), ("destroy", ctypes.c_void_p), ("td", ctypes.c_void_p),
                ("pending", ctypes.c_void_p), ("counts_offset", ctypes.c_int), ("nfamilies", ctypes.c_int),
                ("families", ctypes.c_void_p * MAX_FAMILIES)]


def readout_mode(readout: str | None = None) -> str:
    """``readout`` if given, else ``$DECKMARK_APRILTAG_READOUT``, else ``"auto"``; validated."""
    source, field = ("detector", "readout") if readout is not None else ("environment", READOUT_ENV)
    value = readout if readout is not None else (os.environ.get(READOUT_ENV) or "auto")
    value = value.strip().lower() if isinstance(value, str) else value
    if value not in READOUTS:
        raise DeckmarkError(f"expected one of {', '.join(READOUTS)}, got {value!r}", source=source, field=field)
    return value


def cache_dir() -> Path:
    """``.cache/native`` in the repository (``DECKMARK_NATIVE_CACHE`` overrides it)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / ".cache" / "native"


def library_path() -> Path:
    """Where the compiled readout for this source, these flags and this machine lives."""
    digest = hashlib.sha256(SOURCE.read_bytes())
    digest.update(repr((CFLAGS, platform.machine(), sys.platform)).encode())
    return cache_dir() / f"apriltag_frame-{digest.hexdigest()[:16]}.so"


def build(*, quiet: bool = True) -> Path:
    """Compile ``apriltag_frame.c`` unless it is already built; returns the shared library.

    Several processes may build at once: each writes its own temporary file and renames it
    into place, so a reader never sees half a library.

    Raises
    ------
    MissingToolError
        No C compiler (``$CC``, ``cc`` or ``gcc``), an unwritable cache, or a failed compile.
    """
    out = library_path()
    if out.is_file():
        return out
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise MissingToolError(f"no C compiler to build {SOURCE.name} (set CC, or apt-get install gcc libc6-dev)",
                               source=_WHAT, field="cc")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise MissingToolError(f"cannot create {out.parent}: {e.strerror}; set {CACHE_ENV} to a writable folder",
                               source=_WHAT, field=CACHE_ENV) from None
    tmp = out.with_name(f".{out.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    if not quiet:
        print(f"apriltag_frame: {cc} {' '.join(CFLAGS)} {SOURCE.name} -> {out}", file=sys.stderr)
    try:
        res = subprocess.run([cc, *CFLAGS, "-o", str(tmp), str(SOURCE)], capture_output=True, text=True,
                             timeout=300)
        if res.returncode != 0:
            tail = " / ".join((res.stderr or res.stdout).strip().splitlines()[-3:])
            raise MissingToolError(f"{cc} could not build {SOURCE.name}: {tail}", source=_WHAT, field="cc")
        os.replace(tmp, out)
    except OSError as e:
        raise MissingToolError(f"building {SOURCE.name} into {out.parent} failed: {e}", source=_WHAT,
                               field=CACHE_ENV) from None
    finally:
        tmp.unlink(missing_ok=True)
    return out


_LOADED: dict[tuple[int, ...], ctypes.CDLL] = {}
_FAILED: dict[tuple[int, ...], MissingToolError] = {}
_LOAD_LOCK = threading.Lock()
_WARNED = False


def _own_layout() -> tuple[int, ...]:
    # frame_ctx as declared above, then deckmark_row as _new_pool reads it: three int64
    # (slot, code index, hamming), the decision margin, c[2], p[8], H[9] (doubles)
    f = frame_ctx
    return (ctypes.sizeof(f), f.td.offset, f.pending.offset, f.counts_offset.offset, f.nfamilies.offset,
            f.families.offset, _ROW_BYTES, 8 * _MARGIN, 8 * _CENTRE, 8 * _CORNERS, 8 * _H, ROW_WORDS,
            MAX_FAMILIES)


def load(library_layout: Sequence[int]) -> ctypes.CDLL:
    """The compiled readout, built if needed and checked against the caller's struct layouts.

    Parameters
    ----------
    library_layout : sequence of int
        The sizes and offsets of libapriltag's structs as the caller declares them, in the
        order of ``deckmark_frame_layout`` (zarray, matd, detection, image_u8).

    Raises
    ------
    MissingToolError
        It cannot be built or loaded, or it was compiled with other layouts. A failure is
        remembered for the process: the compiler is not run again for every detector.
    """
    key = tuple(int(v) for v in library_layout)
    with _LOAD_LOCK:
        if key in _LOADED:
            return _LOADED[key]
        if key in _FAILED:
            raise _FAILED[key]
        try:
            path = build()
            try:
                lib = ctypes.CDLL(str(path))
            except OSError as e:
                raise MissingToolError(f"cannot load {path}: {e}", source=_WHAT, field="library") from None
            layout_fn = _bind(lib, "deckmark_frame_layout", ctypes.c_int, [ctypes.c_void_p, ctypes.c_int])
            got = (ctypes.c_int64 * 64)()
            n = layout_fn(ctypes.addressof(got), len(got))
            want = key + _own_layout()
            if tuple(got[:n]) != want:
                raise MissingToolError(f"{path.name} was compiled with struct layouts {tuple(got[:n])}, expected "
                                       f"{want}", source=_WHAT, field="layout")
        except MissingToolError as e:
            _FAILED[key] = e
            raise
        _LOADED[key] = lib
        return lib


def warn_fallback(error: MissingToolError) -> None:
    """Say once per process that the Python readout is used instead, and why."""
    global _WARNED
    if not _WARNED:
        _WARNED = True
        warnings.warn(f"deckmark: {error}; AprilTag detections are read out in Python instead (the same records, "
                      f"slower by about 10-100 us a frame; {READOUT_ENV}=python hides this warning)",
                      RuntimeWarning, stacklevel=3)


def _bind(lib: ctypes.CDLL, name: str, restype, argtypes):
    fn = lib[name]
    fn.restype = restype
    fn.argtypes = argtypes
    return fn


class FrameReader:
    """One detector's frames through the compiled readout.

    Parameters
    ----------
    lib : ctypes.CDLL
        From :func:`load`.
    detect_addr, destroy_addr : int
        Addresses of ``apriltag_detector_detect`` and ``apriltag_detections_destroy``.
    td_addr : int
        The ``apriltag_detector_t``; it must outlive the reader.
    counts_offset : int
        Offset in it of ``nedges``, followed by ``nsegments`` and ``nquads`` (``uint32_t``).
    families : sequence of (int, str, list of int)
        Per family added to the detector: the address of its ``apriltag_family_t``, the name
        its records carry and the printed id of each of its codes.
    """

    def __init__(self, lib: ctypes.CDLL, detect_addr: int, destroy_addr: int, td_addr: int, counts_offset: int,
                 families: Sequence[tuple[int, str, list[int]]]):
        if len(families) > MAX_FAMILIES:
            raise DeckmarkError(f"{len(families)} families in one detector; the compiled readout holds at most "
                                f"{MAX_FAMILIES}", source="detector config", field="family")
        self._ctx = frame_ctx(detect=detect_addr, destroy=destroy_addr, td=td_addr, pending=None,
                              counts_offset=counts_offset, nfamilies=len(families))
        for slot, (address, _, _) in enumerate(families):
            self._ctx.families[slot] = address
        self._ctx_addr = ctypes.addressof(self._ctx)
        # a row's slot of -1 (a family the context does not hold) raises KeyError in read()
        self._slots = {slot: (name, ids) for slot, (_, name, ids) in enumerate(families)}
        self._detect = _bind(lib, "deckmark_frame_detect", ctypes.c_int,
                             [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_void_p,
                              ctypes.c_void_p, ctypes.c_int])
        self._read_pending = _bind(lib, "deckmark_frame_read_pending", ctypes.c_int,
                                   [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int])
        self._drop_pending = _bind(lib, "deckmark_frame_drop_pending", None, [ctypes.c_void_p])
        self._new_pool(POOL_ROWS)

    def _new_pool(self, rows: int) -> None:
        pool = np.zeros((rows, ROW_WORDS))
        # the integers and the margin are read through ctypes views, one value at a time
        self._ints = (ctypes.c_int64 * (rows * ROW_WORDS)).from_buffer(pool)
        self._doubles = (ctypes.c_double * (rows * ROW_WORDS)).from_buffer(pool)
        self._base = ctypes.addressof(self._ints)
        # Every row's arrays are made now, by numpy in one loop each: right after the detector
        # has run, numpy's indexing code is as cold as the rest and costs more than a list lookup.
        corners = pool[:, _CORNERS:_H].reshape(rows, 4, 2)
        hs = pool[:, _H:].reshape(rows, 3, 3)
        if not (np.shares_memory(corners, pool) and np.shares_memory(hs, pool)):  # pragma: no cover
            raise AssertionError("numpy copied a pool view; the records would not see the rows")
        self._centres, self._corners, self._hs = list(pool[:, _CENTRE:_CORNERS]), list(corners), list(hs)
        self._rows, self._used = rows, 0

    def read(self, width: int, height: int, buf: int) -> tuple[list[Detection], int, int, int]:
        """Detect in the C-contiguous 8-bit image at address ``buf``.

        Returns the records (in the library's order) and the detector's counters after the
        frame: ``nquads``, ``nedges``, ``nsegments``.
        """
        used = self._used
        n = self._detect(self._ctx_addr, width, height, width, buf, self._base + _ROW_BYTES * used, self._rows - used)
        if n < 0:
            raise MissingToolError("apriltag_detector_detect returned NULL", source="libapriltag")
        if n + 1 > self._rows - used:  # C's own test: the header and rows did not fit, they wait
            self._read_into_new_pool(n)
            used = 0
        else:
            self._used = used + n + 1
        ints, header = self._ints, ROW_WORDS * used
        out = []
        if n:
            slots, doubles, centres, corners, hs = self._slots, self._doubles, self._centres, self._corners, self._hs
            try:
                for r in range(used + 1, used + n + 1):
                    i = ROW_WORDS * r
                    name, ids = slots[ints[i]]
                    out.append(Detection(name, ids[ints[i + _CODE]], ints[i + _HAMMING], doubles[i + _MARGIN],
                                         corners[r], centres[r], hs[r]))
            except KeyError:
                raise MissingToolError("libapriltag returned a detection of a family this detector did not add",
                                       source="libapriltag") from None
        return out, ints[header + 2], ints[header], ints[header + 1]

    def _read_into_new_pool(self, n: int) -> None:
        """A pool large enough for the waiting frame; its header and rows are written at row 0."""
        try:
            self._new_pool(max(POOL_ROWS, n + 1))
        except BaseException:
            self._drop_pending(self._ctx_addr)
            raise
        got = self._read_pending(self._ctx_addr, self._base, self._rows)
        if got != n:  # pragma: no cover - the pool was sized for them
            self._drop_pending(self._ctx_addr)
            raise MissingToolError(f"{n} detections waited, {got} were read", source=_WHAT)
        self._used = n + 1

    def close(self) -> None:
        self._drop_pending(self._ctx_addr)


def main() -> int:
    try:
        print(build(quiet=False))
    except MissingToolError as e:
        print(f"apriltag_frame: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
