"""A tag family: a layout, a minimum Hamming distance and the codes, each with its id.

This module holds the :class:`Family` record itself and imports no other part of
``families`` but the layout; where families come from (the built-ins, generated definitions,
JSON files) is ``registry.load_family``'s business.

A *subset* keeps only the ids actually printed, with their original ids, so the detector's
decode table stays small: the thesis kept 4 of tagCustom48h12's 42,211 codes so the table
fit the JeVois camera's memory. ``load_family("tagCustom48h12[0-3]")`` gives that subset.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.limits import MAX_IDS
from deckmark.store import write_json

from .codes import min_distance
from .layout import MAX_NBITS, Layout, parse_layout

FORMAT = "deckmark.family/1"
# NAME[ids]: a subset of a family, by the ids written in the brackets
SUBSET_PATTERN = re.compile(r"^(?P<base>[^\[\]]+)\[(?P<ids>[^\[\]]*)\]$")


@dataclass(frozen=True, eq=False)
class Family:
    """A code family as the detector needs it.

    Attributes
    ----------
    name : str
        ``tag36h11``, ``tagCustom48h12[0,1,2,3]`` ...
    layout : Layout
    h : int
        Minimum Hamming distance the family was built for (over all rotations).
    codes : ndarray of uint64, shape (ncodes,)
        One code per id present, most significant bit first in the layout's bit order.
    ids : ndarray of int64, shape (ncodes,)
        The original id of each code: ``arange(ncodes)`` for a full family, kept by subsets.
        libapriltag reports a detection's id as the index into ``codes``; map it through
        ``ids`` to get the printed id.
    generator : dict or None
        Seed, seed convention, minimum complexity ... when the generator made the family.
    """

    name: str
    layout: Layout
    h: int
    codes: np.ndarray
    ids: np.ndarray
    generator: dict | None = None
    source: str | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        where = self.source or self.name or "family"
        if not isinstance(self.name, str) or not self.name:
            raise DeckmarkError("empty family name; expected e.g. 'tagCustom48h12'", source=where, field="name")
        if not isinstance(self.layout, Layout):
            raise DeckmarkError("layout must be a Layout (use parse_layout)", source=where, field="layout")
        nbits = self.layout.nbits
        if isinstance(self.h, bool) or not isinstance(self.h, (int, np.integer)) or not 1 <= int(self.h) <= nbits:
            raise DeckmarkError(f"h = {self.h!r}; expected a whole number from 1 to nbits = {nbits}",
                                source=where, field="h")
        codes = np.asarray(self.codes)
        if codes.ndim != 1 or (codes.size and codes.dtype.kind not in "ui"):
            raise DeckmarkError(f"codes must be a 1-D array of unsigned integers, got shape {codes.shape} "
                                f"dtype {codes.dtype}", source=where, field="codes")
        if codes.dtype.kind == "i" and codes.size and codes.min() < 0:
            raise DeckmarkError("codes must not be negative", source=where, field="codes")
        codes = codes.astype(np.uint64)
        if codes.size and int(codes.max()) >> nbits:
            bad = int(np.argmax(codes >> np.uint64(nbits) != 0))
            raise DeckmarkError(f"code {bad} ({int(codes[bad]):#x}) has more than nbits = {nbits} bits",
                                source=where, field="codes")
        ids = np.arange(len(codes), dtype=np.int64) if self.ids is None else np.asarray(self.ids)
        if ids.shape != codes.shape or (ids.size and ids.dtype.kind not in "ui"):
            raise DeckmarkError(f"ids must be whole numbers, one per code ({len(codes)}), got shape {ids.shape}",
                                source=where, field="ids")
        ids = ids.astype(np.int64)
        if ids.size and ids.min() < 0:
            raise DeckmarkError("ids must not be negative", source=where, field="ids")
        # Increasing ids (every full family) are unique without a sort: np.unique made
        # load_family("tagCustom48h12") take 11 ms instead of 0.8 ms (2-core dev machine).
        if ids.size > 1 and not np.all(ids[1:] > ids[:-1]):
            ordered = np.sort(ids)
            if np.any(ordered[1:] == ordered[:-1]):
                raise DeckmarkError("ids must be unique", source=where, field="ids")
        if self.generator is not None and not isinstance(self.generator, dict):
            raise DeckmarkError("generator must be a mapping of settings or null", source=where, field="generator")
        codes.setflags(write=False)
        ids.setflags(write=False)
        object.__setattr__(self, "codes", codes)
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "h", int(self.h))

    @property
    def ncodes(self) -> int:
        return int(len(self.codes))

    @property
    def nbits(self) -> int:
        return self.layout.nbits

    @property
    def base_name(self) -> str:
        """The name without a subset suffix: ``tagCustom48h12`` for ``tagCustom48h12[0,1]``."""
        m = SUBSET_PATTERN.match(self.name)
        return m.group("base") if m else self.name

    @cached_property
    def _index_of_id(self) -> dict[int, int]:
        return {int(i): k for k, i in enumerate(self.ids)}

    def describe_ids(self) -> str:
        """The ids present, as text: 'a to b' when contiguous, else the first 20."""
        if not self.ncodes:
            return "none (the family is empty)"
        if self.ids[-1] - self.ids[0] + 1 == self.ncodes and np.all(np.diff(self.ids) == 1):
            return f"{self.ids[0]} to {self.ids[-1]}"
        shown = ", ".join(str(i) for i in self.ids[:20])
        return shown + (", ..." if self.ncodes > 20 else "")

    def index_of(self, tag_id: int) -> int:
        """Position of ``tag_id`` in :attr:`codes` (what libapriltag reports as the id)."""
        try:
            return self._index_of_id[int(tag_id)]
        except (KeyError, TypeError, ValueError):
            raise DeckmarkError(f"no tag id {tag_id!r}; expected one of {self.describe_ids()}",
                                source=self.name, field="id") from None

    def code_of(self, tag_id: int) -> int:
        """The code of the tag with the original id ``tag_id``."""
        return int(self.codes[self.index_of(tag_id)])

    def subset(self, tag_ids: Iterable[int]) -> "Family":
        """The family cut down to ``tag_ids`` (in that order), keeping their original ids."""
        wanted = [int(i) for i in tag_ids]
        if not wanted:
            raise DeckmarkError("empty subset; expected at least one tag id", source=self.name, field="ids")
        if len(set(wanted)) != len(wanted):
            raise DeckmarkError(f"tag ids repeat in subset {wanted}; expected each id once",
                                source=self.name, field="ids")
        index = [self.index_of(i) for i in wanted]
        return Family(
            name=f"{self.base_name}[{','.join(str(i) for i in wanted)}]",
            layout=self.layout,
            h=self.h,
            codes=self.codes[index],
            ids=self.ids[index],
            generator=self.generator,
        )

    def to_dict(self) -> dict[str, Any]:
        """The family JSON (``<name>.json``): layout, nbits, h, codes in hex, ids, generator settings.

        ``width_at_border``, ``total_width`` and ``reversed_border`` are written for readers
        that do not parse layouts; :meth:`from_dict` checks them against the layout.
        """
        digits = max(1, math.ceil(self.nbits / 4))
        return {
            "format": FORMAT,
            "name": self.name,
            "layout": {"name": self.layout.name, "string": self.layout.string},
            "nbits": self.nbits,
            "h": self.h,
            "width_at_border": self.layout.width_at_border,
            "total_width": self.layout.total_width,
            "reversed_border": self.layout.reversed_border,
            "ncodes": self.ncodes,
            "codes": [f"0x{int(c):0{digits}x}" for c in self.codes],
            "ids": [int(i) for i in self.ids],
            "generator": None if self.generator is None else dict(self.generator),
        }

    @classmethod
    def from_dict(cls, d: dict, *, source: str | None = None) -> "Family":
        """A family from its JSON form, each field checked; errors name the source and field."""
        where = source or (d.get("name") if isinstance(d, dict) and isinstance(d.get("name"), str) else "family")

        def bad(field_name: str, message: str) -> DeckmarkError:
            return DeckmarkError(message, source=where, field=field_name)

        if not isinstance(d, dict):
            raise bad("(top level)", f"expected a JSON object, got {type(d).__name__}")
        known = {"format", "name", "layout", "nbits", "h", "width_at_border", "total_width", "reversed_border",
                 "ncodes", "codes", "ids", "generator"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise bad(unknown[0], f"unknown field; expected only {', '.join(sorted(known))}")
        for required in ("name", "layout", "nbits", "h", "codes"):
            if required not in d:
                raise bad(required, "missing; expected it in a family file")
        if "format" in d and d["format"] != FORMAT:
            raise bad("format", f"{d['format']!r}; expected {FORMAT!r}")
        name = d["name"]
        if not isinstance(name, str) or not name.strip():
            raise bad("name", f"{name!r}; expected a non-empty string such as 'tagCustom24h13'")

        lay = d["layout"]
        if isinstance(lay, str):
            layout = parse_layout(lay, source=where)
        elif isinstance(lay, dict):
            if "string" in lay:
                if not isinstance(lay["string"], str):
                    raise bad("layout.string", f"{lay['string']!r}; expected a dbwx string")
                layout = parse_layout("custom_" + lay["string"], source=where)
                lay_name = lay.get("name")
                if isinstance(lay_name, str) and lay_name and lay_name != layout.name:
                    named = parse_layout(lay_name, source=where)
                    if named.string != layout.string:
                        raise bad("layout.name", f"{lay_name!r} does not match layout.string; expected the name "
                                                 f"of that string's layout")
                    layout = named
            elif "name" in lay:
                layout = parse_layout(str(lay["name"]), source=where)
            else:
                raise bad("layout", "expected {'name': ..., 'string': ...}")
        else:
            raise bad("layout", f"{lay!r}; expected a layout name or {{'name': ..., 'string': ...}}")

        def whole(field_name: str, value: Any) -> int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise bad(field_name, f"{value!r}; expected a whole number")
            return value

        nbits = whole("nbits", d["nbits"])
        if nbits > MAX_NBITS:
            raise bad("nbits", f"{nbits}; expected at most {MAX_NBITS} (codes are 64-bit words)")
        if nbits != layout.nbits:
            raise bad("nbits", f"{nbits}, but the layout has {layout.nbits} data cells; expected {layout.nbits}")
        h = whole("h", d["h"])
        if not 1 <= h <= nbits:
            raise bad("h", f"{h}; expected a whole number from 1 to nbits = {nbits}")
        for key in ("width_at_border", "total_width", "reversed_border"):
            if key in d and d[key] != getattr(layout, key):
                raise bad(key, f"{d[key]!r} does not match the layout; expected {getattr(layout, key)!r}")

        raw_codes = d["codes"]
        if not isinstance(raw_codes, list):
            raise bad("codes", f"expected a list of hex strings such as '0x{0:0{max(1, math.ceil(nbits / 4))}x}'")
        values = []
        for k, c in enumerate(raw_codes):
            try:
                if isinstance(c, str):
                    v = int(c, 16)
                elif isinstance(c, int) and not isinstance(c, bool):
                    v = c
                else:
                    raise ValueError
            except ValueError:
                raise bad(f"codes[{k}]", f"{c!r}; expected a hex string such as '0x1a2b'") from None
            if v < 0 or v >> nbits:
                raise bad(f"codes[{k}]", f"{c!r} does not fit in nbits = {nbits} bits")
            values.append(v)
        if "ncodes" in d and d["ncodes"] != len(values):
            raise bad("ncodes", f"{d['ncodes']!r}, but codes holds {len(values)}; expected {len(values)}")
        if not values:
            raise bad("codes", "empty; expected at least one code")
        if len(set(values)) != len(values):
            k = next(k for k, v in enumerate(values) if values.index(v) != k)
            raise bad(f"codes[{k}]", f"repeats codes[{values.index(values[k])}]; expected distinct codes "
                                     f"(a detector could not tell the two tags apart)")
        if len(values) <= MAX_CHECKED_CODES:
            # the family's promise: every pair of codes, in every rotation, at least h bits apart
            found = min_distance(np.asarray(values, dtype=np.uint64), layout)
            if found < h:
                raise bad("h", f"{h}, but two codes (or a code and its own rotation) are only {found} bits apart; "
                               f"expected h at most {found}")
        ids = d.get("ids")
        if ids is None:
            ids_arr = np.arange(len(values), dtype=np.int64)
        else:
            if not isinstance(ids, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in ids):
                raise bad("ids", "expected a list of whole numbers, one per code")
            if len(ids) != len(values):
                raise bad("ids", f"{len(ids)} ids for {len(values)} codes; expected one per code")
            ids_arr = np.asarray(ids, dtype=np.int64)
        generator = d.get("generator")
        if generator is not None and not isinstance(generator, dict):
            raise bad("generator", f"{generator!r}; expected an object of generator settings or null")
        return cls(name=name, layout=layout, h=h, codes=np.asarray(values, dtype=np.uint64), ids=ids_arr,
                   generator=generator, source=source)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Family):
            return NotImplemented
        return (self.name == other.name and self.layout == other.layout and self.h == other.h
                and np.array_equal(self.codes, other.codes) and np.array_equal(self.ids, other.ids)
                and self.generator == other.generator)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"Family({self.name!r}, layout={self.layout.name[:40]!r}, h={self.h}, ncodes={self.ncodes})"


# the pairwise distance check is O(n^2): 20,000 codes take about 2.5 s on 2 cores, the
# 42,211 of tagCustom48h12 about 10 s; larger families in a file are checked for repeats only
MAX_CHECKED_CODES = 20_000


def save_family(family: Family, path) -> Path:
    """Write ``family`` as JSON to ``path`` atomically (a temporary file renamed into place)."""
    return write_json(path, family.to_dict())


def parse_ids(text: str, *, source: str | None = None, field: str = "ids",
              example: str = "0,1,2,3 or 0-3") -> list[int]:
    """Tag ids from ``0,1,2,3``, ``0-3`` or a mix (``0-3,7``), in the order written.

    Raises
    ------
    DeckmarkError
        Naming ``source`` and ``field``, for an item that is not a whole number or a range, or
        a range that runs backwards.
    """
    spans: list[tuple[int, int]] = []
    count = 0
    for part in str(text).split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d{1,12})(?:\s*-\s*(\d{1,12}))?", part)
        if not m:
            raise DeckmarkError(f"bad id list item {part[:40]!r}; expected whole numbers and ranges, e.g. {example}",
                                source=source, field=field)
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise DeckmarkError(f"range {part!r} runs backwards; expected low-high", source=source, field=field)
        # counted before anything is expanded: 0-999999999 would be a billion ints (gigabytes)
        count += hi - lo + 1
        if count > MAX_IDS:
            raise DeckmarkError(f"the list holds more than {MAX_IDS:,} ids (at {part!r}); expected at most that "
                                f"(no family has more codes)", source=source, field=field)
        spans.append((lo, hi))
    return [i for lo, hi in spans for i in range(lo, hi + 1)]
