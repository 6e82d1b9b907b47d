"""The AprilTag 3 family generator: a lexicode search over a fixed walk of candidate codes.

This follows the apriltag-generation tooling (``TagFamilyGenerator``) step by step, so that
the families it makes equal the official ones bit for bit:

1. The walk. ``V0 = java.util.Random(seed).nextLong()``; candidate ``k`` (``k = 0 ..
   2**nbits - 1``) is ``(V0 + (k + 1) * 982451653) mod 2**nbits``. The step is odd, so the
   walk visits every ``nbits``-bit word exactly once.
2. A candidate must differ from its own three rotations in at least ``h`` bits.
3. It must be complex enough: in the tag rendered by the tooling's ``renderToArray``, the
   number of black/white changes between 4-neighbours must be at least
   ``0.3333 * 2 * area`` (area: cells that are black or white).
4. It must be at least ``h`` bits away from every stored rotation of every code already
   accepted. Accepted codes are kept in walk order: the id of a code is its rank.

The rotation is libapriltag's (and the tooling's) quarter turn on codes whose bits are laid
out one quadrant at a time (see :mod:`deckmark.families.layout`): a rotation by
``nbits // 4`` bits within the quadrant blocks, the centre bit fixed.

Two seed conventions exist. The public Java source seeds with ``nbits*10000 + h*100 + 7``
(``"public"``); the official AprilTag 3 code lists were made with
``nbits*10000 + h*100 + min_complexity`` (``"official"``), a per-family number the public
source does not record. :data:`OFFICIAL_MIN_COMPLEXITY` holds the values that reproduce
libapriltag 3.4.5's lists; they were found here by trying 0..19 and comparing the first
codes with the library's, and the tests check the families in full (tagCircle21h7) or in
part (the first codes of the others). The complexity threshold itself (step 3) does not
depend on ``min_complexity``.

The classic families (tag16h5, tag25h9, tag36h11) come from an older search
(:func:`generate_classic_codes`): the same walk and Hamming tests on a row-major ``d x d``
code with the old quarter turn, a complexity that counts the rectangles a greedy cover
paints (at least ``min(10, nbits // 3)``), the seed ``nbits*10000 + h*100 + min_complexity``,
and the codes then moved to the classic layout's bit order as the tooling's
``upgradeCode`` does. It reproduced tag16h5 and tag25h9 in full and the first 300 codes
of tag36h11 here; the tests check tag16h5 in full and the first codes of the other two.

Everything but step 4 is a pure function of the candidate, so the walk is cut into blocks,
steps 2 and 3 run vectorised over a block, and only the candidates that pass them are
checked, again vectorised, against the accepted codes; the few that pass all are then
accepted in walk order, each dropping the later ones of its block that come too close.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from deckmark.errors import DeckmarkError

from .family import Family
from .layout import MAX_NBITS, Layout, parse_layout

PRIME = 982451653  # the walk's step, from the tooling
COMPLEXITY_FRACTION = 0.3333  # the tooling's energy threshold, a fraction of the maximum energy 2 * area
SEED_CONVENTIONS = ("public", "official")

_MASK64 = (1 << 64) - 1
_JAVA_MULT = 0x5DEECE66D
_JAVA_ADD = 0xB
_JAVA_MASK48 = (1 << 48) - 1


# --------------------------------------------------------------------------- the walk

def java_random_next_long(seed: int) -> int:
    """``new java.util.Random(seed).nextLong()``, as a signed 64-bit Python int.

    java.util.Random is a 48-bit linear congruential generator; ``nextLong`` joins two
    32-bit draws, the second sign-extended, as ``(hi << 32) + lo``.
    """
    state = (int(seed) ^ _JAVA_MULT) & _JAVA_MASK48

    def next32() -> int:
        nonlocal state
        state = (state * _JAVA_MULT + _JAVA_ADD) & _JAVA_MASK48
        v = state >> 16
        return v - (1 << 32) if v & (1 << 31) else v  # Java's (int) cast

    hi = next32()
    lo = next32()
    v = ((hi << 32) + lo) & _MASK64
    return v - (1 << 64) if v & (1 << 63) else v


# (layout name, h) -> the seed's min_complexity of the official family. Found by search
# against libapriltag 3.4.5 (see the module docstring); checked by tests/test_families_gen.py.
OFFICIAL_MIN_COMPLEXITY: dict[tuple[str, int], int] = {
    ("circle_9", 7): 10,        # tagCircle21h7
    ("circle_11", 12): 15,      # tagCircle49h12
    ("standard_9", 12): 10,     # tagStandard41h12
    ("standard_10", 13): 12,    # tagStandard52h13
    ("custom_dddddddddddbbbbbbbbddbwwwwwwbddbwddddwbddbwdxxdwbddbwdxxdwbddbwddddwbddbwwwwwwbddbbbbbbbbddddddddddd", 12): 12,  # tagCustom48h12
}


def official_min_complexity(layout: Layout, min_hamming: int) -> int:
    """The ``min_complexity`` of the official family with this layout and h, if there is one."""
    key = (layout.name, int(min_hamming))
    if key not in OFFICIAL_MIN_COMPLEXITY:
        key = ("custom_" + layout.string, int(min_hamming))
    if key not in OFFICIAL_MIN_COMPLEXITY:
        raise DeckmarkError(f"no official AprilTag 3 family has layout {layout.name} with h={min_hamming}, "
                            f"so the 'official' seed convention needs --min-complexity", source="generator",
                            field="min_complexity")
    return OFFICIAL_MIN_COMPLEXITY[key]


def seed_for(layout: Layout, min_hamming: int, seed_convention: str = "public",
             min_complexity: int | None = None) -> int:
    """The ``java.util.Random`` seed of the walk.

    Parameters
    ----------
    layout : Layout
    min_hamming : int
    seed_convention : {"public", "official"}
        ``"public"``: ``nbits*10000 + h*100 + 7`` (the public Java source).
        ``"official"``: ``nbits*10000 + h*100 + min_complexity`` (the AprilTag 3 lists).
    min_complexity : int, optional
        Only for ``"official"``; defaults to the official family's (:func:`official_min_complexity`).
    """
    if seed_convention not in SEED_CONVENTIONS:
        raise DeckmarkError(f"unknown seed convention {seed_convention!r}; expected one of "
                            f"{', '.join(SEED_CONVENTIONS)}", source="generator", field="seed_convention")
    if seed_convention == "public":
        offset = 7
    else:
        offset = official_min_complexity(layout, min_hamming) if min_complexity is None else int(min_complexity)
    return layout.nbits * 10000 + int(min_hamming) * 100 + offset


def walk_start(seed: int, nbits: int) -> int:
    """``V0 mod 2**nbits`` for the seed: the walk's origin (candidate k is origin + (k+1)*PRIME)."""
    return java_random_next_long(seed) % (1 << nbits)


def walk_block(v0: int, k0: int, count: int, nbits: int) -> np.ndarray:
    """Candidates ``k0 .. k0+count-1`` of the walk from origin ``v0``, as uint64.

    uint64 arithmetic wraps modulo 2**64, a multiple of 2**nbits, so masking the wrapped
    sum gives the walk exactly.
    """
    mask = np.uint64((1 << nbits) - 1)
    k = np.arange(k0 + 1, k0 + 1 + count, dtype=np.uint64)
    start = np.uint64(int(v0) & _MASK64)
    with np.errstate(over="ignore"):
        return (start + k * np.uint64(PRIME)) & mask


# --------------------------------------------------------------------------- rotation

def quadrant_rotate90(codes: np.ndarray, nbits: int) -> np.ndarray:
    """One quarter turn of codes laid out a quadrant at a time (libapriltag's ``rotate90``).

    Vectorised over a uint64 array. The centre bit (when ``nbits % 4 == 1``) is the least
    significant and stays in place.
    """
    w = np.asarray(codes, dtype=np.uint64)
    p, l = (nbits - 1, 1) if nbits % 4 == 1 else (nbits, 0)
    mask = np.uint64((1 << nbits) - 1)
    ul = np.uint64(l)
    out = ((w >> ul) << np.uint64(p // 4 + l)) | ((w >> np.uint64(3 * p // 4 + l)) << ul) | (w & ul)
    return out & mask


def popcount(a: np.ndarray) -> np.ndarray:
    """Set bits of each uint64 (numpy's bitwise_count)."""
    return np.bitwise_count(a)


# --------------------------------------------------------------------------- complexity

@dataclass(frozen=True)
class ComplexityModel:
    """The energy of a rendered tag as a few masked popcounts, for one layout.

    ``energy(v) = constant + sum_w w * popcount(v & ones_w) + sum_w w * popcount(~v & zeros_w)
    + sum_d popcount((v ^ (v >> d)) & pairs_d)``: the first term counts changes between
    fixed cells, the second and third between a data cell and a fixed neighbour (a data
    bit next to black counts when it is 1, next to white when it is 0), the last between
    two data cells whose bit positions differ by ``d``.
    """

    nbits: int
    constant: int
    next_to_black: tuple[tuple[int, int], ...]   # (weight, mask of bits)
    next_to_white: tuple[tuple[int, int], ...]
    pairs: tuple[tuple[int, int], ...]           # (shift d, mask of the lower bit positions)
    area: int
    min_energy: int                              # smallest energy that passes

    def energy(self, codes: np.ndarray) -> np.ndarray:
        v = np.asarray(codes, dtype=np.uint64)
        e = np.full(v.shape, self.constant, dtype=np.int64)
        for weight, mask in self.next_to_black:
            e += weight * popcount(v & np.uint64(mask)).astype(np.int64)
        nv = ~v
        for weight, mask in self.next_to_white:
            e += weight * popcount(nv & np.uint64(mask)).astype(np.int64)
        for d, mask in self.pairs:
            e += popcount((v ^ (v >> np.uint64(d))) & np.uint64(mask)).astype(np.int64)
        return e

    def complex_enough(self, codes: np.ndarray) -> np.ndarray:
        return self.energy(codes) >= self.min_energy


def render_map(layout: Layout) -> np.ndarray:
    """Each cell of the tag as the tooling's ``renderToArray`` draws it, before the data.

    Returns an int array ``(total_width, total_width)``: ``-1 - i`` for data bit ``i``
    (bit 0 the most significant), 0 black, 1 white, 2 not part of the tag. The tooling draws
    one quadrant, turns the image, four times; a centre cell that is not data is never drawn
    and keeps the array's initial 0 (black), which matters for the complexity of layouts
    with an odd width and a hole in the middle (tagCustom24h13).
    """
    n = layout.total_width
    grid = layout.grid
    im = np.zeros((n, n), dtype=np.int64)
    bit = 0
    for _ in range(4):
        im = _java_rot90(im)
        for y in range(n // 2 + 1):
            for x in range(y, n - 1 - y):
                c = grid[y, x]
                if c == "d":
                    im[y, x] = -1 - bit
                    bit += 1
                else:
                    im[y, x] = {"b": 0, "w": 1, "x": 2}[c]
    if layout.nbits % 4 == 1:
        im[n // 2, n // 2] = -1 - bit
        bit += 1
    if bit != layout.nbits:
        raise DeckmarkError(f"layout renders {bit} data cells but has nbits={layout.nbits}",
                            source=layout.name, field="layout")
    return _java_rot90(im)


def _java_rot90(im: np.ndarray) -> np.ndarray:
    # the tooling's ImageLayout.rotate90: im2[n-1-x][y] = im1[y][x]
    n = im.shape[0]
    out = np.empty_like(im)
    y, x = np.mgrid[0:n, 0:n]
    out[n - 1 - x, y] = im[y, x]
    return out


def complexity_model(layout: Layout) -> ComplexityModel:
    """Build the :class:`ComplexityModel` of a layout from its :func:`render_map`."""
    m = render_map(layout)
    nbits = layout.nbits
    n = m.shape[0]
    const = 0
    to_black = np.zeros(nbits, dtype=np.int64)
    to_white = np.zeros(nbits, dtype=np.int64)
    pairs: dict[int, int] = {}

    def pos(cell: int) -> int:  # bit position of data cell value -1-i
        return nbits - 1 - (-1 - cell)

    edges = [(m[y, x], m[y, x + 1]) for y in range(n) for x in range(n - 1)]
    edges += [(m[y, x], m[y + 1, x]) for x in range(n) for y in range(n - 1)]
    for a, b in edges:
        if a == 2 or b == 2:
            continue
        if a >= 0 and b >= 0:
            const += int(a != b)
        elif a < 0 and b < 0:
            pa, pb = pos(a), pos(b)
            hi, lo = max(pa, pb), min(pa, pb)
            pairs[hi - lo] = pairs.get(hi - lo, 0) | (1 << lo)
        else:
            cell, fixed = (a, b) if a < 0 else (b, a)
            (to_black if fixed == 0 else to_white)[pos(cell)] += 1
    area = int(np.count_nonzero(m != 2))
    threshold = COMPLEXITY_FRACTION * float(2 * area)  # the tooling compares int >= double
    min_energy = math.ceil(threshold)

    def grouped(weights: np.ndarray) -> tuple[tuple[int, int], ...]:
        out = []
        for w in sorted(set(int(x) for x in weights if x > 0)):
            mask = 0
            for p in np.flatnonzero(weights == w):
                mask |= 1 << int(p)
            out.append((w, mask))
        return tuple(out)

    return ComplexityModel(nbits=nbits, constant=const, next_to_black=grouped(to_black),
                           next_to_white=grouped(to_white), pairs=tuple(sorted(pairs.items())),
                           area=area, min_energy=min_energy)


def energy_reference(code: int, layout: Layout) -> int:
    """The energy of one code, cell by cell as the tooling counts it (slow; for checking)."""
    m = render_map(layout)
    nbits = layout.nbits
    img = m.copy()
    data = m < 0
    idx = -1 - m[data]
    img[data] = (int(code) >> (nbits - 1 - idx)) & 1
    e = 0
    n = img.shape[0]
    for y in range(n):
        for x in range(n - 1):
            a, b = img[y, x], img[y, x + 1]
            e += int({a, b} == {0, 1})
    for x in range(n):
        for y in range(n - 1):
            a, b = img[y, x], img[y + 1, x]
            e += int({a, b} == {0, 1})
    return e


# --------------------------------------------------------------------------- the search

@dataclass
class GenerationResult:
    """What :func:`generate_codes` found."""

    codes: np.ndarray            # uint64, in acceptance order (the ids)
    candidates_tested: int       # walk positions examined
    complete: bool               # the whole walk of 2**nbits candidates was examined
    seconds: float
    seed: int
    v0: int


def check_params(layout: Layout, min_hamming, *, source: str = "generator") -> None:
    """DeckmarkError unless ``1 <= min_hamming <= nbits <= 63``."""
    if not isinstance(min_hamming, (int, np.integer)) or isinstance(min_hamming, bool) or min_hamming < 1:
        raise DeckmarkError(f"minimum Hamming distance {min_hamming!r}; expected a whole number >= 1",
                            source=source, field="min_hamming")
    if layout.nbits > MAX_NBITS:
        raise DeckmarkError(f"layout has {layout.nbits} data bits; expected at most {MAX_NBITS}",
                            source=layout.name, field="nbits")
    if min_hamming > layout.nbits:
        raise DeckmarkError(f"minimum Hamming distance {min_hamming} exceeds the layout's {layout.nbits} "
                            f"data bits; expected h <= nbits", source=source, field="min_hamming")


def _far_from_all(cands: np.ndarray, rot: np.ndarray, h: int, budget: int = 1 << 22) -> np.ndarray:
    """Boolean: each candidate is at least h away from every code in rot (vectorised, chunked)."""
    ok = np.zeros(cands.shape[0], dtype=bool)
    if rot.size == 0 or cands.size == 0:
        ok[:] = True
        return ok
    hh = np.uint8(h)
    live = np.arange(cands.size)
    sub = cands
    r0 = 0
    # Few codes at a time, dropping the rejected candidates after each group: in a dense
    # family most candidates fall at the first codes, so the work shrinks as it goes.
    while r0 < rot.size and live.size:
        step = int(min(max(4, budget // max(1, live.size)), 4096))
        d = popcount(sub[:, None] ^ rot[None, r0:r0 + step])
        keep = (d >= hh).all(axis=1)
        live, sub = live[keep], sub[keep]
        r0 += step
    ok[live] = True
    return ok


def generate_codes(layout: Layout | str, min_hamming: int, *, seed: int | None = None,
                   seed_convention: str = "public", min_complexity: int | None = None,
                   max_codes: int | None = None, max_candidates: int | None = None,
                   block: int = 1 << 18,
                   progress: Callable[[int, int], None] | None = None) -> GenerationResult:
    """Run the lexicode search; see the module docstring for the steps.

    Parameters
    ----------
    layout : Layout or str
        The tag layout (a :class:`Layout` or anything :func:`parse_layout` accepts).
    min_hamming : int
        h: the minimum Hamming distance over all codes and rotations.
    seed : int, optional
        The ``java.util.Random`` seed; by default from ``seed_convention``.
    seed_convention : {"public", "official"}
    min_complexity : int, optional
        Enters only the ``"official"`` seed.
    max_codes : int, optional
        Stop once this many codes are accepted (the first ``max_codes`` of the full family).
    max_candidates : int, optional
        Stop after this many walk positions.
    block : int
        Walk positions per vectorised block.
    progress : callable(candidates_done, codes_found), optional
        Called after every block.
    """
    if isinstance(layout, str):
        layout = parse_layout(layout, source="--layout")
    check_params(layout, min_hamming)
    for label, value in (("max_codes", max_codes), ("max_candidates", max_candidates)):
        if value is not None and (isinstance(value, bool) or int(value) < 1):
            raise DeckmarkError(f"{label} {value!r}; expected a whole number >= 1", source="generator", field=label)
    h = int(min_hamming)
    nbits = layout.nbits
    if seed is None:
        seed = seed_for(layout, h, seed_convention, min_complexity)
    v0 = walk_start(seed, nbits)
    total = 1 << nbits
    end = total if max_candidates is None else min(total, int(max_candidates))
    model = complexity_model(layout)
    hh = np.uint8(h)

    accepted: list[int] = []
    rot = np.zeros(0, dtype=np.uint64)          # every stored rotation, 4 per accepted code
    pending_rot: list[np.ndarray] = []
    t0 = time.perf_counter()
    k = 0
    # Start small so the first codes come fast while the family is sparse, then grow.
    size = min(block, 4096)
    done = False
    while k < end and not done:
        count = min(size, end - k)
        v = walk_block(v0, k, count, nbits)
        r1 = quadrant_rotate90(v, nbits)
        r2 = quadrant_rotate90(r1, nbits)
        # Rotation is a bit permutation, so d(r1,r2) = d(r2,r3) = d(v,r1) and d(r1,r3) = d(v,r2),
        # and d(v,r3) = d(r1,v): two distances stand for the tooling's six.
        good = (popcount(v ^ r1) >= hh) & (popcount(v ^ r2) >= hh)
        pos = np.flatnonzero(good)
        if pos.size:
            pos = pos[model.complex_enough(v[pos])]
        if pos.size:
            if pending_rot:
                rot = np.concatenate([rot] + pending_rot)
                pending_rot = []
            pos = pos[_far_from_all(v[pos], rot, h)]
        # Accept in walk order; each acceptance rules out the later survivors too close to it.
        cand = v[pos]
        alive = np.ones(cand.size, dtype=bool)
        i = 0
        while True:
            nxt = np.flatnonzero(alive[i:])
            if nxt.size == 0:
                break
            i += int(nxt[0])
            c = cand[i]
            rc = np.empty(4, dtype=np.uint64)
            rc[0] = c
            for j in range(1, 4):
                rc[j] = quadrant_rotate90(rc[j - 1:j], nbits)[0]
            accepted.append(int(c))
            pending_rot.append(rc)
            alive[i] = False
            rest = np.flatnonzero(alive[i + 1:]) + i + 1
            if rest.size:
                near = (popcount(cand[rest][:, None] ^ rc[None, :]) < hh).any(axis=1)
                alive[rest[near]] = False
            if max_codes is not None and len(accepted) >= max_codes:
                k = k + int(pos[i]) + 1
                done = True
                break
        if not done:
            k += count
            # Grow the block while few candidates survive (a dense family), shrink it when
            # many are accepted per block (the sequential step is then the cost).
            size = min(block, size * 2) if pos.size < 256 else max(1024, size // 2)
        if progress is not None:
            progress(k, len(accepted))
    return GenerationResult(codes=np.array(accepted, dtype=np.uint64), candidates_tested=k,
                            complete=(k >= total), seconds=time.perf_counter() - t0, seed=int(seed), v0=int(v0))


ALGORITHMS = ("apriltag3", "classic")


def generate(layout: Layout | str, min_hamming: int, *, name: str | None = None, seed: int | None = None,
             seed_convention: str = "public", min_complexity: int | None = None,
             max_codes: int | None = None, max_candidates: int | None = None,
             algorithm: str = "apriltag3", progress: Callable[[int, int], None] | None = None):
    """Generate a :class:`~deckmark.families.family.Family`.

    Parameters
    ----------
    algorithm : {"apriltag3", "classic"}
        ``"apriltag3"``: :func:`generate_codes` (every AprilTag 3 family but the classic
        ones). ``"classic"``: :func:`generate_classic_codes`, only for ``classic_N`` layouts
        (tag16h5, tag25h9, tag36h11); ``seed_convention`` and ``max_candidates`` do not apply
        and ``min_complexity`` is the rectangle count.
    Other parameters as :func:`generate_codes`.

    The family's ``generator`` dict records everything needed to rerun the search: the
    algorithm, seed and its convention, min_complexity, the walk's step and origin, how much
    of the walk was examined and whether it is complete.
    """
    if isinstance(layout, str):
        layout = parse_layout(layout, source="--layout")
    if algorithm not in ALGORITHMS:
        raise DeckmarkError(f"unknown algorithm {algorithm!r}; expected one of {', '.join(ALGORITHMS)}",
                            source="generator", field="algorithm")
    if algorithm == "classic":
        d = layout.total_width - 4
        if d < 1 or layout.string != parse_layout(f"classic_{layout.total_width}").string:
            raise DeckmarkError(f"the classic algorithm needs a classic_N layout; got {layout.name[:60]}",
                                source="generator", field="layout")
        check_params(layout, min_hamming)
        res = generate_classic_codes(d, min_hamming, min_complexity=min_complexity, seed=seed, max_codes=max_codes)
        mc = res.seed - layout.nbits * 10000 - int(min_hamming) * 100
        settings = {"algorithm": "classic-rectangles", "seed": res.seed,
                    "seed_convention": "classic" if seed is None else "explicit", "min_complexity": mc,
                    "step": PRIME, "walk_origin": res.v0, "candidates_tested": res.candidates_tested,
                    "complete": res.complete, "max_codes": max_codes}
    else:
        res = generate_codes(layout, min_hamming, seed=seed, seed_convention=seed_convention,
                             min_complexity=min_complexity, max_codes=max_codes,
                             max_candidates=max_candidates, progress=progress)
        mc = None
        if seed is None and seed_convention == "official":
            mc = res.seed - layout.nbits * 10000 - int(min_hamming) * 100
        settings = {
            "algorithm": "apriltag3-lexicode",
            "seed": res.seed,
            "seed_convention": seed_convention if seed is None else "explicit",
            "min_complexity": mc,
            "complexity_fraction": COMPLEXITY_FRACTION,
            "step": PRIME,
            "walk_origin": res.v0,
            "candidates_tested": res.candidates_tested,
            "complete": res.complete,
            "max_codes": max_codes,
        }
    if progress is not None and algorithm == "classic":
        progress(res.candidates_tested, res.codes.size)
    return Family(name=name or layout.family_name(int(min_hamming)), layout=layout, h=int(min_hamming),
                  codes=res.codes, ids=np.arange(res.codes.size, dtype=np.int64), generator=settings)



# --------------------------------------------------------------------------- the classic search

def classic_rotate90(codes: np.ndarray, d: int) -> np.ndarray:
    """The old tooling's quarter turn of a row-major ``d x d`` code (bit 0 at one corner)."""
    w = np.asarray(codes, dtype=np.uint64)
    out = np.zeros_like(w)
    n = d * d
    one = np.uint64(1)
    # The old rotate90 shifts in bit r + d*c for r = d-1..0, c = 0..d-1: step s lands at n-1-s.
    for s in range(n):
        r, c = d - 1 - s // d, s % d
        out |= ((w >> np.uint64(r + d * c)) & one) << np.uint64(n - 1 - s)
    return out


def _rectangles(d: int) -> np.ndarray:
    rects = []
    for y0 in range(d):
        for y1 in range(y0, d):
            for x0 in range(d):
                for x1 in range(x0, d):
                    m = np.zeros((d, d), dtype=np.int32)
                    m[y0:y1 + 1, x0:x1 + 1] = 1
                    rects.append(m.ravel())
    return np.array(rects, dtype=np.int32)


def rectangle_complexity(codes: np.ndarray, d: int) -> np.ndarray:
    """The old tooling's complexity: rectangles its greedy cover paints to draw the code.

    The code is laid out row-major from bit 0 (``a[y][x] = bit y*d + x``). Each step paints the
    rectangle and colour that fix the most wrong cells (the first best, in the order
    y0, y1, x0, x1, colour), until every cell is right; the count of steps is the complexity.
    """
    v = np.asarray(codes, dtype=np.uint64)
    n = d * d
    cells = ((v[:, None] >> np.arange(n, dtype=np.uint64)[None, :]) & np.uint64(1)).astype(np.int8)
    rects = _rectangles(d).astype(np.float32)   # (R, n); float32 so the products go to BLAS
    out = np.full(cells.shape, -1, dtype=np.int8)
    count = np.zeros(v.shape[0], dtype=np.int64)
    for _ in range(n + 1):
        wrong = cells != out
        live = wrong.any(axis=1)
        if not live.any():
            break
        count += live
        imp = np.empty((v.shape[0], rects.shape[0], 2), dtype=np.int32)
        for colour in (0, 1):
            gain = (wrong & (cells == colour)).astype(np.float32)
            loss = (~wrong & (cells != colour)).astype(np.float32)
            imp[:, :, colour] = np.rint((gain - loss) @ rects.T)  # small whole numbers: exact
        best = imp.reshape(v.shape[0], -1).argmax(axis=1)   # first maximum, as the loops pick it
        r, colour = best // 2, (best % 2).astype(np.int8)
        paint = (rects[r] > 0) & live[:, None]
        out = np.where(paint, colour[:, None], out)
    return count


def classic_upgrade(old_codes: np.ndarray, layout: Layout) -> np.ndarray:
    """Old row-major codes in the classic layout's bit order, as the tooling's ``upgradeCode`` does."""
    d = layout.width_at_border - 2
    old = np.asarray(old_codes, dtype=np.uint64)
    out = np.zeros_like(old)
    one = np.uint64(1)
    for x, y in zip(layout.bit_x, layout.bit_y):
        out = (out << one) | ((old >> np.uint64((d - x) + (d - y) * d)) & one)
    return out


def generate_classic_codes(d: int, min_hamming: int, *, min_complexity: int | None = None,
                           seed: int | None = None, max_codes: int | None = None,
                           block: int = 1 << 16) -> GenerationResult:
    """The older search the classic families (tag16h5, tag25h9, tag36h11) come from.

    Same walk and Hamming tests as :func:`generate_codes`, but on a row-major ``d x d`` code
    with the old quarter turn, and a code must need at least ``min_complexity`` rectangles
    (:func:`rectangle_complexity`; default ``min(10, d*d // 3)``, the old tool's default).
    The seed is ``nbits*10000 + h*100 + min_complexity``. Returns the codes in the classic
    layout's bit order (:func:`classic_upgrade`), as libapriltag stores them.
    """
    nbits = d * d
    if nbits > MAX_NBITS:
        raise DeckmarkError(f"{d}x{d} = {nbits} bits; expected at most {MAX_NBITS}", source="generator", field="d")
    h = int(min_hamming)
    if not 1 <= h <= nbits:
        raise DeckmarkError(f"minimum Hamming distance {h}; expected 1 to nbits = {nbits}", source="generator",
                            field="min_hamming")
    mc = min(10, nbits // 3) if min_complexity is None else int(min_complexity)
    if seed is None:
        seed = nbits * 10000 + h * 100 + mc
    v0 = walk_start(seed, nbits)
    total = 1 << nbits
    hh = np.uint8(h)
    accepted: list[int] = []
    rot = np.zeros(0, dtype=np.uint64)
    t0 = time.perf_counter()
    k = 0
    done = False
    size = min(block, 1024)
    while k < total and not done:
        count = min(size, total - k)
        v = walk_block(v0, k, count, nbits)
        r1 = classic_rotate90(v, d)
        r2 = classic_rotate90(r1, d)
        pos = np.flatnonzero((popcount(v ^ r1) >= hh) & (popcount(v ^ r2) >= hh))
        pos = pos[_far_from_all(v[pos], rot, h)]
        if pos.size:
            pos = pos[rectangle_complexity(v[pos], d) >= mc]
        cand = v[pos]
        alive = np.ones(cand.size, dtype=bool)
        new_rot = []
        for i in range(cand.size):
            if not alive[i]:
                continue
            c = cand[i:i + 1]
            rc = [c]
            for _ in range(3):
                rc.append(classic_rotate90(rc[-1], d))
            rc = np.concatenate(rc)
            accepted.append(int(c[0]))
            new_rot.append(rc)
            rest = np.arange(i + 1, cand.size)
            if rest.size:
                near = (popcount(cand[rest][:, None] ^ rc[None, :]) < hh).any(axis=1)
                alive[rest[near]] = False
            if max_codes is not None and len(accepted) >= max_codes:
                k += int(pos[i]) + 1
                done = True
                break
        if new_rot:
            rot = np.concatenate([rot] + new_rot)
        if not done:
            k += count
            size = min(block, size * 2) if pos.size < 64 else max(256, size // 2)
    layout = parse_layout(f"classic_{d + 4}")
    return GenerationResult(codes=classic_upgrade(np.array(accepted, dtype=np.uint64), layout),
                            candidates_tested=k, complete=k >= total, seconds=time.perf_counter() - t0,
                            seed=int(seed), v0=int(v0))
