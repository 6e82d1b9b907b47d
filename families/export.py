"""Families out of deckmark: JSON, C source for libapriltag, an OpenCV ArUco dictionary.

* JSON: :meth:`Family.to_dict` (layout, nbits, h, codes in hex, ids, generator settings and
  seed), written atomically.
* C: ``<name>.c`` and ``<name>.h`` in the shape of libapriltag's own family files
  (``tag36h11.c``): a static code table, ``<name>_create()`` filling an
  ``apriltag_family_t`` and ``<name>_destroy()``. They ``#include "apriltag.h"`` and
  compile as they are inside the AprilTag source tree. The PyPI wheel ships the library
  but no headers, so :func:`minimal_apriltag_header` writes a small ``apriltag.h`` that
  declares the family struct and the few detector calls a program needs, laid out as in
  AprilTag 3.4.5; the tests build a family and a driver against it and detect through
  the real library.
* OpenCV: a ``cv2.aruco.Dictionary`` for square layouts with the data block right inside a
  black ring (the classic layouts, non-reversed). OpenCV's own ``DICT_APRILTAG_*`` tables
  store each AprilTag turned by 180 degrees (checked against ``DICT_APRILTAG_36h11``: all
  587 byte lists equal ours after a half turn), so ``orientation="opencv"`` reproduces those
  tables, and a detection's corner 0 is then AprilTag's corner 2; ``orientation="apriltag"``
  draws the marker exactly as libapriltag's ``apriltag_to_image`` does.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.store import atomic_path, atomic_write_text

from .codes import render_cells
from .family import Family, save_family

ORIENTATIONS = ("opencv", "apriltag")


def c_identifier(name: str) -> str:
    """The C name of a family: the family name with anything not [A-Za-z0-9_] replaced by '_'."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if not ident or ident[0].isdigit():
        ident = "f_" + ident
    return ident


def _c_comment(text: str) -> str:
    """``text`` safe inside a C block comment (a family name or setting from a JSON file)."""
    return str(text).replace("*/", "* /")


def _c_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= ord(ch) < 127:
            out.append(ch)
        else:
            out.append("".join(f"\\{b:03o}" for b in ch.encode()))  # octal stops after 3 digits
    return '"' + "".join(out) + '"'


def to_c_source(family: Family, *, ident: str | None = None) -> tuple[str, str]:
    """The ``(<name>.c, <name>.h)`` texts of a family, as libapriltag's family files have them.

    A subset keeps only its codes; libapriltag then reports the index into them as the id,
    and the comment above the table lists the original ids.
    """
    ident = ident or c_identifier(family.name)
    layout = family.layout
    n = family.ncodes
    digits = 16
    lines = [
        f"/* {_c_comment(family.name)}: AprilTag family written by deckmark.",
        f" * layout {layout.name if len(layout.name) < 60 else 'custom'}: {layout.string}",
        f" * nbits {layout.nbits}, minimum Hamming distance {family.h}, {n} codes.",
    ]
    if not np.array_equal(family.ids, np.arange(n)):
        lines.append(" * A subset: libapriltag reports the index into codedata; original ids by index:")
        lines.append(" *   " + ", ".join(str(int(i)) for i in family.ids))
    if family.generator:
        settings = ", ".join(f"{k}={v}" for k, v in family.generator.items() if v is not None)
        lines.append(f" * generator: {_c_comment(settings)}")
    lines.append(" */")
    lines += [
        "#include <stdlib.h>",
        "#include <string.h>",
        f'#include "{ident}.h"',
        "",
        f"static uint64_t codedata[{max(n, 1)}] = {{",
    ]
    if n:
        lines += [f"   0x{int(c):0{digits}x}UL," for c in family.codes]
    else:
        lines.append("   0x0UL,")
    lines += [
        "};",
        "",
        f"apriltag_family_t *{ident}_create(void)",
        "{",
        f"   static const char name[] = {_c_string(family.name)};",
        "   apriltag_family_t *tf = calloc(1, sizeof(apriltag_family_t));",
        "   tf->name = malloc(sizeof name);  /* strdup is POSIX, not C99 */",
        "   memcpy(tf->name, name, sizeof name);",
        f"   tf->h = {family.h};",
        f"   tf->ncodes = {n};",
        "   tf->codes = codedata;",
        f"   tf->nbits = {layout.nbits};",
        f"   tf->bit_x = calloc({layout.nbits}, sizeof(uint32_t));",
        f"   tf->bit_y = calloc({layout.nbits}, sizeof(uint32_t));",
    ]
    # bit_x/bit_y are uint32_t in the struct but hold negative offsets for cells outside the
    # border; libapriltag's own files assign the negative int, which wraps the same way.
    for i, (x, y) in enumerate(zip(layout.bit_x, layout.bit_y)):
        lines.append(f"   tf->bit_x[{i}] = {x};")
        lines.append(f"   tf->bit_y[{i}] = {y};")
    lines += [
        f"   tf->width_at_border = {layout.width_at_border};",
        f"   tf->total_width = {layout.total_width};",
        f"   tf->reversed_border = {'true' if layout.reversed_border else 'false'};",
        "   return tf;",
        "}",
        "",
        f"void {ident}_destroy(apriltag_family_t *tf)",
        "{",
        "   free(tf->bit_x);",
        "   free(tf->bit_y);",
        "   free(tf->name);",
        "   free(tf);",
        "}",
        "",
    ]
    guard = "_" + ident.upper()
    header = "\n".join([
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        '#include "apriltag.h"',
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        f"apriltag_family_t *{ident}_create(void);",
        f"void {ident}_destroy(apriltag_family_t *tf);",
        "",
        "#ifdef __cplusplus",
        "}",
        "#endif",
        "",
        "#endif",
        "",
    ])
    return "\n".join(lines), header


def minimal_apriltag_header() -> str:
    """An ``apriltag.h`` for building against the wheel's libapriltag, which ships no headers.

    It declares ``apriltag_family_t``, ``image_u8_t``, ``zarray_t`` and
    ``apriltag_detection_t`` with the layout of AprilTag 3.4.5, keeps the detector opaque,
    and declares the calls that create a detector, add a family, detect and free.
    """
    return """\
/* Minimal declarations of AprilTag 3.4.5's public API, written by deckmark for building
 * family files and small programs against libapriltag.so without the library's headers.
 * The struct layouts are those of apriltag.h, image_u8.h, zarray.h in 3.4.5. */
#ifndef _APRILTAG_H
#define _APRILTAG_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct apriltag_family apriltag_family_t;
struct apriltag_family
{
    uint32_t ncodes;
    uint64_t *codes;
    int width_at_border;
    int total_width;
    bool reversed_border;
    uint32_t nbits;
    uint32_t *bit_x;
    uint32_t *bit_y;
    uint32_t h;
    char *name;
    void *impl;
};

typedef struct image_u8 { int32_t width, height, stride; uint8_t *buf; } image_u8_t;
typedef struct zarray { size_t el_sz; int size; int alloc; char *data; } zarray_t;
typedef struct matd matd_t;

typedef struct apriltag_detection
{
    apriltag_family_t *family;
    int id;
    int hamming;
    float decision_margin;
    matd_t *H;
    double c[2];
    double p[4][2];
} apriltag_detection_t;

typedef struct apriltag_detector apriltag_detector_t;

apriltag_detector_t *apriltag_detector_create(void);
void apriltag_detector_add_family_bits(apriltag_detector_t *td, apriltag_family_t *fam, int bits_corrected);
void apriltag_detector_remove_family(apriltag_detector_t *td, apriltag_family_t *fam);
zarray_t *apriltag_detector_detect(apriltag_detector_t *td, image_u8_t *im_orig);
void apriltag_detections_destroy(zarray_t *detections);
void apriltag_detector_destroy(apriltag_detector_t *td);
image_u8_t *apriltag_to_image(apriltag_family_t *fam, uint32_t idx);
image_u8_t *image_u8_create(unsigned int width, unsigned int height);
void image_u8_destroy(image_u8_t *im);

#ifdef __cplusplus
}
#endif

#endif
"""


def export_c(family: Family, out_dir, *, ident: str | None = None, with_minimal_header: bool = False) -> list[Path]:
    """Write ``<ident>.c`` and ``<ident>.h`` (and optionally a minimal ``apriltag.h``) into ``out_dir``."""
    ident = ident or c_identifier(family.name)
    source, header = to_c_source(family, ident=ident)
    out = Path(out_dir)
    paths = [atomic_write_text(out / f"{ident}.c", source), atomic_write_text(out / f"{ident}.h", header)]
    if with_minimal_header:
        paths.append(atomic_write_text(out / "apriltag.h", minimal_apriltag_header()))
    return paths


def export_json(family: Family, path) -> Path:
    """Write the family JSON (see :meth:`Family.to_dict`) atomically."""
    return save_family(family, path)


# --------------------------------------------------------------------------- OpenCV

def opencv_bits(family: Family, *, orientation: str = "opencv") -> np.ndarray:
    """(ncodes, n, n) uint8 data bits of each code as OpenCV's ArUco grid (1 = white).

    Raises
    ------
    DeckmarkError
        The layout is reversed, or its data cells are not exactly the square right inside
        the black ring with only white or empty cells outside it.
    """
    if orientation not in ORIENTATIONS:
        raise DeckmarkError(f"orientation {orientation!r}; expected one of {', '.join(ORIENTATIONS)}",
                            source=family.name, field="orientation")
    layout = family.layout
    s = layout.border_start
    inner0, size = s + 1, layout.width_at_border - 2
    grid = layout.grid
    inner = grid[inner0:inner0 + size, inner0:inner0 + size]
    ring = np.zeros_like(grid, dtype=bool)
    ring[s:s + layout.width_at_border, s:s + layout.width_at_border] = True
    ring[inner0:inner0 + size, inner0:inner0 + size] = False
    outside = ~np.zeros_like(ring)
    outside[s:s + layout.width_at_border, s:s + layout.width_at_border] = False
    ok = (not layout.reversed_border and size >= 1 and np.all(inner == "d") and np.all(grid[ring] == "b")
          and np.all(np.isin(grid[outside], ["w", "x"])))
    if not ok:
        raise DeckmarkError(f"layout {layout.name[:60]} cannot be an OpenCV ArUco dictionary; expected a "
                            f"square block of data cells right inside a black ring, nothing reversed "
                            f"(the classic_N layouts)", source=family.name, field="layout")
    cells = render_cells(family.codes, layout)[:, inner0:inner0 + size, inner0:inner0 + size].astype(np.uint8)
    return np.ascontiguousarray(np.rot90(cells, 2, axes=(1, 2)) if orientation == "opencv" else cells)


def to_opencv_dictionary(family: Family, *, orientation: str = "opencv", max_correction_bits: int | None = None):
    """A ``cv2.aruco.Dictionary`` with one marker per code, id = index into the family's codes.

    Parameters
    ----------
    family : Family
        A square, non-reversed layout (classic_N).
    orientation : {"opencv", "apriltag"}
        ``"opencv"``: as OpenCV's own ``DICT_APRILTAG_*`` (the AprilTag turned 180 degrees).
        ``"apriltag"``: OpenCV draws the marker exactly as libapriltag does.
    max_correction_bits : int, optional
        Defaults to ``(h - 1) // 2``, as OpenCV's AprilTag dictionaries have it.
    """
    import cv2

    bits = opencv_bits(family, orientation=orientation)
    size = bits.shape[1]
    rows = [cv2.aruco.Dictionary.getByteListFromBits(b) for b in bits]
    byte_list = np.concatenate(rows, axis=0) if rows else np.zeros((0, (size * size + 7) // 8, 4), np.uint8)
    corr = (family.h - 1) // 2 if max_correction_bits is None else int(max_correction_bits)
    return cv2.aruco.Dictionary(byte_list, size, corr)


def write_opencv_dictionary(family: Family, path, *, orientation: str = "opencv") -> Path:
    """Write the dictionary with ``cv::FileStorage`` (YAML or JSON by suffix), atomically.

    Read it back with ``cv2.aruco.Dictionary().readDictionary(fs.root())``.
    """
    import cv2

    dictionary = to_opencv_dictionary(family, orientation=orientation)
    path = Path(path)
    with atomic_path(path) as tmp:  # the temporary name keeps the suffix FileStorage reads
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        dictionary.writeDictionary(fs)
        fs.release()
    return path
