"""deckmark's Python API: one module for a notebook or a script.

``import deckmark as dm`` gives every name here (``dm.load_family``, ``dm.render_frame``,
``dm.detect``, ``dm.run_bench``, ``dm.load_results``, ``dm.recall_by_range``,
``dm.make_report`` ...), loaded on first use: ``import deckmark`` alone imports no area.

The functions are thin wrappers over the areas' own (named in each docstring), with the
names and units the command line, the scenarios and the result columns use: a detector
setting is a :class:`DetectorConfig` field (``quad_decimate``, ``quad_sigma``,
``critical_angle_deg`` ...) everywhere, lengths are metres (``range_min_m``), angles degrees
(``*_deg``), pixels ``*_px``, times seconds (``*_s``).

The flow, as on the command line::

    family -> scene -> render_frame -> detect -> estimate_pose
    scenario -> run_bench (a folder) -> load_results -> recall_by_range, ... -> make_report

Bad input raises one :class:`DeckmarkError` naming the file (or argument) and the field.

Examples
--------
>>> import deckmark as dm
>>> frame = dm.render_frame(dm.SCENARIOS_DIR / "render/thesis-faceon.yaml",
...                         overrides={"camera.preset": "jevois-60deg", "camera.width_px": 160,
...                                    "camera.height_px": 120, "marker.array": "tag36h11_24in",
...                                    "pose.range_m": 1.5, "render.spp": 8})
>>> [(d.family, d.id) for d in dm.detect(frame.image_u8, family="tag36h11")]
[('tag36h11', 0)]
"""

from __future__ import annotations

import inspect
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from deckmark.bench.detect.config import DetectorConfig
from deckmark.errors import DeckmarkError

if TYPE_CHECKING:  # for the annotations only: each area is imported when a function needs it
    import pandas as pd

    from deckmark.bench.detect.interface import Detector, FrameDetections
    from deckmark.bench.detect.pose import ArrayPose
    from deckmark.bench.sweep import RunOutput
    from deckmark.camera import CameraModel
    from deckmark.families.family import Family
    from deckmark.markers.spec import ArraySpec
    from deckmark.render.frame import FrameRecord
    from deckmark.render.scene import SceneSpec
    from deckmark.reports.load import BenchData
    from deckmark.scenario import Scenario

__all__ = [
    "SCENARIOS_DIR", "REPORT_KINDS", "DeckmarkError",
    # families
    "load_family", "family_theory",
    # render
    "load_scene", "scene_grid", "render_frame", "render_folder", "RenderedFrame",
    # detect and pose
    "DetectorConfig", "make_detector", "detect", "read_image", "load_camera", "load_array_spec", "estimate_pose",
    # bench
    "load_scenario", "run_bench",
    # results, measures, reports
    "load_results", "recall_by_range", "range_extent", "pose_errors", "false_positive_rates", "frame_rates",
    "make_report",
]

SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "scenarios"
"""The ready scenarios of a source checkout (``tiny-test.yaml``, ``thesis-hover.yaml`` ...),
their scenes (``render/``) and marker arrays (``markers/``)."""

REPORT_KINDS = ("layout", "sweep", "lens", "thesis", "detectors")
"""The reports :func:`make_report` builds, as ``deckmark report KIND``."""

_CANDIDATE = ("config_id",)


# -- families ------------------------------------------------------------------------------

def load_family(name_or_path: str) -> Family:
    """A tag family by name, subset or JSON file (``deckmark.families.load_family``).

    Parameters
    ----------
    name_or_path : str
        A built-in name (``"tag36h11"``), a generated one (``"tagCustom24h13"``), a subset
        of ids (``"tagCustom48h12[0-3]"``, the thesis's four printed codes) or a family JSON
        file written by ``deckmark families generate``.

    Returns
    -------
    Family
        ``name``, ``layout``, ``h`` (minimum Hamming distance, bits), ``codes``, ``ids``,
        ``nbits`` and ``ncodes``.

    Examples
    --------
    >>> import deckmark as dm
    >>> fam = dm.load_family("tagCustom48h12[0-3]")
    >>> fam.nbits, fam.h, fam.ncodes, fam.ids.tolist()
    (48, 12, 4, [0, 1, 2, 3])
    """
    from deckmark.families.registry import load_family as load

    return load(name_or_path)


def family_theory(family: str | Family, bits_corrected: Iterable[int] | None = None, *,
                  measure: bool = False) -> pd.DataFrame:
    """False-positive rate and decode-table memory of a family, per bits corrected.

    The rows ``deckmark families theory`` prints (``deckmark.families.theory``): Table 3.1's
    formula and libapriltag 3.4.5's decode table.

    Parameters
    ----------
    family : str or Family
        As :func:`load_family` takes it, or a loaded family.
    bits_corrected : iterable of int, optional
        The detector's most bits corrected to tabulate (default 0, 1, 2, 3; libapriltag's
        limit is 3).
    measure : bool
        Also build a real libapriltag detector in a child process and measure its memory
        growth where the table is predicted under 1 GB (seconds to minutes); default off.

    Returns
    -------
    pandas.DataFrame
        One row per bits corrected: ``family``, ``nbits``, ``ncodes``, ``bits_corrected``,
        ``fp_rate_pct`` (chance in percent that a random word decodes, the thesis's Table
        3.1), ``fp_rate_4rot_pct`` (the 4 rotations the detector tries, an upper bound),
        ``capacity``, ``nentries`` and ``entries_inserted`` (the library's table sizing,
        counts), ``table_bytes`` and ``table_mb`` (the decode table, bytes and 10^6 bytes),
        ``status`` and ``note`` (where the library's 32-bit arithmetic wraps), and with
        ``measure`` ``measured_rss_growth_mb``, ``build_s`` (seconds) and ``has_table``.

    Examples
    --------
    >>> import deckmark as dm
    >>> t = dm.family_theory("tagCustom48h12[0-3]", [2])
    >>> int(t["table_bytes"].iloc[0])   # the thesis's "432 Kb" (432.2 KiB)
    442560
    """
    import pandas as pd

    from deckmark.families import theory

    fam = family if not isinstance(family, str) else load_family(family)
    ks = [0, 1, 2, 3] if bits_corrected is None else [int(k) for k in bits_corrected]
    rates = pd.DataFrame(theory.false_positive_table(fam.nbits, fam.ncodes, ks))
    memory = pd.DataFrame(theory.decode_memory_rows([fam], ks, measure=measure))
    if not measure:
        memory = memory.drop(columns=["measured_rss_growth_mb", "build_s", "has_table"])
    memory = memory.drop(columns=[c for c in ("ncodes", "nbits") if c in memory.columns])
    table = rates.merge(memory, on="bits_corrected")
    return table[["family", *[c for c in table.columns if c != "family"]]]


# -- render --------------------------------------------------------------------------------

def load_scene(path_or_dict: str | Path | dict, *, overrides: dict | None = None,
               source: str | None = None) -> SceneSpec:
    """A scene read and checked (``deckmark.render.load_scene``), from a YAML file or a dict.

    Parameters
    ----------
    path_or_dict : str, Path or dict
        A scene YAML file (see ``scenarios/render/``) or the same content as a mapping.
        Lengths take a unit or are metres (``range_m: 24in``), angles are degrees (``*_deg``).
    overrides : dict, optional
        Dotted field names to values, applied before the check (``{"pose.range_m": 3.0}``).
    source : str, optional
        For a mapping: the file name errors give, and where a relative ``marker.array`` is
        looked for.

    Returns
    -------
    SceneSpec
        Validated: the camera, the marker's array spec and the camera above the deck.

    Examples
    --------
    >>> import deckmark as dm
    >>> scene = dm.load_scene({"camera": {"preset": "jevois-60deg", "width_px": 160, "height_px": 120},
    ...                        "marker": {"array": "tag36h11_24in"}, "pose": {"range_m": "2m"}})
    >>> scene.pose.range_m, scene.camera_model().width_px
    (2.0, 160)
    """
    from deckmark.render.load import load_scene as load

    return load(path_or_dict, overrides=overrides, source=source)


def scene_grid(base: str | Path | dict | SceneSpec, grid: dict[str, Sequence]) -> list[SceneSpec]:
    """Every combination of dotted-field values over a base scene (``deckmark render --sweep``).

    Parameters
    ----------
    base : str, Path, dict or SceneSpec
        The scene, as :func:`load_scene` takes it.
    grid : dict of str to sequence
        Dotted field -> values (``{"pose.range_m": [1, 2, 4]}``), in the fields' units.

    Returns
    -------
    list of SceneSpec
        One validated scene per combination, the last field varying fastest.

    Examples
    --------
    >>> import deckmark as dm
    >>> scenes = dm.scene_grid(dm.SCENARIOS_DIR / "render/thesis-hover.yaml",
    ...                        {"pose.range_m": [2, 3], "sun.elevation_deg": [30, 60]})
    >>> [(s.pose.range_m, s.sun.elevation_deg) for s in scenes]
    [(2.0, 30.0), (2.0, 60.0), (3.0, 30.0), (3.0, 60.0)]
    """
    from deckmark.render.batch import scene_grid as grid_of

    return grid_of(base, grid)


@dataclass(frozen=True)
class RenderedFrame:
    """One rendered frame as arrays, with its exact ground truth.

    Attributes
    ----------
    image_u8 : ndarray of uint8, shape (H, W)
        The sensor's 8-bit output (what detectors see), as written to the frame's PNG.
    radiance : ndarray of float32, shape (H, W)
        Linear radiance at the sensor, W m^-2 sr^-1, as written to the frame's EXR.
    truth : dict
        The frame's ground truth (its JSON): ``range_m``, ``T_cam_array`` (4x4, metres),
        per tag ``corners_px`` (OpenCV's pixel convention) and ``px_per_cell``, the
        ``exposure``, ``sun`` and the scene.
    scene : SceneSpec
        The scene rendered.
    record : FrameRecord or None
        The files (``png_path``, ``exr_path``, ``json_path``), whether it was rendered or
        found cached, and the render time in seconds; None when no folder was given.
    """

    image_u8: np.ndarray
    radiance: np.ndarray
    truth: dict
    scene: SceneSpec
    record: FrameRecord | None

    @property
    def camera(self) -> CameraModel:
        """The camera model the frame was traced through (intrinsics in pixels, distortion)."""
        return self.scene.camera_model()

    @property
    def array(self) -> ArraySpec | None:
        """The marker's array spec (tag corners in metres), None for a frame without a marker."""
        from deckmark.render.scene import load_marker

        return load_marker(self.scene)


def render_frame(scene: str | Path | dict | SceneSpec, out_dir: str | Path | None = None, *,
                 overrides: dict | None = None, spp: int | None = None,
                 variant: str | None = None) -> RenderedFrame:
    """Render one frame (Mitsuba 3) to arrays and ground truth (``deckmark.render.render_frame``).

    Parameters
    ----------
    scene : str, Path, dict or SceneSpec
        As :func:`load_scene` takes it.
    out_dir : str or Path, optional
        Keep the frame in ``out_dir/frames/<id>.{png,exr,json}``; a frame already there (same
        content hash) is read, not rendered again. Default: a temporary folder, removed.
    overrides : dict, optional
        Dotted scene fields to values (``{"pose.range_m": 3.0}``), for a path or dict.
    spp : int, optional
        Samples per pixel (default the scene's ``render.spp``).
    variant : str, optional
        Mitsuba variant (default: CUDA with a GPU, else LLVM, else scalar).

    Returns
    -------
    RenderedFrame
        ``image_u8``, ``radiance``, ``truth``, ``scene`` and ``record``.

    Examples
    --------
    >>> import deckmark as dm
    >>> frame = dm.render_frame(dm.SCENARIOS_DIR / "render/thesis-faceon.yaml",
    ...                         overrides={"camera.preset": "jevois-60deg", "camera.width_px": 160,
    ...                                    "camera.height_px": 120, "pose.range_m": 2.0, "render.spp": 4})
    >>> frame.image_u8.shape, frame.image_u8.dtype, round(frame.truth["range_m"], 3)
    ((120, 160), dtype('uint8'), 2.0)
    """
    from deckmark.render.frame import render_frame as render
    from deckmark.render.output import read_exr
    from deckmark.render.scene import SceneSpec

    if not isinstance(scene, SceneSpec):
        scene = load_scene(scene, overrides=overrides)
    elif overrides:
        scene = load_scene(scene.to_dict(), overrides=overrides, source=scene.source)

    def read(folder: str | Path) -> tuple[np.ndarray, np.ndarray, FrameRecord]:
        rec = render(scene, folder, spp=spp, variant=variant)
        return read_image(rec.png_path), np.asarray(read_exr(rec.exr_path), np.float32), rec

    if out_dir is not None:
        image, radiance, rec = read(out_dir)
        return RenderedFrame(image, radiance, rec.truth, scene, rec)
    with tempfile.TemporaryDirectory(prefix="deckmark-frame-") as tmp:
        image, radiance, rec = read(tmp)
    return RenderedFrame(image, radiance, rec.truth, scene, None)


def render_folder(scenes: str | Path | dict | SceneSpec | Iterable, out_dir: str | Path, *,
                  grid: dict[str, Sequence] | None = None, spp: int | None = None, variant: str | None = None,
                  progress: bool = False) -> list[FrameRecord]:
    """Render scenes into a folder, resumably (``deckmark render SCENE... -o OUT``).

    Every scene is checked before the first renders; frames already in the folder are not
    rendered again, so an interrupted call, made again, renders only what is missing.

    Parameters
    ----------
    scenes : str, Path, dict, SceneSpec, or an iterable of them
        One scene or several, as :func:`load_scene` takes them.
    out_dir : str or Path
        Frames go to ``out_dir/frames/<id>.{exr,png,json}``.
    grid : dict of str to sequence, optional
        Render every combination of these dotted-field values over each scene
        (:func:`scene_grid`, ``deckmark render --sweep``).
    spp : int, optional
        Samples per pixel (default each scene's ``render.spp``).
    variant : str, optional
        Mitsuba variant, as for :func:`render_frame`.
    progress : bool
        Show a progress bar.

    Returns
    -------
    list of FrameRecord
        Per frame: ``frame_id``, ``png_path``, ``exr_path``, ``json_path``, ``truth`` (with
        ``range_m``), ``rendered`` (False when found in the folder) and ``render_s``.

    Examples
    --------
    >>> import deckmark as dm, tempfile
    >>> out = tempfile.mkdtemp()
    >>> scene = {"camera": {"preset": "jevois-60deg", "width_px": 160, "height_px": 120},
    ...          "marker": {"array": "tag36h11_24in"}, "render": {"spp": 4}}
    >>> records = dm.render_folder(scene, out, grid={"pose.range_m": [1.5, 3.0]})
    >>> [round(r.truth["range_m"], 3) for r in records], [r.rendered for r in records]
    ([1.5, 3.0], [True, True])
    >>> [r.rendered for r in dm.render_folder(scene, out, grid={"pose.range_m": [1.5, 3.0]})]
    [False, False]
    """
    from deckmark.render.batch import render_batch
    from deckmark.render.scene import SceneSpec

    if isinstance(scenes, (str, Path, dict, SceneSpec)):
        scenes = [scenes]
    specs = [s for base in scenes for s in scene_grid(base, grid or {})]
    return render_batch(specs, out_dir, spp=spp, progress=progress, variant=variant)


# -- detect and pose -----------------------------------------------------------------------

def read_image(path: str | Path) -> np.ndarray:
    """An image file as 8-bit grey (``deckmark detect``'s reader).

    Parameters
    ----------
    path : str or Path
        A PNG, JPEG, PGM, TIFF ... file; colour is converted with OpenCV's weights, other
        bit depths are refused.

    Returns
    -------
    ndarray of uint8, shape (H, W)

    Examples
    --------
    >>> import deckmark as dm
    >>> dm.read_image(dm.SCENARIOS_DIR / "no-such.png")
    Traceback (most recent call last):
    ...
    deckmark.errors.DeckmarkError: .../no-such.png, field 'image': no such image file; expected an 8-bit image ...
    """
    from deckmark.bench.detect.cli import read_image as read

    return read(str(path))


def load_camera(name_or_path: str | Path | CameraModel) -> CameraModel:
    """A camera model: a preset by name or a YAML/JSON camera file (``deckmark.camera``).

    Parameters
    ----------
    name_or_path : str, Path or CameraModel
        A preset (``"jevois-ar0135-125deg"``, the thesis's Table 3.2 camera, with its rows
        put right; ``"jevois-60deg"`` ...), or a file with ``width_px``, ``height_px``,
        ``fx``, ``fy``, ``cx``, ``cy`` (pixels) and ``k1 k2 p1 p2 k3``, or ``preset: NAME``
        and the fields to change. A CameraModel is returned as it is.

    Returns
    -------
    CameraModel
        Intrinsics in pixels, Brown-Conrady distortion (OpenCV's order).

    Examples
    --------
    >>> import deckmark as dm
    >>> cam = dm.load_camera("jevois-ar0135-125deg")
    >>> cam.width_px, cam.height_px, round(cam.fy, 1), round(cam.cx, 1)
    (640, 480, 393.3, 331.1)
    """
    from deckmark.camera import CameraModel, load_camera as load

    return name_or_path if isinstance(name_or_path, CameraModel) else load(name_or_path)


def load_array_spec(name_or_path: str | Path | ArraySpec) -> ArraySpec:
    """A marker array's spec: every tag's family, id and corners in metres (``*.array.json``).

    Parameters
    ----------
    name_or_path : str, Path or ArraySpec
        A ``*.array.json`` file, or the name of one in ``scenarios/markers/``
        (``"thesis_48h12_24in"``), as a scene's ``marker.array`` names it. An ArraySpec is
        returned as it is.

    Returns
    -------
    ArraySpec
        ``name``, ``tags`` (each with ``family``, ``id``, ``size_at_border_m`` and its
        corners in the array frame, metres).

    Examples
    --------
    >>> import deckmark as dm
    >>> spec = dm.load_array_spec("thesis_48h12_24in")
    >>> sorted((t.family, t.id) for t in spec.tags)
    [('tagCustom48h12', 0), ('tagCustom48h12', 1), ('tagCustom48h12', 2), ('tagCustom48h12', 3)]
    """
    from deckmark.markers.spec import ArraySpec, load_array_spec as load
    from deckmark.render.scene import resolve_array_path

    if isinstance(name_or_path, ArraySpec):
        return name_or_path
    return load(resolve_array_path(str(name_or_path), source="load_array_spec"))


def _config(config: DetectorConfig | dict | None, settings: dict[str, Any]) -> DetectorConfig:
    """A config from a DetectorConfig or mapping, with ``settings`` changed; names checked."""
    if config is None:
        base: dict[str, Any] = {}
    elif isinstance(config, DetectorConfig):
        base = config.to_dict()
    elif isinstance(config, dict):
        base = dict(config)
    else:
        raise DeckmarkError(f"expected a DetectorConfig or a mapping of its fields, got {type(config).__name__}",
                            source="detector config", field="config")
    return DetectorConfig.from_dict({**base, **settings})


def make_detector(config: DetectorConfig | dict | None = None, /, *, board: str | Path | ArraySpec | None = None,
                  camera: str | Path | CameraModel | None = None, **settings: Any) -> Detector:
    """A detector, to run on many images (``deckmark.bench.detect.make_detector``).

    Use it as a context manager (or call ``close()``): it holds the library's detector.

    Parameters
    ----------
    config : DetectorConfig or dict, optional
        The settings; default the thesis's detector (libapriltag, ``tagCustom48h12[0-3]``,
        ``bits_corrected=2``, ``quad_decimate=2``).
    board : str, Path or ArraySpec, optional
        The ChArUco board (only for ``detector="charuco"``), as :func:`load_array_spec`
        takes it.
    camera : str, Path or CameraModel, optional
        The camera the images come from (only for ``corner_refinement="edges"``), as
        :func:`load_camera` takes it.
    **settings
        :class:`DetectorConfig` fields that replace the config's, with the names and units
        of the command line and the scenarios: ``detector``, ``family``, ``bits_corrected``,
        ``quad_decimate`` (a factor), ``quad_sigma`` (pixels), ``critical_angle_deg``
        (degrees), ``nthreads`` ... An unknown name is refused, naming it.

    Returns
    -------
    Detector
        ``detect(image_u8)`` gives a FrameDetections.

    Examples
    --------
    >>> import deckmark as dm, numpy as np
    >>> with dm.make_detector(family="tag36h11", quad_decimate=1.0) as det:
    ...     len(det.detect(np.full((120, 160), 255, np.uint8)))
    0
    >>> dm.make_detector(decimate=2)
    Traceback (most recent call last):
    ...
    deckmark.errors.DeckmarkError: detector config, field 'decimate': unknown setting(s) ['decimate']; expected ...
    """
    from deckmark.bench.detect.registry import make_detector as make

    cfg = _config(config, settings)
    spec = None if board is None else load_array_spec(board)
    cam = None if camera is None else load_camera(camera)
    return make(cfg, board=spec, camera=cam)


def detect(image: np.ndarray | str | Path, config: DetectorConfig | dict | None = None, /, *,
           board: str | Path | ArraySpec | None = None, camera: str | Path | CameraModel | None = None,
           **settings: Any) -> FrameDetections:
    """Detect tags in one image (``deckmark detect IMAGE``).

    Parameters
    ----------
    image : ndarray of uint8, shape (H, W), or str or Path
        An 8-bit grey image, or an image file (:func:`read_image`).
    config : DetectorConfig or dict, optional
        As for :func:`make_detector`.
    board, camera : optional
        As for :func:`make_detector`.
    **settings
        :class:`DetectorConfig` fields, as for :func:`make_detector`.

    Returns
    -------
    FrameDetections
        A sequence of Detection records (``family``, ``id``, ``hamming`` bits corrected,
        ``decision_margin``, ``corners_px`` and ``center_px`` in OpenCV's pixel convention,
        ``side_px``), with ``nquads`` (candidate quads) and ``host_time_s`` (seconds).

    Examples
    --------
    >>> import numpy as np, deckmark as dm
    >>> from deckmark.markers.draw import tag_image
    >>> image = np.pad(tag_image("tag36h11", 7, px_per_cell=20), 40, constant_values=255)
    >>> found = dm.detect(image, family="tag36h11", bits_corrected=1)
    >>> [(d.family, d.id, d.hamming) for d in found]
    [('tag36h11', 7, 0)]
    """
    img = read_image(image) if isinstance(image, (str, Path)) else image
    with make_detector(config, board=board, camera=camera, **settings) as det:
        return det.detect(img)


def estimate_pose(detections: Iterable, array: str | Path | ArraySpec, camera: str | Path | CameraModel, *,
                  method: str = "joint", previous: np.ndarray | ArrayPose | None = None,
                  tag_method: str = "apriltag") -> ArrayPose | None:
    """The marker array's pose in the camera frame from one frame's detections.

    ``deckmark.bench.detect.pose.estimate_array_pose``: corners undistorted through the
    camera model, then solved; the reprojection error is measured through the full model.

    Parameters
    ----------
    detections : iterable of Detection
        One frame's detections (a FrameDetections); tags not in the array are ignored.
    array : str, Path or ArraySpec
        The array, as :func:`load_array_spec` takes it (corners in metres).
    camera : str, Path or CameraModel
        The camera the image came from, as :func:`load_camera` takes it.
    method : {"joint", "largest_tag", "joint_tracked"}
        Every corner of every tag found (``joint``), the thesis's largest tag alone
        (``largest_tag``), or ``joint`` with ``previous`` to pick between the two planar
        solutions (``joint_tracked``).
    previous : ndarray (4, 4) or ArrayPose, optional
        The last frame's pose, for ``joint_tracked``.
    tag_method : {"apriltag", "ippe_square"}
        The per-tag solver ``largest_tag`` uses.

    Returns
    -------
    ArrayPose or None
        ``T_cam_array`` (4x4: array frame to camera frame, metres), ``reproj_err_px``
        (RMS, pixels), ``tags_used``, ``ambiguous``; None when no tag of the array was found.

    Examples
    --------
    >>> import numpy as np, deckmark as dm
    >>> frame = dm.render_frame(dm.SCENARIOS_DIR / "render/thesis-faceon.yaml",
    ...                         overrides={"camera.preset": "jevois-60deg", "camera.width_px": 160,
    ...                                    "camera.height_px": 120, "marker.array": "tag36h11_24in",
    ...                                    "pose.range_m": 1.5, "render.spp": 8})
    >>> pose = dm.estimate_pose(dm.detect(frame.image_u8, family="tag36h11"), frame.array, frame.camera)
    >>> bool(abs(np.linalg.norm(pose.T_cam_array[:3, 3]) - frame.truth["range_m"]) < 0.05)
    True
    """
    from deckmark.bench.detect.pose import estimate_array_pose

    return estimate_array_pose(detections, load_array_spec(array), load_camera(camera), method=method,
                               previous=previous, tag_method=tag_method)


# -- bench ---------------------------------------------------------------------------------

def load_scenario(path_or_dict: str | Path | dict, *, source: str | None = None) -> Scenario:
    """A scenario read and checked (``deckmark.scenario.load_scenario``).

    Parameters
    ----------
    path_or_dict : str, Path or dict
        A scenario YAML file (see ``scenarios/``) or its content as a mapping: the scene,
        the layouts, the sweep grid, the negatives and the detectors (``detectors.grid``
        over :class:`DetectorConfig` fields, e.g. ``{quad_decimate: [1, 2]}``).
    source : str, optional
        For a mapping: the file name errors give, and what paths are relative to.

    Returns
    -------
    Scenario

    Examples
    --------
    >>> import deckmark as dm
    >>> sc = dm.load_scenario(dm.SCENARIOS_DIR / "tiny-test.yaml")
    >>> sc.name, sc.detectors.grid
    ('tiny-test', {'bits_corrected': [0, 2]})
    """
    from deckmark.scenario import load_scenario as load

    return load(path_or_dict, source=source)


def run_bench(scenario: str | Path | dict | Scenario, out_dir: str | Path, *, frames: int | None = None,
              negatives: int | None = None, spp: int | None = None, workers: int | None = None,
              scheduler: str | None = None, frames_dir: str | Path | None = None,
              progress: bool = False) -> RunOutput:
    """Render, detect and score a scenario into a folder (``deckmark bench SCENARIO -o OUT``).

    Resumable: a run interrupted and made again does only what is missing, and a finished
    one made again renders and scores nothing (``deckmark.bench.sweep.run_scenario``).

    Parameters
    ----------
    scenario : str, Path, dict or Scenario
        As :func:`load_scenario` takes it.
    out_dir : str or Path
        Gets ``results.parquet`` (a row per frame, configuration and tag), ``frames.parquet``
        (per frame and configuration), ``poses.parquet``, ``summary.csv``, ``run.json`` and
        the CSVs the command line writes (columns: ``deckmark.bench.schema``).
    frames, negatives : int, optional
        Frames with the marker per layout and frames without it (the scenario's by default),
        sampled stratified over the grid (``--frames``, ``--negatives``).
    spp : int, optional
        Render samples per pixel (default the scenario's).
    workers : int, optional
        Worker threads of the local cluster (default one per core).
    scheduler : str, optional
        A Dask scheduler's address (``tcp://host:8786``) instead of the local cluster.
    frames_dir : str or Path, optional
        A folder whose ``frames/`` holds the rendered frames (default ``out_dir``).
    progress : bool
        Show progress bars.

    Returns
    -------
    RunOutput
        ``out_dir``, ``summary`` (a DataFrame, per configuration), ``tables`` (``results``,
        ``frames``, ``poses``), ``frames_rendered``, ``parts_written``, ``parts_skipped``.

    Examples
    --------
    >>> import deckmark as dm
    >>> run = dm.run_bench(dm.SCENARIOS_DIR / "tiny-test.yaml", "out/tiny-test")
    >>> sorted(run.tables), len(run.summary)        # 2 settings of bits_corrected
    (['frames', 'poses', 'results'], 2)
    >>> dm.run_bench(dm.SCENARIOS_DIR / "tiny-test.yaml", "out/tiny-test").parts_written
    0
    """
    from deckmark.bench.sweep import run_scenario

    return run_scenario(scenario, out_dir, frames=frames, negatives=negatives, scheduler=scheduler, spp=spp,
                        frames_dir=frames_dir, progress=progress, workers=workers)


# -- results, measures, reports ------------------------------------------------------------

def load_results(*folders: str | Path) -> BenchData:
    """The three tables of one or more bench folders, checked and concatenated.

    ``deckmark.reports.load.load_results``: every column of ``deckmark.bench.schema`` is
    checked before anything is computed.

    Parameters
    ----------
    *folders : str or Path
        Bench output folders (each with ``frames.parquet``; ``results.parquet``,
        ``poses.parquet`` and ``summary.csv`` where written).

    Returns
    -------
    BenchData
        ``frames`` (a row per frame and configuration: ``range_m``, ``array_detected``,
        ``emulated_fps`` ...), ``results`` (per tag: ``detected``, ``corner_err_px`` ...),
        ``poses`` (per pose method: ``trans_err_m``, ``rot_err_deg`` ...), ``summary``,
        ``runs`` (each ``run.json``) and ``missing`` (what was absent, in words).

    Examples
    --------
    >>> import deckmark as dm
    >>> run = dm.run_bench(dm.SCENARIOS_DIR / "tiny-test.yaml", "out/tiny-test")
    >>> data = dm.load_results("out/tiny-test")
    >>> len(data.frames), int(data.frames["is_negative"].sum())   # (4 + 2 negatives) x 2 settings
    (12, 4)
    >>> dm.load_results("out/no-such-run")
    Traceback (most recent call last):
    ...
    deckmark.errors.DeckmarkError: out/no-such-run, field 'RESULTS': no such folder; expected a bench output folder ...
    """
    from deckmark.reports.load import load_results as load

    return load(*folders)


def _frames(data: BenchData | pd.DataFrame | str | Path, what: str) -> pd.DataFrame:
    """The frames table of a BenchData, a folder, or a frames table as it is."""
    import pandas as pd

    if isinstance(data, (str, Path)):
        data = load_results(data)
    if isinstance(data, pd.DataFrame):
        return data
    frames = getattr(data, "frames", None)
    if not isinstance(frames, pd.DataFrame):
        raise DeckmarkError(f"expected BenchData (load_results), a bench folder or a frames table, got "
                            f"{type(data).__name__}", source=what, field="data")
    return frames


def recall_by_range(data: BenchData | pd.DataFrame | str | Path, by: Sequence[str] = _CANDIDATE) -> pd.DataFrame:
    """Recall per range bin with its exact 95 % interval (``deckmark.reports.measure``).

    Recall is the fraction of frames with the marker in which the array was detected (one
    of its tags with the right id). Range bins are the distinct ``range_m`` values when
    there are at most 15, else 15 equal-width bins named by their centres.

    Parameters
    ----------
    data : BenchData, frames DataFrame, or str or Path
        What :func:`load_results` gives, its ``frames`` table, or a bench folder.
    by : sequence of str
        Columns to group by besides the range bin (default ``config_id``: each detector
        configuration of each layout); e.g. ``["layout", "bits_corrected"]``.

    Returns
    -------
    pandas.DataFrame
        ``by`` + ``range_bin_m`` (metres), ``frames``, ``detected``, ``recall`` and its
        Clopper-Pearson 95 % interval ``recall_lo``, ``recall_hi``, and ``few_frames``
        (fewer than 10 frames: no verdict rests on that bin).

    Examples
    --------
    >>> import deckmark as dm
    >>> run = dm.run_bench(dm.SCENARIOS_DIR / "tiny-test.yaml", "out/tiny-test")
    >>> table = dm.recall_by_range("out/tiny-test", by=["bits_corrected"])
    >>> print(table[["bits_corrected", "range_bin_m", "frames"]].to_string(index=False))
     bits_corrected  range_bin_m  frames
                  0          1.0       2
                  0          8.0       2
                  2          1.0       2
                  2          8.0       2
    >>> bool(((table["recall_lo"] <= table["recall"]) & (table["recall"] <= table["recall_hi"])).all())
    True
    """
    from deckmark.reports import measure

    return measure.recall_by_range(_frames(data, "recall_by_range"), list(by))


def range_extent(data: BenchData | pd.DataFrame | str | Path, min_recall: float = 0.95,
                 by: Sequence[str] = _CANDIDATE, *, range_min_m: float | None = None,
                 range_max_m: float | None = None) -> pd.DataFrame:
    """The reliable and detected range limits per group, with bootstrap intervals.

    ``deckmark.reports.measure.range_extent``: the largest and smallest range bin whose
    recall is at least ``min_recall``, each bin's frames resampled for the interval.

    Parameters
    ----------
    data : BenchData, frames DataFrame, or str or Path
        As for :func:`recall_by_range`.
    min_recall : float
        The recall that counts as reliable, a fraction in (0, 1].
    by : sequence of str
        Columns to group by (default ``config_id``).
    range_min_m, range_max_m : float, optional
        A range envelope, metres: with both, also the recall over it and how many of its
        bins meet, fail or are open against ``min_recall`` (``envelope_*`` columns).

    Returns
    -------
    pandas.DataFrame
        Per group: ``frames_with_marker``, ``recall`` (``_lo``, ``_hi``),
        ``max_reliable_range_m`` and ``min_reliable_range_m`` (each with ``_lo``, ``_hi``),
        ``max_detected_range_m``, ``min_detected_range_m``, ``range_bins``,
        ``fewest_frames_in_a_bin``.

    Examples
    --------
    >>> import deckmark as dm
    >>> run = dm.run_bench(dm.SCENARIOS_DIR / "tiny-test.yaml", "out/tiny-test")
    >>> ext = dm.range_extent("out/tiny-test", 0.9, by=["bits_corrected"])
    >>> ext["range_bins"].tolist(), bool((ext["max_detected_range_m"] <= 8.0).all())
    ([2, 2], True)
    """
    from deckmark.reports import measure

    if not (isinstance(min_recall, (int, float)) and 0 < min_recall <= 1):
        raise DeckmarkError(f"{min_recall!r}; expected a fraction in (0, 1]", source="range_extent",
                            field="min_recall")
    if (range_min_m is None) != (range_max_m is None):
        missing = "range_max_m" if range_max_m is None else "range_min_m"
        raise DeckmarkError(f"{missing} is not given; expected both ends of the range envelope (metres) or neither",
                            source="range_extent", field=missing)
    envelope = None if range_min_m is None else (float(range_min_m), float(range_max_m))
    return measure.range_extent(_frames(data, "range_extent"), min_recall, list(by), envelope)


def pose_errors(data: BenchData | str | Path, by: Sequence[str] = _CANDIDATE, *,
                method: str | None = None) -> pd.DataFrame:
    """Median and 95th-percentile pose errors per group, with bootstrap intervals.

    ``deckmark.reports.measure.pose_error_stats`` over the poses of frames with the marker
    that were solved (``pose_ok``), joined to their frames' conditions.

    Parameters
    ----------
    data : BenchData, or str or Path
        What :func:`load_results` gives, or a bench folder (the poses table is needed).
    by : sequence of str
        Columns of the poses or frames to group by (default ``config_id``); e.g.
        ``["config_id", "sea_state"]``.
    method : str, optional
        The pose method (``"joint"``, ``"largest_tag"``, ``"joint_tracked"``); default
        ``joint`` where the data has it, else the most common.

    Returns
    -------
    pandas.DataFrame
        ``by`` + ``poses``, ``trans_err_median_m``, ``trans_err_p95_m`` (metres),
        ``rot_err_median_deg``, ``rot_err_p95_deg`` (degrees), each with ``_lo`` and ``_hi``,
        and ``flip_fraction`` (the mirror solution picked) with its interval.

    Examples
    --------
    >>> import deckmark as dm
    >>> run = dm.run_bench(dm.SCENARIOS_DIR / "tiny-test.yaml", "out/tiny-test")
    >>> err = dm.pose_errors("out/tiny-test", by=["bits_corrected"])
    >>> bool((err["trans_err_p95_m"] < 0.5).all()), bool((err["rot_err_p95_deg"] < 10).all())
    (True, True)
    """
    from deckmark.reports import measure

    if isinstance(data, (str, Path)):
        data = load_results(data)
    if getattr(data, "poses", None) is None:
        raise DeckmarkError("no poses table; expected bench output with poses.parquet",
                            source=", ".join(str(s) for s in getattr(data, "sources", [])) or "pose_errors",
                            field="poses")
    chosen = method if method is not None else measure.pick_pose_method(data.poses)
    joined = measure.poses_with_conditions(data.poses, data.frames, chosen)
    return measure.pose_error_stats(joined, list(by))


def false_positive_rates(data: BenchData | pd.DataFrame | str | Path,
                         by: Sequence[str] = _CANDIDATE) -> pd.DataFrame:
    """False detections on the frames without the marker, per group, with exact intervals.

    ``deckmark.reports.measure.false_positive_rates``; empty when the run had no negatives.
    For 10^7 candidate quads per family, see ``deckmark falsepos``.

    Parameters
    ----------
    data : BenchData, frames DataFrame, or str or Path
        As for :func:`recall_by_range`.
    by : sequence of str
        Columns to group by (default ``config_id``).

    Returns
    -------
    pandas.DataFrame
        ``negative_frames``, ``false_positives``, ``fp_per_frame``, ``fp_frame_fraction``
        (share of negative frames with one; ``_lo``, ``_hi``), ``quads`` and
        ``fp_per_mquad`` (per million candidate quads; ``_lo``, ``_hi``).

    Examples
    --------
    >>> import deckmark as dm
    >>> run = dm.run_bench(dm.SCENARIOS_DIR / "tiny-test.yaml", "out/tiny-test")
    >>> fp = dm.false_positive_rates("out/tiny-test", by=["bits_corrected"])
    >>> fp["negative_frames"].tolist(), bool((fp["fp_frame_fraction_hi"] <= 1).all())
    ([2, 2], True)
    """
    from deckmark.reports import measure

    return measure.false_positive_rates(_frames(data, "false_positive_rates"), list(by))


def frame_rates(data: BenchData | pd.DataFrame | str | Path, by: Sequence[str] = _CANDIDATE) -> pd.DataFrame:
    """Emulated JeVois A33 frame rate and host time per group (``deckmark.reports.measure``).

    Parameters
    ----------
    data : BenchData, frames DataFrame, or str or Path
        As for :func:`recall_by_range`.
    by : sequence of str
        Columns to group by (default ``config_id``).

    Returns
    -------
    pandas.DataFrame
        ``emulated_frames`` (frames costed on the emulated A33), ``emulated_fps_median`` (Hz,
        bootstrap ``_lo``, ``_hi``), ``emulated_fps_p05``, ``emulated_fps_worst``,
        ``host_time_median_s`` (seconds on this machine), ``fits_budget_fraction`` (exact
        interval) and the target the rates assume (``emulated_cores``,
        ``emulated_clock_hz``, ``emulated_ipc`` ...).

    Examples
    --------
    >>> import deckmark as dm
    >>> run = dm.run_bench(dm.SCENARIOS_DIR / "tiny-test.yaml", "out/tiny-test")
    >>> rates = dm.frame_rates("out/tiny-test", by=["bits_corrected"])
    >>> rates["emulated_frames"].tolist(), bool((rates["host_time_median_s"] > 0).all())   # tiny-test costs none
    ([0, 0], True)
    """
    from deckmark.reports import measure

    return measure.frame_rates(_frames(data, "frame_rates"), list(by))


def make_report(kind: str, results: BenchData | str | Path | Sequence[str | Path], out: str | Path,
                **options: Any) -> Path:
    """Build a report page and its tables as CSV (``deckmark report KIND RESULTS -o OUT``).

    Parameters
    ----------
    kind : {"layout", "sweep", "lens", "thesis", "detectors"}
        Layout selection, detector parameter sweep, camera and lens sizing, the thesis's
        numbers side by side, or every detector of a run on the same frames.
    results : BenchData, str, Path or sequence of them
        What :func:`load_results` gives, or one or more bench folders.
    out : str or Path
        A folder (the page is ``out/report-<kind>.html``) or an ``.html`` file name; the
        tables go beside the page as ``<page>.<table>.csv``.
    **options
        The report's settings, in SI units with the unit in the name:

        - layout: ``range_min_m``, ``range_max_m`` (metres; default 1 and 5),
          ``budget_hz`` (emulated frame-rate budget, Hz; default 48), ``min_recall``
          (fraction; default 0.95);
        - sweep: ``budget_hz``, ``range_min_m``, ``range_max_m`` (default all ranges);
        - layout, sweep and lens: ``pose_axis`` (``"clip"``: outliers drawn as marked points at
          the axis's edge; ``"log"``; ``"linear"``);
        - detectors: ``budget_hz``, ``min_recall``;
        - lens: ``cell_m`` (largest tag's cell side, metres), ``marker_width_m``,
          ``range_min_m``, ``range_max_m``, ``min_recall``, ``array_name``, ``cameras``
          (presets, files or CameraModels), ``inner_marker_width_m``, ``sensor_width_mm``;
        - thesis: none.

    Returns
    -------
    Path
        The page written (each file atomically).

    Examples
    --------
    >>> import deckmark as dm
    >>> run = dm.run_bench(dm.SCENARIOS_DIR / "tiny-test.yaml", "out/tiny-test")
    >>> page = dm.make_report("sweep", "out/tiny-test", "out/tiny-test", budget_hz=48.0)
    >>> page.name, page.stat().st_size > 10_000
    ('report-sweep.html', True)
    >>> dm.make_report("sweep", "out/tiny-test", "out/tiny-test", budget=48)
    Traceback (most recent call last):
    ...
    deckmark.errors.DeckmarkError: make_report, field 'budget': unknown option for the sweep report; expected some of ['budget_hz', 'pose_axis', 'range_max_m', 'range_min_m']
    """
    from deckmark.reports.detectors import build_detectors_report
    from deckmark.reports.layout import build_layout_report
    from deckmark.reports.lens import build_lens_report
    from deckmark.reports.sweep import build_sweep_report
    from deckmark.reports.thesis import build_thesis_report

    builders = {"layout": build_layout_report, "sweep": build_sweep_report, "lens": build_lens_report,
                "thesis": build_thesis_report, "detectors": build_detectors_report}
    if kind not in builders:
        raise DeckmarkError(f"unknown report {kind!r}; expected one of {list(REPORT_KINDS)}", source="make_report",
                            field="kind")
    build = builders[kind]
    known = sorted(p for p in inspect.signature(build).parameters if p != "data")
    for name in options:
        if name not in known:
            raise DeckmarkError(f"unknown option for the {kind} report; expected some of {known}",
                                source="make_report", field=name)
    if kind == "lens" and options.get("cameras"):
        options["cameras"] = [load_camera(c) for c in options["cameras"]]
    path = Path(out)
    if path.suffix.lower() not in (".html", ".htm"):
        path = path / f"report-{kind}.html"
    if isinstance(results, (str, Path)):
        results = [results]
    data = load_results(*results) if isinstance(results, (list, tuple)) else results
    path.parent.mkdir(parents=True, exist_ok=True)
    return build(data, **options).write(path)
