"""Count: one emulated run of the ARM driver on a set of frames, and what it reports.

Debian's ``qemu-arm`` runs the driver with our TCG plugin (``csrc/armcost_plugin.c``), which
adds up the instructions of every translation block executed, per guest thread, between
marker calls placed around the detector set-up (the decode table) and around every
``apriltag_detector_detect`` call. The tasks build runs the library's workerpool tasks one
after another between task markers, so every count is exact and identical run to run.

The configuration is the bench's own ``DetectorConfig``: the driver sets every libapriltag
field of it (:data:`DRIVER_FIELDS`, the quad threshold parameters included), so the ARM build
runs exactly the host detector's configuration. What it cannot run is refused (ArUco/ChArUco)
or flagged (``corner_refinement="edges"``, host post-processing: see :func:`not_counted`).

Memory: the driver's heap high-water mark (every allocation, the decode table included, as
``malloc_usable_size`` reports it) plus its loaded image, capped at the budget's memory: an
allocation beyond it fails as on the camera.
"""

from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from deckmark.errors import DeckmarkError, MissingToolError
from deckmark.families import libapriltag
from deckmark.families.family import Family
from deckmark.families.registry import load_family
from deckmark.families.theory import MAX_BITS_CORRECTED
from deckmark.store import content_hash

from ..detect.apriltag import MAX_CODES, MIN_DECIMATED_SIDE_PX
from ..detect.config import DetectorConfig
from .budget import DEFAULT_BUDGET
from .toolchain import APRILTAG_VERSION, CORTEX_A7_FLAGS, build

MARKERS = ("seg_begin", "seg_end", "task_begin", "task_end", "phase_end")

# The one detector configuration of the bench (deckmark.bench.detect.DetectorConfig): the
# ARM driver is given every field that libapriltag reads, so it runs the host's detector.
#: DetectorConfig fields the ARM driver sets, and the driver option of each (armcost_driver.c).
_DRIVER_OPTIONS: tuple[tuple[str, str], ...] = (
    ("quad_decimate", "-d"), ("quad_sigma", "-s"), ("refine_edges", "-r"), ("decode_sharpening", "-k"),
    ("nthreads", "-t"), ("bits_corrected", "-b"), ("min_cluster_pixels", "-c"), ("max_nmaxima", "-n"),
    ("critical_angle_deg", "-a"), ("max_line_fit_mse", "-e"), ("min_white_black_diff", "-w"), ("deglitch", "-g"))
#: What the ARM run depends on besides the family, the images and the memory cap.
DRIVER_FIELDS: tuple[str, ...] = tuple(name for name, _ in _DRIVER_OPTIONS)
#: The other DetectorConfig fields, and why none of them is an option of the driver:
#: ``detector`` must be "apriltag" and ``family`` is the family run (both checked);
#: ``corner_refinement`` is host post-processing (``not_counted``); ``aruco_params`` are
#: OpenCV's, unused by libapriltag; ``max_decode_table_mb`` is the host's own resource limit
#: (on the ARM target the budget's memory is the limit, the driver's heap cap).
HOST_ONLY_FIELDS: tuple[str, ...] = ("detector", "family", "corner_refinement", "aruco_params",
                                     "max_decode_table_mb")
# MAX_BITS_CORRECTED (families.theory, 3): libapriltag 3.4.5 accepts more, but builds no
# decode table above 3 bits (never decodes).
#: The plugin counts this many guest threads apart (armcost_plugin.c: MAX_VCPUS).
_MAX_VCPUS = 256
CONFIG_SOURCE = "detector configuration"


def as_config(config: Any, *, source: str = CONFIG_SOURCE) -> DetectorConfig:
    """The bench's ``DetectorConfig`` from itself or a mapping of its fields, checked for the ARM build.

    Refused (``DeckmarkError`` naming the field): a detector other than ``"apriltag"`` (the
    ARM build is libapriltag's C code; OpenCV's ArUco/ChArUco are not in it) and
    ``bits_corrected`` above ``MAX_BITS_CORRECTED``. ``corner_refinement="edges"`` is
    accepted and flagged: see ``not_counted``.
    """
    if isinstance(config, dict):
        config = DetectorConfig.from_dict(config, source=source)
    if not isinstance(config, DetectorConfig):
        raise DeckmarkError(f"expected a deckmark.bench.detect.DetectorConfig or a mapping of its fields, got "
                            f"{type(config).__name__}", source=source, field="config")
    if config.detector != "apriltag":
        raise DeckmarkError(f"detector {config.detector!r} cannot be costed: the ARM build runs libapriltag "
                            f"{APRILTAG_VERSION} only; expected 'apriltag'", source=source, field="detector")
    if config.bits_corrected > MAX_BITS_CORRECTED:
        raise DeckmarkError(f"{config.bits_corrected}; libapriltag corrects 0 to {MAX_BITS_CORRECTED} bits",
                            source=source, field="bits_corrected")
    return config


def driver_args(config: DetectorConfig) -> list[str]:
    """The driver's options for every field in ``DRIVER_FIELDS`` (floats as exact repr)."""
    args = []
    for name, option in _DRIVER_OPTIONS:
        value = getattr(config, name)
        if isinstance(value, bool):
            text = str(int(value))
        elif isinstance(value, float):
            text = repr(value)       # round-trips: the driver's strtod gets the host's double
        else:
            text = str(int(value))
        args += [option, text]
    return args


def driver_key(config: DetectorConfig) -> dict[str, Any]:
    """The fields that change the ARM run (the cache key's part of the configuration)."""
    return {name: getattr(config, name) for name in DRIVER_FIELDS}


def not_counted(config: DetectorConfig) -> str:
    """What of the host detector's work the ARM count leaves out ('' if nothing).

    ``corner_refinement="edges"`` re-fits the corners in host Python (numpy and OpenCV
    after libapriltag returns); it is not part of the ARM build, so the cost is that of
    libapriltag's detection alone, which every record then says in ``not_counted`` and
    ``reason``.
    """
    if config.corner_refinement == "edges":
        return ("not counted: corner_refinement 'edges' is host Python post-processing, not in the ARM build; "
                "the cost is libapriltag's detection alone")
    return ""


def resolve_family(config: DetectorConfig, family: Any, source: str):
    """The family the driver runs: the config's, or a ``Family`` object of the same name."""
    if family is None:
        return as_family(config.family)
    if not isinstance(family, Family):
        raise DeckmarkError(f"family= takes a Family object, got {type(family).__name__}; give a family name or "
                            f"path as the configuration's family", source=source, field="family")
    same = config.family == family.name
    if not same:
        try:
            same = load_family(config.family).name == family.name
        except DeckmarkError:
            same = False
    if not same:
        raise DeckmarkError(f"the configuration names family {config.family!r} but the Family object given is "
                            f"{family.name!r}; expected the same family", source=source, field="family")
    return family


def read_image(item: Any, index: int) -> tuple[np.ndarray, str]:
    if isinstance(item, np.ndarray):
        where = f"images[{index}]"
        image = item
    else:
        where = str(item)
        path = Path(item)
        if not path.is_file():
            raise DeckmarkError("no such image file; expected an 8-bit grayscale PGM or PNG", source=where)
        if path.suffix.lower() not in (".pgm", ".png"):
            raise DeckmarkError(f"unsupported image type {path.suffix!r}; expected an 8-bit grayscale .pgm or .png",
                                source=where, field="format")
        from deckmark.images import imread_quiet

        image = imread_quiet(path)
        if image is None:
            raise DeckmarkError("not a readable image; expected an 8-bit grayscale PGM or PNG", source=where,
                                field="format")
    if image.dtype != np.uint8:
        raise DeckmarkError(f"pixel type {image.dtype}; expected 8-bit (uint8)", source=where, field="dtype")
    if image.ndim != 2:
        raise DeckmarkError(f"shape {image.shape}; expected one grayscale channel (height, width)", source=where,
                            field="shape")
    if min(image.shape) < 8 or max(image.shape) > 8192:
        raise DeckmarkError(f"size {image.shape[1]}x{image.shape[0]}; expected 8 to 8192 pixels a side",
                            source=where, field="shape")
    return np.ascontiguousarray(image), where


def write_pgm(path: Path, image: np.ndarray) -> None:
    """An 8-bit binary PGM (P5, maxval 255), as the driver reads it."""
    header = f"P5\n{image.shape[1]} {image.shape[0]}\n255\n".encode()
    path.write_bytes(header + np.ascontiguousarray(image, dtype=np.uint8).tobytes())


def as_family(family: Any):
    """A ``Family`` from itself, a family name or a family JSON path."""
    if isinstance(family, Family):
        return family
    if isinstance(family, (str, Path)):
        return load_family(str(family))
    raise DeckmarkError(f"{family!r}; expected a family name, a family JSON path or a Family", source="family")


def write_family_text(family, path: Path) -> None:
    """The family in the driver's text format (see ``read_family_text`` in armcost_driver.c)."""
    layout = family.layout
    name = re.sub(r"[^A-Za-z0-9_.,\[\]-]", "_", family.name)   # one token for fscanf
    lines = [f"DMFAM1 {name} {family.ncodes} {layout.nbits} "
             f"{family.h} {layout.width_at_border} {layout.total_width} {int(bool(layout.reversed_border))}",
             " ".join(str(int(v)) for v in layout.bit_x),
             " ".join(str(int(v)) for v in layout.bit_y)]
    lines += [f"{int(c):x}" for c in family.codes]
    path.write_text("\n".join(lines) + "\n")


# The driver's static glibc reads its environment when it starts (LD_LIBRARY_PATH among
# others) and allocates for it, which moves every later heap block: the detector's own
# allocations, the alignment its memcpy and memset run at, and so the count and the heap's
# high-water mark. Importing cv2 puts LD_LIBRARY_PATH in the caller's environment, which
# changed the thesis frame's count by 903 of 30.5 M instructions. So the driver runs with an
# empty environment, from the folder of its inputs, under fixed relative names: the count is
# the same whatever the caller's environment and wherever the checkout and its cache are.
GUEST_ENV: dict[str, str] = {}
DRIVER_NAME = "armcost_driver"


def _write_inputs(tmpdir: Path, loaded: Sequence[tuple[np.ndarray, str]], family) -> tuple[list[str], list[str]]:
    """The images as PGM files and the driver's family option (a built-in by name, else a text
    file), named relative to ``tmpdir``, where the driver runs."""
    names = []
    for k, (image, _) in enumerate(loaded):
        names.append(f"frame{k:05d}.pgm")
        write_pgm(tmpdir / names[-1], image)
    if family.name in libapriltag.BUILTIN_NAMES:
        return names, ["-f", family.name]
    write_family_text(family, tmpdir / "family.txt")
    return names, ["-F", "family.txt"]


def family_key(family) -> str:
    layout = family.layout
    return content_hash(family.name, layout.string, layout.width_at_border, layout.total_width,
                        bool(layout.reversed_border), list(layout.bit_x), list(layout.bit_y), int(family.h),
                        hashlib.sha256(np.asarray(family.codes, dtype=np.uint64).tobytes()).hexdigest(),
                        np.asarray(family.ids).tolist())


@dataclass
class Segment:
    """One counted segment: instructions per guest thread (vCPU index -> count), and its tasks."""

    per_vcpu: dict[int, int]
    phases: list[list[int]] = field(default_factory=list)

    @property
    def total(self) -> int:
        return sum(self.per_vcpu.values())


@dataclass
class DriverRun:
    status: str                       # "ok", "nomem"
    family_name: str
    setup: Segment | None
    frames: list[Segment]
    detections: list[list[dict]]      # per frame: id (the family's original id), hamming, margin, center, corners
    nquads: list[int]                 # per frame: candidate quads examined (libapriltag's td->nquads)
    heap_peak_bytes: int
    image_bytes: int
    wall_s: float


def parse_plugin(text: str) -> list[Segment]:
    segments: list[Segment] = []
    phases: list[list[int]] = []
    current: list[int] = []
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "T":
            current.append(int(parts[1]))
        elif parts[0] == "P":
            phases.append(current)
            current = []
        elif parts[0] == "W":
            raise DeckmarkError(f"counting plugin: {line[2:]}", source="armcost", field="plugin")
        elif parts[0] == "S":
            per = {int(v): int(n) for v, n in (p.split(":") for p in parts[2:])}
            segments.append(Segment(per, phases))
            phases, current = [], []
    return segments


def _parse_driver(stdout: str, ids: np.ndarray) -> tuple[str, str, list[list[dict]], list[int], int]:
    status, name, heap = "", "", 0
    frames: list[list[dict]] = []
    nquads: list[int] = []
    for line in stdout.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "family":
            name = parts[1]
        elif parts[0] == "setup":
            status = parts[1]
        elif parts[0] == "frame":
            frames.append([])
            nquads.append(int(parts[3]))
        elif parts[0] == "det":
            v = [float(x) for x in parts[4:]]
            index = int(parts[2])
            frames[int(parts[1])].append({
                "id": int(ids[index]) if ids is not None else index,
                "hamming": int(parts[3]),
                "decision_margin": v[0],
                "center": (v[1], v[2]),
                "corners": np.array(v[3:11]).reshape(4, 2),
            })
        elif parts[0] == "heap":
            heap = int(parts[1])
    return status, name, frames, nquads, heap


def run_driver(images: Sequence[Any], config: DetectorConfig | dict, *, family: Any = None,
               memory_mb: float = DEFAULT_BUDGET.memory_mb, threads: str = "tasks", count: bool = True,
               timeout_s: float | None = None, per_vcpu: bool | None = None,
               flags: Sequence[str] = CORTEX_A7_FLAGS) -> DriverRun:
    """Run the ARM driver under qemu-arm (with the counting plugin unless ``count`` is False).

    Parameters
    ----------
    images : sequence of (H, W) uint8 arrays or PGM/PNG paths
    config : deckmark.bench.detect.DetectorConfig or dict of its fields
        The driver runs ``config.family`` with every libapriltag field of the config
        (``DRIVER_FIELDS``), as the host's ``make_detector(config)`` does; see ``as_config``
        for what is refused. ``corner_refinement`` is host post-processing and not run.
    family : Family, optional
        A family object (e.g. built in memory) to run instead of loading ``config.family``;
        its name must be the configuration's family.
    memory_mb : float
        Heap cap, MiB: an allocation beyond it fails (as on a camera with that much RAM).
    threads : {"tasks", "real"}
        ``tasks``: the counted build (tasks serially between markers; exact, repeatable).
        ``real``: the library's pthread workerpool; per-thread counts vary with scheduling.
    timeout_s : float, optional
        Wall-clock limit of the emulated run; default 120 s + 30 s per image.
    per_vcpu : bool, optional
        The plugin's per-thread callback counting; default only for ``threads="real"``
        (the tasks build has one guest thread, counted exactly by the faster inline add).
    flags : sequence of str
        ARM compiler flags of the build to run (``CORTEX_A7_FLAGS``, the model's).

    Returns
    -------
    DriverRun
        Its detections carry libapriltag's own pixel coordinates (pixel centres at
        ``i + 0.5``); the host's ``Detection`` records are 0.5 px lower (OpenCV's convention).
    """
    config = as_config(config)
    fam = resolve_family(config, family, CONFIG_SOURCE)
    if fam.ncodes > MAX_CODES:
        raise DeckmarkError(f"{fam.ncodes} codes; libapriltag decodes at most {MAX_CODES}", source=fam.name,
                            field="codes")
    if threads == "real" and config.nthreads >= _MAX_VCPUS:
        raise DeckmarkError(f"{config.nthreads}; the real-threads run counts at most {_MAX_VCPUS - 1} workers",
                            source=CONFIG_SOURCE, field="nthreads")
    loaded = [read_image(im, i) for i, im in enumerate(images)]
    if not loaded:
        raise DeckmarkError("no images given; expected at least one", source="images")
    for image, where in loaded:
        # the host detector refuses these too (libapriltag 3.4.5 crashes on them)
        if min(image.shape) < MIN_DECIMATED_SIDE_PX * max(1.0, config.quad_decimate):
            raise DeckmarkError(f"size {image.shape[1]}x{image.shape[0]} is too small for quad_decimate = "
                                f"{config.quad_decimate:g}; expected at least {MIN_DECIMATED_SIDE_PX} pixels a side "
                                f"after decimation", source=where, field="shape")
    b = build(flags=flags)
    driver = {"tasks": b.driver_tasks, "real": b.driver_threads}.get(threads)
    if driver is None:
        raise DeckmarkError(f"{threads!r}; expected 'tasks' or 'real'", source="run_driver", field="threads")
    timeout = timeout_s if timeout_s is not None else 120.0 + 30.0 * len(loaded)
    with tempfile.TemporaryDirectory(prefix="armcost-") as tmp:
        tmpdir = Path(tmp)
        paths, fam_args = _write_inputs(tmpdir, loaded, fam)
        cmd = [b.qemu_arm]
        counts_path = tmpdir / "counts.txt"
        if count:
            markers = b.markers[driver.name]
            # the tasks build runs one guest thread: the plugin's fast inline counter is exact
            arg = ",".join([f"{b.plugin}", f"out={counts_path}", f"per_vcpu={int(threads == 'real' if per_vcpu is None else per_vcpu)}"]
                           + [f"{m}={markers[m]:#x}" for m in MARKERS])
            cmd += ["-plugin", arg, "-d", "plugin"]
        (tmpdir / DRIVER_NAME).symlink_to(driver)
        cmd += [DRIVER_NAME, *driver_args(config), "-m", repr(float(memory_mb)), *fam_args, *paths]
        t0 = time.perf_counter()
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=tmpdir, env=GUEST_ENV)
        except subprocess.TimeoutExpired:
            raise DeckmarkError(f"the emulated run took longer than {timeout:.0f} s and was stopped; use fewer or "
                                f"smaller images, or a larger timeout", source="armcost", field="timeout_s") from None
        wall = time.perf_counter() - t0
        status, name, detections, nquads, heap = _parse_driver(res.stdout, fam.ids)
        if res.returncode not in (0, 3) or status not in ("ok", "nomem"):
            message = (res.stderr.strip().splitlines() or [f"exit status {res.returncode}"])[-1]
            raise DeckmarkError(f"the ARM driver failed: {message}", source=fam.name, field="family")
        segments = parse_plugin(counts_path.read_text()) if count else []
    setup = segments[0] if segments else None
    frames = segments[1:]
    if count and status == "ok" and len(frames) != len(loaded):
        raise DeckmarkError(f"counted {len(frames)} frames of {len(loaded)}", source="armcost", field="plugin")
    return DriverRun(status=status, family_name=name, setup=setup, frames=frames, detections=detections,
                     nquads=nquads, heap_peak_bytes=heap, image_bytes=b.image_bytes[driver.name], wall_s=wall)


def callgrind_instructions(images: Sequence[Any], config: DetectorConfig | dict, *, family: Any = None,
                           timeout_s: float = 300.0) -> int:
    """x86-64 instructions of the same detect calls, counted by valgrind's callgrind.

    The host build of the same driver, with the same options (``driver_args(config)``), run
    single-threaded with collection switched on only inside ``apriltag_detector_detect``. A
    sanity check of the ARM counts, not a model input.
    """
    config = as_config(config)
    if config.nthreads != 1:
        raise DeckmarkError("callgrind comparison runs single-threaded; expected nthreads 1", source="callgrind",
                            field="nthreads")
    fam = resolve_family(config, family, CONFIG_SOURCE)
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        raise MissingToolError("valgrind not found; apt-get install valgrind", source="armcost", field="tools")
    b = build()
    loaded = [read_image(im, i) for i, im in enumerate(images)]
    with tempfile.TemporaryDirectory(prefix="armcost-cg-") as tmp:
        tmpdir = Path(tmp)
        paths, fam_args = _write_inputs(tmpdir, loaded, fam)
        out = tmpdir / "callgrind.out"
        cmd = [valgrind, "--tool=callgrind", "--toggle-collect=apriltag_detector_detect",
               f"--callgrind-out-file={out}", str(b.host_driver), *driver_args(config), *fam_args, *paths]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, cwd=tmpdir)
        if res.returncode != 0:
            raise DeckmarkError(f"callgrind run failed: {res.stderr.strip()[-300:]}", source="callgrind")
        m = re.search(r"^summary:\s*(\d+)", out.read_text(), re.M)
        if m is None:
            raise DeckmarkError("callgrind wrote no summary line", source=str(out))
        return int(m.group(1))
