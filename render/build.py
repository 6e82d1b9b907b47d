"""The Mitsuba scene dictionary of a scene spec (world = the level frame L, z down)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from deckmark.store import atomic_write_text

from . import deck as deck_surface
from . import dome
from . import environment as env
from . import integrator
from . import water
from .camera_sensor import sensor_dict
from .geometry import Geometry, Rect
from .images import marker_image
from .samples import sampler_dict
from .scene import SceneSpec


# the drops as one merged mesh or as instances of one drop (environment.spray_mesh / spray_instances);
# bench/speed/render_speed.py times both on LLVM side by side
SPRAY_GEOMETRY = "merged"

_TEXTURES: dict = {}
_REFLECTANCES: dict = {}


def _texture_cached(array, max_px: int) -> tuple[np.ndarray, np.ndarray]:
    """The array's print (0 black .. 1 white) and its 3x3 pixel -> array-metres matrix, cached.

    One texel per cell of the finest tag: with nearest-texel lookup that is exact to every cell
    edge at any viewing distance, and small (1,250 texels across for the thesis's four-level
    array). Boards whose cells are not uniform (ChArUco squares that are not a whole number of
    marker cells) are sampled at ``marker.texture_max_px`` across instead.
    """
    from deckmark.errors import DeckmarkError
    from deckmark.markers.texture import array_texture, array_texture_at

    key = (json.dumps(array.to_dict(), sort_keys=True), max_px)
    if key not in _TEXTURES:
        try:
            raster, A = array_texture(array, 1)
        except DeckmarkError:
            raster, A = array_texture_at(array, max_px / max(array.width_m, array.height_m))
        if len(_TEXTURES) > 8:
            _TEXTURES.clear()
        _TEXTURES[key] = (raster.astype(np.float32) / 255.0, A)
    return _TEXTURES[key]


def _reflectance_cached(array, max_px: int, black: float, white: float):
    """(reflectance map, its matrix, its mi.Bitmap or None): built once per array and inks, as a
    sweep renders the same print frame after frame (2 ms of a 640x480 frame's own work)."""
    key = (json.dumps(array.to_dict(), sort_keys=True), max_px, black, white)
    if key not in _REFLECTANCES:
        raster, A = _texture_cached(array, max_px)
        refl = (black + (white - black) * raster).astype(np.float32)
        if len(_REFLECTANCES) > 8:
            _REFLECTANCES.clear()
        _REFLECTANCES[key] = [refl, A, None]
    return _REFLECTANCES[key]


def _marker_bitmap(spec: SceneSpec, array):
    import mitsuba as mi

    m = spec.marker
    entry = _reflectance_cached(array, m.texture_max_px, m.black_reflectance, m.white_reflectance)
    if entry[2] is None:
        entry[2] = mi.Bitmap(np.ascontiguousarray(entry[0][:, :, None]))
    return entry[2], entry[0].shape, entry[1]


_DECK_MAPS: dict = {}


def _deck_bitmap(spec: SceneSpec, level: int):
    """The deck map's mi.Bitmap at ``level``, built once per deck, world seed, user image and
    level: the frames of a sequence at one level share one bitmap (``sequence.py`` sees it
    unchanged) and the map (tens of ms) is not drawn again each frame."""
    import mitsuba as mi

    from .images import image_digests

    key = (spec.deck.model_dump_json(), spec.world_rng_seed, spec.source,
           image_digests(spec).get("deck.texture"), int(level))
    if key not in _DECK_MAPS:
        if len(_DECK_MAPS) > 8:
            _DECK_MAPS.clear()
        # its rows run along the deck's y and the rectangle's v along -y, so they are flipped
        refl = np.flipud(deck_surface.deck_reflectance_map(spec, level))
        _DECK_MAPS[key] = mi.Bitmap(np.ascontiguousarray(refl[:, :, None]))
    return _DECK_MAPS[key]


def _rect_shape(rect: Rect, bsdf: dict, **extra) -> dict:
    import mitsuba as mi

    return {"type": "rectangle", "to_world": mi.ScalarTransform4f(rect.to_world()), "bsdf": bsdf, **extra}


MESH_CACHE = Path(__file__).resolve().parents[1] / ".cache" / "meshes"


def _unit_square_obj(uv_scale: int) -> str:
    """An OBJ file of Mitsuba's rectangle ([-1, 1]^2, normal +z) as two triangles whose texture
    coordinates run over ``uv_scale`` tiles (the corner at (-1, -1) is (0, 0)), written once per
    scale into :data:`MESH_CACHE` (the repository's ``.cache/meshes``; the temporary folder where
    that cannot be written): a scene dictionary can name a mesh file, not hold a mesh that the
    sequence renderer could compare from frame to frame."""
    import tempfile

    s = int(uv_scale)
    name = f"square-uv{s}.obj"
    for folder in (MESH_CACHE, Path(tempfile.gettempdir()) / "deckmark-meshes"):
        path = folder / name
        if path.is_file():
            return str(path)
        try:
            folder.mkdir(parents=True, exist_ok=True)
            atomic_write_text(path, "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
                                    f"vt 0 0\nvt {s} 0\nvt {s} {s}\nvt 0 {s}\n"
                                    "f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
            return str(path)
        except OSError:
            continue
    raise OSError(f"cannot write the sea's mesh {name} into {MESH_CACHE} or the temporary folder")


def _rect_mesh(rect: Rect, bsdf: dict, *, uv_scale: int = 1, **extra) -> dict:
    """:func:`_rect_shape` as a mesh whose texture coordinates run over ``uv_scale`` tiles."""
    import mitsuba as mi

    return {"type": "obj", "filename": _unit_square_obj(uv_scale), "flip_tex_coords": False,
            "face_normals": True, "to_world": mi.ScalarTransform4f(rect.to_world()), "bsdf": bsdf, **extra}


def _box(T: np.ndarray, half: tuple[float, float, float], bsdf: dict, **extra) -> dict:
    import mitsuba as mi

    return {"type": "cube", "to_world": mi.ScalarTransform4f(T @ np.diag([half[0], half[1], half[2], 1.0])),
            "bsdf": bsdf, **extra}


def scene_bounds(half_m: float):
    """A mesh of two triangles of no area at opposite corners of a cube of half-side ``half_m``
    (m) about the level frame's origin: no ray can meet it, and it fixes the scene's bounding box.

    Mitsuba's sun and sky write the scene's bounding sphere into the kernel as constants, so a
    deck that heaves, rolls or pitches (its slab sets the box's height) built a new kernel for
    every frame; with these corners the box, and the kernel, is the same for every frame of a
    scene class. A degenerate triangle is never hit (it has no area, ray tracers skip it).
    """
    import mitsuba as mi

    mesh = mi.Mesh("scene_bounds", vertex_count=6, face_count=2, has_vertex_normals=False,
                   has_vertex_texcoords=False)
    params = mi.traverse(mesh)
    h = float(half_m)
    params["vertex_positions"] = [-h, -h, -h] * 3 + [h, h, h] * 3
    params["faces"] = [0, 1, 2, 3, 4, 5]
    params.update()
    return mesh


def scene_dict(spec: SceneSpec, geo: Geometry, *, force_plugin: bool = False) -> dict:
    """The full Mitsuba scene dictionary (needs the variant set)."""
    import mitsuba as mi

    cam = geo.camera
    haze = spec.haze if spec.haze is not None and spec.haze.model == "volume" else None
    distance_aov = spec.haze is not None and spec.haze.model == "koschmieder"
    # One medium object shared by the camera, every surface's outside and the haze box's inside
    # (so rays stay in the haze after bouncing off the deck or passing through a drop).
    medium_ref = mi.load_dict(env.haze_medium(haze)) if haze is not None else None
    ext = {"exterior": medium_ref} if haze is not None else {}
    d: dict = {"type": "scene"}
    kind = integrator.resolved(spec)     # deckpath: every light sampled at every vertex (integrator.py)
    d["integrator"] = {"type": kind, "max_depth": dome.path_depth(spec),
                       **({} if kind == integrator.NAME else {"hide_emitters": False})}
    if distance_aov:   # Koschmieder haze needs each pixel's distance to the first surface
        d["integrator"] = ({"type": "aov", "aovs": "dd:depth", "radiance": d["integrator"]}
                           if mi.variant().startswith("scalar") else
                           {"type": integrator.DISTANCE_NAME, "radiance": d["integrator"]})
    film = {"type": "hdrfilm", "width": cam.width_px, "height": cam.height_px, "rfilter": {"type": "box"},
            "pixel_format": "luminance", "component_format": "float32"}
    # the sampler measured best per sample (samples.py; independent samples: 3.5x the noise)
    sampler = sampler_dict(spec.render.spp)
    d["camera"] = sensor_dict(geo.ray_model, film=film, sampler=sampler, medium=medium_ref, force_plugin=force_plugin)
    d.update(env.emitters(spec, geo.sun_dir_L))

    # Deck: a slab whose top face is the deck plane (z = 0 in the deck frame), reaching below the sea.
    Lx, Ly = spec.deck.size_m
    depth = spec.deck.freeboard_m + 1.0
    T_slab = geo.T_L_deck @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, depth / 2], [0, 0, 0, 1.0]])
    d["deck"] = _box(T_slab, (Lx / 2, Ly / 2, depth / 2), env.surface_bsdf(spec.deck.reflectance, wet=spec.deck.wet), **ext)

    if deck_surface.has_surface(spec.deck):
        # paint, markings, wear, rust, the user's image: a map on the deck's top (``deck.py``),
        # box-averaged to the frame's pixel footprint (``deck.prefilter_level``)
        tex = {"type": "bitmap", "bitmap": _deck_bitmap(spec, deck_surface.prefilter_level(spec, geo)), "raw": True,
               "filter_type": "bilinear", "wrap_mode": "clamp"}
        d["deck_top"] = _rect_shape(deck_surface.deck_top_rect(spec, geo), env.surface_bsdf(tex, wet=spec.deck.wet),
                                    **ext)

    # Sea: a horizontal plane at sea level, facing up.
    half = env.haze_box_half_extent(spec) if haze is not None else 2000.0
    sea = Rect(np.array([0.0, 0.0, spec.deck.freeboard_m]), np.array([1.0, 0, 0]), np.array([0, -1.0, 0]), half, half)
    if spec.sea.surface == "water":
        state = water.sea_state_description(spec)
        tiles = water.sea_tiles(state, half)
        # the wave map's tiling in the mesh's texture coordinates (data), not in the texture's
        # to_uv (a kernel constant): frames of other wave spectra reuse one kernel
        d["sea"] = _rect_mesh(sea, water.sea_bsdf(spec, state, half, tiles_in_uv=True), uv_scale=tiles, **ext)
    else:
        d["sea"] = _rect_shape(sea, env.surface_bsdf(spec.deck.sea_reflectance), **ext)
    d["bounds"] = scene_bounds(half)

    if spec.marker is not None and geo.array is not None:
        if spec.marker.image is not None:   # the user's own print (``images.py``)
            refl, A = marker_image(spec, geo.array, deck_surface.marker_texel_m(spec, geo))
            bitmap, (Ht, Wt) = mi.Bitmap(np.ascontiguousarray(refl[:, :, None])), refl.shape
        else:
            bitmap, (Ht, Wt), A = _marker_bitmap(spec, geo.array)
        s_x, s_y = A[0, 0], A[1, 1]
        x0, y0 = A[0, 2] - 0.5 * s_x, A[1, 2] - 0.5 * s_y
        Wm, Hm = Wt * s_x, Ht * s_y
        # Mitsuba's rectangle is [-1, 1]^2 with normal +z; turn it over (normal up, toward the
        # camera, = -z of the array) and put its edges on the texture's outer pixel edges.
        M = np.array([[Wm / 2, 0, 0, x0 + Wm / 2], [0, -Hm / 2, 0, y0 + Hm / 2], [0, 0, -1, 0], [0, 0, 0, 1.0]])
        tex = {"type": "bitmap", "bitmap": bitmap, "raw": True, "filter_type": "nearest",
               "wrap_mode": "clamp",
               # local y = -1 (image row 0 by default) is the array's bottom here: flip v
               "to_uv": mi.ScalarTransform4f([[1, 0, 0, 0], [0, -1, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]])}
        gloss = spec.marker.gloss_roughness if spec.marker.finish == "gloss" else None
        bsdf = env.surface_bsdf(tex, wet=spec.deck.wet, gloss_roughness=gloss)
        d["marker"] = {"type": "rectangle", "to_world": mi.ScalarTransform4f(geo.T_L_array @ M), "bsdf": bsdf, **ext}
        t = spec.marker.thickness_m
        # The plywood it is laminated to, just under the print (array z is into the print).
        T_board = geo.T_L_array @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, t / 2 + 1e-4], [0, 0, 0, 1.0]])
        d["board"] = _box(T_board, (geo.array.width_m / 2, geo.array.height_m / 2, max(t / 2 - 1e-4, 1e-5)),
                          env.surface_bsdf(0.5), **ext)

    for i, (kind, rect, height, refl) in enumerate(geo.clutter):
        if kind == "texture":
            tex = {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(refl[:, :, None])), "raw": True,
                   "filter_type": "nearest", "wrap_mode": "clamp"}
            d[f"clutter{i}"] = _rect_shape(rect, env.surface_bsdf(tex, wet=spec.deck.wet), **ext)
            continue
        bsdf = env.surface_bsdf(refl, wet=spec.deck.wet)
        if kind == "patch":
            d[f"clutter{i}"] = _rect_shape(rect, bsdf, **ext)
        else:
            T = np.eye(4)
            T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = rect.axis_u, -rect.axis_v, np.cross(rect.axis_u, -rect.axis_v), rect.center
            d[f"clutter{i}"] = _box(T, (rect.half_u, rect.half_v, height / 2), bsdf, **ext)

    lying = deck_surface.marker_occluder(spec, geo)
    if lying is not None:   # a chain or fitting on the print
        d["marker_occluder"] = _rect_shape(lying, env.surface_bsdf(spec.marker.occlusion.reflectance), **ext)
    standing = deck_surface.person(spec, geo)
    if standing is not None:   # a person beside the print, whose shadow falls across it
        d["marker_person"] = {"type": "cube", "to_world": mi.ScalarTransform4f(standing.to_world()),
                              "bsdf": env.surface_bsdf(spec.marker.occlusion.reflectance), **ext}

    if geo.occluder is not None:
        # two-sided so its underside (seen from the deck or camera) is the vehicle's dark belly
        d["occluder"] = _rect_shape(geo.occluder, {"type": "twosided", "bsdf": env.surface_bsdf(spec.shadow.reflectance)},
                                    **ext)

    if geo.drops is not None and len(geo.drops.radii_m):
        if SPRAY_GEOMETRY == "instanced":
            d.update(env.spray_instances(geo.drops.centers_L, geo.drops.radii_m, exterior=medium_ref))
        else:
            d["spray"] = env.spray_mesh(geo.drops.centers_L, geo.drops.radii_m, exterior=medium_ref)
    d.update(dome.dome_shapes(spec, geo, exterior=medium_ref))   # refracting drops on the dome (dome.py)
    if haze is not None:
        h_top = haze.layer_height_m
        T_box = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, spec.deck.freeboard_m - (h_top + spec.deck.freeboard_m) / 2],
                          [0, 0, 0, 1.0]])
        d["haze_box"] = _box(T_box, (half, half, (h_top + spec.deck.freeboard_m) / 2 + 1e-3), {"type": "null"},
                             interior=medium_ref)
    return d
