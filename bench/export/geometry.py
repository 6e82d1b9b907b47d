"""Image geometry the exports share: a tag's outline in the image, clipping, the pinhole view.

Pixel positions here use deckmark's (OpenCV's) convention, pixel (0, 0)'s centre at (0, 0),
unless a function says otherwise; the image then spans [-0.5, W - 0.5] x [-0.5, H - 0.5].
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from deckmark.camera import CameraModel

EDGE_SAMPLES = 16   # points per tag edge for its outline: a 125-degree lens bows a long edge visibly


def to_camera(T_cam_array: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """Points (N, 3) of the array frame in the camera frame (metres)."""
    p = np.asarray(points_m, float).reshape(-1, 3)
    return p @ T_cam_array[:3, :3].T + T_cam_array[:3, 3]


def imaged(camera: CameraModel, points_cam: np.ndarray) -> np.ndarray:
    """Whether the lens images each camera-frame point at all: in front and inside the fold.

    ``CameraModel.project`` of a point beyond the fold lands back inside the image, on the
    wrong side of the fold; such a position is no image of the point (``CameraModel.fold_radius``).
    """
    p = np.asarray(points_cam, float).reshape(-1, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.hypot(p[:, 0] / p[:, 2], p[:, 1] / p[:, 2])
        return (p[:, 2] > 0) & (r < camera.fold_radius)


def tag_outline(camera: CameraModel, T_cam_array: np.ndarray, corners_m: np.ndarray,
                samples: int = EDGE_SAMPLES) -> np.ndarray:
    """The tag's border square as the lens images it: (M, 2) pixels, in the corners' order.

    Each edge is sampled in the array frame and projected with the distortion, so edges bow as
    they do in the image; points the lens does not image (behind the camera, beyond the fold)
    are left out, which cuts the outline short along the fold by a chord.

    Parameters
    ----------
    camera : CameraModel
    T_cam_array : (4, 4) array
        The array's pose in the camera frame, metres.
    corners_m : (4, 3) array
        The tag's corners on its black/white border, array frame, metres.
    samples : int
        Points per edge.

    Returns
    -------
    numpy.ndarray
        (M, 2) pixel positions, M <= 4 * samples.
    """
    c = np.asarray(corners_m, float)
    t = np.arange(samples)[:, None] / samples
    pts = np.concatenate([c[i] + t * (c[(i + 1) % 4] - c[i]) for i in range(4)])
    pc = to_camera(T_cam_array, pts)
    keep = imaged(camera, pc)
    return camera.project(pc[keep])


def clip_to_rect(poly: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """A polygon (N, 2) clipped to the rectangle [x0, x1] x [y0, y1] (Sutherland-Hodgman).

    Exact for a convex polygon; for a concave one the result may hold zero-width bridges along
    the rectangle's sides, which change neither its area nor its bounding box.
    """
    out = [tuple(p) for p in np.asarray(poly, float)]
    for axis, bound, keep_below in ((0, x0, False), (0, x1, True), (1, y0, False), (1, y1, True)):
        if not out:
            break
        src, out = out, []
        for k, cur in enumerate(src):
            prev = src[k - 1]
            cur_in = cur[axis] <= bound if keep_below else cur[axis] >= bound
            prev_in = prev[axis] <= bound if keep_below else prev[axis] >= bound
            if cur_in != prev_in:
                s = (bound - prev[axis]) / (cur[axis] - prev[axis])
                cross = (prev[0] + s * (cur[0] - prev[0]), prev[1] + s * (cur[1] - prev[1]))
                out.append((bound, cross[1]) if axis == 0 else (cross[0], bound))
            if cur_in:
                out.append(cur)
    return np.array(out, float).reshape(-1, 2)


def polygon_area(poly: np.ndarray) -> float:
    """Area of a simple polygon (N, 2) by the shoelace formula, square pixels."""
    p = np.asarray(poly, float)
    if len(p) < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)


def square_samples(center_m: np.ndarray, half_m: float, n: int) -> np.ndarray:
    """(n * n, 3) points at the centres of an n x n grid over a square of the array plane.

    The grid ``render/groundtruth.py`` measures a tag's visible fraction on (its ``GRID`` points
    over the tag's total size), so a fraction counted here compares with the truth's.
    """
    g = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    X, Y = np.meshgrid(g * half_m, g * half_m)
    c = np.asarray(center_m, float)
    return np.stack([c[0] + X.ravel(), c[1] + Y.ravel(), np.full(X.size, c[2])], axis=1)


def in_image_fraction(camera: CameraModel, T_cam_array: np.ndarray, points_m: np.ndarray) -> float:
    """Share of array-frame points the lens images inside the image (hidden or not)."""
    pc = to_camera(T_cam_array, points_m)
    ok = imaged(camera, pc)
    ok[ok] &= camera.in_image(camera.project(pc[ok]))
    return float(ok.mean())


# -- the pinhole view ----------------------------------------------------------------------

def pinhole_K(camera: CameraModel, scale: float = 1.0) -> np.ndarray:
    """The pinhole intrinsics an undistorted image is given: the camera's K with both focal
    lengths times ``scale`` and the same principal point (pixels, OpenCV's convention)."""
    K = camera.K.copy()
    K[0, 0] *= scale
    K[1, 1] *= scale
    return K


@lru_cache(maxsize=8)
def _undistort_maps(camera: CameraModel, scale: float) -> tuple[np.ndarray, np.ndarray]:
    import cv2

    K = pinhole_K(camera, scale)
    size = (camera.width_px, camera.height_px)
    map_x, map_y = cv2.initUndistortRectifyMap(camera.K, camera.dist, None, K, size, cv2.CV_32FC1)
    # A pinhole pixel whose ray lies beyond the fold has no image in the distorted frame (the
    # polynomial would fetch a pixel from the wrong side): it stays black, as the renderer
    # leaves the distorted image's pixels beyond the fold.
    vv, uu = np.mgrid[0:camera.height_px, 0:camera.width_px]
    r = np.hypot((uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1])
    beyond = r >= camera.fold_radius
    map_x[beyond] = -1e6
    map_y[beyond] = -1e6
    return map_x, map_y


def undistort_image(image: np.ndarray, camera: CameraModel, scale: float = 1.0) -> np.ndarray:
    """The image as a pinhole camera with :func:`pinhole_K` would see it, same size.

    OpenCV's ``initUndistortRectifyMap`` (the Brown-Conrady model the renderer traces) and a
    bilinear ``remap``; pinhole pixels outside the distorted image, or beyond the lens's fold,
    are black (0).
    """
    import cv2

    map_x, map_y = _undistort_maps(camera, float(scale))
    return cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def undistort_points(camera: CameraModel, pixels: np.ndarray, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Distorted pixel positions (N, 2) moved into the pinhole image of :func:`pinhole_K`.

    Inverted by the renderer's own Newton iteration (``render.camera_sensor.undistort_newton``),
    held inside the fold.

    Returns
    -------
    pixels : numpy.ndarray
        (N, 2) pinhole positions (NaN where no ray inside the fold maps to the position).
    valid : numpy.ndarray
        (N,) bool.
    """
    from deckmark.render.camera_sensor import undistort_newton

    uv = np.asarray(pixels, float).reshape(-1, 2)
    xd, yd = (uv[:, 0] - camera.cx) / camera.fx, (uv[:, 1] - camera.cy) / camera.fy
    if camera.has_distortion:
        x, y, valid = undistort_newton(xd, yd, camera)
        valid = np.asarray(valid, bool) & np.isfinite(x) & np.isfinite(y)
    else:
        x, y, valid = xd, yd, np.isfinite(xd) & np.isfinite(yd)
    K = pinhole_K(camera, scale)
    out = np.stack([K[0, 0] * x + K[0, 2], K[1, 1] * y + K[1, 2]], axis=1)
    out[~valid] = np.nan
    return out, valid
