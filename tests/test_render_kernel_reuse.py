"""Frames of one scene class reuse one compiled kernel, and what made them not stays harmless.

A bench run renders many frames that differ in the camera's range, the deck's heave, roll and
pitch, the wave time and the exposure. Mitsuba writes some values into the kernel as constants
(its shutter interval; the scene's bounding sphere, which the sun and the sky sample from), and
compiling a new kernel took about as long as rendering a 640x480 frame at 16 spp: 19 kernel
builds for 21 thesis-hover frames before, 5 after (``render/build.scene_bounds``,
``camera_sensor.SHUTTER_UNIT``). Real renders, 160x120, Dr.Jit's own kernel history.
"""

from pathlib import Path

import numpy as np
import pytest

from deckmark.render.frame import render_radiance
from deckmark.render.geometry import scene_geometry
from deckmark.render.load import load_scene
from deckmark.render.variant import ensure_variant

HOVER = Path(__file__).resolve().parents[1] / "scenarios" / "render" / "thesis-hover.yaml"
# thesis Table 5.2's first wave row: the deck heaves, rolls and pitches from frame to frame
WAVE = {"kind": "regular", "amplitude_m": 0.06, "frequency_hz": 0.66, "roll_amplitude_deg": 0.75,
        "pitch_amplitude_deg": 1.74}
SIZE = {"camera.width_px": 160, "camera.height_px": 120}


def _render_kernels(spec) -> tuple[np.ndarray, list[str]]:
    import drjit as dr

    dr.kernel_history()     # cleared: what follows is this render's
    img, _ = render_radiance(spec, scene_geometry(spec), 4)
    big = [k for k in dr.kernel_history() if k.get("operation_count", 0) > 1000]   # the path tracer's
    return img, [str(k["hash"]) for k in big]


def _assert_one_kernel(frames):
    hashes = [_render_kernels(s)[1] for s in frames]
    assert all(h for h in hashes) and all(h == hashes[0] for h in hashes), hashes


@pytest.fixture()
def kernel_history():
    variant = ensure_variant()
    if variant.startswith("scalar"):
        pytest.skip("the scalar variant compiles no kernels")
    import drjit as dr

    was = dr.flag(dr.JitFlag.KernelHistory)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    yield
    dr.set_flag(dr.JitFlag.KernelHistory, was)


def test_frames_at_other_deck_poses_ranges_and_exposures_reuse_one_kernel(kernel_history):
    frames = [load_scene(HOVER, overrides={**SIZE, "motion.wave": WAVE, "pose.range_m": r, "motion.time_s": t})
              for r, t in ((3.0, 5.0), (3.0, 7.0), (1.5, 11.0))]
    geos = [scene_geometry(s) for s in frames]
    # the deck really moves and the exposures differ, else this would test nothing
    assert not np.allclose(geos[0].T_L_deck, geos[1].T_L_deck, atol=1e-4)
    assert len({round(g.exposure_s, 12) for g in geos}) == 3
    _assert_one_kernel(frames)


def test_the_bounds_mesh_is_never_hit(kernel_history):
    # with and without the two triangles of no area that fix the scene's box: the same image
    import drjit as dr
    import mitsuba as mi

    from deckmark.render.build import scene_dict

    spec = load_scene(HOVER, overrides={**SIZE, "motion.wave": WAVE, "motion.time_s": 5.0})
    geo = scene_geometry(spec)
    d = scene_dict(spec, geo)
    assert "bounds" in d
    scene = mi.load_dict(d)
    assert np.allclose(np.array(scene.bbox().max), 2000.0) and np.allclose(np.array(scene.bbox().min), -2000.0)
    with_bounds = np.array(mi.render(scene, seed=spec.seed, spp=4))
    d = scene_dict(spec, geo)
    del d["bounds"]
    without = np.array(mi.render(mi.load_dict(d), seed=spec.seed, spp=4))
    dr.sync_thread()
    assert np.array_equal(with_bounds, without)


# thesis Table 5.2's fourth regular row: another wave spectrum, so another tiling of the sea's map
OTHER_WAVE = {"kind": "regular", "amplitude_m": 0.24, "frequency_hz": 0.5, "roll_amplitude_deg": 0.87,
              "pitch_amplitude_deg": 6.54}


def test_frames_of_other_wave_spectra_reuse_one_kernel(kernel_history):
    from deckmark.render import water

    # t = 3 s on the second row: the deck's turn rate is 0 there (the camera's rotation, by an angle
    # of 0, is traced all the same)
    frames = [load_scene(HOVER, overrides={**SIZE, "motion.wave": w, "motion.time_s": t})
              for w, t in ((WAVE, 3.0), (OTHER_WAVE, 3.0), (OTHER_WAVE, 3.3))]
    tiles = [water.sea_tiles(water.sea_state_description(s), 2000.0) for s in frames]
    assert tiles[0] != tiles[1]                     # the map tiles the sea differently
    spin = [float(np.linalg.norm(scene_geometry(s).ray_model.angular_velocity_cam_rps)) for s in frames]
    assert spin[1] == 0.0 and spin[0] > 0 and spin[2] > 0
    _assert_one_kernel(frames)


def test_the_sea_mesh_renders_what_the_sea_rectangle_rendered(kernel_history):
    # the map's tiling moved from the texture's to_uv into the mesh's texture coordinates
    import drjit as dr
    import mitsuba as mi

    from deckmark.render import water
    from deckmark.render.build import scene_dict

    spec = load_scene(HOVER, overrides={**SIZE, "motion.wave": OTHER_WAVE, "motion.time_s": 3.3})
    geo = scene_geometry(spec)
    d = scene_dict(spec, geo)
    assert d["sea"]["type"] == "obj"
    state = water.sea_state_description(spec)
    rect = scene_dict(spec, geo)      # a dictionary loads once (its camera is handed over on loading)
    rect["sea"] = {"type": "rectangle", "to_world": d["sea"]["to_world"],
                   "bsdf": water.sea_bsdf(spec, state, 2000.0)}
    scale = [float(np.array(x["bsdf"]["normalmap"]["to_uv"].matrix)[0, 0]) for x in (rect["sea"], d["sea"])]
    assert scale == [water.sea_tiles(state, 2000.0), 1.0] and scale[0] > 1

    def render(scene, seed):
        img = np.array(mi.render(scene, seed=seed, spp=64))[..., 0]
        dr.sync_thread()
        return img

    rect_scene = mi.load_dict(rect)
    mesh, ref, ref2 = render(mi.load_dict(d), 1), render(rect_scene, 2), render(rect_scene, 3)
    blocks = lambda x: x[:120, :160].reshape(15, 8, 20, 8).mean(axis=(1, 3))  # noqa: E731
    own = np.sqrt(np.mean((blocks(ref) - blocks(ref2)) ** 2))
    gap = np.sqrt(np.mean((blocks(mesh) - blocks(ref)) ** 2))
    assert gap < 1.5 * own, (gap, own)
    assert abs(mesh.mean() / ref.mean() - 1.0) < 3e-3
