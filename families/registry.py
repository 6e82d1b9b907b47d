"""Where families come from: :func:`load_family` finds a family by name, path or subset.

Three sources:

* the built-ins, read at run time from libapriltag (``tag36h11``, ``tagCustom48h12`` ...);
* generated definitions (``generated.GENERATED``: ``tagCustom24h13``), built by the generator
  when first asked for, and any a caller adds with :func:`register_generated`;
* family JSON files written by ``family.save_family``.

A *subset* keeps only the ids actually printed, with their original ids, so the detector's
decode table stays small: the thesis kept 4 of tagCustom48h12's 42,211 codes so the table
fit the JeVois camera's memory. ``load_family("tagCustom48h12[0-3]")`` gives that subset.

This module sits above the family record, libapriltag and the generator, so none of them
imports it.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.limits import load_json_document

from . import libapriltag
from .family import SUBSET_PATTERN, Family, parse_ids
from .generated import GENERATED
from .layout import parse_layout

_GENERATED: dict[str, Callable[[], Family]] = dict(GENERATED)
_GENERATED_CACHE: dict[str, Family] = {}


def register_generated(name: str, factory: Callable[[], Family]) -> None:
    """Make ``load_family(name)`` build a family with ``factory()`` (called once, then cached)."""
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", name):
        raise DeckmarkError(f"family name {name!r}; expected letters, digits and underscores",
                            source="register_generated", field="name")
    if name in libapriltag.BUILTIN_NAMES:
        raise DeckmarkError(f"{name!r} is a libapriltag built-in; expected a new name",
                            source="register_generated", field="name")
    if not callable(factory):
        raise DeckmarkError("factory must be callable", source="register_generated", field="factory")
    _GENERATED[name] = factory
    _GENERATED_CACHE.pop(name, None)


def family_names() -> list[str]:
    """Built-in family names, then registered generated ones."""
    return list(libapriltag.BUILTIN_NAMES) + sorted(n for n in _GENERATED if n not in libapriltag.BUILTIN_NAMES)


@dataclass(frozen=True)
class _Spec:
    base: str
    ids: list[int] | None


def _parse_spec(spec: str) -> _Spec:
    m = SUBSET_PATTERN.match(spec)
    if m:
        example = "'tagCustom48h12[0,1,2,3]' or 'tagCustom48h12[0-3]'"
        return _Spec(m.group("base").strip(), parse_ids(m.group("ids"), source=spec, example=example))
    if "[" in spec or "]" in spec:
        raise DeckmarkError(f"bad subset syntax {spec!r}; expected NAME[ids], e.g. 'tagCustom48h12[0-3]'",
                            source=spec, field="family")
    return _Spec(spec, None)


@lru_cache(maxsize=None)
def builtin_family(name: str) -> Family:
    """A libapriltag built-in family, its layout checked against what the library stores.

    Built once per name (a Family is immutable), so repeated loads and subsets of the large
    families do not redo the checks or the id index.
    """
    d = libapriltag.read_builtin(name)
    layout = parse_layout(libapriltag.BUILTIN_LAYOUTS[name], source=name)
    for key in ("width_at_border", "total_width", "reversed_border", "nbits", "bit_x", "bit_y"):
        if getattr(layout, key) != d[key]:
            raise DeckmarkError(f"libapriltag's {key} differs from layout {layout.name}; expected AprilTag 3.4.5",
                                source=str(libapriltag.library_path()), field=key)
    return Family(name=d["name"], layout=layout, h=d["h"], codes=d["codes"],
                  ids=np.arange(d["ncodes"], dtype=np.int64))


def _read_family_json(path: Path, spec: str) -> Family:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DeckmarkError(f"cannot read: {exc.strerror}; expected a family JSON file", source=spec) from None
    data = load_json_document(raw, source=str(path), what="family")
    return Family.from_dict(data, source=str(path))


def load_family(name_or_path: str) -> Family:
    """A family by built-in name, registered generated name, or JSON path; ``NAME[ids]`` gives a subset.

    Parameters
    ----------
    name_or_path : str
        ``tag36h11``, ``tagCustom24h13``, ``out/tagCustom24h13.json``,
        ``tagCustom48h12[0,1,2,3]`` or ``tagCustom48h12[0-3]``.

    Raises
    ------
    DeckmarkError
        Unknown name, unreadable or invalid file, or ids not in the family.
    """
    if not isinstance(name_or_path, (str, Path)) or not str(name_or_path).strip():
        raise DeckmarkError(f"{name_or_path!r}; expected a family name or a family JSON path", source="family")
    text = str(name_or_path).strip()
    path = Path(text)
    if path.suffix.lower() == ".json" or path.is_file():
        return _read_family_json(path, text)
    spec = _parse_spec(text)
    base_path = Path(spec.base)
    if spec.base in libapriltag.BUILTIN_NAMES:
        family = builtin_family(spec.base)
    elif base_path.suffix.lower() == ".json" or base_path.is_file():
        family = _read_family_json(base_path, spec.base)
    elif spec.base in _GENERATED:
        if spec.base not in _GENERATED_CACHE:
            built = _GENERATED[spec.base]()
            if not isinstance(built, Family):
                raise DeckmarkError(f"the generated definition returned {type(built).__name__}; expected a "
                                    f"Family", source=spec.base, field="family")
            _GENERATED_CACHE[spec.base] = built
        family = _GENERATED_CACHE[spec.base]
    else:
        raise DeckmarkError(f"unknown family {spec.base!r}; expected one of {', '.join(family_names())}, "
                            f"or a path to a family JSON file", source=spec.base, field="family")
    return family if spec.ids is None else family.subset(spec.ids)
