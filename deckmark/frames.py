"""Frames and rigid transforms, one convention everywhere.

- A pose is a 4x4 homogeneous transform ``T_a_b``: it takes points in frame b to frame a
  (``p_a = T_a_b @ p_b``), so ``T_a_c = T_a_b @ T_b_c``.
- Camera frame: OpenCV's (x right, y down, z forward). Deck frame: x bow, y starboard,
  z down. Tag frame: x right, y down, z into the tag (AprilTag's).
- Euler angles are 3-2-1 (yaw about z, then pitch about the new y, then roll about the
  newest x), intrinsic: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
"""

from __future__ import annotations

import numpy as np


def rot_x(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler321_to_matrix(yaw_rad: float, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """Rotation matrix of intrinsic 3-2-1 Euler angles (radians)."""
    return rot_z(yaw_rad) @ rot_y(pitch_rad) @ rot_x(roll_rad)


def matrix_to_euler321(R: np.ndarray) -> tuple[float, float, float]:
    """Intrinsic 3-2-1 angles (yaw, pitch, roll) in radians of a rotation matrix."""
    R = np.asarray(R, dtype=float)
    pitch = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    roll = float(np.arctan2(R[2, 1], R[2, 2]))
    return yaw, pitch, roll


def make_T(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """4x4 transform from a 3x3 rotation and a translation (metres)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = np.asarray(R, dtype=float)
    if t is not None:
        T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T


def invert_T(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (T_b_a from T_a_b)."""
    T = np.asarray(T, dtype=float)
    R, t = T[:3, :3], T[:3, 3]
    return make_T(R.T, -R.T @ t)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply T_a_b to an (N, 3) array of points in frame b; returns (N, 3) in frame a."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    T = np.asarray(T, dtype=float)
    return points @ T[:3, :3].T + T[:3, 3]


def rotation_angle_rad(R: np.ndarray) -> float:
    """Angle of a rotation matrix (radians), stable near 0 and pi."""
    R = np.asarray(R, dtype=float)
    cos_angle = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    sin_angle = np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    return float(np.arctan2(sin_angle, cos_angle))


def pose_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """Translation error (metres) and rotation error (radians) between two poses of one frame pair."""
    T_est, T_true = np.asarray(T_est, float), np.asarray(T_true, float)
    trans = float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]))
    rot = rotation_angle_rad(T_est[:3, :3].T @ T_true[:3, :3])
    return trans, rot
