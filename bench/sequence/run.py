"""Run a sequence scenario: render each approach frame by frame, detect, estimate, score.

A sequence scenario (``scenarios/thesis-hover-sequence.yaml``) names a base scene, a
detector, a pose method, a ``trajectory:`` and the thesis's wave conditions (``"5.2:3"``:
Table 5.2's row 3); optionally ``imu:`` (bench/sequence/imu.py ImuModel's fields),
``measurement_sigma_m`` and ``measurement_sigma_deg`` (eq. 4.10's 0.05 m and 1 degree by
default), ``reset_after_s`` (7 s) and ``gate_probability`` (none), ``video`` (true). For each condition this runs one sequence: the trajectory's frames
(bench/sequence/frames.py) rendered through one moved Mitsuba scene (render/sequence.py),
libapriltag on each, the array pose (bench/detect/pose.py, ``largest_tag`` as the thesis,
or ``joint``) through the camera mount of eqs. 4.6-4.7 as the measurement, the simulated
IMU (bench/sequence/imu.py) at 200 Hz, and the chapter-4 UKF (bench/sequence/ukf.py).

Output, one row per frame (``OUT/sequences.parquet``): the frame's time, range, ids
detected, false positives, raw and filtered pose errors (the thesis's eqs. 5.7-5.10: the
norm of the position error and of the Euler-angle error), the filter's NEES and position
sigma, whether it updated, was locked, and its resets. ``OUT/sequence_summary.csv``: one
row per sequence (bench/sequence/metrics.py), with what this run of it cost: ``frames_run``
(rendered now, not resumed), ``wall_s``, ``cpu_s`` (user plus system CPU seconds of the
process's threads and its children, ``resource.getrusage``), both per frame run, and the
1-minute load average at its start and end (``load_start``, ``load_end``): on shared cores
the CPU time, not the wall time, is the figure to scale from. With ``video: true`` (the default) each
frame's overlay (bench/sequence/video.py) goes to ``.../<condition>/overlay/`` and the
sequence to ``OUT/sequences/<name>/<condition>.mp4``.

Resumable: a sequence is cut into parts of ``part_frames`` frames; each part writes its
rows (``part-NNNNN.parquet``) and then, last, the filter's state after its last frame with
the part's content hash (``part-NNNNN.state.json``: state, covariance, clock, lock and
reset counters, the held IMU sample). A rerun skips every part whose state file matches and
starts the next part's filter from that state, so the estimate goes on as if never cut
(tests/test_sequence_ukf.py ``test_sequence_parts_hand_the_filter_state_on``). Frames are
cached by content as every render is.

Run::

    deckmark sequence scenarios/thesis-hover-sequence.yaml -o OUT
"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import time
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from deckmark.errors import DeckmarkError
from deckmark.store import content_hash, source_version, write_json

from ..results import write_csv, write_parquet
from .imu import ImuModel, simulate_imu
from .metrics import sequence_summary
from .trajectory import KINDS, NO_SWAY, THESIS_FRAME_RATE_HZ, Sway
from .ukf import DeckUkf, measurement_from_pose, state_error, true_state
from .video import filtered_T_cam_array, overlay_frame, write_mp4

SEQUENCE_VERSION = 1
TRAJECTORY_KEYS = {"kind", "stride", "rate_hz", "sway"}


@lru_cache(maxsize=1)
def code_version() -> str:
    """Hash of this package's source: a code change makes new parts (frames have their own)."""
    return source_version(Path(__file__).parent)


def load_sequence_scenario(path) -> dict:
    """The scenario as a dict, checked: the fields this module reads, each with its meaning."""
    path = Path(path)
    try:
        sc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise DeckmarkError(f"cannot read the sequence scenario ({exc.__class__.__name__})", source=str(path))
    if not isinstance(sc, dict) or "trajectory" not in sc:
        raise DeckmarkError("expected a mapping with a 'trajectory:' section", source=str(path))
    tr = sc["trajectory"]
    if tr.get("kind") not in KINDS:
        raise DeckmarkError(f"expected one of {', '.join(KINDS)}, got {tr.get('kind')!r}", source=str(path),
                            field="trajectory.kind")
    sc.setdefault("conditions", ["5.2:0"])
    sc.setdefault("pose_method", "largest_tag")
    sc.setdefault("part_frames", 48)
    sc.setdefault("seed", 0)
    sc.setdefault("video", True)
    sc["_source"] = str(path)
    for c in sc["conditions"]:
        _condition(c, str(path))
    return sc


def _condition(name: str, source: str | None = None):
    from deckmark.render.seastate import THESIS_TABLE_5_2, THESIS_TABLE_6_1

    tables = {"5.2": THESIS_TABLE_5_2, "6.1": THESIS_TABLE_6_1}
    try:
        table, row = str(name).split(":")
        return tables[table][int(row)]
    except (ValueError, KeyError, IndexError):
        raise DeckmarkError(f"expected a thesis wave row like '5.2:3' or '6.1:6', got {name!r}", source=source,
                            field="conditions") from None


def build_trajectory(tr: dict, wave, seed: int, wave_seed: int = 0):
    """The trajectory object of a scenario's ``trajectory:`` section for one wave condition.

    ``seed`` draws the sway; ``wave_seed`` must be the rendered scene's world seed, which draws
    an irregular sea's phases (render/geometry.py), so that the trajectory's deck is the rendered one.
    """
    kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in tr.items() if k not in TRAJECTORY_KEYS}
    sway = tr.get("sway", {})
    try:
        sway = Sway(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in sway.items()}, seed=seed) \
            if sway is not None else NO_SWAY
    except TypeError as exc:
        raise DeckmarkError(f"unexpected sway field ({exc}); expected sigma_m, band_hz, components, sigma_yaw_deg",
                            field="trajectory.sway") from None
    try:
        return KINDS[tr["kind"]](wave=wave, sway=sway, wave_seed=wave_seed, **kw)
    except TypeError as exc:
        raise DeckmarkError(f"unexpected trajectory field ({exc})", field="trajectory") from None


def process_cpu_s() -> float:
    """User plus system CPU seconds of this process (all its threads) and its waited-for children."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _euler_err_deg(e: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(e)))


def run_sequences(path, out_dir, *, conditions: list[str] | None = None, max_frames: int | None = None,
                  progress: bool = False) -> pd.DataFrame:
    """Run every sequence of a scenario into ``out_dir``; the per-frame table of them all."""
    import cv2

    from deckmark.render.frame import render_frame
    from deckmark.render.load import load_scene
    from deckmark.render.scene import load_marker
    from deckmark.render.sequence import SequenceRenderer

    from .. import metrics as bench_metrics
    from ..detect.pose import T_vehicle_cam_thesis, deck_pose_in_vehicle, estimate_array_pose
    from ..detect.registry import make_detector
    from .frames import frame_scene

    sc = load_sequence_scenario(path)
    out = Path(out_dir)
    base = load_scene({**sc["scene"], "seed": int(sc["seed"]),
                       "render": {**sc["scene"].get("render", {}), "spp": int(sc.get("spp", 4))}})
    array = load_marker(base)
    T_V_C = T_vehicle_cam_thesis()
    tr = sc["trajectory"]
    stride, rate = int(tr.get("stride", 1)), float(tr.get("rate_hz", THESIS_FRAME_RATE_HZ))
    imu_model = ImuModel(**{k: tuple(v) if isinstance(v, list) else v for k, v in (sc.get("imu") or {}).items()})
    # eq. 4.10 unless the scenario says otherwise (a joint-array pose may deserve less)
    noise = np.diag([float(sc.get("measurement_sigma_m", 0.05)) ** 2] * 3
                    + [math.radians(float(sc.get("measurement_sigma_deg", 1.0))) ** 2] * 3)
    all_rows = []
    summaries = []
    with make_detector(dict(sc.get("detector") or {})) as detector:
        for cname in conditions or sc["conditions"]:
            wave = _condition(cname, sc["_source"])
            seq_seed = int(sc["seed"]) * 1000 + wave.row + (0 if wave.table == "5.2" else 100)
            try:    # built and evaluated once here, so a bad trajectory value names the file
                traj = build_trajectory(tr, wave, seq_seed, wave_seed=base.world_rng_seed)
                traj.at([0.0])
            except DeckmarkError as exc:
                exc.source = exc.source or str(sc["_source"])
                raise
            times = traj.frame_times(rate_hz=rate, stride=stride)
            if max_frames is not None:
                times = times[:max_frames]
            motion = traj.at(times)
            x_true = true_state(motion)
            imu = simulate_imu(traj, 0.0, float(times[-1]), imu_model, seed=seq_seed)
            ukf = DeckUkf(wave=wave, measurement_noise=noise,
                          **{k: sc[k] for k in ("reset_after_s", "gate_probability") if k in sc})
            renderer = SequenceRenderer()
            folder = out / "sequences" / sc["name"] / cname.replace(":", "-")
            pf = int(sc["part_frames"])
            seq_rows = []
            # what this run of the sequence cost: resumed parts cost nothing and are not counted
            wall0, cpu0, load0, frames_run = time.perf_counter(), process_cpu_s(), os.getloadavg()[0], 0
            for p0 in range(0, len(times), pf):
                idx = range(p0, min(p0 + pf, len(times)))
                # the IMU's random draws depend on the sequence's length, so it is part of the key
                key = content_hash(SEQUENCE_VERSION, code_version(), {k: v for k, v in sc.items() if k != "_source"},
                                   cname, len(times), p0, len(idx))
                part = folder / f"part-{p0 // pf:05d}.parquet"
                state = folder / f"part-{p0 // pf:05d}.state.json"
                saved = json.loads(state.read_text()) if state.exists() else None
                if saved is not None and saved.get("key") == key and part.exists():
                    ukf.load_state(saved["ukf"])
                    seq_rows.append(pd.read_parquet(part))
                    continue
                rows = []
                for i in idx:
                    t = float(times[i])
                    t_prev = float(times[i - 1]) if i > 0 else -math.inf
                    for k in np.flatnonzero((imu.t_s > t_prev) & (imu.t_s <= t + 1e-12)):
                        ukf.imu(imu.t_s[k], imu.accel_mps2[k], imu.gyro_rps[k], imu.gravity_V_mps2[k])
                    spec = frame_scene(base, motion, i, T_V_C, wave)
                    rec = render_frame(spec, out, renderer=renderer)
                    image = cv2.imread(str(rec.png_path), cv2.IMREAD_UNCHANGED)
                    fd = detector.detect(image)
                    truth = rec.truth
                    # the scored truth is the trajectory's: the render must have put deck and camera there
                    if not (np.allclose(truth["T_L_deck"], motion.T_L_D(i), atol=1e-6)
                            and np.allclose(truth["T_L_cam"], motion.camera_motion(T_V_C)[0][i], atol=1e-6)):
                        raise DeckmarkError(f"frame {i}: the rendered deck or camera is not the trajectory's",
                                            source=str(rec.json_path))
                    scores, false, _ = bench_metrics.match_detections(truth.get("tags") or [], fd.detections)
                    camera = spec.camera_model()
                    pose = estimate_array_pose(fd.detections, array, camera, method=sc["pose_method"])
                    y = None
                    if pose is not None:
                        T_V_D = deck_pose_in_vehicle(pose.T_cam_array, T_vehicle_cam=T_V_C,
                                                     T_deck_array=np.asarray(truth["T_deck_array"], float))
                        y = measurement_from_pose(T_V_D)
                    updated = bool(ukf.measure(t, y)) if y is not None else False
                    e_raw = state_error(x_true[i, :6], y) if y is not None else np.full(6, np.nan)
                    e_f = state_error(x_true[i], ukf.x)
                    rows.append({
                        "sequence": sc["name"], "condition": cname, "amplitude_m": wave.amplitude_m,
                        "frame_index": i, "t_s": t, "frame_id": rec.frame_id,
                        "range_m": float(np.linalg.norm(np.asarray(truth["T_cam_array"])[:3, 3])),
                        "detected": pose is not None,
                        "tags_detected": int(sum(s.detected for s in scores)),
                        "ids_detected": ",".join(str(d.id) for d in sorted(fd.detections, key=lambda d: d.id)),
                        "false_positives": len(false),
                        "raw_pos_err_m": float(np.linalg.norm(e_raw[:3])),
                        "raw_rot_err_deg": _euler_err_deg(e_raw[3:6]),
                        "filt_pos_err_m": float(np.linalg.norm(e_f[:3])),
                        "filt_rot_err_deg": _euler_err_deg(e_f[3:6]),
                        "filt_vel_err_mps": float(np.linalg.norm(e_f[6:9])),
                        "sigma_pos_m": float(math.sqrt(np.trace(ukf.P[:3, :3]))),
                        "sigma_rot_deg": float(np.degrees(math.sqrt(np.trace(ukf.P[3:6, 3:6])))),
                        "nees": ukf.nees(x_true[i]), "updated": updated, "locked": ukf.locked,
                        "resets": ukf.resets})
                    if sc["video"]:
                        T_f = filtered_T_cam_array(ukf.x, T_V_C, np.asarray(truth["T_deck_array"], float))
                        text = (f"t {t:5.2f} s  range {rows[-1]['range_m']:.2f} m  raw {100 * rows[-1]['raw_pos_err_m']:.1f} cm"
                                f"  UKF {100 * rows[-1]['filt_pos_err_m']:.1f} cm")
                        (folder / "overlay").mkdir(parents=True, exist_ok=True)
                        cv2.imwrite(str(folder / "overlay" / f"{i:05d}.png"),
                                    overlay_frame(image, truth, fd.detections, camera, T_f, array, text))
                    if progress:
                        print(f"{cname} frame {i + 1}/{len(times)}", file=sys.stderr)
                frames_run += len(rows)
                df = pd.DataFrame(rows)
                folder.mkdir(parents=True, exist_ok=True)
                write_parquet(part, df)
                write_json(state, {"key": key, "ukf": ukf.state_dict()})   # last: it vouches for the part
                seq_rows.append(df)
            seq = pd.concat(seq_rows, ignore_index=True)
            overlays = [folder / "overlay" / f"{i:05d}.png" for i in range(len(times))]
            if sc["video"] and all(o.exists() for o in overlays):
                write_mp4(overlays, folder.parent / f"{folder.name}.mp4", rate / stride)
            all_rows.append(seq)
            cost = {"frames_run": frames_run, "wall_s": time.perf_counter() - wall0, "cpu_s": process_cpu_s() - cpu0,
                    "load_start": load0, "load_end": os.getloadavg()[0]}
            per = max(frames_run, 1)
            cost |= {"wall_s_per_frame": cost["wall_s"] / per if frames_run else math.nan,
                     "cpu_s_per_frame": cost["cpu_s"] / per if frames_run else math.nan}
            if progress:
                print(f"{cname}: {frames_run} frames run ({len(times) - frames_run} resumed) in {cost['wall_s']:.0f} s wall, "
                      f"{cost['cpu_s']:.0f} CPU s ({cost['cpu_s_per_frame']:.2f} CPU s/frame), "
                      f"load {cost['load_start']:.1f} -> {cost['load_end']:.1f}", file=sys.stderr)
            summaries.append({"sequence": sc["name"], "condition": cname, "amplitude_m": wave.amplitude_m,
                              "pose_method": sc["pose_method"], "stride": stride, "frame_rate_hz": rate / stride,
                              **sequence_summary(seq), **cost})
    table = pd.concat(all_rows, ignore_index=True)
    write_parquet(out / "sequences.parquet", table)
    write_csv(out / "sequence_summary.csv", pd.DataFrame(summaries))
    return table
