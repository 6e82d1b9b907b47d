"""The faster render paths give the same frames: one kernel for a sweep, the lens table's rays.

Tiny renders (160x120, 2 spp) on the active variant.
"""

import numpy as np
import pytest

from deckmark.camera import JEVOIS_AR0135_125DEG
from deckmark.render.camera_sensor import RayModel, sensor_dict
from deckmark.render.load import load_scene
from deckmark.render.variant import ensure_variant

HOVER = "scenarios/render/thesis-hover.yaml"
TINY = {"camera.width_px": 160, "camera.height_px": 120}


def _jit():
    if not ensure_variant().startswith(("llvm", "cuda")):
        pytest.skip("kernels are compiled only on a JIT variant")
    import drjit as dr

    return dr


def _megakernel_hashes(dr, spec):
    """Hashes of the kernels that trace many rays (the render's megakernel) for one frame."""
    from deckmark.render.frame import render_radiance
    from deckmark.render.geometry import scene_geometry

    dr.kernel_history()          # clear what came before
    render_radiance(spec, scene_geometry(spec), 2)
    return {k["hash"] for k in dr.kernel_history() if "hash" in k and k.get("size", 0) >= 160 * 120 * 2}


def test_a_new_pose_reuses_the_compiled_kernel():
    # The plugin's pose, motion and lens reach the kernel as opaque values: a sweep's next frame
    # (another range, another deck attitude and motion) launches the same kernel, not a new build.
    dr = _jit()
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        a = load_scene(HOVER, overrides={**TINY, "pose.range_m": 2.0})
        b = load_scene(HOVER, overrides={**TINY, "pose.range_m": 3.7, "pose.azimuth_deg": 170.0, "seed": 9})
        ha, hb = _megakernel_hashes(dr, a), _megakernel_hashes(dr, b)
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert ha and ha == hb


def test_table_and_newton_rays_agree():
    # The table's start and the old start from the distorted position reach the same fixed point.
    ensure_variant()
    import mitsuba as mi

    cam = JEVOIS_AR0135_125DEG
    rng = np.random.default_rng(4)
    fx_, fy_ = rng.random(20000).astype(np.float32), rng.random(20000).astype(np.float32)
    rays = {}
    for mode in ("table", "newton"):
        film = {"type": "hdrfilm", "width": cam.width_px, "height": cam.height_px}
        sensor = mi.load_dict(sensor_dict(RayModel(cam, np.eye(4)), film=film, sampler={"type": "independent"},
                                          force_plugin=True, ray_mode=mode))
        if ensure_variant().startswith("scalar"):
            out = [sensor.sample_ray(0.0, 0.5, mi.Point2f(float(a), float(b)), mi.Point2f(0.5, 0.5))
                   for a, b in zip(fx_[:500], fy_[:500])]
            rays[mode] = (np.array([[r.d.x, r.d.y, r.d.z] for r, _ in out]),
                          np.array([float(np.ravel(np.array(w))[0]) for _, w in out]))
        else:
            ray, w = sensor.sample_ray(0.0, 0.5, mi.Point2f(fx_, fy_), mi.Point2f(0.5, 0.5))
            d = np.array(ray.d)
            rays[mode] = (d.T if d.shape[0] == 3 else d, np.ravel(np.array(w))[:len(fx_)])
    (dt, wt), (dn, wn) = rays["table"], rays["newton"]
    both = (wt > 0) & (wn > 0)
    assert np.mean((wt > 0) != (wn > 0)) < 1e-3 and 0.05 < np.mean(~both) < 0.3
    # directions within 1e-6 (0.0004 px at f = 394 px) except at the rim, where neither converges fully
    assert np.quantile(np.max(np.abs(dt - dn)[both], axis=1), 0.999) < 1e-6
