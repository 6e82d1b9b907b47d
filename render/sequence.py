"""Consecutive frames of one sequence from one loaded Mitsuba scene, moved in place.

A landing approach renders hundreds of frames of the same deck, marker, sea and sky; only
the camera (its pose, motion and exposure) and the deck's pose change. Building and loading
the scene again for each (``mi.load_dict``: the print's texture, the shapes, the
acceleration structure) is what :class:`SequenceRenderer` avoids: it builds each frame's
scene dictionary as ``build.scene_dict`` does, compares it with the loaded one, and where
only poses differ, updates the loaded scene through ``mi.traverse``: a rectangle's
``to_world``, a cube's vertex positions and normals (Mitsuba bakes a cube's transform into
its mesh) and the camera plugin's model (``camera_sensor.set_model``: its pose, motion and
exposure; Mitsuba's own shutter is one fixed unit, ``camera_sensor.SHUTTER_UNIT``). Anything
else that differs (spray drops placed anew, a haze medium, other shapes, a different film)
makes it load the frame afresh, counted in ``rebuilds``; the scene's fixed bounds
(``build.scene_bounds``, a new mesh object every frame) are not compared.

Always on the camera plugin (``force_plugin``), also for a frame at rest, so that a frame
renders the same whichever way it was reached (a fresh build of the same frame with
``force_plugin=True`` is the reference, ``tests/test_render_sequence.py``). Koschmieder haze
(a post-process on the distance AOV) is rendered afresh every frame.
"""

from __future__ import annotations

import time

import numpy as np

from .build import scene_dict
from .camera_sensor import _PENDING
from .frame import render_radiance
from .scene import SceneSpec

_POSED = ("rectangle", "cube")


def _matrix(t) -> np.ndarray:
    return np.array(t.matrix, dtype=np.float64)


def _rotation(T: np.ndarray) -> np.ndarray:
    """The rotation part of a rotation-times-scale transform (columns normalised)."""
    return T[:3, :3] / np.linalg.norm(T[:3, :3], axis=0)


def _same(a, b) -> bool:
    """Equal scene-dictionary values: plain values by value, transforms by matrix, Mitsuba objects by identity."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if hasattr(a, "matrix") and hasattr(b, "matrix"):
        return np.array_equal(_matrix(a), _matrix(b))
    if isinstance(a, (str, int, float, bool, type(None))):
        return type(a) is type(b) and a == b
    return a is b


def _param_name(path: str) -> str:
    """The ``mi.traverse`` name of a scene-dictionary path (Mitsuba names a BSDF's nested BSDF
    ``nested_bsdf`` where the dictionary says ``bsdf``)."""
    keys = path.split(".")
    return ".".join([keys[0]] + ["nested_bsdf" if k == "bsdf" and i > 0 and keys[i] == "bsdf" else k
                                 for i, k in enumerate(keys[1:])])


def _alike(a, b, path: str, names, changes: list) -> bool:
    """``_same``, except where the loaded scene can take the new value in place: a number or a
    bitmap of one size and format that is a parameter of the loaded scene (in ``names``, its
    ``mi.traverse`` keys). Each such change is appended to ``changes`` as (name, value): the
    sea's wave map and its roughness move on every frame."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_alike(a[k], b[k], f"{path}.{k}", names, changes) for k in a)
    if _is_bitmap(a) and _is_bitmap(b) and a is not b:
        new, old = np.asarray(a), np.asarray(b)
        name = _param_name(path.rsplit(".", 1)[0]) + ".data"
        if new.shape != old.shape or new.dtype != old.dtype or a.pixel_format() != b.pixel_format() \
                or name not in names:
            return False
        if not np.array_equal(new, old):
            changes.append((name, new))
        return True
    if isinstance(a, float) and isinstance(b, float) and a != b:
        name = _param_name(path)
        if name not in names:
            return False
        changes.append((name, a))
        return True
    return _same(a, b)


def _is_bitmap(v) -> bool:
    return type(v).__name__ == "Bitmap" and hasattr(v, "pixel_format")


def _without(d: dict, *keys) -> dict:
    return {k: v for k, v in d.items() if k not in keys}


class SequenceRenderer:
    """Renders frames in order, moving one loaded scene where it can.

    Attributes
    ----------
    updates, rebuilds : int
        Frames rendered by moving the loaded scene, and by loading it afresh.
    """

    def __init__(self):
        self._scene = None
        self._dict: dict | None = None
        self._local: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._changes: list = []
        self.updates = 0
        self.rebuilds = 0

    def _plan(self, d: dict) -> list | None:
        """The keys whose pose moved, or None if the loaded scene cannot become ``d`` in place."""
        old = self._dict
        if old is None or old.keys() != d.keys():
            return None
        import mitsuba as mi

        names = set(mi.traverse(self._scene).keys())
        moved, self._changes = [], []
        for key, new in d.items():
            prev = old[key]
            if key == "bounds":     # a new mesh object every frame, of the sea's extent (fixed here)
                continue
            if key == "camera":
                if not (isinstance(new, dict) and new.get("deckmark_key") and prev.get("deckmark_key")
                        and _same(_without(new, "deckmark_key", "shutter_close"),
                                  _without(prev, "deckmark_key", "shutter_close"))):
                    return None
                continue
            if isinstance(new, dict) and new.get("type") in _POSED and _alike(
                    _without(new, "to_world"), _without(prev, "to_world"), key, names, self._changes):
                if not _same(new["to_world"], prev["to_world"]):
                    moved.append(key)
                continue
            if not _alike(new, prev, key, names, self._changes):
                return None
        return moved

    def _load(self, d: dict):
        import mitsuba as mi

        self._scene = mi.load_dict(d)
        self._dict = d
        self._local = {}
        params = mi.traverse(self._scene)
        for key, v in d.items():
            if isinstance(v, dict) and v.get("type") == "cube":
                # the cube's own vertices and normals, from the mesh Mitsuba built and the transform it used
                T = _matrix(v["to_world"])
                T_inv = np.linalg.inv(T)
                P = np.array(params[f"{key}.vertex_positions"], dtype=np.float64).reshape(-1, 3)
                N = np.array(params[f"{key}.vertex_normals"], dtype=np.float64).reshape(-1, 3)
                self._local[key] = (P @ T_inv[:3, :3].T + T_inv[:3, 3], N @ _rotation(T))

    def _move(self, d: dict, moved: list, model) -> None:
        import mitsuba as mi

        params = mi.traverse(self._scene)
        for key in moved:
            T = _matrix(d[key]["to_world"])
            if d[key]["type"] == "rectangle":
                params[f"{key}.to_world"] = mi.Transform4f(T)
                continue
            P_local, N_local = self._local[key]
            params[f"{key}.vertex_positions"] = mi.Float((P_local @ T[:3, :3].T + T[:3, 3]).astype(np.float32).ravel())
            # a rigid move: the normals turn with the rotation part alone
            params[f"{key}.vertex_normals"] = mi.Float((N_local @ _rotation(T).T).astype(np.float32).ravel())
        for name, value in self._changes:
            params[name] = mi.TensorXf(value) if isinstance(value, np.ndarray) else value
        params.update()
        self._scene.sensors()[0].set_model(*model)
        self._dict = d

    def render(self, scene: SceneSpec, geo, spp: int) -> tuple[np.ndarray, float]:
        """Linear radiance (H, W) float32 of the frame and the seconds spent in Mitsuba (update or load, and render).

        ``geo`` is the frame's ``geometry.scene_geometry``. Frames must come in the order of
        one sequence only for speed; any frame renders right.
        """
        import drjit as dr
        import mitsuba as mi

        if scene.haze is not None and scene.haze.model == "koschmieder":
            self._scene, self._dict = None, None
            self.rebuilds += 1
            return render_radiance(scene, geo, spp, force_plugin=True)
        d = scene_dict(scene, geo, force_plugin=True)
        # scene_dict handed the camera model to the plugin registry; this class hands it over itself
        model = _PENDING.pop(d["camera"]["deckmark_key"], None) if isinstance(d["camera"], dict) else None
        t0 = time.perf_counter()
        moved = self._plan(d)
        if moved is None:
            if model is not None:
                _PENDING[d["camera"]["deckmark_key"]] = model
            self._load(d)
            self.rebuilds += 1
        else:
            self._move(d, moved, model)
            self.updates += 1
        img = mi.render(self._scene, seed=scene.seed, spp=spp)
        arr = np.array(img, dtype=np.float32)
        dr.sync_thread()
        elapsed = time.perf_counter() - t0
        if arr.ndim == 3:
            arr = arr[:, :, 0] if arr.shape[2] == 1 else arr[:, :, :3] @ np.array([0.2126, 0.7152, 0.0722], np.float32)
        return arr, elapsed
