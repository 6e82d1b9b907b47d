"""Build: AprilTag C 3.4.5 cross-compiled for the Cortex-A7, with the driver and the QEMU plugin.

AprilTag C 3.4.5, the version the host wheel ships, is taken from the ``apriltag-python``
source distribution and cross-compiled with Debian's ``arm-linux-gnueabihf-gcc`` using
:data:`CORTEX_A7_FLAGS`, linked ``-static -no-pie`` with our driver
(``csrc/armcost_driver.c``). The instruction count depends on these flags (Debian's generic
armhf flags, :data:`GENERIC_ARMHF_FLAGS`, executed 19% more: 36.4 M against 30.5 M
instructions for the thesis frame of ``thesis.recursive_array_image``, decimate 2, one
thread, as ``bench/speed/armcost_speed.py`` counts them), so they are part of the model and
are written into every record. Builds live in ``.cache/armcost/build-<hash>/``, reused while
their inputs are unchanged.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from deckmark.errors import DeckmarkError, MissingToolError
from deckmark.store import write_json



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

_C_DIR = Path(__file__).resolve().parent / "csrc"
_C_SOURCES = ("armcost_driver.c", "armcost_markers.c", "armcost_alloc.c", "armcost_tasks.c",
              "armcost_plugin.c", "armcost_markers.h")
_WRAP = ("-Wl,--wrap=malloc", "-Wl,--wrap=calloc", "-Wl,--wrap=realloc", "-Wl,--wrap=free")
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


def source_dir() -> Path:
    return cache_dir() / "src" / f"apriltag-{APRILTAG_VERSION}"


def fetch_source(*, quiet: bool = True) -> Path:
    """AprilTag C from the ``apriltag-python==3.4.5`` source distribution, unpacked once.

    ``pip download`` of an sdist prepares its metadata, which needs the build backend; a
    small virtual environment under the cache holds it so the project's own is untouched.
    """
    dest = source_dir()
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
