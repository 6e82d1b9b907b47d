"""Corner refinement shared by every detector: corners re-fitted from sub-pixel border edges.

``corner_refinement="edges"`` in a :class:`~deckmark.bench.detect.config.DetectorConfig`
runs :func:`refine_detection` on each detection after the detector itself.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from .interface import TAG_COORDS_APRILTAG, Detection, homography_from_corners


def refine_detection(image: np.ndarray, det: Detection, width_at_border: int,
                     tag_coords: np.ndarray = TAG_COORDS_APRILTAG, camera: Any = None) -> Detection:
    """``det`` with corners from :func:`refine_corners_edges` (unchanged if the refinement fails)."""
    new = refine_corners_edges(image, det.corners_px, det.side_px / max(1, width_at_border), camera=camera)
    if new is None:
        return det
    H = homography_from_corners(new, tag_coords)
    centre = H @ np.array([0.0, 0.0, 1.0])
    return Detection(det.family, det.id, det.hamming, det.decision_margin, new, centre[:2] / centre[2], H)


def refine_corners_edges(image: np.ndarray, corners_px: np.ndarray, cell_px: float, *, camera: Any = None,
                         iterations: int = 2, samples_per_edge: int = 24) -> np.ndarray | None:
    """Corners re-estimated from the four border edges located to sub-pixel precision.

    Along each side of the quad, the image is sampled across the edge (bilinear, every 0.1
    px over +-0.45 of a cell, so the profile stays inside the border ring and its neighbour);
    the edge sits where the step of the same area as the normalized profile would be (an
    area-preserving blur such as a pixel's box filter leaves that unbiased, unlike the
    gradient-weighted search of libapriltag's ``refine_edges`` or a level crossing); a line
    is fitted through those points (total least squares) and neighbouring lines intersected.

    Parameters
    ----------
    image : ndarray (H, W) uint8
    corners_px : ndarray (4, 2)
        Corners in order around the quad (either winding), OpenCV pixel convention.
    cell_px : float
        Approximate side of one cell of the tag in the image, pixels (limits the profile).
    camera : CameraModel, optional
        With lens distortion the sides of a tag are curves in the image: given the camera,
        the edge points are undistorted before the lines are fitted and the corners distorted
        back (without it, barrel distortion biases the corners outwards).

    Returns
    -------
    ndarray (4, 2) or None
        None if an edge could not be located (the caller keeps its corners).
    """
    img = np.asarray(image, dtype=np.float32)
    c = np.asarray(corners_px, dtype=float).reshape(4, 2).copy()
    half = max(0.6, min(4.0, 0.45 * float(cell_px)))
    steps = np.arange(-half, half + 1e-9, 0.1)
    h, w = img.shape
    for _ in range(iterations):
        lines = []
        for i in range(4):
            a, b = c[i], c[(i + 1) % 4]
            ab = b - a
            length = float(np.hypot(*ab))
            if length < 4.0:
                return None
            t = ab / length
            n = np.array([-t[1], t[0]])
            alphas = np.linspace(0.15, 0.85, samples_per_edge)
            base = a[None, :] + alphas[:, None] * ab[None, :]
            pts = base[:, None, :] + steps[None, :, None] * n[None, None, :]
            if pts[..., 0].min() < 0 or pts[..., 1].min() < 0 or pts[..., 0].max() > w - 1 or pts[..., 1].max() > h - 1:
                return None
            mx = pts[..., 0].astype(np.float32)
            my = pts[..., 1].astype(np.float32)
            prof = _remap(img, mx, my)
            k = max(2, len(steps) // 8)
            lo_end, hi_end = prof[:, :k].mean(axis=1), prof[:, -k:].mean(axis=1)
            contrast = np.abs(hi_end - lo_end)
            # Edge offset from the area under the normalized profile: a box-filtered (or any
            # area-preserving) blur of a step keeps that area, so the estimate is unbiased
            # where a level crossing of interpolated samples is not.
            s = np.sign(hi_end - lo_end)
            wgt = (prof - lo_end[:, None]) / np.where(contrast > 0, hi_end - lo_end, 1.0)[:, None]
            area = np.sum(0.5 * (wgt[:, 1:] + wgt[:, :-1]) * np.diff(steps)[None, :], axis=1)
            off = steps[-1] - area
            good = (contrast >= 10.0) & (np.abs(off) < half) & (s != 0)
            edge_pts = [base[j] + off[j] * n for j in np.nonzero(good)[0]]
            if len(edge_pts) < 4:
                return None
            e = np.asarray(edge_pts)
            if camera is not None:
                e = camera.undistort_to_pixels(e)
            centre = e.mean(axis=0)
            _, _, vt = np.linalg.svd(e - centre)
            lines.append((centre, vt[0]))
        new = np.empty_like(c)
        for i in range(4):
            (p1, d1), (p2, d2) = lines[(i - 1) % 4], lines[i]
            M = np.column_stack([d1, -d2])
            if abs(np.linalg.det(M)) < 1e-6:
                return None
            s_ = np.linalg.solve(M, p2 - p1)
            new[i] = p1 + s_[0] * d1
        if camera is not None:
            xd, yd = camera.distort_normalized((new[:, 0] - camera.cx) / camera.fx, (new[:, 1] - camera.cy) / camera.fy)
            new = np.column_stack([camera.fx * xd + camera.cx, camera.fy * yd + camera.cy])
        if np.max(np.linalg.norm(new - c, axis=1)) > max(2.0, cell_px):
            return None
        c = new
    return c


def _remap(img: np.ndarray, mx: np.ndarray, my: np.ndarray) -> np.ndarray:
    return cv2.remap(img, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
