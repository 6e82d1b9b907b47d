"""The theory of a tag family: the chance that a random word decodes (the thesis's Table 3.1)
and the size of libapriltag 3.4.5's decode table, per bits corrected.

    .venv/bin/python examples/family_theory.py [FAMILY]

FAMILY is a name, a subset or a family JSON (default tagCustom48h12[0-3], the thesis's four
printed codes, whose table at 2 bits is the thesis's "432 Kb"). Formulas only; instant.
"""

import sys

import deckmark as dm

name = sys.argv[1] if len(sys.argv) > 1 else "tagCustom48h12[0-3]"
family = dm.load_family(name)
print(f"{family.name}: {family.ncodes} codes of {family.nbits} bits, minimum Hamming distance {family.h}")
table = dm.family_theory(family)
print(table[["bits_corrected", "fp_rate_pct", "fp_rate_4rot_pct", "table_bytes", "table_mb", "status"]]
      .to_string(index=False))
