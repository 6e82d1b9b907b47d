"""Drops on the camera's dome as refracting water, and the thin lens that defocuses them (render/dome.py).

Tiny real renders (160x120, llvm_ad_mono): the aperture's blur circle against the thin-lens
formula, a drop's transmission against Fresnel's, the truth's dome mask against where a drop
changes the frame.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from deckmark.errors import DeckmarkError
from deckmark.render import dome
from deckmark.render.environment import DROP_TRANSMITTANCE, WATER_BSDF, apply_dome_drops, dome_drop_mask
from deckmark.render.frame import render_frame, render_radiance
from deckmark.render.geometry import scene_geometry
from deckmark.render.load import load_scene
from deckmark.render.output import read_exr
from deckmark.render.variant import ensure_variant

# an undistorted 60-degree camera, so a fronto-parallel plane's blur is one disk everywhere
LENS = {"preset": "jevois-ar0135-125deg", "width_px": 160, "height_px": 120, "fov_x_deg": 60.0, "distortion": False}


@pytest.fixture(scope="module", autouse=True)
def _variant():
    ensure_variant(None)


def _disk_kernel(diameter_px: float, oversample: int = 16) -> np.ndarray:
    """A uniform disk of the given diameter (px), its pixels' coverage found on a finer grid."""
    half = int(math.ceil(diameter_px / 2)) + 1
    n = (2 * half + 1) * oversample
    c = (np.arange(n) + 0.5) / oversample - (half + 0.5)
    inside = (c[None, :] ** 2 + c[:, None] ** 2) <= (diameter_px / 2) ** 2
    k = inside.reshape(2 * half + 1, oversample, 2 * half + 1, oversample).mean(axis=(1, 3))
    return (k / k.sum()).astype(np.float32)


def _fit_blur_diameter(sharp: np.ndarray, blurred: np.ndarray, margin: int = 12) -> float:
    """The disk diameter (px) that, convolved with ``sharp``, comes closest to ``blurred``."""
    inner = (slice(margin, -margin), slice(margin, -margin))
    grid = np.arange(0.5, 10.0, 0.05)
    err = [float(np.mean((cv2.filter2D(sharp, -1, _disk_kernel(c), borderType=cv2.BORDER_REFLECT)[inner]
                          - blurred[inner]) ** 2)) for c in grid]
    i = int(np.clip(np.argmin(err), 1, len(grid) - 2))
    # the parabola through the best point and its neighbours
    e0, e1, e2 = err[i - 1], err[i], err[i + 1]
    return float(grid[i] + 0.05 * 0.5 * (e0 - e2) / (e0 - 2 * e1 + e2))


@pytest.mark.parametrize("focus_m", [None, 1.0])
def test_the_aperture_blurs_a_plane_by_the_thin_lens_circle(focus_m):
    # The print, face-on at 0.25 m, fills the view: the thin lens must blur it by one disk of
    # diameter A fx |1/z - 1/z_focus| px (the thin-lens blur circle in pixels; A = f / N with
    # f = fx x 4.8 mm / 160 px = 4.16 mm at f/0.5): 4.61 px focused at infinity, 3.46 at 1 m.
    spec = {"camera": {**LENS, "aperture": "pinhole"}, "marker": {"array": "tag36h11_24in"},
            "pose": {"range_m": 0.25}, "sensor": {"f_number": 0.5}, "render": {"spp": 64}}
    sharp_spec = load_scene(spec)
    lens_spec = load_scene({**spec, "camera": {**LENS, "aperture": "thin-lens", "focus_distance_m": focus_m}})
    geo_sharp, geo_lens = scene_geometry(sharp_spec), scene_geometry(lens_spec)
    assert geo_sharp.ray_model.aperture_radius_m == 0.0
    z = float(geo_lens.T_cam_array[2, 3])
    assert z == pytest.approx(0.25, abs=1e-9)
    f = LENS["width_px"] / 2 / math.tan(math.radians(30)) * 4.8e-3 / 160
    expected = (f / 0.5) * geo_lens.camera.fx * abs(1 / z - (0 if focus_m is None else 1 / focus_m))
    assert dome.blur_diameter_px(lens_spec, geo_lens.camera, z) == pytest.approx(expected, rel=1e-9)
    sharp, _ = render_radiance(sharp_spec, geo_sharp, 64)
    blurred, _ = render_radiance(lens_spec, geo_lens, 64)
    # within 5 %: the fit's grid, the Monte Carlo noise of 64 aperture samples a pixel
    assert _fit_blur_diameter(sharp, blurred) == pytest.approx(expected, rel=0.05)


def _uniform_view(**spray):
    # Overhead at 1 m above a wide plain deck lit by the sun alone (a faint uniform sky): every
    # direction the camera or a drop's refraction sends a ray sees the same radiance.
    return {"camera": {**LENS, "aperture": "pinhole"}, "marker": None, "pose": {"range_m": 1.0},
            "deck": {"size_m": [60.0, 60.0]}, "sky": {"model": "uniform"},
            "sun": {"elevation_deg": 60.0, "azimuth_deg": 0.0, "irradiance_w_m2": 800.0, "sky_irradiance_w_m2": 1.0},
            "world_seed": 5, "render": {"spp": 32, "max_depth": 5},
            "spray": {"dome_drops": 1, "dome_drop_radius_px": 24.0, **spray}}


def test_a_refracting_drop_transmits_what_fresnel_predicts_at_two_interfaces():
    wet = load_scene(_uniform_view(dome_drop_model="refract"))
    dry = load_scene(_uniform_view(dome_drop_model="refract", dome_drops=0))
    geo = scene_geometry(wet)
    (u, v, r), = geo.dome_drops
    assert 0.3 * r < u < 160 - 0.3 * r and 0.3 * r < v < 120 - 0.3 * r, "the drop's core lies in the image"
    a, _ = render_radiance(wet, geo, 32)
    b, _ = render_radiance(dry, scene_geometry(dry), 32)
    vv, uu = np.mgrid[0:120, 0:160]
    core = np.hypot(uu - u, vv - v) < 0.3 * r
    far = ~dome_drop_mask((120, 160), geo.dome_drops)
    assert core.sum() > 20
    # Fresnel at normal incidence: R = ((n1 - n2) / (n1 + n2))^2 per interface, (1 - R)^2 through
    # air -> water -> air (n = 1.33: R = 0.0200, 0.960). In the core the cap meets the ray within
    # 16 degrees of its normal, where R stays within 0.001 of that.
    n1, n2 = WATER_BSDF["int_ior"], WATER_BSDF["ext_ior"]
    R = ((n1 - n2) / (n1 + n2)) ** 2
    expected = (1 - R) ** 2
    ratio = float(a[core].mean() / b[core].mean())
    assert ratio == pytest.approx(expected, abs=0.006)
    # and outside the drop, the same frame
    assert float(a[far].mean() / b[far].mean()) == pytest.approx(1.0, abs=0.002)


def test_a_painted_drop_passes_what_a_traced_one_does():
    # the default blur model paints the same Fresnel share as the traced caps above: a uniform
    # scene seen through a painted drop keeps (1 - R)^2 = 0.960 in its core, 1.0 far from it
    n1, n2 = WATER_BSDF["int_ior"], WATER_BSDF["ext_ior"]
    assert DROP_TRANSMITTANCE == pytest.approx((1 - ((n1 - n2) / (n1 + n2)) ** 2) ** 2, rel=1e-12)
    assert DROP_TRANSMITTANCE == pytest.approx(0.960, abs=5e-4)
    out = apply_dome_drops(np.ones((120, 160), np.float32), np.array([[80.0, 60.0, 20.0]]))
    assert out[60, 80] == pytest.approx(DROP_TRANSMITTANCE, rel=1e-5)
    assert out[5, 5] == pytest.approx(1.0, rel=1e-6)


def test_the_dome_mask_marks_what_a_defocused_drop_covers(tmp_path):
    # At f/4 (f = 138.6 px x 4.8 mm / 160 px = 4.16 mm, A = 1.04 mm) on the default 1 cm dome a
    # drop's blur circle is A fx / 1 cm = 14.4 px. The thin-lens frames through the full pipeline
    # (render_frame's EXR and truth), beside the same drop through a pinhole.
    def scene(aperture, drops):
        return load_scene({**_uniform_view(dome_drop_model="refract", dome_drops=drops),
                           "camera": {**LENS, "aperture": aperture}, "sensor": {"f_number": 4.0}})

    wet = scene("auto", 1)
    geo = scene_geometry(wet)
    fx = geo.camera.fx
    blur = dome.blur_diameter_px(wet, geo.camera, wet.spray.dome_radius_m)
    assert geo.ray_model.aperture_radius_m > 0
    assert blur == pytest.approx(fx * 4.8e-3 / 160 / 4.0 * fx / 0.01, rel=1e-9)
    rec_wet, rec_dry = render_frame(wet, tmp_path), render_frame(scene("thin-lens", 0), tmp_path)
    assert rec_wet.truth["dome_drops"] == 1 and rec_wet.truth["render"]["max_depth"] == 5
    a, b = read_exr(rec_wet.exr_path), read_exr(rec_dry.exr_path)
    sharp_wet, sharp_dry = scene("pinhole", 1), scene("pinhole", 0)
    pa, _ = render_radiance(sharp_wet, scene_geometry(sharp_wet), 32)
    pb, _ = render_radiance(sharp_dry, scene_geometry(sharp_dry), 32)
    (u, v, r), = geo.dome_drops
    mask = dome_drop_mask(a.shape, geo.dome_drops)
    vv, uu = np.mgrid[0:a.shape[0], 0:a.shape[1]]
    d = np.hypot(uu - u, vv - v)
    ring = (d > r + 1) & (d < r + blur / 2 - 1)
    outside = d > r + blur / 2 + 1

    def ratio(x, y, where):
        return float(x[where].mean() / y[where].mean())

    # the mask holds the drop: through a pinhole nothing changes past it, and past the mask and
    # the blur's radius nothing changes through the thin lens
    assert ratio(pa, pb, mask) < 0.95 and ratio(a, b, mask) < 0.95
    assert ratio(pa, pb, ~mask) == pytest.approx(1.0, abs=0.002)
    assert ratio(a, b, outside) == pytest.approx(1.0, abs=0.002)
    # defocused, the drop spreads past its outline, by the blur circle's radius
    assert ratio(a, b, ring) < 0.99
    # and takes from the frame the light the sharp drop takes (within 3 %: the drop is not a
    # plane but stands 0.7 of its radius off the dome)
    lost_sharp, lost_blurred = float((pb - pa).sum() / pb.mean()), float((b - a).sum() / b.mean())
    assert lost_blurred == pytest.approx(lost_sharp, rel=0.03)


def test_the_aperture_is_off_unless_asked_and_sized_from_the_f_number():
    base = {"camera": {"preset": "jevois-ar0135-125deg"}, "spray": {"dome_drops": 2}}
    blur = load_scene(base)
    assert blur.spray.dome_drop_model == "blur" and blur.camera.aperture == "auto"
    assert dome.aperture(blur, blur.camera_model()) == (0.0, math.inf)
    assert scene_geometry(blur).ray_model.aperture_radius_m == 0.0
    refract = load_scene({**base, "spray": {"dome_drops": 2, "dome_drop_model": "refract"}})
    cam = refract.camera_model()
    # f = 393.9 px x 4.8 mm / 640 px = 2.954 mm; at the sensor's f/2 an aperture 1.477 mm across
    radius, focus = dome.aperture(refract, cam)
    assert radius == pytest.approx(393.9 * 4.8e-3 / 640 / 2.0 / 2, rel=1e-12) and math.isinf(focus)
    assert dome.blur_diameter_px(refract, cam, 0.01) == pytest.approx(2 * radius * 393.9 / 0.01)
    # two more path vertices where the depth comes from the content, none where the scene sets it
    assert dome.path_depth(refract) == dome.path_depth(blur) + 2
    fixed = load_scene({**base, "spray": {"dome_drops": 2, "dome_drop_model": "refract"}, "render": {"max_depth": 6}})
    assert dome.path_depth(fixed) == 6


def test_a_drop_is_a_closed_cap_on_the_dome():
    axis = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    theta, a, R = math.radians(70.0), 4e-4, 0.01
    rho = a / math.sin(theta)
    v, n, f = dome.cap_mesh(axis, a, rho, R, theta)
    # the apex stands the cap's height rho (1 - cos theta) off the dome, the rim on the contact circle
    height = (v @ axis).max() - R
    assert height == pytest.approx(rho * (1 - math.cos(theta)), rel=1e-9)
    on_dome = v[np.isclose(v @ axis, R, atol=1e-12)]
    off_centre = np.linalg.norm(on_dome - R * axis, axis=1)
    rim = off_centre[off_centre > 0]     # the base's centre apart: the cap's last ring and the base's
    assert len(rim) == 2 * dome.CAP_SEGMENTS and np.allclose(rim, a, rtol=1e-9)
    # every edge is shared by two faces once the rim's two copies are merged: a closed surface
    key = {tuple(np.round(p / 1e-9).astype(np.int64)): i for i, p in enumerate(v)}
    ids = np.array([key[tuple(np.round(p / 1e-9).astype(np.int64))] for p in v])
    edges = np.sort(np.concatenate([ids[f[:, [0, 1]]], ids[f[:, [1, 2]]], ids[f[:, [2, 0]]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)
    # the faces' winding agrees with the outward normals (out of the water: the base faces the lens)
    tri = v[f]
    gn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(np.sum(gn * n[f].mean(axis=1), axis=1) > 0)
    assert np.allclose(n[np.isclose(v @ axis, R, atol=1e-12) & (n @ axis < 0)], -axis)


def test_refracting_drops_refuse_a_rolling_shutter():
    spec = load_scene({"spray": {"dome_drops": 2, "dome_drop_model": "refract"}, "sensor": {"shutter": "rolling"}})
    with pytest.raises(DeckmarkError, match="rolling") as err:
        dome.dome_shapes(spec, scene_geometry(spec))
    assert err.value.field == "spray.dome_drop_model"
    with pytest.raises(DeckmarkError, match="dome_drop_model"):
        load_scene({"spray": {"dome_drops": 2, "dome_drop_model": "lens"}})
