"""The frames an export reads: a render folder's or a bench run's, each checked before use.

A *render folder* is what ``deckmark render -o OUT`` writes: ``OUT/frames/<id>.{png,exr,json}``
(``OUT/frames`` itself is accepted too). Every truth JSON there is exported, in the order of
the frame ids. A *bench run* is a folder with ``frames.parquet``; its frames live in
``OUT/frames`` (or the ``--frames-dir`` the run was given) next to frames of other runs that
share the cache, so only the frames ``frames.parquet`` lists are exported, in its order, and
the table supplies the scenario, layout and frame index for the readable names.

Every truth is read whole and checked (the fields an export uses, their shapes and types, and
the PNG's size and SHA-256 against the truth's ``checksums``) before anything is written, so a
damaged frame stops the export with one line naming its file. The marker array a frame shows is
read from its array spec (``<name>.array.json``: the tags' corners in the array frame, the
array's size) and checked against the tags the truth lists.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from deckmark.camera import CameraModel
from deckmark.errors import DeckmarkError
from deckmark.limits import load_json_document
from deckmark.store import check_digests

FRAME_ID = re.compile(r"^[0-9a-f]{16}$")   # render/frame.py names frames by a 16-digit content hash
NEGATIVES = "negatives"                     # the bench's pseudo-layout of frames without a marker
BENCH_COLUMNS = ("scenario", "layout", "frame_index", "frame_id", "is_negative")

EXPECTED_SOURCE = ("expected a render folder (deckmark render -o OUT: OUT/frames/<id>.json) or a bench run "
                   "folder (deckmark bench -o OUT: OUT/frames.parquet)")


@dataclass(frozen=True, eq=False)
class ExportFrame:
    """One frame to export, its ground truth checked.

    Attributes
    ----------
    frame_id : str
        The frame's content hash (its file stem in ``frames/``).
    truth_path, png_path : Path
        The truth JSON and the 8-bit image the detectors saw.
    truth : dict
        The truth as read (``render/groundtruth.py``).
    camera : CameraModel
        The camera that rendered it (intrinsics in pixels, OpenCV's pixel convention, Brown-Conrady
        distortion).
    name : str
        A readable file stem, unique within the export (``<scenario>_<layout>_<index>_r<range>m``).
    scenario : str or None
        The bench scenario (None for a render folder).
    layout : str
        The bench layout; for a render folder the array's name; ``negatives`` without a marker.
    frame_index : int or None
        Position in the bench scenario's expansion (None for a render folder).
    array : ArraySpec or None
        The marker array shown (None for a frame without a marker).
    array_file : Path or None
        Where that spec was read from.
    """

    frame_id: str
    truth_path: Path
    png_path: Path
    truth: dict
    camera: CameraModel
    name: str
    scenario: str | None
    layout: str
    frame_index: int | None
    array: Any
    array_file: Path | None

    @property
    def is_negative(self) -> bool:
        return self.array is None

    @property
    def tags(self) -> list[dict]:
        return self.truth["tags"]

    @property
    def range_m(self) -> float:
        """Distance from the camera centre to the array centre (or where it would be), metres."""
        return float(self.truth["range_m"])

    @property
    def T_cam_array(self) -> np.ndarray:
        """4x4 pose of the array in the camera frame at the middle row's time (metres)."""
        return np.asarray(self.truth["T_cam_array"], dtype=float)

    @property
    def T_cam_deck(self) -> np.ndarray:
        """4x4 pose of the deck frame in the camera frame (metres)."""
        return np.asarray(self.truth["T_cam_deck"], dtype=float)

    @property
    def may_hide(self) -> bool:
        """Whether anything in the frame can hide part of a tag from the camera: spray drops in the
        air, drops on the dome, or the occluder that casts the shadow (``groundtruth._fractions``)."""
        return (self.truth["spray_drops"] > 0 or self.truth["dome_drops"] > 0
                or self.truth["scene"].get("shadow") is not None)


@dataclass(frozen=True, eq=False)
class ExportSource:
    """A render folder or bench run, read and checked.

    Attributes
    ----------
    root : Path
        The folder given.
    kind : str
        ``"render"`` or ``"bench"``.
    frames : list of ExportFrame
        In export order.
    run : dict or None
        The bench run's ``run.json`` (None for a render folder or where it is absent).
    """

    root: Path
    kind: str
    frames: list[ExportFrame]
    run: dict | None

    @property
    def arrays(self) -> dict[str, Any]:
        """Array name -> ArraySpec, for every array the frames show, sorted by name."""
        found = {f.array.name: f.array for f in self.frames if f.array is not None}
        return dict(sorted(found.items()))

    @property
    def families(self) -> list[str]:
        """Every tag family in the frames' truths, sorted."""
        return sorted({t["family"] for f in self.frames for t in f.tags})


# -- the truth JSON --------------------------------------------------------------------------

def _bad(path: Path, message: str, field: str | None = None) -> DeckmarkError:
    return DeckmarkError(f"{message}; expected a frame's ground truth as deckmark render writes it",
                         source=str(path), field=field)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _finite(v: Any) -> bool:
    return _is_number(v) and math.isfinite(v)


def _matrix(truth: dict, key: str, path: Path) -> None:
    m = truth.get(key)
    ok = (isinstance(m, list) and len(m) == 4 and all(isinstance(r, list) and len(r) == 4 for r in m)
          and all(_finite(v) for r in m for v in r))
    if not ok or np.max(np.abs(np.asarray(m[3], float) - [0, 0, 0, 1])) > 1e-9:
        raise _bad(path, "is not a 4x4 homogeneous transform of finite numbers", key)
    R = np.asarray(m, float)[:3, :3]
    if np.max(np.abs(R @ R.T - np.eye(3))) > 1e-6:
        raise _bad(path, "its rotation is not orthonormal", key)


def _check_tag(tag: Any, i: int, path: Path) -> None:
    fld = f"tags[{i}]"
    if not isinstance(tag, dict):
        raise _bad(path, "is not an object", fld)
    for key in ("family", "id", "level", "size_at_border_m", "total_size_m", "corners_px", "corners_in_image",
                "visible_fraction", "shadow_fraction"):
        if key not in tag:
            raise _bad(path, "is missing", f"{fld}.{key}")
    if not isinstance(tag["family"], str) or not tag["family"]:
        raise _bad(path, f"is {tag['family']!r}, not a family name", f"{fld}.family")
    for key in ("id", "level"):
        if isinstance(tag[key], bool) or not isinstance(tag[key], int) or tag[key] < 0:
            raise _bad(path, f"is {tag[key]!r}, not a whole number >= 0", f"{fld}.{key}")
    for key in ("size_at_border_m", "total_size_m"):
        if not _finite(tag[key]) or tag[key] <= 0:
            raise _bad(path, f"is {tag[key]!r}, not a positive length in metres", f"{fld}.{key}")
    for key in ("visible_fraction", "shadow_fraction"):
        if not _finite(tag[key]) or not 0.0 <= tag[key] <= 1.0:
            raise _bad(path, f"is {tag[key]!r}, not a fraction in [0, 1]", f"{fld}.{key}")
    corners = tag["corners_px"]
    # a corner behind the camera projects to NaN, which the truth writes as null
    if not (isinstance(corners, list) and len(corners) == 4 and all(
            isinstance(c, list) and len(c) == 2 and all(v is None or _finite(v) for v in c) for c in corners)):
        raise _bad(path, "is not 4 pixel positions [u, v]", f"{fld}.corners_px")
    flags = tag["corners_in_image"]
    if not (isinstance(flags, list) and len(flags) == 4 and all(isinstance(v, bool) for v in flags)):
        raise _bad(path, "is not 4 true/false flags", f"{fld}.corners_in_image")
    for k, (c, inside) in enumerate(zip(corners, flags)):
        if inside and None in c:
            raise _bad(path, "says the corner is in the image but gives no position", f"{fld}.corners_px[{k}]")


def read_truth(path: Path) -> dict:
    """A frame's ground truth, checked for every field an export uses.

    Parameters
    ----------
    path : Path
        ``frames/<id>.json``.

    Returns
    -------
    dict
        The truth as written by ``render/frame.py``.

    Raises
    ------
    DeckmarkError
        Naming the file (and field) when it cannot be read, is not JSON, or a field is missing or
        malformed; or when the PNG it lists is missing or not the image it vouches for.
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise _bad(path, f"cannot be read ({exc.strerror or exc.__class__.__name__})") from None
    truth = load_json_document(raw, source=str(path), what="frame ground-truth")
    if not isinstance(truth, dict):
        raise _bad(path, "is not a JSON object")
    for key in ("frame_id", "scene", "camera", "T_cam_array", "T_cam_deck", "range_m", "tags", "array_name",
                "files", "checksums", "spray_drops", "dome_drops"):
        if key not in truth:
            raise _bad(path, "is missing", key)
    if truth["frame_id"] != path.stem:
        raise _bad(path, f"names frame {truth['frame_id']!r}, not the file's {path.stem!r}", "frame_id")
    if not isinstance(truth["scene"], dict) or not isinstance(truth["scene"].get("name"), str):
        raise _bad(path, "is not a scene record with a name", "scene")
    for key in ("T_cam_array", "T_cam_deck"):
        _matrix(truth, key, path)
    if not _finite(truth["range_m"]) or truth["range_m"] <= 0:
        raise _bad(path, f"is {truth['range_m']!r}, not a positive distance in metres", "range_m")
    for key in ("spray_drops", "dome_drops"):
        if isinstance(truth[key], bool) or not isinstance(truth[key], int) or truth[key] < 0:
            raise _bad(path, f"is {truth[key]!r}, not a count", key)
    if not isinstance(truth["tags"], list):
        raise _bad(path, "is not a list", "tags")
    for i, tag in enumerate(truth["tags"]):
        _check_tag(tag, i, path)
    marker = truth["scene"].get("marker")
    if truth["tags"]:
        if not isinstance(truth["array_name"], str) or not isinstance(marker, dict) \
                or not isinstance(marker.get("array"), str):
            raise _bad(path, "lists tags but names no marker array", "array_name")
    elif truth["array_name"] is not None or marker is not None:
        raise _bad(path, "names a marker array but lists none of its tags", "tags")
    png = truth["files"].get("png") if isinstance(truth["files"], dict) else None
    if png != f"{path.stem}.png":
        raise _bad(path, f"lists image {png!r}, not {path.stem}.png", "files.png")
    digests = truth["checksums"]
    if not isinstance(digests, dict) or not isinstance(digests.get(png), dict):
        raise _bad(path, f"records no size and SHA-256 of {png}", "checksums")
    problems = check_digests(path.parent, {png: digests[png]})
    if problems:
        raise DeckmarkError(f"{problems[0]}; expected the image the frame's truth vouches for (render it again)",
                            source=str(path.parent / png))
    return truth


def camera_of(truth: dict, path: Path) -> CameraModel:
    """The frame's camera model; a DeckmarkError naming the truth file when it is malformed."""
    cam = truth["camera"]
    if not isinstance(cam, dict):
        raise _bad(path, "is not a camera record", "camera")
    try:
        return CameraModel.from_dict(cam, source=str(path))
    except DeckmarkError as exc:
        raise DeckmarkError(exc.message, source=str(path), field=f"camera.{exc.field}" if exc.field else "camera") \
            from None


# -- array specs -----------------------------------------------------------------------------

class _Arrays:
    """Array specs by the name a scene gave, read once, each checked against the first frame's tags."""

    def __init__(self, array_dirs: Iterable[Path], scenario_source: str | None):
        self.dirs = [Path(d) for d in array_dirs]
        self.source = scenario_source
        self.found: dict[str, tuple[Any, Path]] = {}

    def _locate(self, ref: str, array_name: str, truth_path: Path) -> Path:
        from deckmark.render.scene import MARKER_DIRS, resolve_array_path

        for d in self.dirs:
            for cand in (d / ref, d / f"{ref}.array.json", d / f"{array_name}.array.json"):
                if cand.is_file():
                    return cand
        try:
            return resolve_array_path(ref, source=self.source)
        except DeckmarkError:
            where = ", ".join(str(d) for d in [*self.dirs, *MARKER_DIRS])
            raise DeckmarkError(f"shows marker array {ref!r}, whose spec is not in {where}; expected "
                                f"{array_name}.array.json there (pass --arrays DIR)", source=str(truth_path),
                                field="scene.marker.array") from None

    def get(self, truth: dict, truth_path: Path) -> tuple[Any, Path]:
        from deckmark.markers.spec import load_array_spec

        ref = truth["scene"]["marker"]["array"]
        if ref not in self.found:
            where = self._locate(ref, truth["array_name"], truth_path)
            self.found[ref] = (load_array_spec(where), where)
        spec, where = self.found[ref]
        _check_array(spec, where, truth, truth_path)
        return spec, where


def _check_array(spec: Any, where: Path, truth: dict, truth_path: Path) -> None:
    """The spec must be the array the frame shows: same name, same tags, levels and sizes."""
    if spec.name != truth["array_name"]:
        raise DeckmarkError(f"shows array {truth['array_name']!r} but its spec {where} is array {spec.name!r}; "
                            "expected the spec it was rendered with (pass --arrays DIR)", source=str(truth_path),
                            field="array_name")
    placed = {(t.family, t.id): t for t in spec.tags}
    listed = {(t["family"], t["id"]) for t in truth["tags"]}
    for tag in truth["tags"]:
        p = placed.get((tag["family"], tag["id"]))
        if p is None or p.level != tag["level"] or \
                abs(p.size_at_border_m - tag["size_at_border_m"]) > 1e-9 * max(1.0, p.size_at_border_m):
            raise DeckmarkError(f"lists tag {tag['family']}:{tag['id']} (level {tag['level']}, "
                                f"{tag['size_at_border_m']} m at its border), which {where} does not place so; "
                                "expected the spec it was rendered with (pass --arrays DIR)",
                                source=str(truth_path), field="tags")
    if set(placed) != listed:
        raise DeckmarkError(f"lists {len(listed)} tags, its array spec {where} places {len(placed)}; expected the "
                            "spec it was rendered with (pass --arrays DIR)", source=str(truth_path), field="tags")


# -- the folders -----------------------------------------------------------------------------

def _stem_part(text: str) -> str:
    # underscores separate the name's parts, so none inside a part; nothing a shell or a
    # file system would trip over
    return re.sub(r"[^A-Za-z0-9.+-]+", "-", text).strip("-.") or "x"


def _unique(names: list[str], ids: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    for n in names:
        seen[n] = seen.get(n, 0) + 1
    return [f"{n}_{fid}" if seen[n] > 1 else n for n, fid in zip(names, ids)]


def _bench_rows(root: Path) -> list[dict]:
    import pandas as pd

    table = root / "frames.parquet"
    try:
        df = pd.read_parquet(table)
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise DeckmarkError(f"cannot be read as a Parquet table ({exc.__class__.__name__}); expected the "
                            "frames table of a bench run", source=str(table)) from None
    missing = [c for c in BENCH_COLUMNS if c not in df.columns]
    if missing:
        raise DeckmarkError(f"has no column(s) {missing}; expected the frames table of a bench run "
                            "(bench/schema.py)", source=str(table))
    # one row per (frame, configuration): keep each frame once, where the run first scored it
    rows = df[list(BENCH_COLUMNS)].drop_duplicates("frame_id", keep="first")
    out = []
    for r in rows.itertuples(index=False):
        if not isinstance(r.frame_id, str) or not FRAME_ID.match(r.frame_id):
            raise DeckmarkError(f"lists frame id {r.frame_id!r}; expected 16 hexadecimal digits",
                                source=str(table), field="frame_id")
        if pd.isna(r.frame_index) or pd.isna(r.is_negative) or pd.isna(r.scenario) or pd.isna(r.layout):
            raise DeckmarkError(f"has an empty scenario, layout, frame_index or is_negative for frame {r.frame_id}; "
                                "expected the frames table of a bench run", source=str(table))
        out.append({"frame_id": r.frame_id, "scenario": str(r.scenario), "layout": str(r.layout),
                    "frame_index": int(r.frame_index), "is_negative": bool(r.is_negative)})
    return out


def _run_json(root: Path) -> dict | None:
    path = root / "run.json"
    if not path.is_file():
        return None
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DeckmarkError(f"cannot be read ({exc.strerror or exc.__class__.__name__}); expected a bench run's "
                            "description", source=str(path)) from None
    data = load_json_document(raw, source=str(path), what="bench run description")
    if not isinstance(data, dict):
        raise DeckmarkError("is not a JSON object; expected a bench run's description", source=str(path))
    return data


def _frames_folder(root: Path) -> Path | None:
    for folder in (root / "frames", root):
        if folder.is_dir() and any(FRAME_ID.match(p.stem) for p in folder.glob("*.json")):
            return folder
    return None


def load_source(run_dir: str | Path, *, frames_dir: str | Path | None = None, array_dirs: Iterable[Path] = (),
                progress: bool = True) -> ExportSource:
    """Read and check every frame of a render folder or a bench run.

    Parameters
    ----------
    run_dir : path
        A render folder (``OUT`` with ``OUT/frames/<id>.json``, or ``OUT/frames`` itself) or a
        bench run folder (with ``frames.parquet``).
    frames_dir : path, optional
        A bench run's frame cache, where it was run with ``--frames-dir`` (its ``frames/``
        subfolder holds the frames; default ``run_dir``).
    array_dirs : paths
        Folders searched first for the frames' array specs (``<name>.array.json``), before
        ``scenarios/markers``.
    progress : bool
        Show a progress bar on stderr.

    Returns
    -------
    ExportSource

    Raises
    ------
    DeckmarkError
        One line naming the folder or file at fault: not a render or bench folder, a frame
        listed but missing, a damaged truth JSON or image, an array spec not found or not the one
        a frame shows.
    """
    from tqdm import tqdm

    root = Path(run_dir)
    if not root.is_dir():
        raise DeckmarkError(f"is not a folder; {EXPECTED_SOURCE}", source=str(root))
    run = None
    if (root / "frames.parquet").is_file():
        kind = "bench"
        rows = _bench_rows(root)
        run = _run_json(root)
        folder = Path(frames_dir) / "frames" if frames_dir is not None else root / "frames"
        entries = [(folder / f"{r['frame_id']}.json", r) for r in rows]
        for path, _ in entries:
            if not path.is_file():
                raise DeckmarkError(f"lists frame {path.stem}, which is not in {folder}; expected the run's "
                                    "frame cache there (pass --frames-dir where the run was given one)",
                                    source=str(root / "frames.parquet"))
    else:
        kind = "render"
        folder = _frames_folder(root)
        if folder is None:
            raise DeckmarkError(f"holds neither frames.parquet nor frames/<id>.json; {EXPECTED_SOURCE}",
                                source=str(root))
        entries = [(p, None) for p in sorted(folder.glob("*.json")) if FRAME_ID.match(p.stem)]
    scenario_source = run.get("scenario_file") if run else None
    arrays = _Arrays(array_dirs, scenario_source if isinstance(scenario_source, str) else None)

    staged = []
    for path, row in tqdm(entries, desc="export: read", unit="frame", disable=not progress, leave=False):
        truth = read_truth(path)
        camera = camera_of(truth, path)
        spec, spec_file = arrays.get(truth, path) if truth["tags"] else (None, None)
        if row is not None and row["is_negative"] != (spec is None):
            raise DeckmarkError(f"frames.parquet says frame {path.stem} is{'' if row['is_negative'] else ' not'} "
                                "a frame without a marker, its truth says otherwise; expected the frames the "
                                "run rendered", source=str(path))
        if row is not None:
            layout = NEGATIVES if row["is_negative"] else row["layout"]
            index = row["frame_index"]
            parts = [row["scenario"], layout, f"{index:04d}"]
        else:
            layout = NEGATIVES if spec is None else spec.name
            index = None
            parts = [truth["scene"]["name"], layout, path.stem]
        name = "_".join(_stem_part(p) for p in parts) + f"_r{truth['range_m']:.2f}m"
        staged.append(dict(frame_id=path.stem, truth_path=path, png_path=path.parent / truth["files"]["png"],
                           truth=truth, camera=camera, name=name, scenario=row["scenario"] if row else None,
                           layout=layout, frame_index=index, array=spec, array_file=spec_file))
    if not staged:
        raise DeckmarkError(f"lists no frames; {EXPECTED_SOURCE}", source=str(root))
    names = _unique([s["name"] for s in staged], [s["frame_id"] for s in staged])
    frames = [ExportFrame(**{**s, "name": n}) for s, n in zip(staged, names)]
    return ExportSource(root=root, kind=kind, frames=frames, run=run)
