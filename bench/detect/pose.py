"""Tag and array pose from detections, the camera model and the array spec; the camera mount.

Every solve works on undistorted corners (the camera's Brown-Conrady model inverted, as the
thesis's JeVois pipeline undistorted before its pose solve) with the pinhole K; reprojection
errors are measured the other way, through the full camera model against the detected
(distorted) corners, in pixels.

Per tag
    ``"apriltag"``: libapriltag's own estimate (homography start, orthogonal iteration, and
    the second local minimum it searches for); ``"ippe_square"``: OpenCV's
    ``solvePnPGeneric(SOLVEPNP_IPPE_SQUARE)``. Both give the two solutions of the planar
    ambiguity, best first.

Per array (:func:`estimate_array_pose`)
    ``"largest_tag"``: the thesis's rule (section 4.1.2: "the pose of the largest visible
    marker in the array"), the tag pose carried to the array frame through the spec;
    ``"joint"``: every detected corner of every tag of the array with its 3D position in the
    array frame, IPPE on the plane, both solutions refined by Levenberg-Marquardt;
    ``"joint_tracked"``: the same, with the previous frame's pose to pick between the two
    solutions (and as a third start) so the mirror solution does not flip in.

Frames: ``T_a_b`` takes points in b to a (``deckmark.frames``). Tag frame x right, y down, z
into the tag; array frame likewise (``deckmark.markers.spec``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Iterable, Sequence

import cv2
import numpy as np

from deckmark.camera import CameraModel
from deckmark.errors import DeckmarkError
from deckmark.frames import euler321_to_matrix, invert_T, make_T, rotation_angle_rad, transform_points

from .apriltag import tag_pose_orthogonal_iteration
from .aruco import ARUCO_PREFIX
from .interface import TAG_COORDS_APRILTAG, TAG_COORDS_ARUCO, Detection

TAG_METHODS = ("apriltag", "ippe_square")
ARRAY_METHODS = ("largest_tag", "joint", "joint_tracked")

# The thesis's camera mount, eq. 4.6-4.7 (Nicholson 2022, section 4.1.2): r_c/v in the FRD
# vehicle frame, and Phi_c/v = [phi, theta, psi] = [pi/4, 0, pi/2], 3-2-1 intrinsic from the
# vehicle to the camera. The text (section 5.1) says the camera looks 45 degrees down from the
# vehicle's long axis, which this reproduces (tests/test_detect_pose.py).
THESIS_R_C_V_M = (0.0938, 0.0, 0.0883)
THESIS_PHI_C_V_RAD = (math.pi / 4, 0.0, math.pi / 2)  # roll, pitch, yaw


def T_vehicle_cam_thesis() -> np.ndarray:
    """T_vehicle_cam of the thesis's JeVois mount (eq. 4.6-4.7): camera frame (OpenCV) to FRD vehicle."""
    roll, pitch, yaw = THESIS_PHI_C_V_RAD
    return make_T(euler321_to_matrix(yaw, pitch, roll), THESIS_R_C_V_M)


def T_deck_array_top_to_bow(offset_m: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """T_deck_array of an array lying face up with its printed top edge towards the bow.

    Array x (right as viewed) is the deck's y (starboard), array y (down the print) points
    aft, both z down; ``offset_m`` is the array centre in the deck frame.
    """
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return make_T(R, offset_m)


def deck_pose_in_vehicle(T_cam_array: np.ndarray, *, T_vehicle_cam: np.ndarray | None = None,
                         T_deck_array: np.ndarray | None = None) -> np.ndarray:
    """T_vehicle_deck from an array pose: through the camera mount and the array's place on the deck.

    Defaults: the thesis's mount and :func:`T_deck_array_top_to_bow` at the deck origin.
    """
    T_vc = T_vehicle_cam_thesis() if T_vehicle_cam is None else np.asarray(T_vehicle_cam, float)
    T_da = T_deck_array_top_to_bow() if T_deck_array is None else np.asarray(T_deck_array, float)
    return T_vc @ np.asarray(T_cam_array, float) @ invert_T(T_da)


# -- helpers -------------------------------------------------------------------------------

def is_aruco_family(family: str) -> bool:
    return family.startswith(ARUCO_PREFIX)


# corners of a tag of side 1 in its own frame (x right, y down), in each detector's order
_APRILTAG_ORDER = TAG_COORDS_APRILTAG / 2
_ARUCO_ORDER = TAG_COORDS_ARUCO / 2
# ArUco's order (TL, TR, BR, BL) to libapriltag's (BL, BR, TR, TL)
_ARUCO_TO_APRILTAG = [3, 2, 1, 0]


def tag_object_points(family: str, size_m: float) -> np.ndarray:
    """(4, 3) corners of a tag of border side ``size_m`` in its own frame, in its detector's order."""
    unit = _ARUCO_ORDER if is_aruco_family(family) else _APRILTAG_ORDER
    return np.column_stack([unit * float(size_m), np.zeros(4)])


def _rvec_tvec_to_T(rvec, tvec) -> np.ndarray:
    R, _ = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))
    return make_T(R, np.asarray(tvec, float).reshape(3))


def _T_to_rvec_tvec(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rvec, _ = cv2.Rodrigues(np.asarray(T, float)[:3, :3])
    return rvec.reshape(3, 1), np.asarray(T, float)[:3, 3].reshape(3, 1).copy()


def reprojection_error_px(T_cam_obj: np.ndarray, object_points: np.ndarray, image_points_px: np.ndarray,
                          camera: CameraModel) -> float:
    """RMS distance (pixels) between detected corners and the object points projected through the camera."""
    proj = camera.project(transform_points(T_cam_obj, object_points))
    d = proj - np.asarray(image_points_px, float).reshape(-1, 2)
    if not np.all(np.isfinite(d)):
        return float("inf")
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def _fit_rigid(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """T with dst = T(src) in the least-squares sense (Kabsch), for 3 or more points."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    U, _, Vt = np.linalg.svd((src - cs).T @ (dst - cd))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return make_T(R, cd - R @ cs)


def _check_camera(camera) -> CameraModel:
    if not isinstance(camera, CameraModel):
        raise DeckmarkError(f"expected a CameraModel (deckmark.camera.load_camera), got {type(camera).__name__}",
                            source="camera")
    return camera


# -- per tag -------------------------------------------------------------------------------

@dataclass
class PoseSolution:
    """One solution of a pose solve.

    ``T`` is T_cam_obj; ``reproj_err_px`` the RMS reprojection error through the camera model;
    ``object_err`` libapriltag's object-space error (NaN for OpenCV solves).
    """

    T: np.ndarray
    reproj_err_px: float
    object_err: float = float("nan")


@dataclass
class TagPose:
    """A tag's pose, both solutions of the planar ambiguity, best (lowest reprojection error) first."""

    family: str
    id: int
    method: str
    size_m: float
    solutions: list[PoseSolution]
    ambiguous: bool

    @property
    def T_cam_tag(self) -> np.ndarray:
        return self.solutions[0].T

    @property
    def reproj_err_px(self) -> float:
        return self.solutions[0].reproj_err_px

    @property
    def alternative(self) -> PoseSolution | None:
        return self.solutions[1] if len(self.solutions) > 1 else None


def estimate_tag_pose(detection: Detection, size_m: float, camera: CameraModel, *, method: str = "ippe_square",
                      ambiguity_px: float = 0.5, apriltag_iterations: int = 50) -> TagPose:
    """Pose of one tag (T_cam_tag; tag frame x right, y down, z into the tag).

    Parameters
    ----------
    detection : Detection
    size_m : float
        The tag's side at the black/white border (AprilTag's tag size; ArUco's marker length).
    camera : CameraModel
    method : {"ippe_square", "apriltag"}
    ambiguity_px : float
        The pose is flagged ambiguous when the second solution reprojects within this RMS
        error (pixels): the corners cannot tell the two apart.
    """
    camera = _check_camera(camera)
    if method not in TAG_METHODS:
        raise DeckmarkError(f"unknown tag pose method {method!r}; expected one of {', '.join(TAG_METHODS)}",
                            source="pose", field="method")
    if not (isinstance(size_m, (int, float)) and math.isfinite(size_m) and size_m > 0):
        raise DeckmarkError(f"expected a positive tag size in metres, got {size_m!r}", source="pose", field="size_m")
    corners = np.asarray(detection.corners_px, float).reshape(4, 2)
    und = camera.undistort_to_pixels(corners)
    obj = tag_object_points(detection.family, size_m)
    if is_aruco_family(detection.family):
        # both solvers take libapriltag's order; the tag frame is the same
        order = _ARUCO_TO_APRILTAG
        und_a, obj_a = und[order], obj[order]
    else:
        und_a, obj_a = und, obj
    solutions: list[PoseSolution] = []
    if method == "apriltag":
        for R, t, err in tag_pose_orthogonal_iteration(und_a, size_m, camera.fx, camera.fy, camera.cx, camera.cy,
                                                       n_iters=apriltag_iterations):
            T = make_T(R, t)
            solutions.append(PoseSolution(T, reprojection_error_px(T, obj, corners, camera), err))
    else:
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj_a.astype(np.float64), und_a.astype(np.float64), camera.K,
                                                 None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        for i in range(n):
            T = _rvec_tvec_to_T(rvecs[i], tvecs[i])
            solutions.append(PoseSolution(T, reprojection_error_px(T, obj, corners, camera)))
    solutions = [s for s in solutions if np.all(np.isfinite(s.T)) and s.T[2, 3] > 0]
    if not solutions:
        raise DeckmarkError(f"no pose solution in front of the camera for {detection.family}:{detection.id}",
                            source="pose", field="corners_px")
    solutions.sort(key=lambda s: s.reproj_err_px)
    ambiguous = len(solutions) > 1 and solutions[1].reproj_err_px <= ambiguity_px
    return TagPose(detection.family, int(detection.id), method, float(size_m), solutions, bool(ambiguous))


# -- per array -----------------------------------------------------------------------------

@dataclass
class ArrayPose:
    """The array's pose in the camera frame.

    Attributes
    ----------
    T_cam_array : ndarray (4, 4)
    method : str
    tags_used : list of (family, id)
    reproj_err_px : float
        RMS over the corners used, through the camera model.
    ambiguous : bool
        The alternative solution reprojects within ``ambiguity_px``.
    T_alt : ndarray (4, 4) or None
        The other solution of the planar ambiguity, if one was found.
    alt_reproj_err_px : float
    n_points : int
        Corners in the solve.
    """

    T_cam_array: np.ndarray
    method: str
    tags_used: list[tuple[str, int]]
    reproj_err_px: float
    ambiguous: bool
    T_alt: np.ndarray | None = None
    alt_reproj_err_px: float = float("nan")
    n_points: int = 0
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"T_cam_array": self.T_cam_array.tolist(), "method": self.method,
                "tags_used": [[f, int(i)] for f, i in self.tags_used], "reproj_err_px": self.reproj_err_px,
                "ambiguous": self.ambiguous, "T_alt": None if self.T_alt is None else self.T_alt.tolist(),
                "alt_reproj_err_px": self.alt_reproj_err_px, "n_points": self.n_points}


def match_detections(detections: Iterable[Detection], spec) -> list[tuple[Detection, object]]:
    """Pairs (detection, TagPlacement) of the spec's tags found; the largest detection per tag."""
    by_key = {(t.family, int(t.id)): t for t in spec.tags}
    best: dict[tuple[str, int], Detection] = {}
    for d in detections:
        key = (d.family, int(d.id))
        if key in by_key and (key not in best or d.area_px2 > best[key].area_px2):
            best[key] = d
    return [(best[k], by_key[k]) for k in by_key if k in best]


def _refine(T0: np.ndarray, obj: np.ndarray, und: np.ndarray, K: np.ndarray, weights: np.ndarray | None = None,
            iterations: int = 30) -> np.ndarray:
    """Levenberg-Marquardt on the (weighted) reprojection error of undistorted points (pinhole K)."""
    rvec, tvec = _T_to_rvec_tvec(T0)
    x = np.concatenate([rvec.ravel(), tvec.ravel()])
    w = np.ones(len(obj)) if weights is None else np.asarray(weights, float)
    sw = np.repeat(np.sqrt(w), 2)
    obs = np.asarray(und, float).reshape(-1)

    def residual(x):
        proj, jac = cv2.projectPoints(obj, x[:3].reshape(3, 1), x[3:].reshape(3, 1), K, None)
        return sw * (proj.reshape(-1) - obs), sw[:, None] * jac[:, :6]

    r, J = residual(x)
    cost = float(r @ r)
    lam = 1e-3
    for _ in range(iterations):
        JtJ, g = J.T @ J, J.T @ r
        step = np.linalg.solve(JtJ + lam * np.diag(np.diag(JtJ) + 1e-12), -g)
        r_new, J_new = residual(x + step)
        cost_new = float(r_new @ r_new)
        if cost_new < cost:
            x, r, J = x + step, r_new, J_new
            lam = max(lam / 10, 1e-9)
            if cost - cost_new < 1e-14 * max(cost, 1e-30):
                break
            cost = cost_new
        else:
            lam *= 10
            if lam > 1e8:
                break
    return _rvec_tvec_to_T(x[:3], x[3:])


def estimate_array_pose(detections: Iterable[Detection], spec, camera: CameraModel, method: str = "joint",
                        previous: np.ndarray | "ArrayPose" | None = None, *, tag_method: str = "apriltag",
                        ambiguity_px: float = 0.5, track_tolerance_px: float = 1.0,
                        weighted: bool = True, outlier_px: float = 2.0) -> ArrayPose | None:
    """Pose of the array (T_cam_array) from the detections of its tags; None if none was found.

    Parameters
    ----------
    detections : iterable of Detection
        Detections of one frame (a FrameDetections works); those not in the spec are ignored.
    spec : ArraySpec
        The array (``deckmark.markers.spec.load_array_spec``): each tag's corners in metres.
    camera : CameraModel
    method : {"joint", "largest_tag", "joint_tracked"}
    previous : ndarray (4, 4) or ArrayPose, optional
        Last frame's T_cam_array, for ``joint_tracked`` (without it, that method is ``joint``).
    tag_method : {"apriltag", "ippe_square"}
        The tag pose used by ``largest_tag`` (the thesis ran AprilTag's own).
    ambiguity_px : float
        Flag the pose ambiguous when the other solution reprojects within this RMS error.
    track_tolerance_px : float
        ``joint_tracked`` keeps the candidate closest in rotation to ``previous`` among those
        whose reprojection error is within this of the best.
    weighted : bool
        ``joint``: weight each tag's corners by its side in pixels squared (a small tag's
        corners are noisier); False gives every corner the same weight.
    outlier_px : float
        ``joint``: a tag with a corner farther than this from where the consensus pose puts
        it is left out (see ``ArrayPose.extra['outlier_tags']``).
    """
    camera = _check_camera(camera)
    if method not in ARRAY_METHODS:
        raise DeckmarkError(f"unknown array pose method {method!r}; expected one of {', '.join(ARRAY_METHODS)}",
                            source="pose", field="method")
    pairs = match_detections(detections, spec)
    if not pairs:
        return None
    if method == "largest_tag":
        det, place = max(pairs, key=lambda p: p[0].area_px2)
        tp = estimate_tag_pose(det, place.size_at_border_m, camera, method=tag_method, ambiguity_px=ambiguity_px)
        T_tag_array = invert_T(_fit_rigid(tag_object_points(place.family, place.size_at_border_m),
                                          np.asarray(place.corners_m, float)))
        sols = [s.T @ T_tag_array for s in tp.solutions]
        alt = tp.alternative
        return ArrayPose(sols[0], method, [(det.family, int(det.id))], tp.reproj_err_px, tp.ambiguous,
                         sols[1] if alt is not None else None, alt.reproj_err_px if alt is not None else float("nan"),
                         4, {"tag_method": tag_method})
    prev_T = previous.T_cam_array if isinstance(previous, ArrayPose) else previous
    prev_T = None if (method != "joint_tracked" or prev_T is None) else np.asarray(prev_T, float)
    inliers = _consensus(pairs, camera, outlier_px) if len(pairs) > 1 else pairs
    distinct, n_points = _joint_candidates(inliers, camera, weighted, prev_T)
    if not distinct:
        return None
    best_err, best_T = distinct[0]
    if prev_T is not None:
        prev_R = prev_T[:3, :3]
        ok = [c for c in distinct if c[0] <= best_err + track_tolerance_px]
        best_err, best_T = min(ok, key=lambda c: rotation_angle_rad(c[1][:3, :3].T @ prev_R))
    others = [c for c in distinct if c[1] is not best_T]
    alt_err, alt_T = (others[0] if others else (float("nan"), None))
    ambiguous = alt_T is not None and alt_err <= ambiguity_px
    dropped = [(d.family, int(d.id)) for d, _ in pairs if all(d is not e for e, _ in inliers)]
    return ArrayPose(best_T, method, [(d.family, int(d.id)) for d, _ in inliers], best_err, bool(ambiguous), alt_T,
                     alt_err, n_points, {"outlier_tags": dropped})


def _points(pairs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    obj = np.concatenate([np.asarray(p.corners_m, float).reshape(4, 3) for _, p in pairs])
    raw = np.concatenate([np.asarray(d.corners_px, float).reshape(4, 2) for d, _ in pairs])
    side = np.repeat([d.side_px for d, _ in pairs], 4)
    return obj, raw, side


def _joint_candidates(pairs, camera: CameraModel, weighted: bool, prev_T: np.ndarray | None):
    """Refined solutions (reprojection error px, T_cam_array), best first, distinct by 1 degree."""
    obj, raw, side = _points(pairs)
    # Corner errors grow as tags shrink (fewer edge pixels, and the detector's own bias does
    # not shrink with the tag): weight each tag's corners by its side squared, so small tags
    # refine the pose without pulling it off the large ones.
    weights = side ** 2 / np.max(side) ** 2 if weighted else None
    und = camera.undistort_to_pixels(raw)
    K = camera.K
    n, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, und, K, None, flags=cv2.SOLVEPNP_IPPE)
    starts = [_rvec_tvec_to_T(rvecs[i], tvecs[i]) for i in range(n)]
    if prev_T is not None:
        starts.append(prev_T)
    cands = []
    for T0 in starts:
        try:
            T = _refine(T0, obj, und, K, weights)
        except (cv2.error, np.linalg.LinAlgError):
            T = T0
        if np.all(np.isfinite(T)) and T[2, 3] > 0:
            cands.append((reprojection_error_px(T, obj, raw, camera), T))
    cands.sort(key=lambda c: c[0])
    distinct = []
    for err, T in cands:
        if all(rotation_angle_rad(T[:3, :3].T @ U[:3, :3]) > math.radians(1.0) for _, U in distinct):
            distinct.append((err, T))
    return distinct, len(obj)


def _tag_residual_px(T: np.ndarray, det: Detection, place, camera: CameraModel) -> float:
    proj = camera.project(transform_points(T, np.asarray(place.corners_m, float)))
    d = np.linalg.norm(proj - np.asarray(det.corners_px, float), axis=1)
    return float(np.max(d)) if np.all(np.isfinite(d)) else float("inf")


def _consensus(pairs, camera: CameraModel, outlier_px: float):
    """The tags that agree: each tag's own two poses are tried on all tags; the pose that most
    tags fit (every corner within ``outlier_px``; among as many, the closest fit) names the inliers.
    A tag whose corners are off (occluded corner, a false quad) is left out of the joint solve."""
    best = None
    for det, place in pairs:
        for _, T in _joint_candidates([(det, place)], camera, False, None)[0]:
            res = [(_tag_residual_px(T, d, p, camera), d, p) for d, p in pairs]
            fits = [(d, p) for r, d, p in res if r <= outlier_px]
            # most tags first; among as many, the pose that fits them best
            score = (len(fits), -max([r for r, _, _ in res if r <= outlier_px], default=np.inf))
            if best is None or score > best[0]:
                best = (score, fits)
    if best is None or not best[1]:
        return pairs
    return best[1]


# -- synthetic views with exact ground truth -------------------------------------------------

@lru_cache(maxsize=2)
def _sample_rays(camera: CameraModel, n: int) -> np.ndarray:
    """Normalized undistorted coordinates of every sample of every pixel, row-major, (H*W*n*n, 2)."""
    # Stratified jitter (one random point in each of the n x n sub-cells, fixed seed): a
    # regular grid would quantize every axis-aligned edge to 1/n pixel.
    rng = np.random.default_rng(20220514)
    vv, uu = np.meshgrid(np.arange(camera.height_px), np.arange(camera.width_px), indexing="ij")
    shape = uu.shape + (n, n)
    cell = np.arange(n) / n - 0.5
    su = uu[..., None, None] + cell[None, None, None, :] + rng.random(shape) / n
    sv = vv[..., None, None] + cell[None, None, :, None] + rng.random(shape) / n
    rays = camera.undistort_pixels(np.stack([su.ravel(), sv.ravel()], axis=1))
    rays.setflags(write=False)
    return rays


def render_planar_view(texture: np.ndarray, A_tex_to_array: np.ndarray, T_cam_array: np.ndarray,
                       camera: CameraModel, *, supersample: int = 4, background: int = 128,
                       occluders_px: Sequence[tuple[float, float, float, float]] = (),
                       occluder_value: int = 90, chunk_rows: int = 64) -> np.ndarray:
    """An 8-bit image of a flat textured array seen through ``camera`` (no renderer needed).

    Each output pixel is the mean of ``supersample`` x ``supersample`` samples (stratified,
    jittered with a fixed seed, so the image is reproducible); each sample's
    pixel position is undistorted (``camera.undistort_pixels``), cast as a ray, intersected with
    the array plane (z = 0 in the array frame) and looked up in the texture (nearest texture
    pixel; a texture exact to its cells makes that exact). So the true image of an array point
    ``p`` is ``camera.project(transform_points(T_cam_array, p))``, distortion included.

    Parameters
    ----------
    texture : ndarray (Ht, Wt) uint8
    A_tex_to_array : ndarray (3, 3)
        ``[x_m, y_m, 1] = A @ [u, v, 1]`` for texture pixel centres (``markers.texture.array_texture``).
    T_cam_array : ndarray (4, 4)
    camera : CameraModel
    supersample : int
        Samples per pixel side.
    background : int
        Value where the ray misses the texture.
    occluders_px : sequence of (u0, v0, u1, v1)
        Image rectangles painted ``occluder_value`` over the array (partial occlusion).
    """
    camera = _check_camera(camera)
    tex = np.asarray(texture)
    if tex.ndim != 2 or tex.dtype != np.uint8:
        raise DeckmarkError(f"expected a 2-D uint8 texture, got {tex.dtype} {tex.shape}", source="texture")
    n = int(supersample)
    A_inv = np.linalg.inv(np.asarray(A_tex_to_array, float))
    T_array_cam = invert_T(T_cam_array)
    R, o = T_array_cam[:3, :3], T_array_cam[:3, 3]
    W, H = camera.width_px, camera.height_px
    out = np.empty((H, W), dtype=np.uint8)
    ht, wt = tex.shape
    rays = _sample_rays(camera, n)
    per_row = W * n * n
    for r0 in range(0, H, chunk_rows):
        rows = np.arange(r0, min(H, r0 + chunk_rows))
        xn = rays[r0 * per_row: (rows[-1] + 1) * per_row]
        d = np.column_stack([xn, np.ones(len(xn))]) @ R.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -o[2] / d[:, 2]
            p = o[None, :2] + t[:, None] * d[:, :2]
            uv = np.column_stack([p, np.ones(len(p))]) @ A_inv.T
            iu = np.floor(uv[:, 0] / uv[:, 2] + 0.5)
            iv = np.floor(uv[:, 1] / uv[:, 2] + 0.5)
        hit = (t > 0) & np.isfinite(iu) & np.isfinite(iv) & (iu >= 0) & (iu < wt) & (iv >= 0) & (iv < ht)
        vals = np.full(len(xn), float(background))
        vals[hit] = tex[iv[hit].astype(np.int64), iu[hit].astype(np.int64)]
        block = vals.reshape(len(rows), W, n * n).mean(axis=2)
        out[rows[0]: rows[-1] + 1] = np.clip(np.rint(block), 0, 255).astype(np.uint8)
    for u0, v0, u1, v1 in occluders_px:
        out[max(0, int(v0)): max(0, int(v1)), max(0, int(u0)): max(0, int(u1))] = occluder_value
    return out


def look_at_T_cam_array(camera_pos_array_m: Sequence[float], target_array_m: Sequence[float] = (0.0, 0.0, 0.0),
                        up_hint_array: Sequence[float] = (0.0, -1.0, 0.0), roll_rad: float = 0.0) -> np.ndarray:
    """T_cam_array of a camera at ``camera_pos_array_m`` looking at ``target_array_m`` (array frame).

    The image's up direction follows ``up_hint_array`` (default: the print's top edge), then
    the camera is rolled about its optical axis by ``roll_rad``.
    """
    c = np.asarray(camera_pos_array_m, float)
    z = np.asarray(target_array_m, float) - c
    z /= np.linalg.norm(z)
    up = np.asarray(up_hint_array, float)
    x = np.cross(-up, z)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross([1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R_array_cam = np.column_stack([x, y, z])
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    R_array_cam = R_array_cam @ np.array([[cr, -sr, 0.0], [sr, cr, 0.0], [0.0, 0.0, 1.0]])
    return invert_T(make_T(R_array_cam, c))
