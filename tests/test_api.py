"""The Python API, ``import deckmark as dm``: loaded lazily, documented, its examples run, and
its names and errors those of the command line and the scenarios."""

from __future__ import annotations

import dataclasses
import doctest
import importlib.util
import inspect
import pkgutil
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import deckmark
import deckmark.api as api
from deckmark.errors import DeckmarkError

ROOT = Path(__file__).resolve().parents[1]


def _docs_script():
    spec = importlib.util.spec_from_file_location("api_docs", ROOT / "scripts" / "api_docs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _modules_after(code: str) -> list[str]:
    """deckmark's modules loaded in a fresh interpreter after ``code``."""
    out = subprocess.run([sys.executable, "-c", f"import sys\n{code}\n"
                          "print(' '.join(sorted(m for m in sys.modules if m.startswith('deckmark'))))"],
                         capture_output=True, text=True, check=True, cwd=ROOT)
    return out.stdout.split()


def test_import_deckmark_imports_no_area_until_a_name_is_used():
    assert _modules_after("import deckmark") == ["deckmark"]
    used = _modules_after("import deckmark as dm\nfam = dm.load_family('tag36h11')")
    assert "deckmark.api" in used and "deckmark.families.registry" in used
    # a family needs no renderer, bench engine or report: each area is loaded by the function that uses it
    assert not [m for m in used if m.startswith(("deckmark.render", "deckmark.reports", "deckmark.bench.sweep"))]


def test_the_spine_table_is_the_api():
    assert list(deckmark.API_NAMES) == list(api.__all__)
    for name in api.__all__:
        assert getattr(deckmark, name) is getattr(api, name), name
    assert set(api.__all__) <= set(dir(deckmark))
    with pytest.raises(AttributeError, match="no_such_name"):
        deckmark.no_such_name  # noqa: B018
    # `from deckmark import errors` still finds the submodule, not an API name
    from deckmark import errors
    assert errors.DeckmarkError is api.DeckmarkError


def test_no_api_name_hides_a_module():
    """dm.render would be the function or the package depending on what was imported first."""
    submodules = {m.name for m in pkgutil.iter_modules(deckmark.__path__)}
    areas = {folder for folder in ("families", "markers", "render", "bench", "reports", "api")}
    assert submodules and not (set(api.__all__) & (submodules | areas))


def test_every_public_name_is_documented():
    assert _docs_script().docstring_problems(api) == []


def test_the_docstring_check_finds_what_is_missing(tmp_path):
    docs = _docs_script()
    fake = types.ModuleType("fake")
    source = tmp_path / "fake.py"
    fake.__file__ = str(source)

    def undocumented(x):
        return x

    def no_returns(a, b, *rest, **settings) -> int:
        """Do a thing.

        Parameters
        ----------
        a, b : int
            Metres.
        *rest
            More.

        Examples
        --------
        >>> 1
        1
        """

    def complete(a: float) -> float:
        """Twice ``a``.

        Parameters
        ----------
        a : float
            A length, metres.

        Returns
        -------
        float
            Metres.

        Examples
        --------
        >>> 2 * 1.0
        2.0
        """
        return 2 * a

    @dataclasses.dataclass
    class Plain:
        """A class with no sections."""

        x: int = 0

        def method(self):
            return self.x

    fake.__doc__ = "A module."
    fake.undocumented, fake.no_returns, fake.complete, fake.Plain = undocumented, no_returns, complete, Plain
    Plain.__module__ = "fake"
    fake.LIMIT_M = 3.0
    fake.__all__ = ["undocumented", "no_returns", "complete", "Plain", "LIMIT_M"]
    source.write_text("LIMIT_M = 3.0\n")
    problems = docs.docstring_problems(fake)
    assert problems == ["undocumented: no docstring",
                        "no_returns: Parameters does not describe **settings",
                        "no_returns: returns int but has no Returns section",
                        "Plain: a class with no Parameters or Attributes section",
                        "Plain.method: no docstring",
                        "LIMIT_M: a constant with no docstring (a string literal after it)"]


@pytest.mark.slow
def test_the_docstring_examples_run(tmp_path, monkeypatch):
    """Each Examples section, as doctest runs it (they bench the tiny scenario into out/tiny-test)."""
    monkeypatch.chdir(tmp_path)
    result = doctest.testmod(api, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, report=True)
    assert result.failed == 0
    documented = [n for n in api.__all__ if inspect.isfunction(getattr(api, n))]
    assert result.attempted >= 3 * len(documented)
    assert (tmp_path / "out/tiny-test/report-sweep.html").is_file()


def test_pdoc_builds_the_reference(tmp_path):
    pytest.importorskip("pdoc", reason="pdoc is the docs extra: make docs installs it")
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "api_docs.py"), str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    page = (tmp_path / "deckmark" / "api.html").read_text()
    for name in api.__all__:
        assert f'id="{name}"' in page, name
    # numpy sections rendered as such, with the units the docstrings state
    assert "critical_angle_deg" in page and "W m^-2 sr^-1" in page and ">Parameters<" in page


def test_detector_settings_have_one_name(tmp_path):
    """A DetectorConfig field is the keyword of make_detector/detect, the scenario's key and
    the command-line option with dashes; an old or unknown name is refused, naming it."""
    from deckmark.bench.detect.cli import cli as detect_cli

    fields = {f.name for f in dataclasses.fields(api.DetectorConfig)} - {"aruco_params", "max_decode_table_mb"}
    options = {p.name: p.opts for p in detect_cli.params}
    for name in fields:
        assert f"--{name.replace('_', '-')}" in options[name], name
    config = api.DetectorConfig(family="tag36h11", critical_angle_deg=20.0, quad_sigma=0.8)
    with api.make_detector(config, quad_decimate=1.0) as det:
        assert det.config == config.replace(quad_decimate=1.0)
    with pytest.raises(DeckmarkError, match="critical_angle_deg") as exc:
        api.detect(np.full((60, 80), 255, np.uint8), family="tag36h11", critical_angle_rad=0.2)
    assert exc.value.field == "critical_angle_rad"
    with pytest.raises(DeckmarkError) as exc:
        api.make_detector(family="tag36h11", quad_decimate=0.5)
    assert exc.value.field == "quad_decimate"
    with pytest.raises(DeckmarkError) as exc:
        api.make_detector("tag36h11")
    assert exc.value.field == "config"


def test_render_frame_gives_the_arrays_of_its_files(tmp_path):
    import cv2

    from deckmark.render.output import read_exr

    over = {"camera.preset": "jevois-60deg", "camera.width_px": 160, "camera.height_px": 120,
            "marker.array": "tag36h11_24in", "pose.range_m": 2.5, "render.spp": 4}
    frame = api.render_frame(api.SCENARIOS_DIR / "render/thesis-faceon.yaml", tmp_path, overrides=over)
    assert frame.record is not None and frame.record.png_path.parent == tmp_path / "frames"
    assert np.array_equal(frame.image_u8, cv2.imread(str(frame.record.png_path), cv2.IMREAD_GRAYSCALE))
    assert frame.radiance.dtype == np.float32 and np.array_equal(frame.radiance, read_exr(frame.record.exr_path))
    assert frame.radiance.shape == frame.image_u8.shape == (120, 160)
    assert frame.truth["frame_id"] == frame.record.frame_id and frame.truth["range_m"] == pytest.approx(2.5)
    assert frame.camera.width_px == 160 and [t.id for t in frame.array.tags] == [0]
    # without a folder: the same frame (same content, same seed), nothing kept
    loose = api.render_frame(frame.scene)
    assert loose.record is None and np.array_equal(loose.image_u8, frame.image_u8)


def test_bad_input_names_the_argument(tmp_path):
    with pytest.raises(DeckmarkError) as exc:
        api.make_report("summary", tmp_path, tmp_path)
    assert exc.value.field == "kind" and "layout" in exc.value.message
    with pytest.raises(DeckmarkError) as exc:
        api.load_results(tmp_path)
    assert exc.value.source == str(tmp_path) and "frames.parquet" in exc.value.message
    with pytest.raises(DeckmarkError) as exc:
        api.range_extent(tmp_path, min_recall=95)
    assert exc.value.field == "min_recall"
    with pytest.raises(DeckmarkError) as exc:
        api.range_extent(tmp_path, 0.9, range_min_m=1.0)
    assert exc.value.field == "range_max_m"
    with pytest.raises(DeckmarkError) as exc:
        api.recall_by_range(42)
    assert exc.value.field == "data"
    with pytest.raises(DeckmarkError) as exc:
        api.load_array_spec("no_such_array")
    assert exc.value.field == "marker.array"
    with pytest.raises(DeckmarkError) as exc:
        api.load_scene({"pose": {"range_m": "far"}})
    assert exc.value.field == "pose.range_m"


@pytest.mark.slow
def test_make_report_builds_every_kind_with_its_options(tmp_path):
    run = api.run_bench(api.SCENARIOS_DIR / "tiny-test.yaml", tmp_path / "run")
    data = api.load_results(run.out_dir)
    pages = {
        "layout": api.make_report("layout", data, tmp_path / "reports", range_min_m=1.0, range_max_m=8.0,
                                  budget_hz=30.0, min_recall=0.9),
        "sweep": api.make_report("sweep", [run.out_dir], tmp_path / "reports" / "sweep.html"),
        "lens": api.make_report("lens", run.out_dir, tmp_path / "reports", cameras=["jevois-60deg"],
                                cell_m=0.6096 / 10, marker_width_m=0.6096),
        "thesis": api.make_report("thesis", run.out_dir, tmp_path / "reports"),
        "detectors": api.make_report("detectors", run.out_dir, tmp_path / "reports", budget_hz=30.0),
    }
    assert sorted(pages) == sorted(api.REPORT_KINDS)
    assert pages["sweep"] == tmp_path / "reports" / "sweep.html"
    for kind, page in pages.items():
        if kind != "sweep":
            assert page == tmp_path / "reports" / f"report-{kind}.html"
        assert "</html>" in page.read_text() and list(page.parent.glob(f"{page.stem}.*.csv")), kind
    layout = pages["layout"].read_text()
    assert "1 – 8 m" in layout and "30 Hz" in layout  # the options reached the report, in their units
    assert "jevois-60deg" in pages["lens"].read_text()
