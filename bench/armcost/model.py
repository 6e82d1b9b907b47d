"""Emulated JeVois A33 (Cortex-A7) cost of an AprilTag detector configuration.

The thesis's camera, a JeVois A33, ran AprilTag on its own quad-core Cortex-A7 at 1.35 GHz
and reached 48 Hz at 640x480 (Nicholson 2022, section 3.3). Host timings cannot say whether
another layout or setting keeps that rate, so this module runs the detector's own C code
compiled for ARMv7 and counts what it executes:

1. **Build** (``build``): AprilTag C 3.4.5, the version the host wheel ships, taken from the
   ``apriltag-python`` source distribution, cross-compiled with Debian's
   ``arm-linux-gnueabihf-gcc`` using ``CORTEX_A7_FLAGS``, linked ``-static -no-pie`` with our
   driver (``csrc/armcost_driver.c``). The instruction count depends on these flags
   (Debian's generic armhf flags, ``GENERIC_ARMHF_FLAGS``, executed 19% more: 36.4 M against
   30.5 M instructions for the thesis frame of ``recursive_array_image``, decimate 2, one
   thread, as ``bench/speed/armcost_speed.py`` counts them), so they are part of the model and
   are written into every record.
2. **Count** (``run_driver``): Debian's ``qemu-arm`` runs the driver with our TCG plugin
   (``csrc/armcost_plugin.c``), which adds up the instructions of every translation block
   executed, per guest thread, between marker calls placed around the detector set-up (the
   decode table) and around every ``apriltag_detector_detect`` call. The tasks build runs the
   library's workerpool tasks one after another between task markers, so every count is exact
   and identical run to run. The configuration is the bench's own
   (``deckmark.bench.detect.DetectorConfig``): the driver sets every libapriltag field of it
   (``DRIVER_FIELDS``, the quad threshold parameters included), so the ARM build runs
   exactly the host detector's configuration. What it cannot run is refused (ArUco/ChArUco)
   or flagged (``corner_refinement="edges"``, host post-processing: see ``not_counted``).
3. **Model** (``frame_costs``): the measured tasks of each workerpool phase are placed on
   ``nthreads`` cores the way the pool's workers take them (in order, each free worker takes
   the next one); the frame's critical path is the serial part plus each phase's longest
   worker. Time on the A33 = critical-path instructions / (IPC x clock).
4. **Memory**: the driver's heap high-water mark (every allocation, the decode table
   included, as ``malloc_usable_size`` reports it) plus its loaded image, capped at the
   budget's memory: an allocation beyond it fails as on the camera, and the configuration is
   reported as not fitting, with the reason.

The model's one free parameter is the IPC (instructions per cycle), ``DEFAULT_IPC``;
``calibrate_ipc`` derives it from a frame rate measured on a real camera.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import heapq
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from deckmark.errors import DeckmarkError, MissingToolError
from deckmark.families.theory import MAX_BITS_CORRECTED, decode_table_bytes
from deckmark.store import content_hash, write_json

from ..detect.apriltag import MAX_CODES, MIN_DECIMATED_SIDE_PX
from ..detect.config import THESIS_BITS_CORRECTED, THESIS_FAMILY, DetectorConfig

# --- the model's stated constants -------------------------------------------------------

APRILTAG_VERSION = "3.4.5"
#: PyPI package whose source distribution carries AprilTag C of the host wheel's version.
SDIST_PACKAGE = "apriltag-python"
#: Its build backend: ``pip download`` prepares metadata, which needs the backend importable.
SDIST_BACKEND = "scikit-build-core"

#: The Cortex-A7 build (JeVois A33 core: ARMv7-A, VFPv4 + NEON, hard-float ABI).
CORTEX_A7_FLAGS: tuple[str, ...] = ("-mcpu=cortex-a7", "-mfpu=neon-vfpv4", "-mfloat-abi=hard", "-O2")
#: Debian armhf's baseline (ARMv7-A, Thumb-2, VFPv3-D16, no NEON): what a distribution
#: package of libapriltag is built for. Only for comparison (``bench/speed/armcost_speed.py``).
GENERIC_ARMHF_FLAGS: tuple[str, ...] = ("-march=armv7-a", "-mthumb", "-mfpu=vfpv3-d16", "-mfloat-abi=hard", "-O2")
#: As CMake's Release build of the library, but at -O2 (asserts off) and C99 with GNU extensions.
LIBRARY_FLAGS: tuple[str, ...] = ("-std=gnu99", "-DNDEBUG", "-D_GNU_SOURCE")

A33_CLOCK_HZ = 1.35e9          # Allwinner A33 as clocked in the JeVois-A33 (issue 5, thesis camera)
A33_CORES = 4                  # quad-core Cortex-A7
#: Instructions per cycle of the Cortex-A7. A nominal 1.0: the core is in-order and can
#: dual-issue only some instruction pairs (ARM Cortex-A7 MPCore Technical Reference Manual),
#: so its IPC is below 2; no measured A33 value is built in.
#: Replace it with ``calibrate_ipc`` (``deckmark armcost calibrate``) from a camera measurement.
DEFAULT_IPC = 1.0

#: The 32-bit target's whole address space: no allocation can be larger.
ADDRESS_SPACE_BYTES = 2**32
# sizeof(struct quick_decode_entry) is 16 bytes on ARM EABI too (uint64 rcode, uint16 id,
# uint8 hamming, uint8 rotation, padded to the 8-byte alignment of uint64), so the host's
# decode_table_bytes (families.theory) holds on the target.
MIB = 1024 * 1024

#: Bumped whenever the driver, plugin or model changes what a cached result means.
CODE_VERSION = "armcost-2"

_C_DIR = Path(__file__).resolve().parent / "csrc"
_C_SOURCES = ("armcost_driver.c", "armcost_markers.c", "armcost_alloc.c", "armcost_tasks.c",
              "armcost_plugin.c", "armcost_markers.h")
_WRAP = ("-Wl,--wrap=malloc", "-Wl,--wrap=calloc", "-Wl,--wrap=realloc", "-Wl,--wrap=free")
_MARKERS = ("seg_begin", "seg_end", "task_begin", "task_end", "phase_end")
_MARKER_SYMBOLS = {"seg_begin": "armcost_segment_begin", "seg_end": "armcost_segment_end",
                   "task_begin": "armcost_task_begin", "task_end": "armcost_task_end",
                   "phase_end": "armcost_phase_end"}

_APT_HINT = ("install Debian's packages: apt-get install qemu-user gcc-arm-linux-gnueabihf "
             "(or run 'make test', which runs scripts/setup.d/30-armcost.sh as root)")


def cache_dir() -> Path:
    """``.cache/armcost`` in the repository (``DECKMARK_ARMCOST_CACHE`` overrides it)."""
    env = os.environ.get("DECKMARK_ARMCOST_CACHE")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / ".cache" / "armcost"


# --- budget and configuration -----------------------------------------------------------

@dataclass(frozen=True)
class Budget:
    """What a frame must fit in: rate, memory, and the processor that runs it.

    Parameters
    ----------
    rate_hz : float
        Required frame rate, Hz (thesis camera: 48).
    memory_mb : float
        Memory available to the detector, MiB (JeVois A33: 256).
    clock_hz : float
        Core clock, Hz (A33: 1.35e9).
    cores : int
        Cores the detector's threads may use (A33: 4).
    ipc : float
        Instructions per cycle of one core (``DEFAULT_IPC``).
    """

    rate_hz: float = 48.0
    memory_mb: float = 256.0
    clock_hz: float = A33_CLOCK_HZ
    cores: int = A33_CORES
    ipc: float = DEFAULT_IPC

    def __post_init__(self) -> None:
        for name in ("rate_hz", "memory_mb", "clock_hz", "ipc"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise DeckmarkError(f"{value!r}; expected a positive number", source="budget", field=name)
        if isinstance(self.cores, bool) or not isinstance(self.cores, int) or self.cores < 1:
            raise DeckmarkError(f"{self.cores!r}; expected a whole number >= 1", source="budget", field="cores")


DEFAULT_BUDGET = Budget()

_QUANTITY = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-zA-Z]+)\s*$")
_UNITS = {
    "hz": ("rate_hz", 1.0), "khz": ("rate_hz", 1e3),
    "mb": ("memory_mb", 1.0), "mib": ("memory_mb", 1.0), "gb": ("memory_mb", 1024.0), "gib": ("memory_mb", 1024.0),
    "kb": ("memory_mb", 1 / 1024), "kib": ("memory_mb", 1 / 1024),
    "mhz": ("clock_hz", 1e6), "ghz": ("clock_hz", 1e9),
    "cores": ("cores", 1), "core": ("cores", 1),
    "ipc": ("ipc", 1.0),
}


def parse_budget(text: str, *, base: Budget = DEFAULT_BUDGET, source: str = "--budget") -> Budget:
    """A budget from ``"48hz,256mb"``; items may also be ``1.2ghz``, ``2cores``, ``0.8ipc``.

    Memory units are binary (``mb`` = MiB, as the camera's 256 MB of RAM). A rate below
    1 kHz is given in ``hz``; items not given keep ``base``'s value.
    """
    values: dict[str, Any] = {}
    for item in str(text).split(","):
        if not item.strip():
            continue
        m = _QUANTITY.match(item)
        unit = m.group(2).lower() if m else None
        if m is None or unit not in _UNITS:
            raise DeckmarkError(f"{item.strip()!r}; expected items like 48hz, 256mb, 1.35ghz, 4cores, 1.0ipc",
                                source=source, field="budget")
        name, scale = _UNITS[unit]
        if name in values:
            raise DeckmarkError(f"{name} given twice", source=source, field="budget")
        value = float(m.group(1)) * scale
        if name == "cores":
            if value != int(value):
                raise DeckmarkError(f"{item.strip()!r}; cores must be a whole number", source=source, field="budget")
            value = int(value)
        values[name] = value
    if not values:
        raise DeckmarkError(f"{text!r} is empty; expected e.g. 48hz,256mb", source=source, field="budget")
    try:
        return dataclasses.replace(base, **values)
    except DeckmarkError as exc:
        raise DeckmarkError(exc.message, source=source, field=exc.field) from None


# The one detector configuration of the bench (deckmark.bench.detect.DetectorConfig): the
# ARM driver is given every field that libapriltag reads, so it runs the host's detector.

#: DetectorConfig fields the ARM driver sets, and the driver option of each (armcost_driver.c).
_DRIVER_OPTIONS: tuple[tuple[str, str], ...] = (
    ("quad_decimate", "-d"), ("quad_sigma", "-s"), ("refine_edges", "-r"), ("decode_sharpening", "-k"),
    ("nthreads", "-t"), ("bits_corrected", "-b"), ("min_cluster_pixels", "-c"), ("max_nmaxima", "-n"),
    ("critical_angle_rad", "-a"), ("max_line_fit_mse", "-e"), ("min_white_black_diff", "-w"), ("deglitch", "-g"))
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


def _resolve_family(config: DetectorConfig, family: Any, source: str):
    """The family the driver runs: the config's, or a ``Family`` object of the same name."""
    from deckmark.families.family import Family
    from deckmark.families.registry import load_family
    if family is None:
        return _load_family(config.family)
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


# --- tools and build --------------------------------------------------------------------

@dataclass(frozen=True)
class Tools:
    arm_cc: str
    arm_nm: str
    host_cc: str
    qemu_arm: str


def find_tools() -> Tools:
    """The cross-compiler, qemu-arm and a host C compiler; ``MissingToolError`` saying what to install."""
    found = {name: shutil.which(name) for name in ("arm-linux-gnueabihf-gcc", "arm-linux-gnueabihf-nm",
                                                    "qemu-arm")}
    host = shutil.which("gcc") or shutil.which("cc")
    missing = [n for n, p in found.items() if p is None]
    if missing:
        raise MissingToolError(f"{', '.join(missing)} not found; {_APT_HINT}", source="armcost", field="tools")
    if host is None:
        raise MissingToolError("no host C compiler (gcc) to build the QEMU plugin; apt-get install gcc",
                               source="armcost", field="tools")
    libc = subprocess.run([found["arm-linux-gnueabihf-gcc"], "-print-file-name=libc.a"], capture_output=True,
                          text=True, timeout=30).stdout.strip()
    if not os.path.isabs(libc) or not os.path.exists(libc):
        raise MissingToolError("the armhf C library for static linking is missing; "
                               "apt-get install libc6-dev-armhf-cross", source="armcost", field="tools")
    return Tools(found["arm-linux-gnueabihf-gcc"], found["arm-linux-gnueabihf-nm"], host, found["qemu-arm"])


@functools.lru_cache(maxsize=None)
def _tool_version(exe: str) -> str:
    out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=30)
    return out.stdout.splitlines()[0] if out.stdout else ""


@dataclass(frozen=True)
class Build:
    """What ``build`` produced (all under ``.cache/armcost/build-<hash>/``)."""

    dir: Path
    driver_tasks: Path       # ARM, workerpool tasks run serially between markers (the counted build)
    driver_threads: Path     # ARM, the library's own pthread workerpool (cross-check only)
    host_driver: Path        # x86-64, same sources, library workerpool (native timing, callgrind)
    plugin: Path
    markers: dict            # binary name -> {marker: address}
    image_bytes: dict        # binary name -> bytes of its loaded segments (text + data + bss)
    flags: tuple[str, ...]
    qemu_arm: str
    id: str


def _source_dir() -> Path:
    return cache_dir() / "src" / f"apriltag-{APRILTAG_VERSION}"


def fetch_source(*, quiet: bool = True) -> Path:
    """AprilTag C from the ``apriltag-python==3.4.5`` source distribution, unpacked once.

    ``pip download`` of an sdist prepares its metadata, which needs the build backend; a
    small virtual environment under the cache holds it so the project's own is untouched.
    """
    dest = _source_dir()
    if (dest / "apriltag.c").is_file():
        return dest
    root = cache_dir()
    root.mkdir(parents=True, exist_ok=True)
    venv = root / "fetchenv"
    py = venv / "bin" / "python"
    def run(cmd: list[str], what: str) -> None:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
        if res.returncode != 0:
            tail = (res.stderr or res.stdout).strip().splitlines()[-3:]
            raise MissingToolError(f"{what} failed: {' / '.join(tail)}", source="armcost", field="source")
    if not py.exists():
        run([sys.executable, "-m", "venv", str(venv)], "creating the fetch environment")
    if subprocess.run([str(py), "-c", "import scikit_build_core"], capture_output=True).returncode != 0:
        run([str(py), "-m", "pip", "install", "-q", SDIST_BACKEND], f"pip install {SDIST_BACKEND}")
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        run([str(py), "-m", "pip", "download", "-q", "--no-deps", "--no-binary", ":all:", "--no-build-isolation",
             f"{SDIST_PACKAGE}=={APRILTAG_VERSION}", "-d", tmp], f"pip download {SDIST_PACKAGE}=={APRILTAG_VERSION}")
        archives = list(Path(tmp).glob("*.tar.gz"))
        if not archives:
            raise MissingToolError(f"pip download gave no source archive of {SDIST_PACKAGE}", source="armcost",
                                   field="source")
        with tarfile.open(archives[0]) as tar:
            try:
                tar.extractall(tmp, filter="data")
            except TypeError:   # Python < 3.11.4 has no extraction filters
                tar.extractall(tmp)
        found = [p.parent for p in Path(tmp).rglob("apriltag.c") if (p.parent / "common" / "workerpool.c").exists()]
        if not found:
            raise MissingToolError(f"{archives[0].name} holds no AprilTag C source", source="armcost", field="source")
        version = re.search(r"project\(apriltag VERSION ([0-9.]+)", (found[0] / "CMakeLists.txt").read_text())
        if not version or version.group(1) != APRILTAG_VERSION:
            raise MissingToolError(f"{archives[0].name} holds AprilTag {version.group(1) if version else '?'}, "
                                   f"expected {APRILTAG_VERSION}", source="armcost", field="source")
        dest.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(dir=dest.parent))
        shutil.copytree(found[0], staging / "src")
        os.replace(staging / "src", dest)
        staging.rmdir()
    return dest


def _library_sources(src: Path) -> list[Path]:
    files = [src / "apriltag.c", src / "apriltag_quad_thresh.c", src / "apriltag_pose.c"]
    files += sorted(src.glob("tag*.c"))
    files += sorted((src / "common").glob("*.c"))
    return files


def _compile_all(jobs: list[list[str]]) -> None:
    def one(cmd: list[str]) -> subprocess.CompletedProcess:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    with ThreadPoolExecutor(max_workers=max(1, min(4, os.cpu_count() or 1))) as pool:
        for cmd, res in zip(jobs, pool.map(one, jobs)):
            if res.returncode != 0:
                raise DeckmarkError(f"compiling failed: {' '.join(cmd[:1] + cmd[-3:])}: {res.stderr.strip()[:800]}",
                                    source="armcost", field="build")


def _loaded_bytes(elf: Path) -> int:
    """Sum of the memory sizes of an ELF's PT_LOAD segments (32- or 64-bit, little-endian)."""
    import struct
    data = elf.read_bytes()
    is64 = data[4] == 2
    if is64:
        phoff, = struct.unpack_from("<Q", data, 0x20)
        phentsize, phnum = struct.unpack_from("<HH", data, 0x36)
    else:
        phoff, = struct.unpack_from("<I", data, 0x1C)
        phentsize, phnum = struct.unpack_from("<HH", data, 0x2A)
    total = 0
    for i in range(phnum):
        off = phoff + i * phentsize
        p_type, = struct.unpack_from("<I", data, off)
        if p_type != 1:
            continue
        memsz = struct.unpack_from("<Q", data, off + 0x28)[0] if is64 else struct.unpack_from("<I", data, off + 0x14)[0]
        total += memsz
    return total


def _marker_addresses(nm: str, binary: Path) -> dict:
    out = subprocess.run([nm, str(binary)], capture_output=True, text=True, timeout=60, check=True).stdout
    symbols = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3:
            symbols[parts[2]] = int(parts[0], 16)
    missing = [s for s in _MARKER_SYMBOLS.values() if s not in symbols]
    if missing:
        raise DeckmarkError(f"{binary.name} lacks marker symbols {missing}", source="armcost", field="build")
    # Thumb functions' symbol values carry bit 0; the plugin clears it too.
    return {m: symbols[s] & ~1 for m, s in _MARKER_SYMBOLS.items()}


_BUILD_CACHE: dict[str, Build] = {}


def build(*, quiet: bool = True, flags: Sequence[str] = CORTEX_A7_FLAGS) -> Build:
    """Fetch AprilTag C 3.4.5 and build the ARM drivers, the host driver and the plugin, once.

    Reuses ``.cache/armcost/build-<hash>/`` when its inputs (our C sources, flags, compiler
    versions) are unchanged. ``flags`` are the ARM compiler's target and optimisation flags
    (the model's are ``CORTEX_A7_FLAGS``). Raises ``MissingToolError`` naming what to install.
    """
    flags = tuple(flags)
    tools = find_tools()
    digest = hashlib.sha256()
    for name in _C_SOURCES:
        digest.update(name.encode() + b"\0" + (_C_DIR / name).read_bytes())
    for part in (APRILTAG_VERSION, flags, LIBRARY_FLAGS, _WRAP, _tool_version(tools.arm_cc),
                 _tool_version(tools.host_cc), _tool_version(tools.qemu_arm)):
        digest.update(repr(part).encode())
    build_id = digest.hexdigest()[:16]
    if build_id in _BUILD_CACHE:
        return _BUILD_CACHE[build_id]
    out = cache_dir() / f"build-{build_id}"
    manifest_path = out / "manifest.json"
    if not manifest_path.is_file():
        import fcntl
        cache_dir().mkdir(parents=True, exist_ok=True)
        # sweep workers may all start here at once: one builds, the others wait for it
        with open(cache_dir() / ".build.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not manifest_path.is_file():
                src = fetch_source(quiet=quiet)
                if not quiet:
                    print(f"armcost: building AprilTag {APRILTAG_VERSION} for Cortex-A7 into {out}",
                          file=sys.stderr)
                tmp = Path(tempfile.mkdtemp(prefix=f".build-{build_id}.", dir=cache_dir()))
                try:
                    _build_into(tmp, src, tools, flags)
                    if out.exists():
                        shutil.rmtree(out)   # a half-finished folder from an interrupted build
                    os.replace(tmp, out)
                except BaseException:
                    shutil.rmtree(tmp, ignore_errors=True)
                    raise
    manifest = json.loads(manifest_path.read_text())
    result = Build(dir=out, driver_tasks=out / "armcost_driver_tasks", driver_threads=out / "armcost_driver_threads",
                   host_driver=out / "armcost_driver_host", plugin=out / "armcost_plugin.so",
                   markers=manifest["markers"], image_bytes=manifest["image_bytes"], flags=tuple(manifest["flags"]),
                   qemu_arm=tools.qemu_arm, id=build_id)
    _BUILD_CACHE[build_id] = result
    return result


def _build_into(out: Path, src: Path, tools: Tools, arm_flags: tuple[str, ...]) -> None:
    lib = _library_sources(src)
    ours = [_C_DIR / n for n in ("armcost_driver.c", "armcost_markers.c", "armcost_alloc.c", "armcost_tasks.c")]
    includes = ["-I", str(src), "-I", str(_C_DIR)]
    jobs = []
    objects: dict[str, dict[str, Path]] = {"arm": {}, "host": {}}
    for target, cc, flags in (("arm", tools.arm_cc, list(arm_flags)), ("host", tools.host_cc, ["-O2"])):
        (out / target).mkdir(parents=True)
        for path in lib + ours:
            rel = path.relative_to(src) if path.is_relative_to(src) else Path("deckmark") / path.name
            obj = out / target / (str(rel).replace("/", "__")[:-2] + ".o")
            objects[target][str(rel)] = obj
            jobs.append([cc, *flags, *LIBRARY_FLAGS, "-w", *includes, "-c", str(path), "-o", str(obj)])
    jobs.append([tools.host_cc, "-O2", "-shared", "-fPIC", "-fvisibility=hidden", "-Wall", "-o",
                 str(out / "armcost_plugin.so"), str(_C_DIR / "armcost_plugin.c")])
    _compile_all(jobs)

    def objs(target: str, tasks: bool) -> list[str]:
        chosen = []
        for rel, obj in objects[target].items():
            if rel == "apriltag_pose.c":
                continue
            if tasks and rel == "common/workerpool.c":
                continue
            if not tasks and rel == "deckmark/armcost_tasks.c":
                continue
            chosen.append(str(obj))
        return chosen

    links = [
        [tools.arm_cc, *arm_flags, "-static", "-no-pie", *_WRAP, *objs("arm", True), "-lm", "-lpthread",
         "-o", str(out / "armcost_driver_tasks")],
        [tools.arm_cc, *arm_flags, "-static", "-no-pie", *_WRAP, *objs("arm", False), "-lm", "-lpthread",
         "-o", str(out / "armcost_driver_threads")],
        [tools.host_cc, "-O2", "-no-pie", *_WRAP, *objs("host", False), "-lm", "-lpthread",
         "-o", str(out / "armcost_driver_host")],
    ]
    _compile_all(links)
    manifest = {
        "apriltag_version": APRILTAG_VERSION,
        "flags": list(arm_flags),
        "library_flags": list(LIBRARY_FLAGS),
        "arm_cc": _tool_version(tools.arm_cc),
        "qemu": _tool_version(tools.qemu_arm),
        "markers": {name: _marker_addresses(tools.arm_nm, out / name)
                    for name in ("armcost_driver_tasks", "armcost_driver_threads")},
        "image_bytes": {name: _loaded_bytes(out / name)
                        for name in ("armcost_driver_tasks", "armcost_driver_threads", "armcost_driver_host")},
    }
    write_json(out / "manifest.json", manifest)


# --- inputs: images and families --------------------------------------------------------

def _read_image(item: Any, index: int) -> tuple[np.ndarray, str]:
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
        import cv2
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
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


def _load_family(family: Any):
    from deckmark.families.family import Family
    from deckmark.families.registry import load_family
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


def _write_inputs(tmpdir: Path, loaded: Sequence[tuple[np.ndarray, str]], family) -> tuple[list[str], list[str]]:
    """The images as PGM files and the driver's family option (a built-in by name, else a text file)."""
    from deckmark.families import libapriltag
    paths = []
    for k, (image, _) in enumerate(loaded):
        p = tmpdir / f"frame{k:05d}.pgm"
        write_pgm(p, image)
        paths.append(str(p))
    if family.name in libapriltag.BUILTIN_NAMES:
        return paths, ["-f", family.name]
    write_family_text(family, tmpdir / "family.txt")
    return paths, ["-F", str(tmpdir / "family.txt")]


def _family_key(family) -> str:
    layout = family.layout
    return content_hash(family.name, layout.string, layout.width_at_border, layout.total_width,
                        bool(layout.reversed_border), list(layout.bit_x), list(layout.bit_y), int(family.h),
                        hashlib.sha256(np.asarray(family.codes, dtype=np.uint64).tobytes()).hexdigest(),
                        np.asarray(family.ids).tolist())


# --- running the driver -----------------------------------------------------------------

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


def _parse_plugin(text: str) -> list[Segment]:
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
    fam = _resolve_family(config, family, CONFIG_SOURCE)
    if fam.ncodes > MAX_CODES:
        raise DeckmarkError(f"{fam.ncodes} codes; libapriltag decodes at most {MAX_CODES}", source=fam.name,
                            field="codes")
    if threads == "real" and config.nthreads >= _MAX_VCPUS:
        raise DeckmarkError(f"{config.nthreads}; the real-threads run counts at most {_MAX_VCPUS - 1} workers",
                            source=CONFIG_SOURCE, field="nthreads")
    loaded = [_read_image(im, i) for i, im in enumerate(images)]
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
                           + [f"{m}={markers[m]:#x}" for m in _MARKERS])
            cmd += ["-plugin", arg, "-d", "plugin"]
        cmd += [str(driver), *driver_args(config), "-m", repr(float(memory_mb)), *fam_args, *paths]
        t0 = time.perf_counter()
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise DeckmarkError(f"the emulated run took longer than {timeout:.0f} s and was stopped; use fewer or "
                                f"smaller images, or a larger timeout", source="armcost", field="timeout_s") from None
        wall = time.perf_counter() - t0
        status, name, detections, nquads, heap = _parse_driver(res.stdout, fam.ids)
        if res.returncode not in (0, 3) or status not in ("ok", "nomem"):
            message = (res.stderr.strip().splitlines() or [f"exit status {res.returncode}"])[-1]
            raise DeckmarkError(f"the ARM driver failed: {message}", source=fam.name, field="family")
        segments = _parse_plugin(counts_path.read_text()) if count else []
    setup = segments[0] if segments else None
    frames = segments[1:]
    if count and status == "ok" and len(frames) != len(loaded):
        raise DeckmarkError(f"counted {len(frames)} frames of {len(loaded)}", source="armcost", field="plugin")
    return DriverRun(status=status, family_name=name, setup=setup, frames=frames, detections=detections,
                     nquads=nquads, heap_peak_bytes=heap, image_bytes=b.image_bytes[driver.name], wall_s=wall)


# --- the cost model ---------------------------------------------------------------------

def schedule_phase(tasks: Sequence[int], workers: int) -> list[int]:
    """Per-worker instructions when ``workers`` take ``tasks`` in order, each free one taking the next.

    This is how libapriltag's workerpool hands out tasks: a shared queue, read in order by
    whichever worker is idle. Ties go to the lowest-numbered worker.
    """
    loads = [0] * workers
    free = [(0, w) for w in range(workers)]
    for n in tasks:
        t, w = heapq.heappop(free)
        loads[w] += n
        heapq.heappush(free, (t + n, w))
    return loads


def split_threads(segment: Segment, nthreads: int, cores: int) -> tuple[list[int], int]:
    """Instructions per thread and on the critical path of one frame.

    Returns ``(per_thread, critical)``: ``per_thread[0]`` is the calling thread (the work
    outside the workerpool); with ``nthreads > 1``, ``per_thread[1:]`` are the pool's
    ``nthreads`` workers. ``critical`` is the serial part plus each phase's longest worker,
    with at most ``cores`` workers running at once.
    """
    total = segment.total
    if nthreads <= 1:
        return [total], total
    in_tasks = sum(sum(p) for p in segment.phases)
    serial = total - in_tasks
    loads = [0] * nthreads
    critical = serial
    for phase in segment.phases:
        for w, n in enumerate(schedule_phase(phase, nthreads)):
            loads[w] += n
        critical += max(schedule_phase(phase, min(nthreads, cores)), default=0)
    return [serial, *loads], critical


def emulated_time_s(critical_instructions: int, budget: Budget = DEFAULT_BUDGET) -> float:
    """Seconds on the A33: critical-path instructions / (IPC x clock)."""
    return critical_instructions / (budget.ipc * budget.clock_hz)


def calibrate_ipc(critical_instructions: float, measured_hz: float, clock_hz: float = A33_CLOCK_HZ) -> float:
    """The IPC that makes the model give ``measured_hz`` for a frame of ``critical_instructions``.

    From time = instructions / (IPC x clock) and time = 1 / rate:
    IPC = instructions x rate / clock.
    """
    if not measured_hz > 0 or not clock_hz > 0 or not critical_instructions > 0:
        raise DeckmarkError("measured rate, clock and instructions must be positive", source="calibrate",
                            field="measured_hz")
    return critical_instructions * measured_hz / clock_hz


# --- the one call for the bench ---------------------------------------------------------

def _image_key(image: np.ndarray) -> str:
    return hashlib.sha256(np.asarray(image.shape, dtype=np.int64).tobytes() + image.tobytes()).hexdigest()[:16]


def frame_costs(images: Sequence[Any], config: DetectorConfig | dict, budget: Budget | str = DEFAULT_BUDGET, *,
                family: Any = None, use_cache: bool = True, timeout_s: float | None = None) -> list[dict]:
    """Emulated A33 cost of the host detector ``config`` on each image: one tidy record per frame.

    Parameters
    ----------
    images : sequence of (H, W) uint8 arrays or PGM/PNG paths
    config : deckmark.bench.detect.DetectorConfig or dict of its fields
        The bench's configuration, run as it is on the host (``run_driver``); its family is
        the family costed. ``detector`` other than ``"apriltag"`` is refused;
        ``corner_refinement="edges"`` is costed without the refinement and flagged in
        ``not_counted`` and ``reason`` (see ``not_counted``).
    budget : Budget or str (``"48hz,256mb"``, see ``parse_budget``)
    family : Family, optional
        As in ``run_driver``: a family object of the configuration's family name.
    use_cache : bool
        Reuse the counts of an identical earlier run, kept under ``.cache/armcost/results/``
        by the content hash of the images, family, the configuration's ``DRIVER_FIELDS``,
        memory cap and build.

    Returns
    -------
    list of dict, one per frame, with keys ``frame``, ``image``, ``width_px``, ``height_px``,
    the configuration's fields (its names, without ``aruco_params``) and ``config_id``,
    ``family`` (the family run, its name normalised), ``ncodes``, ``arm_flags``,
    ``setup_instructions`` (adding the family: its decode table, once per detector),
    ``instructions_total``, ``instructions_per_thread`` (list: calling thread, then each
    worker), ``instructions_critical``, ``ipc``, ``clock_hz``, ``cores``,
    ``emulated_time_s``, ``emulated_fps`` (Hz), ``peak_rss_mb`` (MiB), ``decode_table_mb``
    (MiB), ``ndetections``, ``detected_ids``, ``budget_hz``, ``budget_mb``, ``margin_hz``
    (emulated_fps - budget_hz), ``margin_mb`` (budget_mb - peak_rss_mb), ``fits_budget``,
    ``not_counted`` (what of the host's work the count leaves out; '' if nothing) and
    ``reason`` (why it does not fit, then ``not_counted``; '' when it fits and all is counted).
    """
    config = as_config(config)
    if isinstance(budget, str):
        budget = parse_budget(budget, source="budget")
    if not isinstance(budget, Budget):
        raise DeckmarkError(f"expected a Budget or a text like 48hz,256mb, got {type(budget).__name__}",
                            source="budget", field="budget")
    fam = _resolve_family(config, family, CONFIG_SOURCE)
    loaded = [_read_image(im, i) for i, im in enumerate(images)]
    if not loaded:
        raise DeckmarkError("no images given; expected at least one", source="images")
    table = decode_table_bytes(fam.ncodes, fam.nbits, int(config.bits_corrected))
    note = not_counted(config)
    b = build()
    key = content_hash(CODE_VERSION, b.id, _family_key(fam), driver_key(config), float(budget.memory_mb),
                       [_image_key(im) for im, _ in loaded])
    cached = cache_dir() / "results" / f"{key}.json"
    run: dict | None = None
    if use_cache and cached.is_file():
        try:
            run = json.loads(cached.read_text())
        except (OSError, json.JSONDecodeError):
            run = None
    if run is None:
        if table >= ADDRESS_SPACE_BYTES:
            run = {"status": "too_big", "frames": [], "setup": None, "detections": [], "heap_peak_bytes": 0,
                   "image_bytes": b.image_bytes["armcost_driver_tasks"]}
        else:
            r = run_driver([im for im, _ in loaded], config, family=fam, memory_mb=budget.memory_mb,
                           timeout_s=timeout_s)
            run = {"status": r.status,
                   "setup": r.setup.total if r.setup else None,
                   "frames": [{"per_vcpu": {str(k): v for k, v in s.per_vcpu.items()}, "phases": s.phases}
                              for s in r.frames],
                   "detections": [[{"id": d["id"], "hamming": d["hamming"]} for d in f] for f in r.detections],
                   "heap_peak_bytes": r.heap_peak_bytes, "image_bytes": r.image_bytes}
        if use_cache:
            write_json(cached, run)
    settings = {k: v for k, v in config.to_dict().items() if k != "aruco_params"}
    records = []
    peak_mb = (run["heap_peak_bytes"] + run["image_bytes"]) / MIB
    for k, (image, where) in enumerate(loaded):
        rec: dict[str, Any] = {
            "frame": k, "image": where, "width_px": int(image.shape[1]), "height_px": int(image.shape[0]),
            **settings, "config_id": config.config_id, "family": fam.name, "ncodes": fam.ncodes,
            "arm_flags": " ".join(b.flags), "apriltag_version": APRILTAG_VERSION,
            "setup_instructions": run["setup"], "ipc": budget.ipc, "clock_hz": budget.clock_hz,
            "cores": budget.cores, "decode_table_mb": table / MIB,
            "budget_hz": budget.rate_hz, "budget_mb": budget.memory_mb, "not_counted": note,
        }
        if run["status"] != "ok":
            if run["status"] == "too_big":
                reason = (f"decode table of {table / MIB:.0f} MB cannot be allocated on the 32-bit target "
                          f"(its whole address space is {ADDRESS_SPACE_BYTES // MIB} MB)")
            else:
                reason = (f"decode table of {table / MIB:.0f} MB could not be allocated within "
                          f"{budget.memory_mb:g} MB")
            rec.update(instructions_total=None, instructions_per_thread=None, instructions_critical=None,
                       emulated_time_s=math.nan, emulated_fps=math.nan, peak_rss_mb=math.nan, ndetections=0,
                       detected_ids=[], margin_hz=math.nan, margin_mb=math.nan, fits_budget=False,
                       reason="; ".join(r for r in (reason, note) if r))
            records.append(rec)
            continue
        seg = Segment({int(v): n for v, n in run["frames"][k]["per_vcpu"].items()}, run["frames"][k]["phases"])
        per_thread, critical = split_threads(seg, int(config.nthreads), budget.cores)
        t = emulated_time_s(critical, budget)
        fps = 1.0 / t
        reasons = []
        if fps < budget.rate_hz:
            reasons.append(f"emulated {fps:.1f} Hz is below the {budget.rate_hz:g} Hz budget")
        if peak_mb > budget.memory_mb:
            reasons.append(f"peak memory {peak_mb:.1f} MB exceeds {budget.memory_mb:g} MB")
        fits = not reasons
        if note:
            reasons.append(note)
        dets = run["detections"][k]
        rec.update(instructions_total=seg.total, instructions_per_thread=per_thread, instructions_critical=critical,
                   emulated_time_s=t, emulated_fps=fps, peak_rss_mb=peak_mb, ndetections=len(dets),
                   detected_ids=sorted(d["id"] for d in dets), margin_hz=fps - budget.rate_hz,
                   margin_mb=budget.memory_mb - peak_mb, fits_budget=fits, reason="; ".join(reasons))
        records.append(rec)
    return records


# --- the thesis anchors -----------------------------------------------------------------

#: Nicholson (2022) section 3.3: the 24-inch recursive tagCustom48h12 array of ids 0..3
#: (Figure 3.4), detected with pose estimation at 48 Hz at 640x480 on the JeVois A33, the
#: family cut to those 4 codes (432 KB of memory), bits corrected 2: the bench's default
#: configuration (THESIS_FAMILY and THESIS_BITS_CORRECTED come from bench.detect).
THESIS_FULL_FAMILY = "tagCustom48h12"
THESIS_RATE_HZ = 48.0


def recursive_array_image(family: Any = THESIS_FAMILY, *, width_px: int = 640, height_px: int = 480,
                          outer_px: float = 460.0, background: int = 150, noise_sigma: float = 3.0,
                          seed: int = 0, supersample: int = 4) -> np.ndarray:
    """A fronto-parallel camera frame of a recursive array: each id nested in the previous one's hole.

    The family's ids in order, outermost first (``tagCustom48h12[0,1,2,3]``: id 0 outside);
    each nested tag fills its parent's hole exactly (tagCustom48h12: 2 of 10 cells, so each
    level is 1/5 of its parent). The outer tag spans ``outer_px`` pixels, centred on a
    uniform ``background`` with Gaussian noise of ``noise_sigma`` grey levels. Pixels are
    the mean of ``supersample``\\ :sup:`2` point samples, so levels smaller than a pixel blur
    as a camera would.

    Returns
    -------
    (height_px, width_px) uint8 array
    """
    fam = _load_family(family)
    layout = fam.layout
    if layout.hole is None:
        raise DeckmarkError("this family's layout has no centred hole to nest a tag in", source=fam.name,
                            field="layout")
    hole_start, hole_width = layout.hole
    n = layout.total_width
    # cell values of every level: 0 black, 1 white, -1 hole
    cells = []
    for code in fam.codes:
        g = np.where(layout.grid == "w", 1, 0).astype(np.int8)
        g[layout.grid == "x"] = -1
        bits = [(int(code) >> (layout.nbits - 1 - i)) & 1 for i in range(layout.nbits)]
        for (col, row), bit in zip(layout.bit_cells(), bits):
            g[row, col] = bit
        cells.append(g)
    s = supersample
    ys, xs = np.mgrid[0:height_px * s, 0:width_px * s]
    x0 = (width_px - outer_px) / 2
    y0 = (height_px - outer_px) / 2
    u = ((xs + 0.5) / s - x0) / outer_px * n
    v = ((ys + 0.5) / s - y0) / outer_px * n
    value = np.full(u.shape, background / 255.0)
    active = (u >= 0) & (u < n) & (v >= 0) & (v < n)
    for g in cells:
        col = np.clip(np.floor(u).astype(np.int64), 0, n - 1)
        row = np.clip(np.floor(v).astype(np.int64), 0, n - 1)
        c = g[row, col]
        value = np.where(active & (c >= 0), c.astype(float), value)
        active = active & (c < 0)
        u = (u - hole_start) / hole_width * n
        v = (v - hole_start) / hole_width * n
    value = np.where(active, 0.5, value)   # the innermost hole: mid grey
    image = value.reshape(height_px, s, width_px, s).mean(axis=(1, 3)) * 255.0
    rng = np.random.default_rng(seed)
    image = image + rng.normal(0.0, noise_sigma, image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


#: The thesis's detector: the 4-code subset, bits corrected 2, decimate 2 (section 3.3).
THESIS_CONFIG = DetectorConfig(detector="apriltag", family=THESIS_FAMILY, bits_corrected=THESIS_BITS_CORRECTED,
                               quad_decimate=2.0)


def thesis_anchors(budget: Budget = DEFAULT_BUDGET, *, threads: Iterable[int] = (1, 2, 3, 4),
                   config: DetectorConfig | dict = THESIS_CONFIG) -> list[dict]:
    """The thesis configuration next to its 48 Hz, and the full family that cannot fit.

    One record (as ``frame_costs``) per thread count for ``config`` (its ``nthreads``
    replaced; its family must be the thesis's 4-code subset, ``THESIS_FAMILY``) on the
    thesis's recursive array frame, with ``thesis_hz`` (48) and ``implied_ipc`` (the IPC at
    which the model would give 48 Hz); then one for the same settings with the full
    42,211-code family, which at bits corrected 2 is reported as not fitting (its decode
    table exceeds the 32-bit address space).
    """
    from deckmark.families.registry import load_family
    config = as_config(config)
    threads = [int(nt) for nt in threads]
    if not threads:
        raise DeckmarkError("no thread counts given; expected e.g. 1, 2, 3, 4", source="thesis_anchors",
                            field="threads")
    if load_family(config.family).name != load_family(THESIS_FAMILY).name:
        raise DeckmarkError(f"family {config.family!r}; the thesis frame shows {THESIS_FAMILY}", source=CONFIG_SOURCE,
                            field="family")
    image = recursive_array_image(THESIS_FAMILY)
    records = []
    for nt in threads:
        rec = frame_costs([image], config.replace(nthreads=nt), budget)[0]
        rec["image"] = "thesis recursive array, 640x480"
        rec["thesis_hz"] = THESIS_RATE_HZ
        rec["implied_ipc"] = (calibrate_ipc(rec["instructions_critical"], THESIS_RATE_HZ, budget.clock_hz)
                              if rec["instructions_critical"] else math.nan)
        records.append(rec)
    full = config.replace(family=THESIS_FULL_FAMILY, nthreads=max(threads))
    rec = frame_costs([image], full, budget)[0]
    rec["image"] = "thesis recursive array, 640x480"
    rec["thesis_hz"] = THESIS_RATE_HZ
    rec["implied_ipc"] = math.nan
    records.append(rec)
    return records


# --- cross-check of the counting ---------------------------------------------------------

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
    fam = _resolve_family(config, family, CONFIG_SOURCE)
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        raise MissingToolError("valgrind not found; apt-get install valgrind", source="armcost", field="tools")
    b = build()
    loaded = [_read_image(im, i) for i, im in enumerate(images)]
    with tempfile.TemporaryDirectory(prefix="armcost-cg-") as tmp:
        tmpdir = Path(tmp)
        paths, fam_args = _write_inputs(tmpdir, loaded, fam)
        out = tmpdir / "callgrind.out"
        cmd = [valgrind, "--tool=callgrind", "--toggle-collect=apriltag_detector_detect",
               f"--callgrind-out-file={out}", str(b.host_driver), *driver_args(config), *fam_args, *paths]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        if res.returncode != 0:
            raise DeckmarkError(f"callgrind run failed: {res.stderr.strip()[-300:]}", source="callgrind")
        m = re.search(r"^summary:\s*(\d+)", out.read_text(), re.M)
        if m is None:
            raise DeckmarkError("callgrind wrote no summary line", source=str(out))
        return int(m.group(1))


# --- per configuration ------------------------------------------------------------------

#: Record fields that name a configuration (``config_id`` identifies it; the rest say what it is).
_CONFIG_KEYS = ("family", "config_id", "detector", *DRIVER_FIELDS, "corner_refinement")


def summarize(records: Sequence[dict]) -> list[dict]:
    """One record per (family, detector configuration) over its frames: does the image set fit?

    Frames are grouped by ``family`` and ``config_id``; the configuration's fields are
    copied from the group's first record. ``fits_budget`` only if every frame fits;
    ``emulated_fps_min`` is the slowest frame and ``margin_hz`` its margin (the budget must
    hold for every frame, not on average); ``peak_rss_mb_max`` and ``margin_mb`` likewise;
    ``reason`` is the first non-empty frame reason.
    """
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault((r["family"], r["config_id"]), []).append(r)
    out = []
    for rows in groups.values():
        fps = [r["emulated_fps"] for r in rows if not math.isnan(r["emulated_fps"])]
        peak = [r["peak_rss_mb"] for r in rows if not math.isnan(r["peak_rss_mb"])]
        first = rows[0]
        worst = min(fps) if len(fps) == len(rows) else math.nan
        out.append({
            **{k: first.get(k) for k in _CONFIG_KEYS}, "nframes": len(rows),
            "emulated_fps_median": float(np.median(fps)) if fps else math.nan,
            "emulated_fps_min": worst,
            "peak_rss_mb_max": max(peak) if len(peak) == len(rows) else math.nan,
            "budget_hz": first["budget_hz"], "budget_mb": first["budget_mb"],
            "margin_hz": worst - first["budget_hz"],
            "margin_mb": (first["budget_mb"] - max(peak)) if len(peak) == len(rows) else math.nan,
            "fits_budget": all(r["fits_budget"] for r in rows),
            "not_counted": first.get("not_counted", ""),
            "reason": next((r["reason"] for r in rows if r["reason"]), ""),
        })
    return out
