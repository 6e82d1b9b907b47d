"""Rasters of a whole array: textures for the renderer and pixels for print and tests.

Pixel convention is OpenCV's: pixel (0, 0) is the centre of the top-left pixel, so pixel
``(u, v)`` covers ``[u - 0.5, u + 0.5) x [v - 0.5, v + 0.5)``. Each pixel takes the value of
the cell under its centre, so where every cell edge falls on a pixel edge (``array_texture``)
the raster is exact to the cells.

libapriltag reports corners with pixel (0, 0)'s centre at (0.5, 0.5) (AprilRobotics/apriltag
issue 121; measured in ``tests/test_markers_detect.py``): subtract 0.5 from its corners before
comparing them with corners mapped through the matrix returned here.
"""

from __future__ import annotations

import math

import numpy as np

from deckmark.errors import DeckmarkError

from .draw import EMPTY, tag_cells
from .spec import ArraySpec

_ALIGN_TOL_PX = 1e-6


def _window(spec: ArraySpec, window_m) -> tuple[float, float, float, float]:
    if window_m is None:
        return (-spec.width_m / 2, -spec.height_m / 2, spec.width_m / 2, spec.height_m / 2)
    x0, y0, x1, y1 = (float(v) for v in window_m)
    if not (x1 > x0 and y1 > y0):
        raise DeckmarkError(f"expected a window (x0, y0, x1, y1) with x1 > x0 and y1 > y0, got {window_m!r}",
                            field="window_m")
    return (x0, y0, x1, y1)


def pixel_to_array_matrix(px_per_m: float, origin_m: tuple[float, float]) -> np.ndarray:
    """3x3 ``A`` with ``[x_m, y_m, 1] = A @ [u, v, 1]`` for a raster whose top-left pixel edge is ``origin_m``."""
    s = 1.0 / px_per_m
    return np.array([[s, 0.0, origin_m[0] + 0.5 * s],
                     [0.0, s, origin_m[1] + 0.5 * s],
                     [0.0, 0.0, 1.0]])


def array_to_pixels(A: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """(N, 2) pixel coordinates (OpenCV convention) of array-frame points (N, 2 or 3) under ``A``."""
    pts = np.asarray(points_m, dtype=float)[..., :2]
    h = np.concatenate([pts, np.ones(pts.shape[:-1] + (1,))], axis=-1)
    uv = h @ np.linalg.inv(A).T
    return uv[..., :2] / uv[..., 2:3]


def board_black_rects(spec: ArraySpec) -> list[tuple[float, float, float, float]]:
    """(x0, y0, x1, y1) of the black chessboard squares of a ChArUco spec, array frame, metres."""
    b = spec.board
    if not b or b.get("type") != "charuco":
        return []
    ox, oy = b["chessboard_origin_m"]
    sq = b["square_length_m"]
    return [(ox + c * sq, oy + r * sq, ox + (c + 1) * sq, oy + (r + 1) * sq) for c, r in b["black_squares"]]


def _cells_index(centres: np.ndarray, start: float, cell: float, n: int):
    """Indices of pixel centres that fall in ``[start, start + n*cell)`` and the cell each falls in."""
    k = np.floor((centres - start) / cell).astype(np.int64)
    hit = np.flatnonzero((k >= 0) & (k < n))
    return hit, k[hit]


def _point_raster(spec: ArraySpec, xs: np.ndarray, ys: np.ndarray, fill_empty: int, outside: int) -> np.ndarray:
    """Each pixel the value of the cell under the point (xs[col], ys[row]), array frame."""
    img = np.full((len(ys), len(xs)), outside, dtype=np.uint8)
    ax, ay = spec.width_m / 2, spec.height_m / 2
    ci = np.flatnonzero((xs >= -ax) & (xs < ax))
    ri = np.flatnonzero((ys >= -ay) & (ys < ay))
    if len(ci) and len(ri):
        img[ri[0]:ri[-1] + 1, ci[0]:ci[-1] + 1] = 255 if spec.background == "white" else fill_empty
    for bx0, by0, bx1, by1 in board_black_rects(spec):
        c = np.flatnonzero((xs >= bx0) & (xs < bx1))
        r = np.flatnonzero((ys >= by0) & (ys < by1))
        if len(c) and len(r):
            img[r[0]:r[-1] + 1, c[0]:c[-1] + 1] = 0
    for t in sorted(spec.tags, key=lambda t: t.level):
        cells = tag_cells(t.family, t.id)
        n = cells.shape[0]
        tx0, ty0, _, _ = t.extent_m
        cell = t.total_size_m / n
        cols, kc = _cells_index(xs, tx0, cell, n)
        rows, kr = _cells_index(ys, ty0, cell, n)
        if not len(cols) or not len(rows):
            continue
        sub = cells[np.ix_(kr, kc)]
        block = img[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
        painted = sub != EMPTY
        block[painted] = np.where(sub[painted] == 0, 0, 255).astype(np.uint8)
    return img


def rasterize(spec: ArraySpec, px_per_m: float, *, window_m=None, fill_empty: int = 255,
              outside: int = 255, samples: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The array (or a window of it) as a uint8 raster, each pixel the cell under its centre.

    Parameters
    ----------
    spec : ArraySpec
    px_per_m : float
        Pixels per metre.
    window_m : (x0, y0, x1, y1), optional
        The part of the array frame to draw, metres; default the whole array. Parts outside the
        array are ``outside`` (e.g. a white table around a face-on test image).
    fill_empty : int
        Grey value inside the array where nothing is printed (the innermost hole).
    outside : int
        Grey value outside the array.
    samples : int
        Point samples per pixel along each axis, averaged (1: the cell under the pixel centre;
        more: the pixel's mean over its footprint, for cells smaller than a pixel).

    Returns
    -------
    image : numpy.ndarray
        uint8 (H, W).
    A : numpy.ndarray
        3x3, ``[x_m, y_m, 1] = A @ [u, v, 1]`` (OpenCV pixel convention).
    """
    if not (isinstance(px_per_m, (int, float)) and math.isfinite(px_per_m) and px_per_m > 0):
        raise DeckmarkError(f"expected a positive number of pixels per metre, got {px_per_m!r}",
                            field="px_per_m")
    if isinstance(samples, bool) or int(samples) != samples or not 1 <= samples <= 16:
        raise DeckmarkError(f"expected 1 to 16 samples per pixel and axis, got {samples!r}", field="samples")
    x0, y0, x1, y1 = _window(spec, window_m)
    w = int(math.ceil((x1 - x0) * px_per_m - _ALIGN_TOL_PX))
    h = int(math.ceil((y1 - y0) * px_per_m - _ALIGN_TOL_PX))
    if w * h > 400_000_000:
        raise DeckmarkError(f"a {w} x {h} pixel raster is too large; lower the resolution or draw a window",
                            field="px_per_m")
    k = int(samples)
    if k == 1:
        img = _point_raster(spec, x0 + (np.arange(w) + 0.5) / px_per_m, y0 + (np.arange(h) + 0.5) / px_per_m,
                            fill_empty, outside)
    else:
        acc = np.zeros((h, w), dtype=np.uint32)
        offsets = (np.arange(k) + 0.5) / k
        for oy in offsets:
            ys = y0 + (np.arange(h) + oy) / px_per_m
            for ox in offsets:
                acc += _point_raster(spec, x0 + (np.arange(w) + ox) / px_per_m, ys, fill_empty, outside)
        img = ((acc + (k * k) // 2) // (k * k)).astype(np.uint8)
    return img, pixel_to_array_matrix(px_per_m, (x0, y0))


def finest_cell_m(spec: ArraySpec) -> float:
    """The smallest cell of any tag in the array, metres."""
    return min(t.total_size_m / tag_cells(t.family, t.id).shape[0] for t in spec.tags)


def _edges_m(spec: ArraySpec) -> list[float]:
    edges = [spec.width_m, spec.height_m]
    for t in spec.tags:
        x0, y0, x1, y1 = t.extent_m
        edges += [x0 + spec.width_m / 2, y0 + spec.height_m / 2]
    for x0, y0, _, _ in board_black_rects(spec):
        edges += [x0 + spec.width_m / 2, y0 + spec.height_m / 2]
    return edges


def array_texture(spec: ArraySpec, px_per_cell: int, *, fill_empty: int = 255) -> tuple[np.ndarray, np.ndarray]:
    """A raster of the whole array exact to every cell edge.

    Parameters
    ----------
    spec : ArraySpec
    px_per_cell : int
        Pixels across one cell of the finest tag (the innermost level of a recursive array);
        coarser tags get a whole multiple of it.
    fill_empty : int
        Grey value where nothing is printed.

    Returns
    -------
    texture : numpy.ndarray
        uint8 (H, W).
    A : numpy.ndarray
        3x3 with ``[x_m, y_m, 1]^T = A @ [u, v, 1]^T`` from texture pixels (OpenCV convention,
        pixel (0, 0) is the centre of the top-left pixel) to the array frame in metres.

    Raises
    ------
    DeckmarkError
        If some tag edge or square does not fall on a pixel edge at this resolution (boards whose
        squares are not a whole number of marker cells): use :func:`array_texture_at`.
    """
    if isinstance(px_per_cell, bool) or int(px_per_cell) != px_per_cell or px_per_cell < 1:
        raise DeckmarkError(f"expected a whole number of pixels per cell >= 1, got {px_per_cell!r}",
                            field="px_per_cell")
    px_per_m = int(px_per_cell) / finest_cell_m(spec)
    for e in _edges_m(spec):
        if abs(e * px_per_m - round(e * px_per_m)) > 1e-6 * max(1.0, abs(e * px_per_m)):
            raise DeckmarkError(f"array {spec.name!r}: an edge at {e:.9g} m from the array's corner does not fall "
                                f"on a cell edge of the finest tag ({finest_cell_m(spec):.9g} m); use "
                                "array_texture_at(spec, px_per_m) for boards whose cells are not uniform",
                                source=spec.name, field="px_per_cell")
    return rasterize(spec, px_per_m, fill_empty=fill_empty)


def array_texture_at(spec: ArraySpec, px_per_m: float, *, fill_empty: int = 255,
                     samples: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A raster of the whole array at ``px_per_m`` pixels per metre (cells need not be uniform).

    Each pixel takes the value of the cell under its centre, or with ``samples`` > 1 the mean of
    ``samples**2`` points spread over its footprint (grey where a pixel straddles cell edges,
    so cells finer than a pixel average out instead of aliasing). ``A`` is as for
    :func:`array_texture`.
    """
    return rasterize(spec, px_per_m, fill_empty=fill_empty, samples=samples)
