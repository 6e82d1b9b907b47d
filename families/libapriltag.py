"""libapriltag (AprilTag C 3.4.5, shipped in the apriltag-python wheel) reached through ctypes.

Two things live here: reading the built-in families out of the real library at run time
(so no code list is copied into this repository), and building an ``apriltag_family_t`` in
memory from any :class:`~deckmark.families.family.Family`, so the real detector decodes a
custom family without recompiling anything.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from deckmark.errors import DeckmarkError, MissingToolError

from .family import Family

LIBRARY_ENV = "DECKMARK_LIBAPRILTAG"

BUILTIN_NAMES: tuple[str, ...] = (
    "tag16h5", "tag25h9", "tag36h11", "tagCircle21h7", "tagCircle49h12",
    "tagStandard41h12", "tagStandard52h13", "tagCustom48h12",
)

# The layout the AprilTag tooling generated each built-in family from (apriltag-generation
# Tag*.java); checked field by field against the library in tests/test_families_core.py.
BUILTIN_LAYOUTS: dict[str, str] = {
    "tag16h5": "classic_8",
    "tag25h9": "classic_9",
    "tag36h11": "classic_10",
    "tagCircle21h7": "circle_9",
    "tagCircle49h12": "circle_11",
    "tagStandard41h12": "standard_9",
    "tagStandard52h13": "standard_10",
    "tagCustom48h12": "custom_dddddddddddbbbbbbbbddbwwwwwwbddbwddddwbddbwdxxdwbddbwdxxdwbddbwddddwbddbwwwwwwbddbbbbbbbbddddddddddd",
}


class apriltag_family_t(ctypes.Structure):
    """``struct apriltag_family`` of AprilTag 3.4.5 (apriltag.h), field for field.

    ``bit_x``/``bit_y`` are declared ``uint32_t`` in C but hold negative cell offsets for bits
    outside the border; the decoder reads them into an ``int`` first.
    """

    _fields_ = [
        ("ncodes", ctypes.c_uint32),
        ("codes", ctypes.POINTER(ctypes.c_uint64)),
        ("width_at_border", ctypes.c_int),
        ("total_width", ctypes.c_int),
        ("reversed_border", ctypes.c_bool),
        ("nbits", ctypes.c_uint32),
        ("bit_x", ctypes.POINTER(ctypes.c_uint32)),
        ("bit_y", ctypes.POINTER(ctypes.c_uint32)),
        ("h", ctypes.c_uint32),
        ("name", ctypes.c_char_p),
        ("impl", ctypes.c_void_p),
    ]


def library_path() -> Path:
    """Path of ``libapriltag.so``: ``$DECKMARK_LIBAPRILTAG`` if set, else the apriltag wheel's copy.

    Of the wheel's three identical files (``libapriltag.so``, ``.so.3``, ``.so.3.4.5``, copies
    rather than links) the one its own extension module links against (its SONAME, ``.so.3``)
    comes first, so that a process using both deckmark and the wheel's binding holds one copy
    of the library, and the two bindings run the same code (``bench/speed/detect_speed.py``).

    Raises
    ------
    MissingToolError
        Neither is there.
    """
    env = os.environ.get(LIBRARY_ENV)
    if env:
        path = Path(env)
        if not path.is_file():
            raise MissingToolError(f"{LIBRARY_ENV} points to {path}, which is not a file; expected the path "
                                   f"of libapriltag.so", source=LIBRARY_ENV)
        return path
    spec = importlib.util.find_spec("apriltag")
    if spec is not None and spec.submodule_search_locations:
        for folder in spec.submodule_search_locations:
            for candidate in ("libapriltag.so.3", "libapriltag.so", "libapriltag.dylib"):
                path = Path(folder) / candidate
                if path.is_file():
                    return path
    raise MissingToolError("libapriltag not found; install the PyPI package apriltag-python (>= 3.4.5, it "
                           f"ships libapriltag.so) or set {LIBRARY_ENV} to the library's path",
                           source="libapriltag")


@lru_cache(maxsize=1)
def load_library() -> ctypes.CDLL:
    """The loaded libapriltag, with argument and return types declared for what deckmark calls."""
    path = library_path()
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise MissingToolError(f"cannot load {path}: {exc}", source="libapriltag") from exc
    for name in BUILTIN_NAMES:
        create = getattr(lib, f"{name}_create")
        create.restype = ctypes.POINTER(apriltag_family_t)
        create.argtypes = []
        destroy = getattr(lib, f"{name}_destroy")
        destroy.restype = None
        destroy.argtypes = [ctypes.POINTER(apriltag_family_t)]
    return lib


def _signed(values: np.ndarray) -> tuple[int, ...]:
    return tuple(int(v) for v in values.astype(np.uint32).view(np.int32))


@lru_cache(maxsize=None)
def _read_builtin_cached(name: str) -> dict:
    lib = load_library()
    ptr = getattr(lib, f"{name}_create")()
    if not ptr:
        raise MissingToolError(f"{name}_create returned NULL", source="libapriltag")
    try:
        fam = ptr.contents
        ncodes, nbits = int(fam.ncodes), int(fam.nbits)
        codes = np.ctypeslib.as_array(fam.codes, shape=(ncodes,)).astype(np.uint64)
        bit_x = np.ctypeslib.as_array(fam.bit_x, shape=(nbits,)).copy()
        bit_y = np.ctypeslib.as_array(fam.bit_y, shape=(nbits,)).copy()
        out = {
            "name": fam.name.decode() if fam.name else name,
            "ncodes": ncodes,
            "codes": codes,
            "width_at_border": int(fam.width_at_border),
            "total_width": int(fam.total_width),
            "reversed_border": bool(fam.reversed_border),
            "nbits": nbits,
            "bit_x": _signed(bit_x),
            "bit_y": _signed(bit_y),
            "h": int(fam.h),
        }
    finally:
        getattr(lib, f"{name}_destroy")(ptr)
    out["codes"].setflags(write=False)
    return out


def read_builtin(name: str) -> dict:
    """One built-in family as libapriltag holds it.

    Calls ``<name>_create``, copies every field, then ``<name>_destroy``.

    Returns
    -------
    dict
        ``name, ncodes, codes (read-only uint64 array), width_at_border, total_width,
        reversed_border, nbits, bit_x, bit_y (tuples of signed ints), h``.
    """
    if name not in BUILTIN_NAMES:
        raise DeckmarkError(f"unknown built-in family {name!r}; expected one of {', '.join(BUILTIN_NAMES)}",
                            source=name, field="family")
    return dict(_read_builtin_cached(name))


class CFamily:
    """An ``apriltag_family_t`` built in memory from a :class:`Family`; it owns its buffers.

    Pass :attr:`ptr` to ``apriltag_detector_add_family_bits``. Keep this object alive as long
    as any detector uses it, and give each detector its own ``CFamily``: the detector stores
    its decode table in the struct's ``impl`` field and frees it when the family is removed
    or the detector destroyed.
    """

    def __init__(self, family: Family):
        layout = family.layout
        self.family = family
        self._codes = np.ascontiguousarray(family.codes, dtype=np.uint64).copy()
        self._bit_x = np.asarray(layout.bit_x, dtype=np.int32).view(np.uint32).copy()
        self._bit_y = np.asarray(layout.bit_y, dtype=np.int32).view(np.uint32).copy()
        self._name = ctypes.create_string_buffer(family.name.encode())
        self._struct = apriltag_family_t(
            ncodes=len(self._codes),
            codes=self._codes.ctypes.data_as(ctypes.POINTER(ctypes.c_uint64)),
            width_at_border=layout.width_at_border,
            total_width=layout.total_width,
            reversed_border=layout.reversed_border,
            nbits=layout.nbits,
            bit_x=self._bit_x.ctypes.data_as(ctypes.POINTER(ctypes.c_uint32)),
            bit_y=self._bit_y.ctypes.data_as(ctypes.POINTER(ctypes.c_uint32)),
            h=family.h,
            name=ctypes.cast(self._name, ctypes.c_char_p),
            impl=None,
        )
        self._ptr = ctypes.pointer(self._struct)

    @property
    def ptr(self) -> "ctypes._Pointer[apriltag_family_t]":
        """Pointer to the struct, for libapriltag calls."""
        return self._ptr

    def __repr__(self) -> str:
        return f"CFamily({self.family.name!r}, ncodes={len(self._codes)})"
