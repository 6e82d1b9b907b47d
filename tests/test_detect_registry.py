"""The detector registry: a new detector is one class and one line in ``registry.DETECTORS``,
and the command line, scenarios and the sweep engine find it there."""

from __future__ import annotations

import time

import numpy as np
import pytest

from deckmark.bench import scenario_run as sr
from deckmark.bench import sweep
from deckmark.bench.detect import registry
from deckmark.bench.detect.config import DetectorConfig
from deckmark.bench.detect.interface import Detection, FrameDetections, as_image_u8
from deckmark.errors import DeckmarkError
from deckmark.scenario import load_scenario


class DarkestQuadDetector:
    """A detector written against the interface only: it reports the image's darkest 8x8
    block as tag 0 of its family, which is enough to show where a result comes from."""

    def __init__(self, config: DetectorConfig):
        self.config = config
        self.closed = False

    @classmethod
    def from_config(cls, config: DetectorConfig, *, board=None, camera=None) -> "DarkestQuadDetector":
        return cls(config)

    def detect(self, image: np.ndarray) -> FrameDetections:
        t0 = time.perf_counter()
        img = as_image_u8(image)
        h, w = (s // 8 * 8 for s in img.shape)
        blocks = img[:h, :w].reshape(h // 8, 8, w // 8, 8).mean(axis=(1, 3))
        r, c = np.unravel_index(np.argmin(blocks), blocks.shape)
        x0, y0 = 8.0 * c, 8.0 * r
        corners = np.array([[x0, y0 + 7], [x0 + 7, y0 + 7], [x0 + 7, y0], [x0, y0]])
        det = Detection(self.config.family, 0, 0, float("nan"), corners, corners.mean(axis=0), np.eye(3))
        return FrameDetections([det], 1, -1, -1, time.perf_counter() - t0, img.shape[1], img.shape[0])

    def close(self) -> None:
        self.closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@pytest.fixture
def darkest(monkeypatch):
    monkeypatch.setitem(registry.DETECTORS, "darkest", DarkestQuadDetector)  # the one line
    monkeypatch.setattr(sweep._local, "detectors", {}, raising=False)
    return DarkestQuadDetector


def test_a_registered_detector_is_built_by_name(darkest):
    config = DetectorConfig(detector="darkest", family="tag36h11")
    img = np.full((64, 80), 200, np.uint8)
    img[24:32, 40:48] = 10
    with registry.make_detector(config) as det:
        assert isinstance(det, darkest)
        found = det.detect(img)
    assert det.closed
    assert found[0].center_px.tolist() == [43.5, 27.5]
    registry.check_config(config)  # no check of its own: the name is enough
    # the sweep engine builds its detectors through the registry
    assert isinstance(sweep._detector(config), darkest)


def test_a_scenario_names_a_registered_detector(darkest):
    data = {"name": "t", "scene": {"marker": {"array": "tag36h11_24in"}},
            "layouts": [{"name": "a", "detector": {"detector": "darkest", "family": "tag36h11"}}]}
    plan = sr.build_plan(load_scenario(data, source="zoo.yaml"))
    assert [c.detector for c in plan.detector_configs] == ["darkest"]
    data["layouts"][0]["detector"]["detector"] = "brightest"
    with pytest.raises(DeckmarkError, match="unknown detector 'brightest'; expected one of .*darkest") as e:
        sr.build_plan(load_scenario(data, source="zoo.yaml"))
    assert e.value.source == "zoo.yaml" and e.value.field == "detectors.detector"


def test_the_command_line_offers_every_registered_detector():
    from deckmark.bench.detect.cli import cli

    option = next(p for p in cli.params if p.name == "detector")
    assert tuple(option.type.choices) == tuple(registry.DETECTORS)


@pytest.mark.parametrize("name", list(registry.DETECTORS))
def test_every_registered_class_has_the_interface(name):
    import inspect

    cls = registry.DETECTORS[name]
    for attribute in ("from_config", "detect", "close", "__enter__", "__exit__"):
        assert callable(getattr(cls, attribute, None)), (name, attribute)
    keywords = inspect.signature(cls.from_config).parameters
    assert {"board", "camera"} <= set(keywords), name  # the registry passes both to every detector


@pytest.mark.parametrize("name", ["apriltag", "aruco"])
def test_every_builtin_detector_takes_the_registry_arguments(name):
    family = "tag36h11" if name == "apriltag" else "DICT_4X4_50"
    det = registry.make_detector(DetectorConfig(detector=name, family=family, bits_corrected=0),
                                 board=None, camera=None)
    with det:
        out = det.detect(np.full((48, 64), 128, np.uint8))
    assert isinstance(out, FrameDetections) and len(out) == 0
    assert det.config.detector == name


def test_charuco_still_needs_its_board():
    with pytest.raises(DeckmarkError, match="needs the board") as e:
        registry.make_detector(DetectorConfig(detector="charuco", family="DICT_4X4_50"))
    assert e.value.field == "board"


def test_the_readme_example_runs_and_prints_what_it_says(capsys):
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = readme.split("```python\n", 1)[1].split("```", 1)[0]
    exec(compile(code, "README.md", "exec"), {})
    promised = code.rstrip().rsplit("# ", 1)[1]
    assert capsys.readouterr().out.strip() == promised == "[('tag36h11', 7)]"
