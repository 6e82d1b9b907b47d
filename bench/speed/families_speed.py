"""Speed of the family generator (a benchmark script, not a test).

Prints, as medians of ``--repeats`` runs on one core:

* the time of the full 2**24 walk of tagCustom24h13 and its candidates tested per second
  (target: under 10 s);
* the time to the first 1,000 codes of tagCustom48h12 (official seed; target: under 60 s);
* the full 2**21 walk of tagCircle21h7, and the classic search of tag16h5 (full) and
  tag25h9 (to its 35th code);
* a plain Python loop over candidates (the tooling's per-candidate checks, written directly)
  on the first 2**17 candidates of the tagCustom24h13 walk, extrapolated to the full walk,
  and the ratio to the vectorised search.

Run: ``.venv/bin/python bench/speed/families_speed.py [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from deckmark.families.generated import TAG_CUSTOM_24H13_LAYOUT  # noqa: E402
from deckmark.families.generator import (  # noqa: E402
    PRIME, complexity_model, generate_classic_codes, generate_codes, seed_for, walk_start)
from deckmark.families.layout import parse_layout  # noqa: E402
from deckmark.families.libapriltag import BUILTIN_LAYOUTS  # noqa: E402


def _median_time(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _python_loop(layout, h: int, count: int) -> tuple[float, int]:
    """The search as a plain Python loop over candidates, for the first ``count`` candidates."""
    nbits = layout.nbits
    mask = (1 << nbits) - 1
    p, l = (nbits - 1, 1) if nbits % 4 == 1 else (nbits, 0)

    def rot(w: int) -> int:
        return (((w >> l) << (p // 4 + l)) | ((w >> (3 * p // 4 + l)) << l) | (w & l)) & mask

    model = complexity_model(layout)
    v = walk_start(seed_for(layout, h, "public"), nbits)
    rotcodes: list[int] = []
    t0 = time.perf_counter()
    for _ in range(count):
        v = (v + PRIME) & mask
        r1 = rot(v)
        r2 = rot(r1)
        if (v ^ r1).bit_count() < h or (v ^ r2).bit_count() < h:
            continue
        if any((v ^ w).bit_count() < h for w in rotcodes):
            continue
        if model.energy(np.array([v], dtype=np.uint64))[0] < model.min_energy:
            continue
        r3 = rot(r2)
        rotcodes += [v, r1, r2, r3]
    return time.perf_counter() - t0, len(rotcodes) // 4


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    r = args.repeats

    l24 = parse_layout("custom_" + TAG_CUSTOM_24H13_LAYOUT)
    t24, res24 = _median_time(lambda: generate_codes(l24, 13, seed_convention="public"), r)
    print(f"tagCustom24h13 full walk: {res24.candidates_tested} candidates, {res24.codes.size} codes, "
          f"median {t24:.3f} s over {r} runs ({res24.candidates_tested / t24 / 1e6:.1f} M candidates/s; target < 10 s)")

    l48 = parse_layout(BUILTIN_LAYOUTS["tagCustom48h12"])
    t48, res48 = _median_time(lambda: generate_codes(l48, 12, seed_convention="official", max_codes=1000), r)
    print(f"tagCustom48h12 first 1000 codes: {res48.candidates_tested} candidates, "
          f"median {t48:.3f} s over {r} runs (target < 60 s)")

    l21 = parse_layout("circle_9")
    t21, res21 = _median_time(lambda: generate_codes(l21, 7, seed_convention="official"), r)
    print(f"tagCircle21h7 full walk: {res21.candidates_tested} candidates, {res21.codes.size} codes, "
          f"median {t21:.3f} s ({res21.candidates_tested / t21 / 1e6:.1f} M candidates/s)")

    t16, res16 = _median_time(lambda: generate_classic_codes(4, 5), r)
    print(f"tag16h5 (classic search) full walk: {res16.candidates_tested} candidates, {res16.codes.size} codes, "
          f"median {t16:.3f} s")
    t25, res25 = _median_time(lambda: generate_classic_codes(5, 9, max_codes=35), 1)
    print(f"tag25h9 (classic search) all 35 codes: {res25.candidates_tested} candidates, {t25:.2f} s (1 run)")

    count = 1 << 17
    tpy, _ = _python_loop(l24, 13, count)
    full_py = tpy * (1 << 24) / count
    print(f"plain Python loop, first {count} candidates of tagCustom24h13: {tpy:.3f} s "
          f"({count / tpy / 1e6:.3f} M candidates/s), extrapolated full walk {full_py:.1f} s; "
          f"vectorised is {full_py / t24:.0f}x faster")
    return 0


if __name__ == "__main__":
    sys.exit(main())
