"""``deckmark detect`` on a print's own PNG: no camera, every printed id found, sizes in mm from its dpi."""

from __future__ import annotations

import json
import shutil

import cv2
import pytest

from deckmark.cli import main
from deckmark.markers.printout import png_dpi
from deckmark.markers.spec import load_array_spec


def _print(tmp_path, args, name):
    assert main(["markers", *args, "-o", str(tmp_path / name), "--format", "png,pdf"]) == 0
    return tmp_path / f"{name}.png", tmp_path / f"{name}.array.json"


def _rows(text: str, png) -> list[list[str]]:
    """The detection table's rows for ``png``: image, family, id, hamming, margin, u, v, side_px, side_mm."""
    return [r for r in (ln.split() for ln in text.splitlines()) if len(r) == 9 and r[0] == str(png)]


def _detect(args, out):
    assert main(["detect", *args, "--json", str(out)]) == 0
    return json.loads(out.read_text())


def test_thesis_array_print_every_id_found_at_its_size(tmp_path, capsys):
    # 200 dpi puts the innermost tag's 0.49 mm cells at 3.8 px: libapriltag needs no decimation to see them
    png, spec_file = _print(tmp_path, ["array", "recursive", "--family", "tagCustom48h12", "--ids", "0-3",
                                       "--size", "24in", "--dpi", "200", "--scale-bar"], "thesis")
    assert png_dpi(png) == pytest.approx(200, abs=0.01)  # pHYs holds whole pixels per metre
    data = _detect([str(png), "--family", "tagCustom48h12[0-3]", "--quad-decimate", "1"], tmp_path / "d.json")
    text = capsys.readouterr().out
    (entry,) = data["images"]
    spec = load_array_spec(spec_file)
    found = {d["id"]: d for d in entry["detections"]}
    assert sorted(found) == [0, 1, 2, 3] and data["camera"] is None and entry["poses"] == {}
    assert entry["page"]["dpi"] == pytest.approx(200, abs=0.01)
    assert "measured on the page at 200" in text and "side_mm" in text
    side_mm = {t["id"]: t["side_mm"] for t in entry["page"]["tags"]}
    assert side_mm == {int(r[2]): pytest.approx(float(r[-1]), abs=0.005) for r in _rows(text, png)}  # table = JSON
    for t in spec.tags:
        # the quad's side at the border, from the dpi: within 1.5 px (0.19 mm) of the spec's size at border
        assert side_mm[t.id] == pytest.approx(t.size_at_border_m * 1000, abs=0.19), t.id


def test_charuco_print_every_marker_found(tmp_path, capsys):
    png, spec_file = _print(tmp_path, ["array", "charuco", "--dictionary", "DICT_4X4_50", "--squares", "8x5",
                                       "--square-length", "35mm", "--marker-length", "26.25mm", "--margin", "4.375mm",
                                       "--paper", "A4", "--page-margin", "4mm", "--dpi", "150"], "board")
    img = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
    assert img.shape == (1241, 1754)  # A4 landscape at 150 dpi: ceil(210 / 25.4 * 150) x ceil(297 / 25.4 * 150)
    data = _detect([str(png), "--detector", "charuco", "--family", "DICT_4X4_50", "--array", str(spec_file)],
                   tmp_path / "d.json")
    (entry,) = data["images"]
    assert sorted(d["id"] for d in entry["detections"]) == list(range(20))
    assert data["camera"] is None and entry["poses"] == {}
    out = capsys.readouterr().out
    sides = [float(r[-1]) for r in _rows(out, png)]
    assert len(sides) == 20 and all(s == pytest.approx(26.25, abs=0.26) for s in sides)  # 1.5 px at 150 dpi


def test_print_dpi_from_the_option_or_none(tmp_path, capsys):
    png, _ = _print(tmp_path, ["tag", "tag36h11", "7", "--size", "80mm", "--dpi", "100"], "t")
    data = _detect([str(png), "--family", "tag36h11"], tmp_path / "a.json")
    capsys.readouterr()
    # a --dpi given wins over the file's: half the dpi, twice the millimetres
    _detect([str(png), "--family", "tag36h11", "--dpi", "50"], tmp_path / "b.json")
    out = capsys.readouterr().out
    (row,) = _rows(out, png)
    assert float(row[-1]) == pytest.approx(2 * 64.0, abs=0.6)  # 8 of 10 cells of 80 mm at the border
    assert [d["id"] for d in data["images"][0]["detections"]] == [7]
    # a PNG without a resolution: found, sizes in pixels only
    bare = tmp_path / "bare.png"
    cv2.imwrite(str(bare), cv2.imread(str(png), cv2.IMREAD_GRAYSCALE))
    assert png_dpi(bare) is None
    data = _detect([str(bare), "--family", "tag36h11"], tmp_path / "c.json")
    assert [d["id"] for d in data["images"][0]["detections"]] == [7]
    assert data["images"][0]["page"] == {"dpi": None, "tags": []}
    assert "(no dpi: pixels only)" in capsys.readouterr().out


def test_print_with_a_camera_named_or_bad_dpi_is_one_error(tmp_path, capsys):
    png, spec_file = _print(tmp_path, ["tag", "tag36h11", "7", "--size", "80mm", "--dpi", "100"], "t")
    shutil.copy(png, tmp_path / "copy.png")
    for args, words in [
        # a camera named is the camera the images came from: a print's PNG is not its size
        (["--array", str(spec_file), "--camera", "jevois-ar0135-125deg"], "but camera jevois-ar0135-125deg is 640x480"),
        (["--dpi", "-3"], "field '--dpi': expected a positive number of pixels per inch"),
    ]:
        assert main(["detect", str(png), "--family", "tag36h11", *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
