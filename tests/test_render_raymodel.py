"""The sensor plugin's ray model, exactly: each generated ray projects back onto its own pixel.

No detector and no image: the plugin (``camera_sensor.DeckmarkCamera``) is built on the
active variant and its ``sample_ray`` is called directly on a grid of film positions; each
ray is mapped back to the camera frame and projected with ``CameraModel.project`` (the
model the ground truth and the bench use). Whatever the renderer draws at a film position is
what that ray hits, so this is the renderer's geometry, separated from libapriltag's bias.
"""

import math

import numpy as np
import pytest

from deckmark.camera import JEVOIS_AR0135_125DEG, CameraModel
from deckmark.frames import euler321_to_matrix, make_T
from deckmark.render.camera_sensor import RayModel, sensor_dict, undistort_newton
from deckmark.render.variant import ensure_variant

# Sub-pixel offsets from pixel centres (OpenCV convention), including the pixel's own edges.
OFFSETS = [(0.0, 0.0), (0.25, -0.1), (-0.5, 0.5), (0.4, 0.37), (-0.31, -0.45)]
# Thesis Table 3.2's p1, p2 are 3.7e-3 and 9.5e-4; these are larger and of unlike sign and
# size, so a swapped or negated tangential term moves a ray by many pixels.
TANGENTIAL = CameraModel(name="tangential-only", width_px=640, height_px=480, fx=393.9, fy=393.3, cx=331.1, cy=256.0,
                         p1=-0.02, p2=0.012)
T_WORLD_CAM = make_T(euler321_to_matrix(0.7, -0.4, 2.9), np.array([0.3, -1.2, -2.5]))


def plugin_rays(camera: CameraModel, u: np.ndarray, v: np.ndarray, T_world_cam: np.ndarray = T_WORLD_CAM):
    """Camera-frame unit directions (N, 3) and weights (N,) the plugin gives film positions at
    OpenCV pixel positions (u, v), and the positions the plugin actually saw (its film
    coordinates are float32)."""
    variant = ensure_variant()
    import mitsuba as mi

    model = RayModel(camera, T_world_cam)
    film = {"type": "hdrfilm", "width": camera.width_px, "height": camera.height_px, "rfilter": {"type": "box"}}
    sensor = mi.load_dict(sensor_dict(model, film=film, sampler={"type": "independent"}, force_plugin=True))
    assert type(sensor).__name__ == "DeckmarkCamera"
    W, H = camera.width_px, camera.height_px
    fx_, fy_ = ((u + 0.5) / W).astype(np.float32), ((v + 0.5) / H).astype(np.float32)
    if variant.startswith("scalar"):   # one Python call per ray
        out = [sensor.sample_ray(0.0, 0.5, mi.Point2f(float(a), float(b)), mi.Point2f(0.5, 0.5)) for a, b in zip(fx_, fy_)]
        d = np.array([[r.d.x, r.d.y, r.d.z] for r, _ in out])
        w = np.array([float(np.ravel(np.array(wt))[0]) for _, wt in out])
    else:
        ray, wt = sensor.sample_ray(0.0, 0.5, mi.Point2f(fx_, fy_), mi.Point2f(0.5, 0.5))
        d = np.array(ray.d)
        d = d.T if d.shape[0] == 3 else d
        w = np.array(wt)
        w = w.reshape(len(fx_), -1)[:, 0] if w.ndim == 1 or w.shape[0] == len(fx_) else w[0]
    d_cam = d @ T_world_cam[:3, :3]          # world -> camera: R^T d, row-wise
    seen = np.stack([fx_.astype(np.float64) * W - 0.5, fy_.astype(np.float64) * H - 0.5], axis=1)
    return d_cam, w, seen


def film_grid(camera: CameraModel, stride: int):
    vv, uu = np.mgrid[0:camera.height_px:stride, 0:camera.width_px:stride]
    u = np.concatenate([uu.ravel() + du for du, _ in OFFSETS]).astype(float)
    v = np.concatenate([vv.ravel() + dv for _, dv in OFFSETS]).astype(float)
    return u, v


def _stride() -> int:
    # every pixel on a JIT variant (one kernel); a sparser grid when each ray is a Python call
    return 16 if ensure_variant().startswith("scalar") else 1


def fold_image_radius(camera: CameraModel, polar_angle: np.ndarray, fraction: float) -> np.ndarray:
    """Distorted normalized radius, at the given polar angles, of the image of the circle at
    ``fraction`` of the fold radius: inside it every position has a ray inside that circle."""
    theta = np.linspace(-math.pi, math.pi, 4001)
    r = fraction * camera.fold_radius
    xd, yd = camera.distort_normalized(r * np.cos(theta), r * np.sin(theta))
    psi, rho = np.arctan2(yd, xd), np.hypot(xd, yd)
    order = np.argsort(psi)
    return np.interp(polar_angle, psi[order], rho[order], period=2 * math.pi)


@pytest.mark.parametrize("camera", [JEVOIS_AR0135_125DEG, TANGENTIAL], ids=["thesis-125deg", "p1-p2-only"])
@pytest.mark.parametrize("posed", [False, True], ids=["camera-frame", "posed"])
def test_every_ray_projects_back_onto_its_own_pixel(camera, posed):
    u, v = film_grid(camera, _stride())
    d, w, seen = plugin_rays(camera, u, v, T_WORLD_CAM if posed else np.eye(4))
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-6) and np.all(d[:, 2] > 0)
    valid = w > 0
    back = camera.project(d)
    err = np.hypot(*(back - seen).T)
    fold = camera.fold_radius
    if math.isfinite(fold):
        # Positions inside the image of the circle at 99 % of the fold radius have a ray inside
        # it (found independently of the plugin, by projecting that circle).
        xd, yd = (seen[:, 0] - camera.cx) / camera.fx, (seen[:, 1] - camera.cy) / camera.fy
        inner = np.hypot(xd, yd) < fold_image_radius(camera, np.arctan2(yd, xd), 0.99)
        assert 0.05 < np.mean(~valid) < 0.3      # the 125-degree lens's image circle cuts the corners off
    else:
        inner = np.ones(len(valid), bool)
    # Measured (llvm_ad_mono, all 307,200 pixels at 5 offsets): worst 1.8e-5 px (thesis lens)
    # and 3.5e-5 px (p1/p2 only) in the camera frame; 4.7e-5 and 9.6e-5 px posed, the rest
    # being the float32 rotation into the world that any float32 camera does (hence 2e-4
    # there). Undistorting in float32 instead gave 1.06e-4 px in the camera frame, hence the
    # plugin's float64 lens. The last 1 % before the fold (the rim of the image circle, where
    # the radial polynomial's slope goes to zero) converges only to the validity tolerance,
    # 1e-5 normalized (measured worst 0.0038 px there).
    assert valid[inner].all(), "the plugin dropped rays the lens has"
    assert np.max(err[inner]) < (2e-4 if posed else 1e-4), np.max(err[inner])
    assert np.max(err[valid]) < 5e-3, np.max(err[valid])
    print(f"{camera.name}: {len(err)} rays, worst {np.max(err[inner]):.2e} px inside 99 % of the fold, "
          f"{np.max(err[valid]):.2e} px over every traced ray; {np.mean(~valid) * 100:.1f} % dropped")

def test_the_check_sees_a_wrong_tangential_convention():
    # The same rays through a lens with p1 and p2 swapped (a common slip between conventions)
    # land pixels away: the 1e-4 px test above is far from trivial.
    u, v = film_grid(TANGENTIAL, 16)
    d, w, seen = plugin_rays(TANGENTIAL, u, v)
    swapped = CameraModel(**{**TANGENTIAL.to_dict(), "p1": TANGENTIAL.p2, "p2": TANGENTIAL.p1})
    negated = CameraModel(**{**TANGENTIAL.to_dict(), "p1": -TANGENTIAL.p1, "p2": -TANGENTIAL.p2})
    for wrong in (swapped, negated):
        assert np.max(np.hypot(*(wrong.project(d) - seen).T)) > 5.0


def test_numpy_and_plugin_undistortion_agree_on_the_imaged_pixels():
    # frame.pixel_directions (Koschmieder haze, the image-circle mask) runs the same Newton
    # iteration in float64: the same pixels imaged, the same rays.
    from deckmark.render.frame import pixel_directions

    cam = JEVOIS_AR0135_125DEG
    d_np, imaged = pixel_directions(cam)
    stride = _stride()
    vv, uu = np.mgrid[0:cam.height_px:stride, 0:cam.width_px:stride]
    d, w, seen = plugin_rays(cam, uu.ravel().astype(float), vv.ravel().astype(float))
    sub = imaged[::stride, ::stride].ravel()
    assert np.mean(sub != (w > 0)) < 1e-3     # disagreement only at the rim, float32 against float64
    both = sub & (w > 0)
    gap = np.max(np.abs(d - d_np[::stride, ::stride].reshape(-1, 3)), axis=1)
    xd, yd = (seen[:, 0] - cam.cx) / cam.fx, (seen[:, 1] - cam.cy) / cam.fy
    inner = np.hypot(xd, yd) < fold_image_radius(cam, np.arctan2(yd, xd), 0.99)
    assert np.max(gap[both & inner]) < 1e-6 and np.max(gap[both]) < 1e-4
    x, y, ok = undistort_newton(np.array([0.0, 0.3]), np.array([0.0, -0.2]), cam)
    assert ok.all() and np.allclose(np.stack(cam.distort_normalized(x, y), 1), [[0.0, 0.0], [0.3, -0.2]], atol=1e-12)


def test_pixels_the_lens_does_not_image_get_rays_of_no_length():
    # Their weight is 0 either way; a ray of no length meets nothing, so the path ends there
    # instead of being traced through the scene for nothing (12.6 % of the thesis lens's pixels).
    variant = ensure_variant()
    if variant.startswith("scalar"):
        pytest.skip("one Python call per ray: the JIT variants' rays are what the renderer traces")
    import mitsuba as mi

    cam = JEVOIS_AR0135_125DEG
    film = {"type": "hdrfilm", "width": cam.width_px, "height": cam.height_px, "rfilter": {"type": "box"}}
    sensor = mi.load_dict(sensor_dict(RayModel(cam, np.eye(4)), film=film, sampler={"type": "independent"},
                                      force_plugin=True))
    u, v = film_grid(cam, 4)
    pos = mi.Point2f(((u + 0.5) / cam.width_px).astype(np.float32), ((v + 0.5) / cam.height_px).astype(np.float32))
    ray, wt = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
    maxt, w = np.array(ray.maxt), np.array(wt).reshape(len(u), -1)[:, 0]
    assert 0.05 < np.mean(w == 0) < 0.3
    assert np.all(maxt[w == 0] == 0.0) and np.all(maxt[w > 0] > 1e30)
