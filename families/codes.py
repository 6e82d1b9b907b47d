"""Codes as bit words: quarter-turn rotation, Hamming distance, family distance, complexity.

A code is an unsigned integer of ``layout.nbits`` bits, most significant bit first in the
layout's bit order (see :mod:`deckmark.families.layout`). Functions take a Python ``int``
or a ``uint64`` array and return the same kind.
"""

from __future__ import annotations

import numpy as np

from deckmark.errors import DeckmarkError

from .layout import Layout

# Pairwise work is done in blocks of about this many uint64 elements (8 MiB each).
_BLOCK_ELEMENTS = 1 << 20


def _nbits(layout_or_nbits: Layout | int) -> int:
    if isinstance(layout_or_nbits, Layout):
        return layout_or_nbits.nbits
    nbits = int(layout_or_nbits)
    # A rotation-symmetric layout has its data cells in orbits of four plus maybe the centre.
    if not 1 <= nbits <= 63 or nbits % 4 not in (0, 1):
        raise DeckmarkError(f"nbits = {nbits}; expected 1 to 63 with nbits % 4 equal to 0 or 1 (data cells come "
                            f"in fours, plus an optional centre cell)", field="nbits")
    return nbits


def rotate90(code, layout: Layout | int):
    """The code of the tag turned one quarter turn, as libapriltag's ``rotate90`` computes it.

    The bits come in four blocks of ``nbits // 4``, one per quarter of the tag (plus the
    centre cell as the least significant bit when ``nbits % 4 == 1``), so a quarter turn is
    a left rotation of the block part by one block. In the image this is a quarter turn
    counter-clockwise: ``layout.render(rotate90(c)) == np.rot90(layout.render(c))``
    (checked for every built-in family in tests/test_families_core.py).

    Parameters
    ----------
    code : int or array of uint64
    layout : Layout or int
        The layout (or its ``nbits``).

    Returns
    -------
    int or ndarray of uint64
    """
    nbits = _nbits(layout)
    centre = 1 if nbits % 4 == 1 else 0
    p = nbits - centre
    q = p // 4
    if isinstance(code, (int, np.integer)) and not isinstance(code, np.ndarray):
        w = int(code)
        mask = (1 << nbits) - 1
        return (((w >> centre) << (q + centre)) | ((w >> (3 * q + centre)) << centre) | (w & centre)) & mask
    w = np.asarray(code, dtype=np.uint64)
    mask = np.uint64((1 << nbits) - 1)
    c = np.uint64(centre)
    return (((w >> c) << np.uint64(q + centre)) | ((w >> np.uint64(3 * q + centre)) << c)
            | (w & c)) & mask


def rotations(code, layout: Layout | int) -> list:
    """The code and its three quarter turns: ``[code, r90, r180, r270]``."""
    out = [code if not isinstance(code, np.ndarray) else np.asarray(code, dtype=np.uint64)]
    for _ in range(3):
        out.append(rotate90(out[-1], layout))
    return out


def hamming(a, b):
    """Number of differing bits of ``a`` and ``b`` (ints, or uint64 arrays that broadcast)."""
    if all(isinstance(v, (int, np.integer)) and not isinstance(v, np.ndarray) for v in (a, b)):
        return (int(a) ^ int(b)).bit_count()
    return np.bitwise_count(np.asarray(a, dtype=np.uint64) ^ np.asarray(b, dtype=np.uint64)).astype(np.int64)


def self_distance(codes, layout: Layout | int):
    """Smallest distance of each code to its own 90, 180 and 270 degree turns.

    The 270-degree turn is at the same distance as the 90-degree one (rotation only permutes
    bits), so two turns are enough.
    """
    codes = np.asarray(codes, dtype=np.uint64)
    r1 = rotate90(codes, layout)
    r2 = rotate90(r1, layout)
    return np.minimum(hamming(codes, r1), hamming(codes, r2))


def min_distance(codes, layout: Layout | int) -> int:
    """Minimum Hamming distance of a family, over all pairs of codes in all four rotations.

    Includes each code against its own rotations, as the generator requires: a tag that
    decodes to itself turned is as bad as two tags that decode to each other. Pairs
    ``(i, j)`` need only ``j``'s rotations against ``i`` unrotated, since
    ``d(rot_a(ci), rot_b(cj)) = d(ci, rot_{b-a}(cj))``.

    Parameters
    ----------
    codes : array of uint64, shape (n,)
    layout : Layout or int

    Returns
    -------
    int
        For a single code, its distance to its own rotations.
    """
    codes = np.asarray(codes, dtype=np.uint64).ravel()
    n = len(codes)
    if n == 0:
        raise DeckmarkError("no codes; expected at least one", field="codes")
    best = int(self_distance(codes, layout).min())
    if n == 1:
        return best
    rots = np.stack(rotations(codes, layout))  # (4, n)
    rows = max(1, _BLOCK_ELEMENTS // (4 * n))
    for start in range(0, n - 1, rows):
        stop = min(n - 1, start + rows)
        block = codes[start:stop]
        # Only j > i: columns from start + 1, and inside the block mask the lower triangle.
        cols = rots[:, start + 1:]
        d = np.bitwise_count(block[None, :, None] ^ cols[:, None, :])  # (4, rows, n - start - 1)
        i = np.arange(start, stop)[:, None]
        j = np.arange(start + 1, n)[None, :]
        d = np.where((j > i)[None], d, np.uint8(255))
        best = min(best, int(d.min()))
        if best == 0:
            break
    return best


def render_cells(codes, layout: Layout) -> np.ndarray:
    """Cells of each code: int8 array (..., total_width, total_width), 0 black, 1 white, 2 not in the tag.

    Vectorised form of :meth:`Layout.render` for a uint64 array of codes.
    """
    codes = np.asarray(codes, dtype=np.uint64)
    base = np.where(layout.grid == "w", 1, np.where(layout.grid == "x", 2, 0)).astype(np.int8)
    img = np.broadcast_to(base, codes.shape + base.shape).copy()
    shifts = np.arange(layout.nbits - 1, -1, -1, dtype=np.uint64)
    bits = ((codes[..., None] >> shifts) & np.uint64(1)).astype(np.int8)  # (..., nbits), MSB first
    cells = layout.bit_cells()
    img[..., cells[:, 1], cells[:, 0]] = bits
    return img


def complexity(code, layout: Layout):
    """The generator's complexity ("energy") of a code: black/white edges in the rendered tag.

    The tag is rendered with its border cells; every horizontally or vertically adjacent pair
    of tag cells where one is black and the other white counts one. Cells outside the tag
    (``x``) count nothing. The apriltag-generation ``TagFamilyGenerator`` keeps a code only
    when ``complexity >= 0.3333 * max_complexity(layout)`` (see :func:`is_complex_enough`).

    Parameters
    ----------
    code : int or array of uint64
    layout : Layout

    Returns
    -------
    int, or int64 array of the codes' shape
    """
    scalar = not isinstance(code, np.ndarray)
    if scalar and int(code) >> layout.nbits:
        raise DeckmarkError(f"code {int(code):#x} has more than {layout.nbits} bits", source=layout.name,
                            field="code")
    img = render_cells(np.asarray(code, dtype=np.uint64), layout)
    # black (0) + white (1) is the only pair summing to 1; any pair with an x (2) sums to >= 2.
    h = ((img[..., :, :-1] + img[..., :, 1:]) == 1).sum(axis=(-2, -1))
    v = ((img[..., :-1, :] + img[..., 1:, :]) == 1).sum(axis=(-2, -1))
    energy = (h + v).astype(np.int64)
    return int(energy) if scalar else energy


def max_complexity(layout: Layout) -> int:
    """Twice the number of tag cells (``d``, ``b``, ``w``): the generator's ``maxEnergy``."""
    return 2 * int(np.count_nonzero(layout.grid != "x"))


def is_complex_enough(code, layout: Layout, min_fraction: float = 0.3333):
    """The generator's test: ``complexity >= min_fraction * max_complexity`` (0.3333 in AprilTag 3).

    Returns a bool for an int code, a bool array for an array of codes.
    """
    ok = complexity(code, layout) >= min_fraction * max_complexity(layout)
    return bool(ok) if not isinstance(ok, np.ndarray) else ok
