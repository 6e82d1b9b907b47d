"""Small bench output folders for the report tests, from a simple stated model.

The model (not a measurement; it only has to give tables with the bench's columns and
trends a report must show):

- a frame shows one layout (``layout``; its ``array_name`` is ``<layout>_array``, empty on
  frames without the marker, as the bench writes them) at range ``r`` (m), straight on, with the camera ``fx`` px;
  each tag level ``l`` of the layout has cell size ``cell_m[l]`` (m) and ``cells[l]`` cells
  across, so ``px_per_bit = fx * cell_m / r``;
- a tag is visible in full while its width fits the vertical view
  (``2 r tan(fov_y / 2)``), else ``visible_fraction`` is the square of the ratio;
- a tag is detected when fully visible and ``px_per_bit >= T + jitter`` with
  ``T = threshold_px_per_bit * sqrt(quad_decimate)`` and ``jitter`` cycling through
  ``JITTER`` over the frames at one range (the spread of the threshold);
- the array is detected when any of its tags is;
- pose error: ``trans_err_m = pose_k * r**2 * (1 + u)``, ``rot_err_deg = 0.4 * r * (1 + u)``
  with ``u`` cycling through 0, 0.25, 0.5, 0.75 (``pose_k`` per layout);
- emulated A33 frame rate ``fps_base * quad_decimate**1.5`` (x1.1 without edge refinement),
  +-4 % over frames; NaN everywhere when ``emulated=False``;
- frames without the marker: ``quads_found = 300 + 20 k`` and
  ``floor(quads_found * fp_per_quad(bits_corrected))`` false detections.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from deckmark.bench import schema
from deckmark.bench.detect.config import DetectorConfig
from deckmark.camera import PRESETS
from deckmark.store import content_hash

JITTER = (-0.6, -0.2, 0.2, 0.6)

LAYOUTS = {
    # 24-inch recursive 48h12 array: outer tag 10 cells of 2.4 in; inner tag 1/5 of it (model)
    "rec48h12": dict(detector="apriltag", family="tagCustom48h12", cell_m=[0.06096, 0.012192], cells=[10, 10],
                     pose_k=0.004, fps_base=52.0),
    "rec24h13": dict(detector="apriltag", family="tagCustom24h13", cell_m=[0.0762, 0.0254], cells=[8, 8],
                     pose_k=0.005, fps_base=60.0),
    "single36h11": dict(detector="apriltag", family="tag36h11", cell_m=[0.0610], cells=[10],
                        pose_k=0.006, fps_base=70.0),
    "aruco_grid": dict(detector="aruco", family="DICT_4X4_50", cell_m=[0.02], cells=[6],
                       pose_k=0.010, fps_base=90.0),
}

#: libapriltag's quad threshold settings at the detector's defaults: columns of every frames row
QUAD_THRESHOLD_DEFAULTS = {name: getattr(DetectorConfig(), name) for name in (
    "min_cluster_pixels", "max_nmaxima", "critical_angle_deg", "max_line_fit_mse", "min_white_black_diff", "deglitch")}
BASE_CONFIG = dict(bits_corrected=2, quad_decimate=1.0, quad_sigma=0.0, refine_edges=True,
                   decode_sharpening=0.25, nthreads=4, **QUAD_THRESHOLD_DEFAULTS)


def fp_per_quad(bits_corrected: int) -> float:
    return 2e-4 * 4.0 ** bits_corrected


def make_tables(layouts: dict | None = None, configs: list[dict] | None = None,
                ranges_m=(0.3, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0), frames_per_range: int = 4,
                negatives: int = 4, camera: str = "jevois-ar0135-125deg", emulated: bool = True,
                threshold_px_per_bit: float = 4.0, pose_methods=("joint", "largest_tag"),
                scenario: str = "fixture") -> dict[str, pd.DataFrame]:
    """The four bench tables for every layout x configuration (see the module's model)."""
    layouts = LAYOUTS if layouts is None else layouts
    configs = [dict(BASE_CONFIG)] if configs is None else configs
    cam = PRESETS[camera]
    half_fov_y = math.atan(cam.height_px / (2.0 * cam.fy))
    res_rows, frame_rows, pose_rows = [], [], []
    for array_name, lay in layouts.items():
        for config in configs:
            cfg = {**BASE_CONFIG, **config, "detector": lay["detector"], "family": lay["family"]}
            config_id = content_hash("config", array_name, cfg)
            threshold = threshold_px_per_bit * math.sqrt(cfg["quad_decimate"])
            fps = lay["fps_base"] * cfg["quad_decimate"] ** 1.5 * (1.0 if cfg["refine_edges"] else 1.1)
            items = [(r, k, False) for r in ranges_m for k in range(frames_per_range)]
            items += [(float("nan"), k, True) for k in range(negatives)]
            for r, k, negative in items:
                frame_id = content_hash("frame", scenario, array_name, r if not negative else "neg", k)
                frame_fps = fps * (1.0 + 0.04 * ((k % 3) - 1)) if emulated else float("nan")
                tags_detected, false_positives, quads = 0, 0, 0
                if not negative:
                    quads = 20 + 5 * k
                    for level, (cell, cells) in enumerate(zip(lay["cell_m"], lay["cells"])):
                        ppb = cam.fx * cell / r
                        view = 2.0 * r * math.tan(half_fov_y)
                        visible = min(1.0, view / (cell * cells)) ** 2
                        detected = visible >= 1.0 and ppb >= threshold + JITTER[k % len(JITTER)]
                        tags_detected += int(detected)
                        res_rows.append(dict(scenario=scenario, frame_id=frame_id, config_id=config_id, row_kind="tag",
                                             family=lay["family"], tag_id=level, level=level, detected=detected,
                                             wrong_id=False, hamming=(k % 2) if detected else -1,
                                             decision_margin=float(40 + ppb) if detected else float("nan"),
                                             corner_err_px=0.3 + 0.05 * k if detected else float("nan"),
                                             px_per_bit=ppb, visible_fraction=visible, tag_in_shadow_fraction=0.0,
                                             layout=array_name))
                else:
                    quads = 300 + 20 * k
                    false_positives = int(math.floor(quads * fp_per_quad(cfg["bits_corrected"])))
                    for j in range(false_positives):
                        res_rows.append(dict(scenario=scenario, frame_id=frame_id, config_id=config_id,
                                             row_kind="false_positive", family=lay["family"], tag_id=j, level=-1,
                                             detected=False, wrong_id=False, hamming=cfg["bits_corrected"],
                                             decision_margin=5.0, corner_err_px=float("nan"),
                                             px_per_bit=float("nan"), visible_fraction=float("nan"),
                                             tag_in_shadow_fraction=float("nan"), layout=array_name))
                array_detected = tags_detected > 0
                frame_rows.append(dict(
                    scenario=scenario, frame_id=frame_id, config_id=config_id,
                    array_name="" if negative else f"{array_name}_array",
                    # the bench's ranges come out of transforms (1 m reads 0.9999999999999999)
                    range_m=float(np.nextafter(r, 0.0)) if k % 2 == 0 else r,
                    height_m=r, view_angle_deg=0.0, tilt_deg=0.0, spray_density_m3=0.0, shadow_fraction=0.0,
                    haze_visibility_m=float("inf"), sun_elevation_deg=45.0, sea_state=-1, camera=camera,
                    width_px=cam.width_px, height_px=cam.height_px, is_negative=negative, **cfg,
                    array_detected=array_detected, tags_detected=tags_detected, false_positives=false_positives,
                    quads_found=quads, host_time_s=0.004, emulated_time_s=1.0 / frame_fps, emulated_fps=frame_fps,
                    peak_rss_mb=20.0, fits_budget=bool(frame_fps >= 48.0) if emulated else pd.NA,
                    emulated_cores=4.0 if emulated else float("nan"),
                    emulated_clock_hz=1.35e9 if emulated else float("nan"),
                    emulated_ipc=1.0 if emulated else float("nan"),
                    emulated_ipc_source="nominal (the fixture)" if emulated else "",
                    layout=array_name))
                if negative:
                    continue
                u = (k % 4) * 0.25
                for method in pose_methods:
                    scale = 1.0 if method == "joint" else 1.5
                    pose_rows.append(dict(
                        scenario=scenario, frame_id=frame_id, config_id=config_id, pose_method=method,
                        pose_ok=array_detected,
                        trans_err_m=scale * lay["pose_k"] * r * r * (1 + u) if array_detected else float("nan"),
                        rot_err_deg=scale * 0.4 * r * (1 + u) if array_detected else float("nan"),
                        flip=False, reproj_err_px=0.5 if array_detected else float("nan"), layout=array_name))
    # the bench adds a `layout` column to each table (bench/results.py EXTRA); so does the fixture
    tables = {"results": pd.DataFrame(res_rows, columns=[*schema.RESULTS, "layout"]),
              "frames": pd.DataFrame(frame_rows, columns=[*schema.FRAMES, "layout"]),
              "poses": pd.DataFrame(pose_rows, columns=[*schema.POSES, "layout"])}
    tables["summary"] = _summary(tables["frames"], tables["poses"])
    return tables


def _summary(frames: pd.DataFrame, poses: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for (layout, config_id), g in frames.groupby(["layout", "config_id"]):
        pos, neg = g[~g["is_negative"]], g[g["is_negative"]]
        by_r = pos.groupby("range_m")["array_detected"].mean()
        p = poses[(poses["config_id"] == config_id) & (poses["pose_method"] == "joint") & poses["pose_ok"]]
        p = p[p["frame_id"].isin(pos["frame_id"])]
        row = {c: g.iloc[0][c] for c in ["scenario", *schema.CONFIG]}
        row.update(config_id=config_id, array_name=f"{layout}_array", frames=len(g), recall=pos["array_detected"].mean(),
                   max_reliable_range_m=by_r[by_r >= 0.95].index.max(),
                   min_range_m=pos[pos["array_detected"]]["range_m"].min(),
                   trans_err_median_m=p["trans_err_m"].median(), trans_err_p95_m=p["trans_err_m"].quantile(0.95),
                   rot_err_median_deg=p["rot_err_deg"].median(), rot_err_p95_deg=p["rot_err_deg"].quantile(0.95),
                   false_positives_per_frame=neg["false_positives"].mean() if len(neg) else float("nan"),
                   false_positives_per_mquad=(neg["false_positives"].sum() / neg["quads_found"].sum() * 1e6)
                   if len(neg) and neg["quads_found"].sum() else float("nan"),
                   emulated_fps_median=g["emulated_fps"].median(), fits_budget=bool(g["fits_budget"].fillna(False).all()))
        rows.append(row)
    return pd.DataFrame(rows, columns=list(schema.SUMMARY))


RUN = dict(scenario="fixture", frames=0, spp=4, render_variant="llvm_ad_rgb", machine="test fixture (no render)")


def write_folder(path: str | Path, tables: dict[str, pd.DataFrame], run: dict | None = RUN) -> Path:
    """Write the tables as a bench output folder (and ``run.json`` unless ``run`` is None)."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    for name in ("results", "frames", "poses"):
        tables[name].to_parquet(path / f"{name}.parquet", index=False)
    tables["summary"].to_csv(path / "summary.csv", index=False)
    if run is not None:
        run = dict(run)
        run["frames"] = int(tables["frames"]["frame_id"].nunique())
        (path / "run.json").write_text(json.dumps(run))
    return path


def sweep_configs() -> list[dict]:
    """A small grid: quad_decimate x refine_edges x bits_corrected (one layout)."""
    return [dict(BASE_CONFIG, quad_decimate=d, refine_edges=e, bits_corrected=b)
            for d in (1.0, 1.5, 2.0) for e in (True, False) for b in (0, 2)]


# --------------------------------------------------------------------------- reading a page back

from html.parser import HTMLParser  # noqa: E402


class _PageParser(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tables: dict[str, dict] = {}
        self.figures: dict[str, dict] = {}
        self.answer = ""
        self.missing: list[str] = []
        self.external: list[str] = []
        self._table = None
        self._row = None
        self._cell = None
        self._figure = None
        self._capture = None
        self._div_class = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("src", "href"):
            v = a.get(key)
            if v and not v.startswith("data:") and (":" in v.split("/")[0] or v.startswith("//")):
                self.external.append(v)
        if tag in ("script", "link", "iframe"):
            self.external.append(f"<{tag}>")
        if tag == "div":
            cls = a.get("class", "")
            self._div_class.append(cls)
            if a.get("id") == "answer":
                self._capture = "answer"
            elif cls == "missing":
                self._capture = "missing"
                self.missing.append("")
            elif cls == "table":
                name = a["id"].removeprefix("table-")
                self._table = self.tables[name] = {"header": [], "rows": [], "caption": ""}
            elif cls == "caption" and self._table is not None:
                self._capture = "table_caption"
        elif tag == "figure" and a.get("id", "").startswith("fig-"):  # not a frame sheet's thumbnail
            name = a["id"].removeprefix("fig-")
            self._figure = self.figures[name] = {"caption": "", "png": b""}
        elif tag == "img" and self._figure is not None:
            import base64
            self._figure["png"] = base64.b64decode(a["src"].split(",", 1)[1])
        elif tag == "figcaption":
            self._capture = "fig_caption"
        elif tag == "tr" and self._table is not None:
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = ""

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append(self._cell)
            self._cell = None
        elif tag == "tr" and self._row is not None:
            if self._table["header"]:
                self._table["rows"].append(self._row)
            else:
                self._table["header"] = self._row
            self._row = None
        elif tag == "figure":
            self._figure = None
        elif tag == "figcaption":
            self._capture = None
        elif tag == "div":
            cls = self._div_class.pop() if self._div_class else ""
            if cls == "caption" and self._table is not None:
                self._table = None
            if self._capture in ("answer", "missing", "table_caption"):
                self._capture = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data
        elif self._capture == "answer":
            self.answer += data
        elif self._capture == "missing":
            self.missing[-1] += data
        elif self._capture == "fig_caption" and self._figure is not None:
            self._figure["caption"] += data
        elif self._capture == "table_caption" and self._table is not None:
            self._table["caption"] += data


def parse_page(text: str) -> _PageParser:
    """The answer, missing notes, tables (header and cell texts), figures (caption, PNG) of a report page."""
    p = _PageParser()
    p.feed(text)
    return p


def check_page(report, path) -> _PageParser:
    """Assert the written page shows every figure and table of ``report``, and each table as written to CSV.

    Every cell shown must be the CSV's value as the page formats it, and the CSV must hold
    the report's table exactly: so every number on the page comes from the computed tables.
    """
    from deckmark.reports.html import _Table, cell_text, display_columns, unit_of

    path = Path(path)
    page = parse_page(path.read_text())
    assert page.external == [], f"external assets: {page.external}"
    assert page.answer.strip(), "no answer on the first screen"
    assert set(page.figures) == set(report.figures)
    for name, fig in page.figures.items():
        assert fig["png"].startswith(b"\x89PNG"), name
        assert fig["caption"].strip() == report.figures[name].strip()
        # every plot says what it was measured on (the run's provenance), or that it is geometry only
        caption = fig["caption"].lower()
        assert "measured on scenario" in caption or "geometry, not measured" in caption, name
    items = {item.name: item for s in report.sections for item in s.items if isinstance(item, _Table)}
    assert set(page.tables) == set(items)
    for name, item in items.items():
        csv = report.csv_path(path, name)
        assert csv.exists(), csv
        back = pd.read_csv(csv, keep_default_na=True)
        assert list(back.columns) == list(item.frame.columns)
        assert len(back) == len(item.frame)
        shown = [c for c in (item.shown or item.frame.columns) if c != item.flag_column]
        columns = display_columns(item.frame, shown)
        assert page.tables[name]["header"] == [h for h, _ in columns]
        # every page column comes from the table's own columns, none twice
        sources = [c for _, src in columns for c in src]
        assert sorted(sources) == sorted(shown)
        for row_i, row in enumerate(page.tables[name]["rows"]):
            for (_, src), text in zip(columns, row):
                expect = cell_text([item.frame[c].iloc[row_i] for c in src], item.digits.get(src[0], 3), unit_of(src[0]))
                assert text == expect, (name, row_i, src, text, expect)
        for col in item.frame.columns:
            for row_i, v in enumerate(back[col]):
                if isinstance(v, (float, np.floating)) and np.isfinite(v):
                    assert math.isclose(float(v), float(item.frame[col].iloc[row_i]), rel_tol=1e-12, abs_tol=1e-15)
    return page
