"""What a negatives run measures and how the work is split: settings, pairings, quad groups, passes, records.

Sharing the quad search
-----------------------
libapriltag 3.4.5 finds quads once per image for all the families added to a detector, then
decodes every quad with every family (``quad_decode_task`` in apriltag.c). The quads it finds
depend on the family set through two things only (``fit_quads`` in apriltag_quad_thresh.c):
the border polarities searched (``reversed_border``: tag36h11 is black inside white,
tagStandard41h12 and the tagCustom layouts white inside black) and the smallest tag width
(``min_tag_width = width_at_border / quad_decimate``, truncated, at least 3 pixels), which
rejects small quads. Families with equal polarity and equal minimum width therefore see exactly
the quads each would see alone: a :class:`QuadGroup`. At quad_decimate 2 tagStandard41h12,
tagCustom48h12 (full and subset) and tagCustom24h13 form one group (widths 5, 6, 3 all give
3 pixels) and tag36h11 another (8 / 2 = 4 pixels).

Within a group one detector holds every family at every bits-corrected setting, each as a
family struct of its own (a renamed copy), so each (family, bits) pairing keeps its own
decode table and its own detections. The library's overlap removal (step 3 of
``apriltag_detector_detect``) only merges two detections of the same id *and the same family
struct*, so no pairing hides another's false positive; ``tests/test_fpharness.py`` checks
that a shared detector reports, per pairing, exactly what a detector of that pairing alone
reports. A pass runs one detector per group on every frame, so a frame is made once for all
groups; pairings are packed into passes so that each pass's decode tables fit
``max_decode_table_mb`` (first fit, largest first).

Records
-------
Frames come in chunks of ``frames_per_chunk``; chunk ``c`` holds frames ``c*F .. c*F+F-1``. A
pairing is measured over the shortest run of chunks ``0 .. C-1`` whose quads reach the target
(:func:`pairing_prefix`), so its numbers depend neither on the number of workers, nor on how
pairings were packed into passes, nor on interruptions.
"""

from __future__ import annotations

import math
import os
import platform
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.families.family import Family
from deckmark.families.theory import MAX_BITS_CORRECTED, decode_table
from deckmark.limits import (MAX_CANDIDATE_QUADS, MAX_LOCAL_WORKERS, MAX_NEGATIVE_FRAMES, MAX_SAMPLES_PER_PIXEL,
                             SEED_MAX)
from deckmark.store import content_hash

from . import stream

# Bump when the counting or the chunk format changes: chunks written before are not reused.
COUNTING_VERSION = "fpharness-count/1"
CHUNK_FORMAT = "deckmark.fpharness.chunk/1"
DEFAULT_FAMILIES = ("tag36h11", "tagStandard41h12", "tagCustom48h12", "tagCustom48h12[0-3]", "tagCustom24h13")
DEFAULT_BITS = (0, 1, 2, 3)
DEFAULT_QUADS = 10_000_000
DEFAULT_SEED = 20221
DEFAULT_FRAMES_PER_CHUNK = 64
# Holds tag36h11 at 3 bits (1,244 MB, measured) with the small tables; tagStandard41h12 at 3 bits
# (6,664 MB) and tagCustom48h12 at 2 bits (4,670 MB) need the limit raised.
DEFAULT_MAX_DECODE_TABLE_MB = 2048.0
DEFAULT_RENDERED_FRAMES = 8
REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SCENARIO = REPO_ROOT / "scenarios" / "negatives.yaml"
MIB = 2 ** 20
# libapriltag's smallest quad side (pixels of the decimated image), fit_quads in 3.4.5
MIN_TAG_WIDTH_FLOOR = 3
MAX_CODES = 65535


# --------------------------------------------------------------------------- settings

@dataclass(frozen=True)
class DetectorSettings:
    """The libapriltag settings every pairing of a run shares (see ``DetectorConfig`` for each).

    ``nthreads`` changes no result, so it is left out of the run's key: a run may be resumed
    with another thread count.
    """

    quad_decimate: float = 2.0
    quad_sigma: float = 0.0
    refine_edges: bool = True
    decode_sharpening: float = 0.25
    nthreads: int = 1

    def __post_init__(self) -> None:
        from deckmark.bench.detect.config import DetectorConfig

        options = {"quad_decimate": "--quad-decimate", "quad_sigma": "--quad-sigma", "refine_edges": "--refine-edges",
                   "decode_sharpening": "--decode-sharpening", "nthreads": "--threads"}
        try:
            DetectorConfig(detector="apriltag", family="tag36h11", bits_corrected=0, quad_decimate=self.quad_decimate,
                           quad_sigma=self.quad_sigma, refine_edges=self.refine_edges,
                           decode_sharpening=self.decode_sharpening, nthreads=self.nthreads)
        except DeckmarkError as exc:
            raise DeckmarkError(exc.message, source=options.get(exc.field, "detector settings")) from None

    def result_key(self) -> dict:
        """The settings that change what the detector finds."""
        return {"quad_decimate": float(self.quad_decimate), "quad_sigma": float(self.quad_sigma),
                "refine_edges": bool(self.refine_edges), "decode_sharpening": float(self.decode_sharpening)}

    def as_row(self) -> dict:
        """The settings with their units, for run.json."""
        return {"quad_decimate": float(self.quad_decimate), "quad_sigma_px": float(self.quad_sigma),
                "refine_edges": bool(self.refine_edges), "decode_sharpening": float(self.decode_sharpening),
                "detector_threads": int(self.nthreads)}


@dataclass(frozen=True)
class HarnessConfig:
    """Everything a negatives run is asked to do.

    Parameters
    ----------
    families : tuple of str
        Family specs (``load_family``: names, subsets ``NAME[ids]``, JSON paths).
    bits : tuple of int
        Bits corrected, each 0-3 (libapriltag's limit).
    quads : int
        Candidate quads per (family, bits) pairing to reach, at least.
    seed : int
        Seeds the image stream.
    width_px, height_px : int
        Size of every image the detector sees.
    frames_per_chunk : int
        Frames per unit of work written at once.
    workers : int
        Worker processes (one detector thread each unless ``detector.nthreads`` says more).
    detector : DetectorSettings
    max_decode_table_mb : float
        Largest sum of decode tables one pass holds, MiB (2**20 bytes); a pairing whose own
        table is larger is reported as not run.
    scenario : str
        Scenario whose negative frames are rendered as a source.
    rendered_frames : int
        Negative frames rendered once and cached (0: none, the stream is synthetic only).
    spp : int, optional
        Samples per pixel of those renders (default: the scenario's).
    render_size : (int, int), optional
        (width, height) of the renders in pixels (default: the scenario's camera).
    frames_dir : str, optional
        Folder whose ``frames/`` caches the renders (default ``OUT/sources``).
    progress : bool
        Show progress bars.
    """

    families: tuple[str, ...] = DEFAULT_FAMILIES
    bits: tuple[int, ...] = DEFAULT_BITS
    quads: int = DEFAULT_QUADS
    seed: int = DEFAULT_SEED
    width_px: int = 640
    height_px: int = 480
    frames_per_chunk: int = DEFAULT_FRAMES_PER_CHUNK
    workers: int = field(default_factory=lambda: os.cpu_count() or 1)
    detector: DetectorSettings = field(default_factory=DetectorSettings)
    max_decode_table_mb: float = DEFAULT_MAX_DECODE_TABLE_MB
    scenario: str = str(DEFAULT_SCENARIO)
    rendered_frames: int = DEFAULT_RENDERED_FRAMES
    spp: int | None = None
    render_size: tuple[int, int] | None = None
    frames_dir: str | None = None
    progress: bool = True

    def __post_init__(self) -> None:
        def whole(value: Any, option: str, low: int, what: str, high: int | None = None) -> int:
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low or (
                    high is not None and value > high):
                bound = f" up to {high:,}" if high is not None else ""
                raise DeckmarkError(f"expected {what}{bound}, got {value!r}", source=option)
            return int(value)

        if isinstance(self.families, str) or not self.families:
            raise DeckmarkError(f"expected one or more family names, got {self.families!r}", source="--families")
        if len(set(self.families)) != len(self.families):
            raise DeckmarkError(f"families repeat in {list(self.families)}; expected each once", source="--families")
        if isinstance(self.bits, (str, int)) or not self.bits:
            raise DeckmarkError(f"expected one or more bits-corrected values, got {self.bits!r}", source="--bits")
        for b in self.bits:
            if isinstance(b, bool) or not isinstance(b, (int, np.integer)):
                raise DeckmarkError(f"expected whole numbers from 0 to {MAX_BITS_CORRECTED}, got {b!r}",
                                    source="--bits")
            if not 0 <= b <= MAX_BITS_CORRECTED:
                raise DeckmarkError(f"{b} is outside 0-{MAX_BITS_CORRECTED}; libapriltag 3.4.5 corrects at most "
                                    f"{MAX_BITS_CORRECTED} bits (quick_decode_init)", source="--bits")
        if len(set(self.bits)) != len(self.bits):
            raise DeckmarkError(f"bits repeat in {list(self.bits)}; expected each once", source="--bits")
        whole(self.quads, "--quads", 1, "a positive whole number of candidate quads", MAX_CANDIDATE_QUADS)
        whole(self.seed, "--seed", 0, "a whole number >= 0", SEED_MAX)
        whole(self.frames_per_chunk, "--frames-per-chunk", 1, "a positive whole number of frames")
        whole(self.workers, "--workers", 1, "a positive whole number of worker processes", MAX_LOCAL_WORKERS)
        whole(self.rendered_frames, "--rendered-frames", 0, "zero or more frames", MAX_NEGATIVE_FRAMES)
        if self.spp is not None:
            whole(self.spp, "--spp", 1, "a positive whole number of samples per pixel", MAX_SAMPLES_PER_PIXEL)
        m = self.max_decode_table_mb
        if isinstance(m, bool) or not isinstance(m, (int, float, np.integer, np.floating)) or not (
                math.isfinite(m) and m > 0):
            raise DeckmarkError(f"expected a positive number of MiB, got {m!r}", source="--max-decode-table-mb")
        if self.render_size is not None:
            if len(self.render_size) != 2 or any(isinstance(v, bool) or not isinstance(v, (int, np.integer))
                                                 or v < 16 for v in self.render_size):
                raise DeckmarkError(f"expected (width, height) in whole pixels >= 16, got {self.render_size!r}",
                                    source="--render-size")
        if not isinstance(self.detector, DetectorSettings):
            raise DeckmarkError("expected DetectorSettings", source="detector settings")
        # the image size is checked by the stream's own rules
        stream.StreamSpec(seed=int(self.seed), width_px=self.width_px, height_px=self.height_px)
        object.__setattr__(self, "families", tuple(str(f).strip() for f in self.families))
        object.__setattr__(self, "bits", tuple(int(b) for b in self.bits))


# --------------------------------------------------------------------------- pairings and passes

@dataclass(frozen=True)
class QuadGroup:
    """Families whose quad search is identical: same border polarity and smallest quad width."""

    reversed_border: bool
    min_tag_width_px: int

    @property
    def name(self) -> str:
        return f"{'reversed' if self.reversed_border else 'normal'}-border-w{self.min_tag_width_px}"


def quad_group(family: Family, quad_decimate: float) -> QuadGroup:
    """The quad group of ``family`` at ``quad_decimate``, by libapriltag 3.4.5's own arithmetic.

    ``fit_quads``: ``int min_tag_width = width_at_border; if (quad_decimate > 1)
    min_tag_width /= quad_decimate;`` (a float division, truncated back to int), then at
    least 3.
    """
    w = int(family.layout.width_at_border)
    d = np.float32(quad_decimate)
    if d > 1:
        w = int(np.float32(w) / d)
    return QuadGroup(bool(family.layout.reversed_border), max(MIN_TAG_WIDTH_FLOOR, w))


@dataclass(frozen=True, eq=False)
class Pairing:
    """One family at one bits-corrected setting."""

    spec: str
    family: Family
    bits_corrected: int

    @cached_property
    def key(self) -> str:
        """Content hash of the family's layout, codes and ids and the bits: names the pairing's records."""
        import hashlib

        f = self.family
        codes = hashlib.sha256(np.ascontiguousarray(f.codes).tobytes()).hexdigest()
        ids = hashlib.sha256(np.ascontiguousarray(f.ids).tobytes()).hexdigest()
        return "p" + content_hash("fpharness-pairing/1", f.layout.string, f.h, codes, ids, int(self.bits_corrected),
                                  length=12)

    @property
    def name(self) -> str:
        return self.family.name

    @property
    def decode_table(self):
        return decode_table(self.family.ncodes, self.family.nbits, self.bits_corrected)


@dataclass(frozen=True)
class NotRun:
    """A pairing the run cannot or will not measure, and why."""

    pairing: Pairing
    status: str     # "cannot run" or "not run"
    reason: str


@dataclass(frozen=True)
class PassPlan:
    """Pairings measured together: one detector per quad group, one stream of frames."""

    index: int
    key: str
    pairings: tuple[Pairing, ...]
    groups: tuple[tuple[QuadGroup, tuple[Pairing, ...]], ...]
    decode_table_bytes: int


def load_pairings(config: HarnessConfig) -> list[Pairing]:
    """Each family of ``config`` at each of its bits, families loaded; unknown names refused as ``--families``."""
    from deckmark.families.registry import load_family

    out, seen = [], {}
    for spec in config.families:
        try:
            fam = load_family(spec)
        except DeckmarkError as exc:
            raise DeckmarkError(f"{spec!r}: {exc.message}", source="--families") from None
        pairings = [Pairing(spec, fam, b) for b in config.bits]
        if pairings[0].key in seen:
            raise DeckmarkError(f"{seen[pairings[0].key]!r} and {spec!r} are the same family (same layout, codes and "
                                f"ids); expected each family once", source="--families")
        seen[pairings[0].key] = spec
        out.extend(pairings)
    return out


def feasibility(pairing: Pairing, budget_bytes: int) -> NotRun | None:
    """Why ``pairing`` cannot run here (None when it can)."""
    fam, k = pairing.family, pairing.bits_corrected
    t = pairing.decode_table
    if fam.ncodes > MAX_CODES:
        return NotRun(pairing, "cannot run",
                      f"{fam.ncodes} codes; libapriltag decodes at most {MAX_CODES} (16-bit ids)")
    if t.status == "hangs_table_too_small":
        return NotRun(pairing, "cannot run",
                      f"libapriltag 3.4.5's 32-bit decode-table capacity wraps for {fam.ncodes} codes of {fam.nbits} "
                      f"bits at bits_corrected {k}: {t.nentries} slots for {t.entries_inserted} entries, so "
                      f"quick_decode_init never returns (families.theory.decode_table)")
    if t.status != "ok":
        return NotRun(pairing, "cannot run", f"decode table {t.status}: {t.note}")
    if t.table_bytes > budget_bytes:
        return NotRun(pairing, "not run",
                      f"decode table {t.table_bytes / MIB:.0f} MiB ({t.table_bytes / 1e9:.2f} GB) is above "
                      f"--max-decode-table-mb {budget_bytes / MIB:g}; rerun with --max-decode-table-mb "
                      f"{math.ceil(t.table_bytes / MIB / 100) * 100:.0f} or more (the pass holds it in memory once, "
                      f"shared by the workers)")
    return None


def _first_fit(items: list, size, capacity: int) -> list[list]:
    """First fit, largest first: bins of ``items`` whose ``size`` sums to at most ``capacity``."""
    bins: list[list] = []
    loads: list[int] = []
    for item in items:
        need = size(item)
        for i, load in enumerate(loads):
            if load + need <= capacity:
                bins[i].append(item)
                loads[i] += need
                break
        else:
            bins.append([item])
            loads.append(need)
    return bins


def plan_passes(pairings: list[Pairing], settings: DetectorSettings, budget_bytes: int, run_key: str
                ) -> tuple[list[PassPlan], list[NotRun]]:
    """Pack the pairings that can run into passes whose decode tables fit ``budget_bytes`` together.

    Each quad group in a pass costs a quad search on every frame, and each pass costs making
    the frames again. So each group's pairings are first packed into as few detectors as fit
    (first fit, largest table first, ties by family name and bits), and those detectors are
    then packed into passes the same way, a group at most once per pass. The packing is the
    same on every machine. Returns the passes and the pairings left out, with the reason.
    """
    not_run, runnable = [], []
    for p in pairings:
        why = feasibility(p, budget_bytes)
        (not_run if why else runnable).append(why or p)
    runnable.sort(key=lambda p: (-p.decode_table.table_bytes, p.name, p.bits_corrected))
    by_group: dict[QuadGroup, list[Pairing]] = {}
    for p in runnable:
        by_group.setdefault(quad_group(p.family, settings.quad_decimate), []).append(p)
    detectors = []
    for g in sorted(by_group, key=lambda g: g.name):
        for members in _first_fit(by_group[g], lambda p: p.decode_table.table_bytes, budget_bytes):
            detectors.append((g, members, sum(p.decode_table.table_bytes for p in members)))
    detectors.sort(key=lambda d: (-d[2], d[0].name))
    bins: list[list[Pairing]] = []
    loads: list[int] = []
    groups_in: list[set[QuadGroup]] = []
    for g, members, need in detectors:
        for i, load in enumerate(loads):
            if load + need <= budget_bytes and g not in groups_in[i]:
                bins[i].extend(members)
                loads[i] += need
                groups_in[i].add(g)
                break
        else:
            bins.append(list(members))
            loads.append(need)
            groups_in.append({g})
    passes = []
    for i, (members, load) in enumerate(zip(bins, loads)):
        members = sorted(members, key=lambda p: (p.name, p.bits_corrected))
        groups: dict[QuadGroup, list[Pairing]] = {}
        for p in members:
            groups.setdefault(quad_group(p.family, settings.quad_decimate), []).append(p)
        ordered = tuple((g, tuple(ps)) for g, ps in sorted(groups.items(), key=lambda kv: kv[0].name))
        key = "pass-" + content_hash(run_key, sorted(p.key for p in members), length=12)
        passes.append(PassPlan(i, key, tuple(members), ordered, int(load)))
    return passes, not_run


# --------------------------------------------------------------------------- keys and records

def run_key(config: HarnessConfig, spec: stream.StreamSpec) -> str:
    """Content hash of what the results depend on: the frames, the chunking and the detector settings."""
    return "run-" + content_hash(COUNTING_VERSION, spec.key(), int(config.frames_per_chunk),
                                 config.detector.result_key(), length=12)


def chunk_path(root: Path, pass_key: str, chunk: int) -> Path:
    return root / pass_key / f"chunk-{chunk:07d}.json"


@dataclass
class Records:
    """Every chunk written under a run key, indexed by chunk, quad group and pairing."""

    frames: dict[int, dict[str, list]] = field(default_factory=dict)             # chunk -> frame columns
    group_quads: dict[tuple[str, int], list[int]] = field(default_factory=dict)  # (group, chunk) -> quads a frame
    pairing_fps: dict[tuple[str, int], int] = field(default_factory=dict)        # (pairing, chunk) -> count
    detections: dict[tuple[str, int], list[dict]] = field(default_factory=dict)  # (pairing, chunk) -> rows
    chunks_read: int = 0

    def quads(self, group: str, chunk: int) -> int:
        return int(sum(self.group_quads[(group, chunk)]))

    def add(self, rec: dict, source: str = "chunk") -> None:
        """Index one chunk record; a chunk seen before must agree (the same frames give the same quads)."""
        if not isinstance(rec, dict) or rec.get("format") != CHUNK_FORMAT:
            raise DeckmarkError(f"not a {CHUNK_FORMAT} record; expected a chunk written by this version (delete the "
                                f"file to compute it again)", source=source)
        c = int(rec["chunk"])
        for g, quads in rec["groups"].items():
            old = self.group_quads.get((g, c))
            if old is not None and list(old) != list(quads):
                raise DeckmarkError(f"chunk {c} of quad group {g} counted {sum(quads)} quads here and {sum(old)} in "
                                    f"another pass; expected the same frames to give the same quads (delete the "
                                    f"run's chunks folder to start again)", source=source)
            self.group_quads[(g, c)] = [int(q) for q in quads]
        self.frames.setdefault(c, rec["frames"])
        by_pairing: dict[str, list[dict]] = {}
        for d in rec["detections"]:
            by_pairing.setdefault(d["pairing"], []).append(d)
        for pkey, info in rec["pairings"].items():
            self.pairing_fps[(pkey, c)] = int(info["false_positives"])
            self.detections[(pkey, c)] = by_pairing.get(pkey, [])
        self.chunks_read += 1


def load_records(root: Path) -> Records:
    """Read every chunk under ``root`` (``OUT/chunks/<run key>``)."""
    import json

    rec = Records()
    if not root.is_dir():
        return rec
    for path in sorted(root.glob("pass-*/chunk-*.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise DeckmarkError(f"cannot read a chunk ({exc}); expected JSON written by the harness (delete the file "
                                f"to compute it again)", source=str(path)) from None
        rec.add(data, source=str(path))
    return rec


def pairing_prefix(records: Records, pairing_key: str, group: str, target: int) -> tuple[int, int, bool]:
    """(chunks, quads, complete): the shortest run of chunks 0.. whose quads reach ``target``, as far as recorded."""
    c, quads = 0, 0
    while quads < target and (pairing_key, c) in records.pairing_fps and (group, c) in records.group_quads:
        quads += records.quads(group, c)
        c += 1
    return c, quads, quads >= target


# --------------------------------------------------------------------------- what a pass did

@dataclass
class PassReport:
    """What one pass did in this invocation."""

    key: str
    groups: list[str]
    pairings: list[str]
    decode_table_bytes: int
    rss_growth_bytes: int | None = None
    build_s: float = 0.0
    chunks_computed: int = 0
    frames_computed: int = 0
    quads_computed: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0
    gen_s: float = 0.0       # making the frames, summed over workers
    detect_s: float = 0.0    # libapriltag, summed over workers
    cpu_s: float = 0.0       # the workers' processor time: below workers x wall_s when others share the cores

    @property
    def quads_per_s(self) -> float:
        """Quads of the pass's slowest group per second of wall time (build excluded)."""
        if not self.quads_computed or self.wall_s <= 0:
            return math.nan
        return min(self.quads_computed.values()) / self.wall_s

    @property
    def quads_per_cpu_s(self) -> float:
        """Quads of the slowest group per second of worker processor time: the pace one idle core keeps."""
        if not self.quads_computed or self.cpu_s <= 0:
            return math.nan
        return min(self.quads_computed.values()) / self.cpu_s


def machine() -> dict:
    """Where the run ran: for run.json and the speed script."""
    info = {"node": platform.node(), "platform": platform.platform(), "processor": platform.processor()
            or platform.machine(), "cpus": os.cpu_count(), "python": platform.python_version()}
    try:
        import psutil

        info["memory_bytes"] = int(psutil.virtual_memory().total)
    except Exception:  # optional detail
        pass
    return info
