"""Reading a scene: a YAML file or mapping, with overrides, to a checked :class:`SceneSpec`.

:func:`load_scene` validates every field (``scene``), then the camera, the marker's array
spec and the geometry of the camera above the deck (``geometry``), so a scene that loads
renders. It sits above both, so neither imports it.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from deckmark.errors import DeckmarkError
from deckmark.store import read_mapping

from .deck import check_occlusion
from .geometry import scene_geometry
from .scene import SceneSpec, load_marker


def apply_overrides(data: dict, overrides: dict | None, *, source: str) -> dict:
    """Set dotted fields (``pose.range_m``) in a nested dict; a null section is created on demand."""
    data = copy.deepcopy(data)
    for dotted, value in (overrides or {}).items():
        keys = str(dotted).split(".")
        node = data
        for i, key in enumerate(keys[:-1]):
            child = node.get(key)
            if child is None:
                child = node[key] = {}
            if not isinstance(child, dict):
                raise DeckmarkError(f"cannot set {dotted!r}: {'.'.join(keys[:i + 1])} is not a section",
                                    source=source, field=dotted)
            node = child
        node[keys[-1]] = value
    return data


def _error_from_validation(exc: ValidationError, source: str) -> DeckmarkError:
    err = exc.errors()[0]
    loc = [str(p) for p in err["loc"]]
    # drop pydantic's union-branch tags (e.g. 'float', 'literal[...]') from the dotted path
    loc = [p for p in loc if not re.match(r"^(float|int|str|literal\[.*\]|function-.*|tuple\[.*\])$", p)]
    fieldname = ".".join(loc) or None
    msg = err["msg"]
    if err["type"] == "extra_forbidden":
        msg = "unknown field"
        parent = loc[:-1]
        model: Any = SceneSpec
        for part in parent:
            ann = model.model_fields.get(part) if hasattr(model, "model_fields") else None
            if ann is None:
                break
            inner = ann.annotation
            args = getattr(inner, "__args__", None) or ()
            model = next((a for a in (inner, *args) if isinstance(a, type) and issubclass(a, BaseModel)), None)
            if model is None:
                break
        if model is not None and hasattr(model, "model_fields"):
            msg += f"; expected one of {sorted(set(model.model_fields) - {'source'})}"
    elif msg.startswith("Value error, "):
        inner = msg.removeprefix("Value error, ")
        m = re.match(r"^(\w+(?:\.\w+)*): (.*)$", inner)
        if m and fieldname is not None:
            fieldname, inner = f"{fieldname}.{m.group(1)}", m.group(2)
        elif m:
            fieldname, inner = m.group(1), m.group(2)
        msg = inner
    else:
        msg = f"{msg} (got {err.get('input')!r})"
    return DeckmarkError(msg, source=source, field=fieldname)


def load_scene(path_or_dict: str | Path | dict, *, overrides: dict | None = None,
               source: str | None = None) -> SceneSpec:
    """Read and validate a scene spec.

    Parameters
    ----------
    path_or_dict : str, Path or dict
        A YAML file, or the same content as a mapping.
    overrides : dict, optional
        Dotted field names to values (``{"pose.range_m": 3.0, "spray.density_m3": 200}``),
        applied before validation.
    source : str, optional
        For a mapping: the file it was read from, named in error messages and used to find a
        ``marker.array`` path relative to it (default ``"scene"``, relative to the working folder).

    Returns
    -------
    SceneSpec

    Raises
    ------
    DeckmarkError
        For any bad field, naming it; the camera, the marker's array spec and the camera's
        position relative to the deck are checked too, before any rendering.
    """
    if isinstance(path_or_dict, dict):
        data, source = path_or_dict, source or "scene"
    else:
        source = str(path_or_dict)
        data = read_mapping(path_or_dict, what="scene", allow_empty=True)
        data.setdefault("name", Path(path_or_dict).stem)
    data = apply_overrides(data, overrides, source=source)
    data = {k: v for k, v in data.items() if k != "source"}
    try:
        spec = SceneSpec(**data, source=source)
    except ValidationError as exc:
        raise _error_from_validation(exc, source) from None
    spec.camera_model()
    load_marker(spec)
    geo = scene_geometry(spec)  # checks the camera is above the deck and the marker on it
    check_occlusion(spec, geo)   # and that what lies on the marker, or shades it, can be placed
    return spec
