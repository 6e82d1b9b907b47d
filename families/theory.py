"""What a family costs and risks: the false-positive rate and the detector's decode-table memory.

False positives
---------------
A quad fitted to clutter reads a random word. With ``n`` codes of ``nbits`` bits and up to
``k`` bits corrected, the chance that the word decodes is

    n * sum_{i <= k} C(nbits, i) / 2**nbits

which is what the apriltag-generation tooling prints in a family's header and what the
thesis's Table 3.1 lists (in percent). The detector tries the word in all four rotations, so
the rate a detector sees is up to four times that (:func:`false_positive_rate` with
``rotations=4``, a union bound); :func:`false_positive_rate_exact` counts it exactly for
small ``nbits``.

Decode-table memory
-------------------
libapriltag 3.4.5 decodes through a hash table built when a family is added
(``quick_decode_init`` in apriltag.c). It sizes the table with

    capacity = ncodes * (1 + nbits + nbits*(nbits-1) + nbits*(nbits-1)*(nbits-2))

(terms up to ``k``; note that the pair and triple terms are not divided by 2 and 6), all in
32-bit arithmetic, takes ``nentries = 3 * capacity`` entries of 16 bytes (a ``uint64_t``
code, ``uint16_t`` id, two ``uint8_t``) and writes every entry, so the process grows by
about ``48 * capacity`` bytes. It then inserts ``ncodes * sum_{i<=k} C(nbits, i)`` entries.
Three limits follow, each reported by :func:`decode_table`:

* ``k > 3``: the library builds the ``k = 3`` table, inserts the first code, sets errno to
  EINVAL and leaves the family without a table: it allocates the memory and then never
  decodes that family (checked here with tag16h5 at k = 4).
* The 32-bit capacity can wrap. For tagCustom48h12 at ``k = 3`` the triple term
  (42211*48*47*46 = 4.38e9) wraps, the table gets 548 million entries (8.8 GB) for 780
  million insertions, and the insertion loop never finds a free slot: the call does not
  return. (Predicted, not run: it would take 8.8 GB. The same wrap was run with 40,488
  48-bit codes, whose table wraps to 1.9 MB: the library did not return; see the tests.)
* A wrapped negative size makes ``calloc`` fail; the family then has no table.

:func:`measure_decode_table` builds a real detector in a child process and reads the growth
of its resident memory.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import asdict, dataclass

import numpy as np

from deckmark.errors import DeckmarkError

ENTRY_BYTES = 16          # sizeof(struct quick_decode_entry) in 3.4.5: 8 + 2 + 1 + 1, padded to 8
LOAD_FACTOR_INV = 3       # nentries = 3 * capacity
MAX_BITS_CORRECTED = 3    # quick_decode_init refuses more (errno EINVAL, no table)
MEASURE_LIMIT_BYTES = 1_000_000_000


# --------------------------------------------------------------------------- false positives

def false_positive_rate(nbits: int, ncodes: int, bits_corrected: int, *, rotations: int = 1) -> float:
    """Chance that a random ``nbits`` word decodes to one of ``ncodes`` codes (a fraction, not percent).

    Parameters
    ----------
    nbits, ncodes : int
    bits_corrected : int
        k, the most bits the detector corrects.
    rotations : {1, 4}
        1: the tooling's (and the thesis's Table 3.1) formula. 4: the detector tries four
        rotations of the word, so the rate is at most four times as high (union bound,
        capped at 1).
    """
    _check_k(bits_corrected, nbits)
    if rotations not in (1, 4):
        raise DeckmarkError(f"rotations {rotations!r}; expected 1 or 4", source="theory", field="rotations")
    ball = sum(math.comb(nbits, i) for i in range(bits_corrected + 1))
    return min(1.0, rotations * ncodes * ball / 2.0 ** nbits)


def false_positive_table(nbits: int, ncodes: int, bits_corrected=None) -> list[dict]:
    """Tidy rows ``nbits, ncodes, bits_corrected, fp_rate_pct, fp_rate_4rot_pct`` for k = 0 .. 3 or as given."""
    ks = range(0, 4) if bits_corrected is None else bits_corrected
    return [{"nbits": nbits, "ncodes": ncodes, "bits_corrected": int(k),
             "fp_rate_pct": 100.0 * false_positive_rate(nbits, ncodes, int(k)),
             "fp_rate_4rot_pct": 100.0 * false_positive_rate(nbits, ncodes, int(k), rotations=4)}
            for k in ks]


def false_positive_rate_exact(family, bits_corrected: int, *, max_nbits: int = 26) -> float:
    """The exact fraction of all ``2**nbits`` words that the detector decodes, all 4 rotations tried.

    Counts every word within ``bits_corrected`` of any rotation of any code; only for
    ``nbits <= max_nbits`` (the count enumerates every word).
    """
    from .generator import quadrant_rotate90

    nbits = family.nbits
    _check_k(bits_corrected, nbits)
    if nbits > max_nbits:
        raise DeckmarkError(f"exact count enumerates 2**{nbits} words; expected nbits <= {max_nbits}",
                            source=family.name, field="nbits")
    rots = [np.asarray(family.codes, dtype=np.uint64)]
    for _ in range(3):
        rots.append(quadrant_rotate90(rots[-1], nbits))
    targets = np.unique(np.concatenate(rots))
    hit = 0
    step = max(1, (1 << 23) // max(1, targets.size))
    for start in range(0, 1 << nbits, step):
        words = np.arange(start, min(start + step, 1 << nbits), dtype=np.uint64)
        d = np.bitwise_count(words[:, None] ^ targets[None, :]).min(axis=1)
        hit += int(np.count_nonzero(d <= bits_corrected))
    return hit / float(1 << nbits)


def _check_k(k, nbits) -> None:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0 or k > nbits:
        raise DeckmarkError(f"bits_corrected {k!r}; expected a whole number from 0 to nbits = {nbits}",
                            source="theory", field="bits_corrected")


# --------------------------------------------------------------------------- decode table

def _u32(x: int) -> int:
    return x % (1 << 32)


def _i32(x: int) -> int:
    x %= 1 << 32
    return x - (1 << 32) if x >= 1 << 31 else x


@dataclass(frozen=True)
class DecodeTable:
    """The decode table libapriltag 3.4.5 builds for one family and ``bits_corrected``."""

    ncodes: int
    nbits: int
    bits_corrected: int
    capacity: int            # as the library computes it (32-bit, possibly wrapped)
    nentries: int            # 3 * capacity, as a C int
    table_bytes: int         # what calloc is asked for (0 when it cannot be)
    entries_inserted: int    # what the library puts in it
    status: str              # ok | refused_k_above_3 | hangs_table_too_small | calloc_fails
    note: str

    def as_row(self) -> dict:
        return asdict(self)


def decode_table_bytes(ncodes: int, nbits: int, bits_corrected: int) -> int:
    """Bytes libapriltag 3.4.5's formula asks for, in exact (unwrapped) arithmetic.

    3 slots per entry of capacity, 16 bytes a slot, capacity = ncodes (1 + nbits + nbits(nbits-1)
    + nbits(nbits-1)(nbits-2)) up to the level corrected (the library counts ordered bit
    pairs). tagCustom48h12 at 2 bits: 4.67e9 bytes; its 4-code subset at 2 bits: 442,560 bytes
    (432.2 KiB, the thesis's "432 Kb", section 3.6). Where the library's 32-bit arithmetic
    wraps, :func:`decode_table` says what the library really does.
    """
    return LOAD_FACTOR_INV * ENTRY_BYTES * _exact_capacity(ncodes, nbits, bits_corrected)


def _exact_capacity(ncodes: int, nbits: int, bits_corrected: int) -> int:
    """quick_decode_init's capacity without 32-bit wrapping (ordered bit pairs and triples)."""
    k = min(int(bits_corrected), MAX_BITS_CORRECTED)
    per_code = 1 + (k >= 1) * nbits + (k >= 2) * nbits * (nbits - 1) + (k >= 3) * nbits * (nbits - 1) * (nbits - 2)
    return int(ncodes) * per_code


def decode_table(ncodes: int, nbits: int, bits_corrected: int) -> DecodeTable:
    """The size and fate of libapriltag 3.4.5's decode table (see the module docstring)."""
    if isinstance(bits_corrected, bool) or not isinstance(bits_corrected, (int, np.integer)) or bits_corrected < 0:
        raise DeckmarkError(f"bits_corrected {bits_corrected!r}; expected a whole number >= 0",
                            source="theory", field="bits_corrected")
    k = int(bits_corrected)
    kk = min(k, MAX_BITS_CORRECTED)
    # ncodes is uint32_t in the struct: the products are unsigned 32-bit, then stored in an int.
    cap = ncodes
    if kk >= 1:
        cap = _u32(cap + _u32(ncodes * nbits))
    if kk >= 2:
        cap = _u32(cap + _u32(ncodes * nbits * (nbits - 1)))
    if kk >= 3:
        cap = _u32(cap + _u32(ncodes * nbits * (nbits - 1) * (nbits - 2)))
    capacity = _i32(cap)
    nentries = _i32(capacity * LOAD_FACTOR_INV)
    per_code = sum(math.comb(nbits, i) for i in range(kk + 1))
    if nentries <= 0:
        return DecodeTable(ncodes, nbits, k, capacity, nentries, 0, 0, "calloc_fails",
                           "the 32-bit table size wraps negative; calloc fails and the family gets no table")
    table_bytes = nentries * ENTRY_BYTES
    if k > MAX_BITS_CORRECTED:
        return DecodeTable(ncodes, nbits, k, capacity, nentries, table_bytes, min(per_code, nentries),
                           "refused_k_above_3",
                           "bits_corrected > 3: the k=3 table is allocated, then errno=EINVAL and the family "
                           "is left without a table (it never decodes)")
    inserted = ncodes * per_code
    if inserted > nentries:
        return DecodeTable(ncodes, nbits, k, capacity, nentries, table_bytes, inserted, "hangs_table_too_small",
                           "the 32-bit capacity wrapped: more entries than slots, the insertion loop never ends")
    wrapped = capacity != _exact_capacity(ncodes, nbits, kk)
    return DecodeTable(ncodes, nbits, k, capacity, nentries, table_bytes, inserted, "ok",
                       "capacity wrapped in 32 bits but still holds every entry" if wrapped else "")


_CHILD = r"""
import json, sys, time, ctypes
import psutil
from deckmark.families.family import Family
from deckmark.families import libapriltag as la
args = json.loads(sys.stdin.read())
fam = Family.from_dict(args["family"])
lib = la.load_library()
lib.apriltag_detector_create.restype = ctypes.c_void_p
lib.apriltag_detector_add_family_bits.argtypes = [ctypes.c_void_p, ctypes.POINTER(la.apriltag_family_t), ctypes.c_int]
lib.apriltag_detector_destroy.argtypes = [ctypes.c_void_p]
cf = la.CFamily(fam)
td = lib.apriltag_detector_create()
proc = psutil.Process()
try:  # memory freed by the work above (the family's checks) back to the system, or the table reuses it
    ctypes.CDLL("libc.so.6").malloc_trim(0)
except (OSError, AttributeError):
    pass
rss0 = proc.memory_info().rss
t0 = time.perf_counter()
lib.apriltag_detector_add_family_bits(td, cf.ptr, args["k"])
dt = time.perf_counter() - t0
rss1 = proc.memory_info().rss
has_table = bool(cf.ptr.contents.impl)
lib.apriltag_detector_destroy(td)
print(json.dumps({"rss_growth_bytes": rss1 - rss0, "build_s": dt, "has_table": has_table}))
"""


def measure_decode_table(family, bits_corrected: int, *, limit_bytes: int = MEASURE_LIMIT_BYTES,
                         timeout_s: float = 120.0, refuse_hang: bool = True) -> dict:
    """Build a real detector with ``family`` in a child process; return its memory growth.

    Returns ``{"rss_growth_bytes", "build_s", "has_table"}``. Refuses (DeckmarkError) when
    :func:`decode_table` predicts more than ``limit_bytes`` or, unless ``refuse_hang`` is
    False, a table that never finishes; a child running past ``timeout_s`` is killed and
    ``subprocess.TimeoutExpired`` raised.
    """
    pred = decode_table(family.ncodes, family.nbits, bits_corrected)
    if (refuse_hang and pred.status == "hangs_table_too_small") or pred.table_bytes > limit_bytes:
        raise DeckmarkError(f"decode table predicted at {pred.table_bytes / 1e9:.2f} GB ({pred.status}); "
                            f"expected at most {limit_bytes / 1e9:.2f} GB to measure", source=family.name,
                            field="bits_corrected")
    payload = json.dumps({"family": family.to_dict(), "k": int(bits_corrected)})
    res = subprocess.run([sys.executable, "-c", _CHILD], input=payload, capture_output=True, text=True,
                         timeout=timeout_s)
    if res.returncode != 0:
        last = (res.stderr.strip().splitlines() or [f"exit status {res.returncode}"])[-1]
        raise DeckmarkError(f"measuring child failed: {last}",
                            source=family.name, field="bits_corrected")
    return json.loads(res.stdout.strip().splitlines()[-1])


def decode_memory_rows(families, bits_corrected=(0, 1, 2, 3), *, measure: bool = True,
                       limit_bytes: int = MEASURE_LIMIT_BYTES) -> list[dict]:
    """Tidy rows, one per (family, bits_corrected): the formula and, under ``limit_bytes``, the measurement."""
    rows = []
    for fam in families:
        for k in bits_corrected:
            t = decode_table(fam.ncodes, fam.nbits, int(k))
            row = {"family": fam.name, **t.as_row(), "table_mb": t.table_bytes / 1e6,
                   "measured_rss_growth_mb": None, "build_s": None, "has_table": None}
            if measure and t.status != "hangs_table_too_small" and t.table_bytes <= limit_bytes:
                m = measure_decode_table(fam, int(k), limit_bytes=limit_bytes)
                row.update(measured_rss_growth_mb=m["rss_growth_bytes"] / 1e6, build_s=m["build_s"],
                           has_table=m["has_table"])
            rows.append(row)
    return rows
