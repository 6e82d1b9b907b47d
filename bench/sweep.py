"""Running a scenario on Dask: render the frames, score every configuration, write the tables.

The same code runs on an in-process local cluster (the default: one worker with a thread
per core, no processes to start) and on a real Dask cluster (``scheduler="tcp://..."``,
whose workers must see the output folder, e.g. on a shared file system).

Tasks
    ``render-*``: one frame each (:func:`render_task`), cached by the render's content hash.
    Mitsuba uses every core for one frame, so a process renders one frame at a time.
    ``part-*``: one configuration over a chunk of ``part_frames`` frames of its layout (plus
    the negatives), written as one part (:mod:`bench.results`). A part whose id exists is
    skipped: a rerun after an interruption does only what is missing. Parts are submitted once
    every frame is rendered (``render_first``), so scoring never takes cores from a render.

The merged tables, the summaries and ``run.json`` are written last, each atomically.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import math
import os
import platform
import re
import threading
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pandas as pd

from deckmark import __version__
from deckmark.errors import DeckmarkError
from deckmark.limits import MAX_LOCAL_WORKERS, MAX_SAMPLES_PER_PIXEL
from deckmark.scenario import Scenario, load_scenario
from deckmark.store import DISK_FULL, check_output_folder, claimed, content_hash, describe_os_error, write_json

from . import metrics, results
from .scenario_run import Plan, build_plan

# part ids change with it: bump when scoring changes (2: edge refinement given the camera,
# the ARM cost run with the full detector configuration; 3: the A33 model's settings per frame;
# 4: OpenCV ArUco's CORNER_REFINE_APRILTAG corners moved -0.5 px to deckmark's convention)
BENCH_VERSION = "bench/4"

_render_lock = threading.Lock()
_local = threading.local()


# -- frames ------------------------------------------------------------------------------------

def render_task(scene: Any, frames_root: str, spp: int | None, spp_choice: Any = None) -> Any:
    """Render one frame into ``frames_root/frames`` (or find it cached); one render per process at a
    time (Dr.Jit's pool already uses every core), while another thread builds the next frame's
    scene or reads out and writes the last one (``render_frame``'s ``render_lock``)."""
    from deckmark.render import render_frame

    return render_frame(scene, frames_root, spp=spp, spp_choice=spp_choice, render_lock=_render_lock)


def _truth(record: Any) -> dict:
    truth = getattr(record, "truth", None)
    if isinstance(truth, dict) and truth:
        return truth
    return json.loads(Path(record.json_path).read_text())


_IMAGE_CACHE_BYTES = 128 * 2**20  # decoded frames kept per process, shared by the configurations
_images: "dict[str, np.ndarray]" = {}
_images_lock = threading.Lock()


def _image(record: Any) -> np.ndarray:
    """The frame's 8-bit image, decoded once per process while it is being scored."""
    import cv2

    key = str(record.png_path)
    with _images_lock:
        image = _images.get(key)
    if image is not None:
        return image
    image = cv2.imread(key, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DeckmarkError("cannot read the rendered image", source=key)
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.dtype != np.uint8:
        raise DeckmarkError(f"expected an 8-bit image, got {image.dtype}", source=key)
    with _images_lock:
        _images[key] = image
        while sum(im.nbytes for im in _images.values()) > _IMAGE_CACHE_BYTES and len(_images) > 1:
            _images.pop(next(iter(_images)))  # oldest first
    return image


# -- scoring -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class PartTask:
    """What one part scores (picklable, sent to a worker)."""

    out_dir: str
    scenario: str
    layout: str
    config_id: str
    config: Any                         # DetectorConfig
    frame_indices: tuple[int, ...]      # into the plan's frames
    negatives: tuple[bool, ...]
    armcost_frames: tuple[bool, ...]    # which of these frames are emulated
    pose_methods: tuple[str, ...]
    array_spec: str | None              # path of the layout's array spec
    armcost: dict = field(default_factory=dict)

    def part_id(self, frame_ids: list[str]) -> str:
        return content_hash(BENCH_VERSION, results.SCHEMA_ID, self.scenario, self.layout, self.config_id, self.config.to_dict(),
                            list(self.frame_indices), list(frame_ids), list(self.negatives),
                            list(self.armcost_frames), list(self.pose_methods), self.array_spec, self.armcost)


def _detector(config: Any, spec: Any = None, camera: Any = None) -> Any:
    """This thread's detector for ``config`` (and the board, and the camera where they matter).

    The camera changes what a detector returns only with ``corner_refinement="edges"``: the
    sides are undistorted before the lines are fitted (without it, barrel distortion bends
    them and biases the corners; tests/test_bench_sweep_detector.py measures 1.9-3.0 px off
    without the camera and 0.04-0.13 px with it, for a tag near the corner of a 320x240
    image with k1 = -0.35). So only then is it passed and part of the key: other detectors,
    and their decode tables, are shared by every camera.
    """
    from .detect.registry import make_detector

    cache = getattr(_local, "detectors", None)
    if cache is None:
        cache = _local.detectors = {}
    board = spec if config.detector == "charuco" else None  # a ChArUco detector needs its board
    cam = camera if config.corner_refinement == "edges" else None
    key = (config.config_id, getattr(board, "name", None), cam)  # CameraModel: frozen, compared by value
    if key not in cache:
        if len(cache) >= 4:  # a thread keeps a few detectors (their decode tables cost memory)
            old = next(iter(cache))
            cache.pop(old).close()
        cache[key] = make_detector(config, board=board, camera=cam)
    return cache[key]


def _array_spec(path: str | None) -> Any:
    if path is None:
        return None
    from deckmark.markers.spec import load_array_spec

    cache = getattr(_local, "specs", None)
    if cache is None:
        cache = _local.specs = {}
    if path not in cache:
        cache[path] = load_array_spec(path)
    return cache[path]


def _deck_tilt_deg(truth: dict) -> float:
    """The deck's tilt from level (roll and pitch combined): the angle of its normal from the vertical.

    The schema's ``tilt_deg``; computed from ``T_L_deck`` (deck in the level frame), since the
    render's own ``tilt_deg`` field measures the camera axis against the array normal.
    """
    T = truth.get("T_L_deck")
    if T is None:
        return math.nan
    z = np.asarray(T, dtype=float)[:3, 2]
    return math.degrees(math.acos(max(-1.0, min(1.0, float(z[2]) / float(np.linalg.norm(z))))))


def _conditions(truth: dict) -> dict[str, Any]:
    from .schema import FRAME_CONDITIONS

    cam = truth.get("camera") or {}
    row: dict[str, Any] = {}
    for name, (dtype, _) in FRAME_CONDITIONS.items():
        if name == "camera":
            row[name] = cam.get("name", "")
        elif name in ("width_px", "height_px"):
            row[name] = int(cam.get(name, -1))
        elif name == "is_negative":
            row[name] = not truth.get("tags")
        elif name == "array_name":
            row[name] = truth.get("array_name") or ""
        elif name == "tilt_deg":
            row[name] = _deck_tilt_deg(truth)
        elif name == "haze_visibility_m":
            value = truth.get(name)
            row[name] = math.inf if value is None else float(value)  # schema: inf = clear
        elif name == "sea_state":
            value = truth.get(name)
            row[name] = -1 if value is None else int(value)  # schema: -1 = no deck motion
        else:
            value = truth.get(name)
            row[name] = math.nan if value is None else float(value)
    return row


def _motion(truth: dict) -> dict[str, Any]:
    m = truth.get("deck_motion") or {}
    wave = m.get("wave") or {}

    def num(value: Any, default: float = math.nan) -> float:
        return default if value is None else float(value)

    return {"wave_kind": wave.get("kind", "none"), "wave_amplitude_m": num(wave.get("amplitude_m"), 0.0),
            "motion_time_s": num(m.get("time_s")), "deck_roll_deg": num(m.get("roll_deg"), 0.0),
            "deck_pitch_deg": num(m.get("pitch_deg"), 0.0), "deck_heave_m": num(m.get("heave_m"), 0.0)}


def _config_columns(config: Any) -> dict[str, Any]:
    from .schema import CONFIG

    d = config.to_dict()
    d["aruco_params"] = json.dumps(d["aruco_params"], sort_keys=True) if d["aruco_params"] else ""
    return {name: d[name] for name in CONFIG}


_armcost_built = threading.Lock()


def _armcost_records(task: PartTask, images: list[np.ndarray]) -> list[dict] | str:
    """The emulated cost records of ``images``, or the reason there are none (tools missing)."""
    from deckmark.errors import MissingToolError

    from .armcost.budget import parse_budget
    from .armcost.cost import frame_costs
    from .armcost.toolchain import build

    budget = parse_budget(task.armcost.get("budget", "48hz,256mb"), source="armcost.budget")
    try:
        with _armcost_built:  # the first call builds the ARM detector once: not twice at a time
            build()
        # the bench's own config: the ARM driver runs every libapriltag field of it
        return frame_costs(images, task.config, budget, timeout_s=task.armcost.get("timeout_s"))
    except MissingToolError as exc:
        return f"armcost unavailable: {exc}"


def _ipc_source(armcost: dict) -> str:
    """Where the emulated IPC comes from: the scenario's budget, or the model's nominal value."""
    if "ipc" in str(armcost.get("budget", "")).lower():
        return "set by the scenario's armcost.budget"
    return "nominal: no A33 measurement built in (deckmark armcost calibrate fits one)"


def score_part(task: PartTask, *records: Any) -> dict[str, Any]:
    """Detect, score and write one part (skipped if its id exists). Runs on a worker.

    The part is claimed first (``store.claimed``): a second run on the same folder waits for
    it and then finds it done, instead of scoring it again.
    """
    frame_ids = [r.frame_id for r in records]
    part_id = task.part_id(frame_ids)
    if results.part_done(task.out_dir, part_id):
        return {"part_id": part_id, "written": False}
    with claimed(results.parts_dir(task.out_dir) / ".claims" / f"{part_id}.lock"):
        if results.part_done(task.out_dir, part_id):
            return {"part_id": part_id, "written": False}
        return _score_part(task, records, part_id)


def _score_part(task: PartTask, records: tuple[Any, ...], part_id: str) -> dict[str, Any]:
    from deckmark.camera import CameraModel

    from .detect.pose import estimate_array_pose

    spec = _array_spec(task.array_spec)
    config_cols = _config_columns(task.config)
    keys = {"scenario": task.scenario, "config_id": task.config_id}
    res_rows, frame_rows, pose_rows = [], [], []
    images = [_image(r) for r in records]
    emulated = [i for i, flag in enumerate(task.armcost_frames) if flag]
    cost_by_frame: dict[int, dict] = {}
    not_costed = f"not emulated: the ARM build covers libapriltag only, not {task.config.detector}"
    if emulated and task.config.detector == "apriltag":
        costs = _armcost_records(task, [images[i] for i in emulated])
        if isinstance(costs, str):
            not_costed = costs
        else:
            cost_by_frame = dict(zip(emulated, costs))
    previous: dict[str, Any] = {m: None for m in task.pose_methods}
    for k, (record, image) in enumerate(zip(records, images)):
        truth = _truth(record)
        camera = (CameraModel.from_dict(truth["camera"], source=str(record.json_path))
                  if truth.get("camera") else None)
        fd = _detector(task.config, spec, camera).detect(image)
        tags = [] if task.negatives[k] else list(truth.get("tags") or [])
        scores, false, _ = metrics.match_detections(tags, fd.detections)
        base = {**keys, "frame_id": record.frame_id, "layout": task.layout}
        for s in scores:
            res_rows.append({**base, "row_kind": "tag", "family": s.family, "tag_id": s.tag_id, "level": s.level,
                             "detected": s.detected, "wrong_id": s.wrong_id, "hamming": s.hamming,
                             "decision_margin": s.decision_margin, "corner_err_px": s.corner_err_px,
                             "px_per_bit": s.px_per_bit, "visible_fraction": s.visible_fraction,
                             "tag_in_shadow_fraction": s.tag_in_shadow_fraction, "on_tag_id": -1})
        for f in false:
            res_rows.append({**base, "row_kind": "false_positive", "family": f.family, "tag_id": f.tag_id,
                             "level": -1, "detected": False, "wrong_id": f.wrong_id, "hamming": f.hamming,
                             "decision_margin": f.decision_margin, "corner_err_px": math.nan,
                             "px_per_bit": math.nan, "visible_fraction": math.nan,
                             "tag_in_shadow_fraction": math.nan, "on_tag_id": f.on_tag_id})
        cost = cost_by_frame.get(k)
        if cost is not None:
            emul = {"emulated_time_s": cost["emulated_time_s"], "emulated_fps": cost["emulated_fps"],
                    "peak_rss_mb": cost["peak_rss_mb"], "fits_budget": bool(cost["fits_budget"]),
                    "instructions_critical_path": (math.nan if cost["instructions_critical"] is None
                                                   else float(cost["instructions_critical"])),
                    "armcost_reason": cost["reason"], "emulated": True,
                    "emulated_cores": float(cost["cores"]), "emulated_clock_hz": float(cost["clock_hz"]),
                    "emulated_ipc": float(cost["ipc"]), "emulated_ipc_source": _ipc_source(task.armcost)}
        else:
            reason = not_costed if task.armcost_frames[k] else ""
            emul = {"emulated_time_s": math.nan, "emulated_fps": math.nan, "peak_rss_mb": math.nan,
                    "fits_budget": pd.NA, "instructions_critical_path": math.nan, "armcost_reason": reason,
                    "emulated": False, "emulated_cores": math.nan, "emulated_clock_hz": math.nan,
                    "emulated_ipc": math.nan, "emulated_ipc_source": ""}
        frame_rows.append({**base, **_conditions(truth), **_motion(truth), **config_cols,
                           "is_negative": task.negatives[k],
                           "frame_index": task.frame_indices[k],
                           "array_detected": any(s.detected for s in scores),
                           "tags_detected": sum(s.detected for s in scores),
                           "false_positives": len(false), "wrong_ids": sum(f.wrong_id for f in false),
                           "quads_found": int(fd.nquads), "nedges": int(fd.nedges),
                           "nsegments": int(fd.nsegments), "host_time_s": float(fd.host_time_s), **emul})
        if task.negatives[k] or spec is None:
            continue
        if camera is None:
            raise DeckmarkError("the frame's truth has no camera; expected the camera that rendered it",
                                source=str(record.json_path), field="camera")
        T_true = np.asarray(truth["T_cam_array"], dtype=float)
        for method in task.pose_methods:
            kwargs = {"previous": previous[method]} if method == "joint_tracked" else {}
            pose = estimate_array_pose(fd.detections, spec, camera, method=method, **kwargs)
            T = None if pose is None else np.asarray(pose.T_cam_array, dtype=float)
            trans, rot, flip = metrics.pose_errors(T, T_true)
            previous[method] = pose if pose is not None else previous[method]
            pose_rows.append({**base, "pose_method": method, "pose_ok": pose is not None, "trans_err_m": trans,
                              "rot_err_deg": rot, "flip": flip,
                              "reproj_err_px": math.nan if pose is None else float(pose.reproj_err_px),
                              "tags_used": 0 if pose is None else len(pose.tags_used),
                              "ambiguous": False if pose is None else bool(pose.ambiguous)})
    tables = {"results": results.to_arrow("results", res_rows), "frames": results.to_arrow("frames", frame_rows),
              "poses": results.to_arrow("poses", pose_rows)}
    written = results.write_part(task.out_dir, part_id, tables)
    return {"part_id": part_id, "written": written}


# -- the run -----------------------------------------------------------------------------------

_SCHEDULER_ADDRESS = re.compile(r"^(?:(tcp|tls)://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.\-]+):(\d{1,5})$")
SCHEDULER_CONNECT_S = 3.0     # a refused or unreachable port is reported within this
SCHEDULER_HANDSHAKE_S = 10.0  # a server that accepts but is not a Dask scheduler, within this
SCHEDULER_WORKERS_S = 15.0    # a scheduler with no worker, within this


def check_scheduler_address(address: str) -> tuple[str, str, int]:
    """``(scheme, host, port)`` of ``tcp://host:port`` (or ``host:port``, ``tls://...``), else a DeckmarkError."""
    m = _SCHEDULER_ADDRESS.match(str(address).strip())
    if not m or not 0 < int(m.group(3)) < 65536:
        raise DeckmarkError(f"{str(address)[:80]!r}; expected a Dask scheduler address tcp://HOST:PORT "
                            f"(e.g. tcp://127.0.0.1:8786)", source="--scheduler")
    return m.group(1) or "tcp", m.group(2).strip("[]"), int(m.group(3))


def _connect(address: str) -> Any:
    """A client on a running scheduler, each fault reported within seconds and in words."""
    import socket

    from distributed import Client

    scheme, host, port = check_scheduler_address(address)
    try:
        probe = socket.create_connection((host, port), timeout=SCHEDULER_CONNECT_S)
    except OSError as exc:
        raise DeckmarkError(f"cannot reach {host}:{port} ({exc.strerror or exc.__class__.__name__}); expected a "
                            f"running Dask scheduler there", source="--scheduler") from None
    # a Dask server speaks first: a framed msgpack handshake naming its compression and pickle
    # protocol. Anything else (silence, a banner) is not a scheduler, and Dask's own client
    # would wait on it for minutes.
    greeting = b""
    if scheme == "tcp":
        probe.settimeout(SCHEDULER_HANDSHAKE_S)
        try:
            while len(greeting) < 256 and b"pickle-protocol" not in greeting:
                chunk = probe.recv(256)
                if not chunk:
                    break
                greeting += chunk
        except OSError:
            pass
    probe.close()
    if scheme == "tcp" and b"pickle-protocol" not in greeting:
        heard = "said nothing" if not greeting else f"sent {greeting[:24]!r}"
        raise DeckmarkError(f"{host}:{port} accepts connections but does not answer as a Dask scheduler ({heard} "
                            f"within {SCHEDULER_HANDSHAKE_S:g} s)", source="--scheduler")
    try:
        client = Client(f"{scheme}://{host}:{port}", timeout=f"{SCHEDULER_HANDSHAKE_S}s")
    except (OSError, TimeoutError) as exc:
        raise DeckmarkError(f"{host}:{port} accepts connections but does not answer as a Dask scheduler within "
                            f"{SCHEDULER_HANDSHAKE_S:g} s ({exc.__class__.__name__})", source="--scheduler") from None
    try:
        client.wait_for_workers(1, timeout=SCHEDULER_WORKERS_S)
    except (OSError, TimeoutError):
        client.close()
        raise DeckmarkError(f"the scheduler at {host}:{port} has no worker after {SCHEDULER_WORKERS_S:g} s; "
                            f"expected at least one (start one with: dask worker {scheme}://{host}:{port})",
                            source="--scheduler") from None
    return client


class _LazyFileHandler(logging.FileHandler):
    """A log file made only when something is logged: a run refused early writes nothing."""

    def __init__(self, path: Path):
        super().__init__(path, encoding="utf-8", delay=True)

    def _open(self):
        Path(self.baseFilename).parent.mkdir(parents=True, exist_ok=True)
        return super()._open()

    # a log that cannot be written (a full disk) is lost quietly: logging's own report is a
    # traceback on the terminal, and the run's one error line already says what is wrong
    def handleError(self, record: logging.LogRecord) -> None:
        pass

    def close(self) -> None:
        try:
            super().close()
        except OSError:
            pass


@contextmanager
def _dask_log(path: Path | None) -> Iterator[None]:
    """Dask's own log (its task tracebacks among it) to ``path``, or nowhere; never to the terminal,
    where our one-line error says what went wrong."""
    # Dask's configuration gives some loggers below "distributed" handlers of their own, not
    # propagating (distributed.client: "Failed to reconnect to scheduler"); each goes to the file.
    # So does tornado's, Dask's event loop: a signal that lands inside a blocking Dask call had its
    # loop log a traceback of Dask's own (distributed.utils.sync's cancel) on the terminal
    loggers = [logging.getLogger("distributed"), logging.getLogger("tornado")] + [
        logger for name, logger in logging.root.manager.loggerDict.items()
        if name.startswith(("distributed.", "tornado.")) and isinstance(logger, logging.Logger) and logger.handlers]
    saved = [(logger.handlers[:], logger.propagate, logger.level) for logger in loggers]
    handler: logging.Handler = logging.NullHandler()
    if path is not None:
        handler = _LazyFileHandler(path)
        handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    for logger in loggers:
        logger.handlers = [handler]
        logger.propagate = False
        logger.setLevel(logging.WARNING)
    try:
        yield
    finally:
        handler.close()
        for logger, (handlers, propagate, level) in zip(loggers, saved):
            logger.handlers, logger.propagate = handlers, propagate
            logger.setLevel(level)


@contextmanager
def dask_client(scheduler: str | None = None, *, workers: int | None = None,
                log_path: Path | None = None) -> Iterator[Any]:
    """A Dask client: on ``scheduler`` if given, else an in-process local cluster (threads, all cores).

    Dask's log goes to ``log_path`` (the bench: ``OUT/dask.log``), not the terminal.
    """
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with _dask_log(log_path):
            client = _connect(scheduler)
            try:
                yield client
            finally:
                client.close()
        return
    with _dask_log(log_path), dask.config.set({"distributed.admin.tick.limit": "60s"}):
        # no dashboard, and the HTTP servers a scheduler and a worker always start bound to
        # loopback: with dashboard_address=None the scheduler still served on :8787 and the
        # worker on every interface, to anyone who could reach the machine
        cluster = LocalCluster(n_workers=1, threads_per_worker=workers or os.cpu_count() or 1, processes=False,
                               dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False},
                               worker_dashboard_address="127.0.0.1:0")
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
            cluster.close()


@dataclass
class RunOutput:
    out_dir: Path
    summary: pd.DataFrame
    tables: dict[str, pd.DataFrame]
    parts_written: int
    parts_skipped: int
    frames_rendered: int
    render_wall_s: float = math.nan    # from submitting the tasks to the last frame rendered (s)


def _armcost_sample(ranges_m: list[float], k: int) -> set[int]:
    """``k`` positives to emulate (positions within a layout's frames), spanning its ranges.

    The frames are grouped by range (to a millimetre) and taken in turn from each group, the
    nearest first and evenly spaced within a group, so that a frame rate over the sample
    covers the near frames (large in the image, many quads) and the far ones alike.
    """
    n = len(ranges_m)
    if k <= 0 or n <= 0:
        return set()
    groups: dict[float, list[int]] = {}
    for i, r in enumerate(ranges_m):
        groups.setdefault(round(float(r), 3), []).append(i)
    ordered = [groups[r] for r in sorted(groups)]
    # the frames dealt to the groups in turn, nearest first, then evenly spaced within each
    quota = [0] * len(ordered)
    left = min(k, n)
    while left:
        for j, g in enumerate(ordered):
            if left and quota[j] < len(g):
                quota[j] += 1
                left -= 1
    return {g[int(round(x))] for g, q in zip(ordered, quota) if q for x in np.linspace(0, len(g) - 1, q)}


def _array_spec_of(scene: Any) -> str | None:
    """The array spec file of a scene's marker (None for a negative frame)."""
    from deckmark.render.scene import resolve_array_path

    if scene.marker is None:
        return None
    return str(resolve_array_path(scene.marker.array, source=scene.source).resolve())


def part_tasks(plan: Plan, out_dir: Path) -> list[tuple[PartTask, list[int]]]:
    """The parts of a plan in order: per frame chunk, every configuration of its layout."""
    sc = plan.scenario
    spec_of_layout: dict[str, str | None] = {}
    for f, scene in zip(plan.frames, plan.scenes):
        if not f.is_negative and f.layout not in spec_of_layout:
            spec_of_layout[f.layout] = _array_spec_of(scene)
    arm = sc.armcost.model_dump(mode="json")
    tasks = []
    for c, dc, cid in zip(plan.configs, plan.detector_configs, plan.config_ids):
        indices = plan.frames_of(c.layout)
        ranges = [float(plan.scenes[i].pose.range_m) for i in indices if not plan.frames[i].is_negative]
        sample = _armcost_sample(ranges, sc.armcost.frames_per_config) if sc.armcost.enabled else set()
        for start in range(0, len(indices), sc.part_frames):
            chunk = indices[start:start + sc.part_frames]
            frames = [plan.frames[i] for i in chunk]
            flags = tuple((not f.is_negative) and f.index in sample for f in frames)
            tasks.append((PartTask(out_dir=str(out_dir), scenario=sc.name, layout=c.layout, config_id=cid,
                                   config=dc, frame_indices=tuple(chunk),
                                   negatives=tuple(f.is_negative for f in frames), armcost_frames=flags,
                                   pose_methods=tuple(sc.pose_methods), array_spec=spec_of_layout.get(c.layout),
                                   armcost=arm if sc.armcost.enabled else {}), chunk))
    # chunk-major order: every configuration of a chunk before the next chunk, so a worker's
    # recently read frames are reused and an interrupted run has whole chunks done
    return sorted(tasks, key=lambda t: (t[1][0], t[0].layout))


def _spp_by_noise(plan: Plan, out_dir: Path, target: float) -> Any:
    """Samples per pixel for every frame of a plan from the Monte Carlo noise measured on it
    (``render.frame.choose_spp``, at most ``render.scene.AUTO_MAX_SPP``): pilot renders of its
    nearest and farthest positive frames, or its first frame where there are none, once per
    scenario and kept in ``out_dir/spp_auto/`` (a resumed run measures nothing)."""
    from deckmark.render.frame import choose_spp

    positives = [s for f, s in zip(plan.frames, plan.scenes) if not f.is_negative]
    return choose_spp(positives or plan.scenes[:1], out_dir, target=target)


def run_scenario(scenario: Scenario | str | Path, out_dir: str | Path, *, frames: int | None = None,
                 negatives: int | None = None, scheduler: str | None = None, client: Any = None,
                 frames_dir: str | Path | None = None, spp: int | None = None, progress: bool = True,
                 workers: int | None = None, render_first: bool = True) -> RunOutput:
    """Render, detect, score and write a scenario's results into ``out_dir``.

    Parameters
    ----------
    scenario : Scenario or path
    out_dir : path
        Gets ``results.parquet``, ``frames.parquet``, ``poses.parquet``, ``summary.csv``,
        ``recall_vs_range.csv``, ``hamming_tradeoff.csv``, ``pose_by_wave.csv``, ``run.json``,
        ``scenario.json`` (the validated scenario) and ``parts/``.
    frames, negatives : int, optional
        Positive frames per layout and negative frames (``--frames``, ``--negatives``).
    scheduler : str, optional
        Address of a Dask scheduler; default an in-process local cluster.
    client : distributed.Client, optional
        Use this client (tests pass one on a ``LocalCluster`` of worker processes).
    frames_dir : path, optional
        Folder whose ``frames/`` caches the rendered frames (default ``out_dir``, so
        ``out_dir/frames``); several runs may share one.
    spp : int or "auto", optional
        Samples per pixel, overriding the scenario's; ``"auto"`` (or the scenario's ``spp: auto``,
        or, with neither set, every scene's ``render.spp: auto``): the fewest that keep the Monte
        Carlo noise under the scenario's ``target_noise_ratio`` of the sensor's, measured once on
        the plan's nearest and farthest frames and kept in ``out_dir/spp_auto/``.
    render_first : bool
        Run every render before any scoring (default); False scores a chunk as soon as its
        frames exist, beside the next render (the order before, kept for comparison).
    """
    started = _dt.datetime.now(_dt.timezone.utc)
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if frames is not None or negatives is not None:
        sc = sc.with_frames(frames, negatives)
    if spp is None:
        spp = sc.spp
    auto_spp = spp == "auto"
    if spp is not None and not auto_spp and (isinstance(spp, bool) or not isinstance(spp, int)
                                             or not 1 <= spp <= MAX_SAMPLES_PER_PIXEL):
        raise DeckmarkError(f"expected a whole number of samples per pixel from 1 to {MAX_SAMPLES_PER_PIXEL} "
                            f"or 'auto', got {spp!r}", source="--spp")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or not 1 <= workers <= MAX_LOCAL_WORKERS):
        raise DeckmarkError(f"expected a whole number of worker threads from 1 to {MAX_LOCAL_WORKERS}, "
                            f"got {workers!r}", source="--workers")
    if scheduler is not None:
        check_scheduler_address(scheduler)  # an empty or malformed address, before any work
    plan = build_plan(sc)  # validates every frame and configuration: nothing is written before
    out_dir = Path(out_dir)
    if spp is None and plan.scenes and all(s.render.spp == "auto" for s in plan.scenes):
        auto_spp = True   # the base scene's render.spp: auto, chosen once for the run, not per frame
    spp_choice = None
    frames_root = Path(frames_dir) if frames_dir is not None else out_dir
    for folder, option in ((out_dir, "-o"), (frames_root, "--frames-dir")):
        check_output_folder(folder, option)
    frames_dir = frames_root / "frames"
    if auto_spp:
        spp_choice = _spp_by_noise(plan, out_dir, sc.target_noise_ratio)
        spp = spp_choice.spp
    tasks = part_tasks(plan, out_dir.resolve())

    timing: dict[str, float] = {}

    def run(c: Any) -> tuple[list[Any], list[dict]]:
        t_submit = time.perf_counter()
        tag = uuid.uuid4().hex[:12]  # task keys unique to this run, on a shared scheduler too
        renders = [c.submit(render_task, scene, str(frames_root.resolve()), spp, spp_choice, key=f"render-{tag}-{i}",
                            pure=False)
                   for i, scene in enumerate(plan.scenes)]

        def submit_parts() -> list[Any]:
            return [c.submit(score_part, task, *[renders[i] for i in chunk], key=f"part-{tag}-{j}", pure=False)
                    for j, (task, chunk) in enumerate(tasks)]

        # Every render before any part: Dr.Jit's pool already uses every core, so a part scored
        # beside a render (the detector's threads, the ARM emulator) only slows the render down.
        # Dask's priorities cannot say this: its scheduler holds back the renders not yet running
        # and hands a free thread the parts whose frames exist.
        parts = [] if render_first else submit_parts()
        _wait(c, renders, "render", progress)
        timing["render_s"] = time.perf_counter() - t_submit
        parts = parts or submit_parts()
        outcomes = _wait(c, parts, "score", progress)
        return c.gather(renders), outcomes

    try:
        if client is not None:
            records, outcomes = run(client)
        else:
            with dask_client(scheduler, workers=workers, log_path=out_dir / "dask.log") as c:
                records, outcomes = run(c)
    except DeckmarkError:
        raise
    except Exception as exc:  # the cluster itself failed: a lost scheduler or worker, a cancelled task
        from distributed.client import FutureCancelledError

        if isinstance(exc, OSError) and exc.errno in DISK_FULL:  # not the cluster's fault
            raise DeckmarkError(describe_os_error(exc, exc.filename or out_dir)) from None
        if isinstance(exc, (FutureCancelledError, OSError, TimeoutError)) or type(exc).__name__ in (
                "CommClosedError", "KilledWorker", "CancelledError"):
            raise DeckmarkError(f"the Dask cluster failed mid-run ({type(exc).__name__}); what finished is kept: "
                                f"run the same command again to resume (Dask's log: {out_dir / 'dask.log'})",
                                source="--scheduler" if scheduler else "bench") from None
        raise
    part_ids = [o["part_id"] for o in outcomes]
    tables = results.read_parts(out_dir, part_ids)
    summary = write_tables(out_dir, sc, tables)
    rendered = sum(bool(getattr(r, "rendered", False)) for r in records)
    write_json(out_dir / "scenario.json", sc.to_dict())  # the validated scenario, defaults filled in
    meta = run_metadata(sc, plan, records, spp, started, scheduler or
                        (getattr(client, "scheduler", None) and str(client.scheduler.address)))
    if spp_choice is not None:
        meta["spp_auto"] = spp_choice.truth()
    write_json(out_dir / "run.json", meta)
    written = sum(o["written"] for o in outcomes)
    return RunOutput(out_dir=out_dir, summary=summary, tables=tables, parts_written=written,
                     parts_skipped=len(outcomes) - written, frames_rendered=rendered,
                     render_wall_s=timing.get("render_s", math.nan))


def write_tables(out_dir: Path, sc: Scenario, tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """The run's tables and the CSVs made from them, written into ``out_dir``; returns the summary."""
    summary, by_range, tradeoff, by_wave = summaries(tables, sc)
    for name in results.PART_TABLES:
        results.write_parquet(out_dir / f"{name}.parquet", tables[name])
    results.write_csv(out_dir / "summary.csv", summary)
    results.write_csv(out_dir / "recall_vs_range.csv", by_range)
    results.write_csv(out_dir / "hamming_tradeoff.csv", tradeoff)
    results.write_csv(out_dir / "pose_by_wave.csv", by_wave)
    return summary


def _wait(client: Any, futures: list[Any], what: str, progress: bool) -> list[Any]:
    from distributed import as_completed

    if not futures:
        return []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(futures), desc=what, unit="task", leave=False, dynamic_ncols=True)
    try:
        for future in as_completed(futures):
            if future.status == "error":
                future.result()  # raises the task's exception here
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return [f.result() for f in futures]


def _theory_columns(family: str, bits_corrected: int) -> dict[str, float]:
    """Per-quad false-positive rate of a family (families issue's theory), 1 and 4 rotations."""
    from deckmark.families.registry import load_family
    from deckmark.families.theory import false_positive_rate

    nan = {"theory_fp_per_quad": math.nan, "theory_fp_per_quad_4rot": math.nan}
    if family.startswith(("aruco:", "DICT_")):
        return nan
    try:
        fam = load_family(family)
        nbits, ncodes = fam.layout.nbits, fam.ncodes
        return {"theory_fp_per_quad": false_positive_rate(nbits, ncodes, bits_corrected),
                "theory_fp_per_quad_4rot": false_positive_rate(nbits, ncodes, bits_corrected, rotations=4)}
    except DeckmarkError:
        return nan


def summaries(tables: dict[str, pd.DataFrame], scenario: Scenario
              ) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """summary, recall_vs_range, hamming_tradeoff and pose_by_wave tables of a run."""
    fr = tables["frames"]
    edges = scenario.summary.range_bins_m
    summary = metrics.summarize(fr, tables["poses"], edges_m=edges, recall_threshold=scenario.summary.recall_threshold)
    by_range = metrics.recall_vs_range(fr, edges)
    tradeoff = metrics.hamming_tradeoff(fr, theory=_theory_columns)
    by_wave = metrics.pose_by_wave(fr, tables["poses"], scenario.reference.get("thesis_table_5_3"))
    return summary, by_range, tradeoff, by_wave


def _machine() -> dict[str, Any]:
    info: dict[str, Any] = {"node": platform.node(), "platform": platform.platform(),
                            "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                            "python": platform.python_version()}
    try:
        import psutil

        info["memory_gib"] = round(psutil.virtual_memory().total / 2**30, 1)
    except ImportError:  # psutil is a dependency; keep run.json writable without it
        pass
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if line.startswith("model name"):
                    info["cpu_model"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return info


def _mean_spp(records: list[Any], spp: int | None) -> float | None:
    """Samples per pixel over the run's frames (``render.mean_spp`` of each frame's truth)."""
    values = [t["render"].get("mean_spp", t["render"].get("spp")) for t in map(_truth, records)
              if isinstance(t.get("render"), dict)]
    values = [float(v) for v in values if isinstance(v, (int, float))]
    return round(sum(values) / len(values), 3) if values else (float(spp) if isinstance(spp, int) else None)


def run_metadata(sc: Scenario, plan: Plan, records: list[Any], spp: int | None, started: _dt.datetime,
                 scheduler: str | None) -> dict[str, Any]:
    """``run.json``: what was run, on what, when (the reports show it)."""
    first = _truth(records[0]) if records else {}
    render_info = first.get("render") if isinstance(first.get("render"), dict) else {}
    n_neg = sum(f.is_negative for f in plan.frames)
    return {
        "scenario": sc.name,
        "scenario_file": sc.source,
        "description": sc.description,
        "frames": len(plan.frames),
        "positive_frames_per_layout": sc.positive_frames_per_layout,
        "negative_frames": n_neg,
        "layouts": [layout.name for layout in sc.layouts],
        "configurations": len(plan.configs),
        "spp": render_info.get("spp", spp),
        # the edge pass (render/refine.py): samples at the edge pixels, and per pixel over all frames
        "edge_spp": render_info.get("edge_spp"),
        "mean_spp": _mean_spp(records, spp),
        "render_variant": render_info.get("variant"),
        "render_code_version": render_info.get("code_version"),
        "camera": (first.get("camera") or {}).get("name"),
        "camera_model": first.get("camera"),
        "scheduler": scheduler or "in-process LocalCluster",
        "machine": _machine(),
        "deckmark_version": __version__,
        "bench_version": BENCH_VERSION,
        "started_utc": started.isoformat(timespec="seconds"),
        "finished_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
