"""A trajectory's camera frames as scene specs the renderer takes, one per frame.

The renderer places its camera relative to the array centre with the deck level and at
rest (render/geometry.py: range, azimuth, elevation, the camera's heading, pitch and roll)
and moves the deck to ``motion.time_s``; its rolling shutter and motion blur take the
camera's velocity in L and angular velocity in the camera frame. This module writes a
trajectory's camera pose and motion at each frame time in those terms, so the rendered
frame's ground truth is the trajectory's own (tests/test_render_sequence.py).

Seeds: frame ``i`` takes ``seed + i`` (its own Monte Carlo and sensor noise, and its own
spray), and every frame the base scene's world seed (``world_seed``): the waves' phases of
the deck's motion and of the sea surface, the deck's texture, the dome's drops, so the
sequence sees one world moving on in time. The trajectory must carry the same seed as its
``wave_seed`` (render/seastate.py draws an irregular sea's phases from it).
"""

from __future__ import annotations

import math

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.render.geometry import camera_rotation
from deckmark.render.scene import SceneSpec

from .trajectory import MotionState


def wave_fields(wave) -> dict | None:
    """The scene's ``motion.wave`` of a render/seastate.py WaveCondition (None for calm)."""
    if wave is None or wave.kind == "none":
        return None
    return {"kind": wave.kind, "amplitude_m": wave.amplitude_m, "frequency_hz": wave.frequency_hz,
            "roll_amplitude_deg": wave.roll_amplitude_deg, "pitch_amplitude_deg": wave.pitch_amplitude_deg,
            "direction_deg": wave.direction_deg or 0.0}


def _array_centre_at_rest(base: SceneSpec) -> np.ndarray:
    m = base.marker
    return np.zeros(3) if m is None else np.array([m.offset_m[0], m.offset_m[1], -m.thickness_m])


def camera_angles(R_L_C: np.ndarray) -> tuple[float, float, float]:
    """(heading, pitch, roll) in radians with ``geometry.camera_rotation(heading, pitch, roll) == R_L_C``."""
    f = R_L_C[:, 2]
    pitch = math.asin(float(np.clip(-f[2], -1.0, 1.0)))
    heading = math.atan2(f[1], f[0])
    R0 = camera_rotation(heading, pitch, 0.0)
    Rz = R0.T @ R_L_C
    return heading, pitch, math.atan2(Rz[1, 0], Rz[0, 0])


def frame_scene(base: SceneSpec, motion: MotionState, i: int, T_V_C: np.ndarray, wave, *,
                name: str | None = None) -> SceneSpec:
    """The scene of frame ``i`` of a trajectory's MotionState (sampled at the frame times)."""
    T_L_C, v_C, w_C = (x[i] for x in motion.camera_motion(T_V_C))
    offset = T_L_C[:3, 3] - _array_centre_at_rest(base)
    rng = float(np.linalg.norm(offset))
    if not rng > 0:
        raise DeckmarkError(f"frame {i}: the camera is at the array centre", field="trajectory")
    elevation = math.degrees(math.asin(-offset[2] / rng))
    azimuth = math.degrees(math.atan2(offset[1], offset[0])) if math.hypot(offset[0], offset[1]) > 1e-12 else 180.0
    heading, pitch, roll = camera_angles(T_L_C[:3, :3])
    yaw = math.degrees(heading) - azimuth - 180.0
    yaw = (yaw + 180.0) % 360.0 - 180.0
    v_L = T_L_C[:3, :3] @ v_C
    wf = wave_fields(wave)
    upd = {
        "name": name or f"{base.name}-f{i:05d}",
        # each frame its own noise and spray; one world (waves, deck, dome) for the sequence
        "seed": int(base.seed + i),
        "world_seed": int(base.world_rng_seed),
        "pose": base.pose.model_copy(update={"range_m": rng, "azimuth_deg": azimuth, "elevation_deg": elevation,
                                             "camera_pitch_deg": math.degrees(pitch), "camera_yaw_deg": yaw,
                                             "camera_roll_deg": math.degrees(roll)}),
        "motion": base.motion.model_validate({"sea_state": None, "wave": wf, "time_s": float(motion.t_s[i]),
                                              "camera_velocity_mps": tuple(float(x) for x in v_L),
                                              "camera_angular_velocity_deg_s": tuple(float(x) for x in np.degrees(w_C))}),
    }
    return base.model_copy(update=upd)


def T_deck_cam_of(motion: MotionState, i: int, T_V_C: np.ndarray) -> np.ndarray:
    """The trajectory's camera in the deck frame at frame ``i`` (what the rendered truth must say)."""
    T_L_C = motion.camera_motion(T_V_C)[0][i]
    return np.linalg.solve(motion.T_L_D(i), T_L_C)

