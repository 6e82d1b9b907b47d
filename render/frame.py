"""Render one frame: scene spec -> Mitsuba -> sensor -> EXR, PNG and ground-truth JSON.

Frames are cached by content: the id hashes the scene spec, the sample count, the variant and
the code of this package, so asking again for an identical frame returns the files already
on disk without rendering.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from deckmark.store import check_digests, claimed, content_hash, file_digest, report_redo, source_version, write_json

from . import dome
from . import environment as env
from . import integrator, refine
from .geometry import rng_for, scene_geometry
from .groundtruth import ground_truth
from .load import load_scene
from .output import finite, write_exr, write_png, write_truth
from .samples import NOISE_RATIO, PILOT_SPP, SAMPLER, SPP_EXPONENT, edge_allocation, next_spp, noise_parts
from .scene import AUTO_MAX_SPP, SceneSpec, load_marker
from .sensor import choose_exposure, sensor_image
from .variant import ensure_variant

FRAMES_DIR = "frames"
SPP_AUTO_DIR = "spp_auto"     # the sample counts ``spp: auto`` chose, by content, beside frames/


@dataclass(frozen=True)
class FrameRecord:
    frame_id: str
    png_path: Path
    exr_path: Path
    json_path: Path
    truth: dict
    rendered: bool = False     # False when the frame came from the cache
    render_s: float = 0.0      # time inside mi.load_dict + mi.render (0 when cached)
    total_s: float = 0.0


@lru_cache(maxsize=1)
def code_version() -> str:
    """Hash of this package's source: a code change makes new frames."""
    return source_version(Path(__file__).parent)


def frame_id(scene: SceneSpec, spp: int, variant: str, array=None) -> str:
    """The content hash naming a frame: the scene, the array spec's content (not only its name),
    the sample count, the variant, Mitsuba's version and this package's code."""
    import mitsuba as mi

    if array is None:
        array = load_marker(scene)
    from .images import image_digests

    images = image_digests(scene)   # the user's images by content too, not only by file name
    return content_hash({"scene": scene.to_dict(), "array": array.to_dict() if array is not None else None,
                         "spp": spp, "variant": variant, "mitsuba": mi.__version__, "code": code_version(),
                         **({"images": images} if images else {})})


def render_radiance(scene: SceneSpec, geo, spp: int, *, force_plugin: bool = False) -> tuple[np.ndarray, float]:
    """Linear radiance (H, W) float32 of a scene, and the seconds ``mi.load_dict`` + ``mi.render``
    (and the edge pass, ``refine.py``, where ``render.edge_spp`` asks for one) took."""
    arr, elapsed, _ = render_with_edges(scene, geo, spp, force_plugin=force_plugin)
    return arr, elapsed


def render_with_edges(scene: SceneSpec, geo, spp: int, *, force_plugin: bool = False,
                      render_lock=None) -> tuple[np.ndarray, float, np.ndarray | None]:
    """:func:`render_radiance`, and the (H, W) bool mask of the pixels the edge pass traced up to
    ``render.edge_spp`` samples (None where the frame has no edge pass: ``refine.applies``);
    ``render_lock`` (see :func:`render_frame`) held around Mitsuba's part."""
    import drjit as dr
    import mitsuba as mi

    from .build import scene_dict

    d = scene_dict(scene, geo, force_plugin=force_plugin)
    koschmieder = scene.haze is not None and scene.haze.model == "koschmieder"
    with render_lock or contextlib.nullcontext():
        t0 = time.perf_counter()
        mscene = mi.load_dict(d)
        img = mi.render(mscene, seed=scene.seed, spp=spp)
        arr = np.array(img, dtype=np.float32)
        edges = None
        if refine.applies(scene, mi.variant(), spp) and arr.ndim == 3 and arr.shape[2] == 1 + koschmieder:
            seed = int(rng_for(scene.seed, "edges").integers(2**31))
            # in haze the edges are picked on the image the camera sees: under the dimmed sun the
            # haze-free radiance's frame-wide thresholds took 38 % of thesis hover's pixels at
            # 2 spp (640x480, 20 m, sea diffuse, sky uniform), the hazed frame's 3.3 %
            mask = refine.edge_pixels(_developed(arr, scene, geo)) if koschmieder else None
            arr, edges = refine.refine_edges(mscene, arr, spp, scene.render.edge_spp, seed, mask)
        dr.sync_thread()
        del mscene, img
        elapsed = time.perf_counter() - t0
    return _developed(arr, scene, geo), elapsed, edges


def _developed(arr: np.ndarray, scene: SceneSpec, geo) -> np.ndarray:
    """The (H, W) radiance of a rendered film: its luminance, hazed by Koschmieder's law from its
    distance channel where the scene asks for that haze."""
    koschmieder = scene.haze is not None and scene.haze.model == "koschmieder"
    distance = None
    if arr.ndim == 3:
        if koschmieder:
            distance, arr = arr[:, :, -1], arr[:, :, :-1]
        arr = arr[:, :, 0] if arr.shape[2] == 1 else arr[:, :, :3] @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    if koschmieder:
        dirs, imaged = pixel_directions(geo.camera)
        arr = env.koschmieder_haze(arr, distance, dirs @ geo.T_L_cam[:3, :3].T, scene, geo.sun_dir_L)
        arr[~imaged] = 0.0    # outside the lens's image circle no ray is traced
    return arr


def measured_noise_ratio(scene: SceneSpec, spp: int, geo=None) -> float:
    """``samples.noise_ratio`` of a scene rendered at ``spp`` with its seed and another (two renders).

    Only the sampler's seed differs between the two: the second keeps the first's world seed
    (``world_rng_seed``: the deck's grain, wear and rust, the sea's wave phases), which would
    otherwise follow the new seed and count a different deck and sea as Monte Carlo noise
    (a worn non-skid deck's wear moving read as 4.2 times the sensor's noise at 640x480,
    16 spp, where the sampler's own is 0.34: ``bench/speed/deck_noise.py``). The frame's edge
    pass (``render.edge_spp``, ``refine.py``) is part of both renders.
    """
    edge, rest, sensor, _ = measured_noise_parts(scene, spp, geo)
    return float(math.sqrt((edge + rest) / sensor)) if sensor > 0 else 0.0


def measured_noise_parts(scene: SceneSpec, spp: int, geo=None) -> tuple[float, float, float, float]:
    """``samples.noise_parts`` of two renders as in :func:`measured_noise_ratio` (edge pixels:
    those either render's edge pass traced, or, with none, those ``refine.edge_pixels`` picks in
    either), and the share of the frame's pixels that are edge pixels."""
    ensure_variant()
    geo = geo if geo is not None else scene_geometry(scene)
    a, _, mask_a = render_with_edges(scene, geo, spp)
    b, _, mask_b = render_with_edges(scene.model_copy(update={"seed": (scene.seed + 7919) % 2**31,
                                                              "world_seed": scene.world_rng_seed}), geo, spp)
    if mask_a is None or mask_b is None:
        mask_a, mask_b = refine.edge_pixels(a), refine.edge_pixels(b)
    mask = mask_a | mask_b
    return (*noise_parts(a, b, scene, geo.exposure_s, mask), float(np.mean(mask)))


def spp_for_noise_ratio(scenes, target: float = NOISE_RATIO, *, max_spp: int = 64) -> tuple[int, float]:
    """The fewest samples per pixel found to keep every one of ``scenes`` under ``target`` Monte
    Carlo noise over sensor noise, and the worst ratio measured at it (every pixel at one count).

    Two renders of each scene at ``samples.PILOT_SPP``, then at the count ``samples.next_spp``
    extrapolates, measured again, until the ratio is met (or ``max_spp`` is reached). A bench run
    passes its nearest and farthest frames (edges, where the noise is, grow in number with range).
    """
    scenes = [_at_samples(s, None, None) for s in scenes]
    spp, ratio = PILOT_SPP, max(measured_noise_ratio(s, PILOT_SPP) for s in scenes)
    exponent = SPP_EXPONENT
    while ratio > target and spp < max_spp:
        nxt = next_spp(spp, ratio, target, exponent, max_spp=max_spp)
        worst = max(measured_noise_ratio(s, nxt) for s in scenes)
        if 0 < worst < ratio:        # the exponent seen between the two counts, for the next step
            exponent = math.log(ratio / worst) / math.log(nxt / spp)
        spp, ratio = nxt, worst
    return spp, ratio


def samples_for_noise_ratio(scenes, target: float = NOISE_RATIO, *,
                            max_spp: int = 64) -> tuple[int, int | None, float]:
    """The samples per pixel and at the edge pixels (``refine.py``; None: no edge pass) found
    cheapest to keep every one of ``scenes`` under ``target``, and the worst ratio measured.

    Two renders of each scene at ``samples.PILOT_SPP`` on every pixel measure the noise on its
    edge pixels and on the rest apart; ``samples.edge_allocation`` picks the cheapest pair that
    model allows; the pair is measured (the edge pass included), and where the ratio is still
    above ``target`` the model is scaled by what it missed and the pair chosen again. Where no
    edge pass is possible (``refine.possible``: the scalar variant, a volume haze) this is
    :func:`spp_for_noise_ratio`.
    """
    v = ensure_variant()
    if not all(refine.possible(s, v) for s in scenes):
        spp, ratio = spp_for_noise_ratio(scenes, target, max_spp=max_spp)
        return spp, None, ratio
    parts = [measured_noise_parts(_at_samples(s, None, None), PILOT_SPP) for s in scenes]
    scale, tried, measured = 1.0, set(), None
    for _ in range(8):
        model = [(e * scale, r * scale, s, f) for e, r, s, f in parts]
        # a little under the target at first: a pair measured just over it costs another round
        n, m = edge_allocation(model, PILOT_SPP, target * (0.95 if not tried else 1.0), max_spp=max_spp)
        if (n, m) in tried:          # the model moved too little to change the pair: move it more
            scale *= 1.25
            continue
        tried.add((n, m))
        ratio = max(measured_noise_ratio(_at_samples(s, n, m), n) for s in scenes)
        measured = (n, (m if m > n else None), ratio)     # what is returned is what was measured
        if ratio <= target or (n, m) == (max_spp, max_spp):
            break
        predicted = max(math.sqrt((e * (PILOT_SPP / m) ** (2 * SPP_EXPONENT) + r * (PILOT_SPP / n) ** (2 * SPP_EXPONENT)) / s)
                        for e, r, s, _ in model)
        scale *= max((ratio / predicted) ** 2, 1.0) * 1.1   # what the model missed, and a step beyond
    return measured


def _edge_truth(scene: SceneSpec, spp: int, edges: np.ndarray | None) -> dict:
    """The truth's record of the edge pass: samples at the edge pixels, their share of the frame's
    pixels, and the samples per pixel over the frame (``spp`` alone where there was none)."""
    if edges is None:
        return {"edge_spp": None, "edge_pixel_fraction": 0.0, "mean_spp": float(spp)}
    share = float(np.mean(edges))
    return {"edge_spp": scene.render.edge_spp, "edge_pixel_fraction": round(share, 5),
            "mean_spp": round(spp + share * (scene.render.edge_spp - spp), 3)}


def _at_samples(scene: SceneSpec, spp: int | None, edge_spp: int | None) -> SceneSpec:
    """The scene traced at ``spp`` (None: its own) with ``edge_spp`` at its edge pixels
    (None, or equal to ``spp``: no edge pass)."""
    update = {"edge_spp": edge_spp if edge_spp is not None and edge_spp != spp else None}
    if spp is not None:
        update["spp"] = spp
    return scene.model_copy(update={"render": scene.render.model_copy(update=update)})


@dataclass(frozen=True)
class SppChoice:
    """The sample counts ``spp: auto`` chose for a group of frames, and what it measured."""

    spp: int
    noise_ratio: float          # the worst Monte Carlo / sensor noise (rms) measured at ``spp``
    target_noise_ratio: float
    probes: tuple[str, ...]     # the names of the scenes the pilot renders traced
    cached: bool = False        # read from the run folder, not measured now
    edge_spp: int | None = None   # samples in all at the edge pixels (refine.py); None: no edge pass

    def truth(self) -> dict:
        """The frame's ``render.spp_auto`` record (ground truth)."""
        return {"target_noise_ratio": self.target_noise_ratio, "noise_ratio": round(self.noise_ratio, 4),
                "probes": list(self.probes)}


# what does not change a scene's class for the sample count: where the camera is, the waves'
# time and phase, the noise's seed and the frame's name (the lighting, sea, marker and camera do)
_NOT_CLASS = ("name", "seed", "world_seed", "pose", "motion")


def spp_class(scene: SceneSpec) -> str:
    """The content hash grouping frames that share one ``spp: auto`` choice: the scene without
    its pose, motion, seeds, name and sample count."""
    d = {k: v for k, v in scene.to_dict().items() if k not in _NOT_CLASS}
    d["render"] = {k: v for k, v in d["render"].items() if k not in ("spp", "edge_spp")}
    return content_hash("spp-class/1", d)


def spp_probes(scenes) -> list[SceneSpec]:
    """The frames a group's pilot renders trace: its nearest and farthest frames with a marker
    (edges, where the Monte Carlo noise is, change in number and size with range), else its first."""
    scenes = list(scenes)
    marked = [s for s in scenes if s.marker is not None]
    if not marked:
        return scenes[:1]
    near = min(marked, key=lambda s: s.pose.range_m)
    far = max(marked, key=lambda s: s.pose.range_m)
    return [near] if far is near else [near, far]


def choose_spp(scenes, cache_dir: str | Path | None, *, target: float = NOISE_RATIO,
               max_spp: int = AUTO_MAX_SPP) -> SppChoice:
    """The sample count for a group of frames from pilot renders of its probes, cached by content.

    Parameters
    ----------
    scenes : list of SceneSpec
        The group (:func:`spp_probes` picks the frames traced).
    cache_dir : path or None
        The run folder: the choice is kept in ``cache_dir/spp_auto/<hash>.json`` (the hash of the
        probes, the target, the variant and this package's code), so a resumed run measures nothing.
    target : float
        Monte Carlo noise over sensor noise (rms), dimensionless.
    max_spp : int
    """
    import mitsuba as mi

    probes = spp_probes(scenes)
    if not probes:
        raise ValueError("no scenes to choose a sample count for")
    v = ensure_variant()
    key = content_hash("spp-auto/2", [spp_class(p) for p in probes], [p.to_dict()["pose"] for p in probes],
                       [p.to_dict()["motion"] for p in probes], [p.seed for p in probes], float(target),
                       int(max_spp), v, mi.__version__, code_version())
    path = Path(cache_dir) / SPP_AUTO_DIR / f"{key}.json" if cache_dir is not None else None
    if path is not None and path.is_file():
        try:
            rec = json.loads(path.read_text())
            edge = rec["edge_spp"]
            return SppChoice(int(rec["spp"]), float(rec["noise_ratio"]), float(rec["target_noise_ratio"]),
                             tuple(rec["probes"]), cached=True, edge_spp=None if edge is None else int(edge))
        except (OSError, ValueError, KeyError, TypeError):
            pass   # a cut-short record: measure again and replace it
    spp, edge_spp, ratio = samples_for_noise_ratio(probes, target, max_spp=max_spp)
    choice = SppChoice(spp, ratio, float(target), tuple(f"{p.name} at {p.pose.range_m:g} m" for p in probes),
                       edge_spp=edge_spp)
    if ratio > target:   # said once, where it is measured; the truth records the ratio reached
        import sys

        print(f"spp auto: {spp} spp ({edge_spp or spp} at edges; the limit, or the last count tried) leaves the Monte "
              f"Carlo noise at {ratio:.3f} of the sensor's, above the target {target:g} ({', '.join(choice.probes)})",
              file=sys.stderr)
    if path is not None:
        write_json(path, {"spp": spp, "edge_spp": edge_spp, "noise_ratio": ratio, "target_noise_ratio": float(target),
                          "probes": list(choice.probes), "variant": v})
    return choice


@lru_cache(maxsize=8)
def pixel_directions(camera) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) unit ray directions of every pixel centre (camera frame), and (H, W) whether the
    lens images that pixel at all (inside its fold, where the renderer traces rays).

    The same iteration as the sensor plugin (``camera_sensor.undistort_pixels``), in float64,
    so the two agree on which pixels are imaged.
    """
    from .camera_sensor import undistort_pixels

    vv, uu = np.mgrid[0:camera.height_px, 0:camera.width_px]
    x, y, imaged = undistort_pixels(camera, uu, vv)
    d = np.stack([x, y, np.ones_like(x)], axis=-1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return d, imaged


def cached_truth(out: Path, fid: str, *, report: bool = True) -> dict | None:
    """The ground truth of a cached frame whose files pass their check, else None.

    A frame is cached when its truth JSON (written last) reads and the PNG and EXR it lists
    have the sizes and SHA-256 digests it records. A frame that fails (a truncated or
    replaced file, a JSON cut short) is reported once and rendered again; its files are
    replaced atomically.
    """
    rec_json = out / f"{fid}.json"
    if not rec_json.exists():
        return None
    problems: list[str] = []
    try:
        truth = json.loads(rec_json.read_text())
        checksums = truth["checksums"]
        if set(checksums) != {f"{fid}.png", f"{fid}.exr"}:
            raise KeyError("checksums")
        problems = check_digests(out, checksums)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        problems = [f"{rec_json.name} cannot be read ({exc.__class__.__name__})"]
    except (KeyError, TypeError, AttributeError):
        problems = [f"{rec_json.name} records no checksums of its images"]
    if problems:
        if report:
            report_redo(f"frame {out.name}/{fid}", problems)
        return None
    return truth


def _record(out: Path, fid: str, truth: dict, **kw) -> FrameRecord:
    return FrameRecord(fid, out / f"{fid}.png", out / f"{fid}.exr", out / f"{fid}.json", truth, **kw)


def render_frame(scene: SceneSpec | str | Path | dict, out_dir: str | Path, *, spp: int | str | None = None,
                 variant: str | None = None, renderer=None, spp_choice: SppChoice | None = None,
                 render_lock=None) -> FrameRecord:
    """Render a frame into ``out_dir/frames/`` (or return it if already there).

    Parameters
    ----------
    scene : SceneSpec, or a path or dict for :func:`load_scene`
    out_dir : path
    spp : int or "auto", optional
        Samples per pixel; default the scene's ``render.spp``. ``"auto"`` measures this frame
        alone (:func:`choose_spp`, cached in ``out_dir``); a batch chooses once per group instead
        and passes the count with ``spp_choice``.
    variant : str, optional
        Mitsuba variant for this process (the first call decides; see ``variant.py``).
    renderer : sequence.SequenceRenderer, optional
        Renders the radiance by moving the scene it loaded for the previous frame of a
        sequence (``render/sequence.py``) instead of loading this one afresh.
    spp_choice : SppChoice, optional
        How ``spp`` was chosen (``spp: auto``), written to the truth's ``render.spp_auto``.
    render_lock : context manager, optional
        Held around the renderer's own work (``mi.load_dict``, ``mi.render``, the edge pass) and
        nothing else: a process rendering frames on several threads (the bench's Dask worker)
        runs one render at a time, Dr.Jit's pool on every core, while another thread builds the
        next frame's scene or reads out, writes and checks the last one.

    Returns
    -------
    FrameRecord
    """
    if not isinstance(scene, SceneSpec):
        scene = load_scene(scene)
    t_start = time.perf_counter()
    v = ensure_variant(variant)
    spp = spp or scene.render.spp
    if spp == "auto":
        spp_choice = choose_spp([scene], out_dir, target=scene.render.target_noise_ratio)
        spp = spp_choice.spp
    spp = int(spp)
    depth = dome.path_depth(scene)     # the content's, and the dome drops' interfaces
    edge_spp = spp_choice.edge_spp if spp_choice is not None else scene.render.edge_spp
    if edge_spp is not None and (renderer is not None or not refine.applies(_at_samples(scene, spp, edge_spp), v)):
        edge_spp = None    # no edge pass here (refine.applies; a sequence's moved scene): id and truth say so
    if (spp, depth, edge_spp) != (scene.render.spp, scene.render.max_depth, scene.render.edge_spp):
        # the depth the content asks for, written out: the frame's id and truth name it
        scene = scene.model_copy(update={"render": scene.render.model_copy(
            update={"spp": spp, "max_depth": depth, "edge_spp": edge_spp})})
    out = Path(out_dir) / FRAMES_DIR
    array = load_marker(scene)
    fid = frame_id(scene, spp, v, array)
    rec_json = out / f"{fid}.json"
    truth = cached_truth(out, fid)
    if truth is not None:
        return _record(out, fid, truth, rendered=False, total_s=time.perf_counter() - t_start)
    # another run sharing this folder may be rendering it now: wait for it, then look again
    with claimed(out / ".claims" / f"{fid}.lock"):
        truth = cached_truth(out, fid, report=False) if rec_json.exists() else None
        if truth is not None:
            return _record(out, fid, truth, rendered=False, total_s=time.perf_counter() - t_start)
        return _render_new(scene, out, fid, v, spp, array, t_start, renderer, spp_choice, render_lock)


def _render_new(scene: SceneSpec, out: Path, fid: str, v: str, spp: int, array, t_start: float,
                renderer=None, spp_choice: SppChoice | None = None, render_lock=None) -> FrameRecord:
    rec_json = out / f"{fid}.json"
    geo = scene_geometry(scene, array)
    if renderer is not None:
        with render_lock or contextlib.nullcontext():
            radiance, render_s = renderer.render(scene, geo, spp)
        edges = None
    else:
        radiance, render_s, edges = render_with_edges(scene, geo, spp, render_lock=render_lock)
    radiance = dome.after_render(radiance, scene, geo)   # blur: painted on now; refract: rendered
    # the sensor meters the render (auto-exposure) and reads it out; its choice goes to the truth
    exposure = choose_exposure(radiance, scene, geo.exposure_s)
    image = sensor_image(radiance, scene, exposure, rng=rng_for(scene.seed, "sensor"))
    exposure = dataclasses.replace(exposure, saturated_fraction=float(np.mean(image == 255)))
    truth = {"frame_id": fid, "scene": scene.to_dict(), **ground_truth(scene, geo, exposure),
             "render": {"spp": spp, "max_depth": scene.render.max_depth, "sampler": SAMPLER, "variant": v,
                        **_edge_truth(scene, spp, edges),
                        "integrator": integrator.resolved(scene),
                        "code_version": code_version(),
                        **({"spp_auto": spp_choice.truth()} if spp_choice is not None else {})},
             "files": {"png": f"{fid}.png", "exr": f"{fid}.exr"}}
    truth = finite(truth)
    write_exr(out / f"{fid}.exr", radiance)
    write_png(out / f"{fid}.png", image)
    # the truth, written last, vouches for the images: their sizes and digests
    truth["checksums"] = {f"{fid}.{ext}": file_digest(out / f"{fid}.{ext}") for ext in ("png", "exr")}
    write_truth(rec_json, truth)
    return _record(out, fid, truth, rendered=True, render_s=render_s,
                   total_s=time.perf_counter() - t_start)
