"""Export: JSON round trip, C source that compiles against libapriltag and detects, OpenCV dictionaries."""

from __future__ import annotations

import json
import shutil
import subprocess

import cv2
import numpy as np
import pytest

from deckmark.errors import DeckmarkError
from deckmark.families import export
from deckmark.families.libapriltag import library_path
from deckmark.families.registry import load_family

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include FAMILY_HEADER

/* Reads a binary PGM, detects with the exported family, prints "name id hamming" per tag. */
int main(int argc, char **argv)
{
    if (argc < 3) return 2;
    FILE *f = fopen(argv[1], "rb");
    int w, h, maxval;
    if (!f || fscanf(f, "P5 %d %d %d", &w, &h, &maxval) != 3) return 3;
    fgetc(f);
    image_u8_t *im = image_u8_create(w, h);
    for (int y = 0; y < h; y++)
        if (fread(im->buf + y * im->stride, 1, w, f) != (size_t) w) return 4;
    fclose(f);
    apriltag_family_t *tf = FAMILY_CREATE();
    apriltag_detector_t *td = apriltag_detector_create();
    apriltag_detector_add_family_bits(td, tf, atoi(argv[2]));
    zarray_t *dets = apriltag_detector_detect(td, im);
    for (int i = 0; i < dets->size; i++) {
        apriltag_detection_t *det = ((apriltag_detection_t **) dets->data)[i];
        printf("%s %d %d\n", det->family->name, det->id, det->hamming);
    }
    apriltag_detections_destroy(dets);
    apriltag_detector_destroy(td);
    FAMILY_DESTROY(tf);
    image_u8_destroy(im);
    return 0;
}
"""


def _tag_image(family, tag_id, *, px=12, margin=48, flip_bits=()):
    cells = family.layout.render(family.code_of(tag_id))
    img = np.where(cells == 0, 0, 255).astype(np.uint8)  # cells outside the tag (x) print white
    for (r, c) in flip_bits:
        img[r, c] = 255 - img[r, c]
    img = np.kron(img, np.ones((px, px), np.uint8))
    return np.pad(img, margin, constant_values=255)


def _write_pgm(path, img):
    path.write_bytes(b"P5 %d %d 255\n" % (img.shape[1], img.shape[0]) + img.tobytes())


def _build_and_detect(family, tmp_path, img, bits_corrected=2):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (scripts/setup.d/20-families.sh installs gcc)")
    paths = export.export_c(family, tmp_path / "c", with_minimal_header=True)
    ident = paths[0].stem
    (tmp_path / "driver.c").write_text(DRIVER)
    lib = library_path()
    exe = tmp_path / "detect"
    cmd = [cc, "-std=c99", "-O1", "-Wall", "-Werror", f"-I{tmp_path / 'c'}", f'-DFAMILY_HEADER="{ident}.h"',
           f"-DFAMILY_CREATE={ident}_create", f"-DFAMILY_DESTROY={ident}_destroy", str(tmp_path / "driver.c"),
           str(paths[0]), "-o", str(exe), f"-L{lib.parent}", f"-l:{lib.name}", f"-Wl,-rpath,{lib.parent}", "-lm"]
    build = subprocess.run(cmd, capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    _write_pgm(tmp_path / "tag.pgm", img)
    run = subprocess.run([str(exe), str(tmp_path / "tag.pgm"), str(bits_corrected)], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    return [line.split() for line in run.stdout.splitlines()]


def test_json_round_trip_keeps_generator_settings(tmp_path):
    fam = load_family("tagCustom24h13")
    path = export.export_json(fam, tmp_path / "f.json")
    d = json.loads(path.read_text())
    assert d["layout"]["string"] == fam.layout.string and d["nbits"] == 24 and d["h"] == 13
    assert d["codes"] == [f"0x{int(c):06x}" for c in fam.codes]
    assert d["generator"]["seed"] == 241307 and d["generator"]["seed_convention"] == "public"
    again = load_family(str(path))
    assert again == fam


def test_c_source_has_libapriltag_shape():
    src, hdr = export.to_c_source(load_family("tag36h11"))
    assert "static uint64_t codedata[587]" in src
    assert "apriltag_family_t *tag36h11_create(void)" in src and "void tag36h11_destroy" in src
    assert '#include "apriltag.h"' in hdr and "tag36h11_create(void);" in hdr
    assert "tf->width_at_border = 8;" in src and "tf->total_width = 10;" in src
    assert "tf->reversed_border = false;" in src
    # a name or setting from a family file cannot end the header comment early
    fam = load_family("tag16h5")
    odd = export.Family(name="odd*/name", layout=fam.layout, h=fam.h, codes=fam.codes, ids=fam.ids,
                        generator={"note": "x */ y"})
    src, _ = export.to_c_source(odd)
    assert src.split("#include")[0].count("*/") == 1 and "odd__name_create" in src


@pytest.mark.parametrize("name,tag_id,expect_index", [
    ("tag36h11", 5, 5),
    ("tagCustom24h13", 1, 1),                 # reversed border, data outside it, a hole
    ("tagCustom48h12[7,9]", 9, 1),            # a subset: the library reports the index
])
def test_exported_c_compiles_and_detects_through_libapriltag(tmp_path, name, tag_id, expect_index):
    fam = load_family(name)
    dets = _build_and_detect(fam, tmp_path, _tag_image(fam, tag_id))
    assert dets == [[fam.name, str(expect_index), "0"]]
    assert int(fam.ids[int(dets[0][1])]) == tag_id


def test_exported_c_corrects_bits(tmp_path):
    fam = load_family("tag36h11")
    # flip two data cells (inside the border: rows/cols 2..7)
    dets = _build_and_detect(fam, tmp_path, _tag_image(fam, 3, flip_bits=[(3, 4), (6, 2)]), bits_corrected=2)
    assert dets == [["tag36h11", "3", "2"]]


@pytest.mark.parametrize("name", ["tag16h5", "tag25h9", "tag36h11"])
def test_opencv_dictionary_equals_opencv_builtin(name):
    ours = export.to_opencv_dictionary(load_family(name))
    ref = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, "DICT_APRILTAG_" + name[3:]))
    assert ours.markerSize == ref.markerSize and ours.maxCorrectionBits == ref.maxCorrectionBits
    assert np.array_equal(ours.bytesList, ref.bytesList)


def test_opencv_builtin_is_the_apriltag_turned_180_degrees():
    fam = load_family("tag36h11")
    ap = export.to_opencv_dictionary(fam, orientation="apriltag")
    ref = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    assert not np.array_equal(ap.bytesList, ref.bytesList)
    for tag_id in (0, 1, 300, 586):
        ours = cv2.aruco.Dictionary.getBitsFromByteList(ap.bytesList[tag_id:tag_id + 1], 6)
        theirs = cv2.aruco.Dictionary.getBitsFromByteList(ref.bytesList[tag_id:tag_id + 1], 6)
        assert np.array_equal(np.rot90(ours, 2), theirs)


@pytest.mark.parametrize("orientation", ["apriltag", "opencv"])
def test_opencv_draws_and_detects_the_same_id(orientation):
    fam = load_family("tag25h9")
    d = export.to_opencv_dictionary(fam, orientation=orientation)
    tag_id = 17
    img = cv2.aruco.generateImageMarker(d, tag_id, 7 * 20)
    if orientation == "apriltag":
        # OpenCV draws exactly libapriltag's cells (black ring and data; the white ring is the margin)
        cells = img[10::20, 10::20]
        ours = fam.layout.render(fam.code_of(tag_id))[1:-1, 1:-1]
        assert np.array_equal(cells > 127, ours == 1)
    img = cv2.copyMakeBorder(img, 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255)
    corners, ids, _ = cv2.aruco.ArucoDetector(d).detectMarkers(img)
    assert ids is not None and ids.ravel().tolist() == [tag_id]


def test_opencv_refuses_layouts_it_cannot_hold():
    with pytest.raises(DeckmarkError, match="classic"):
        export.to_opencv_dictionary(load_family("tagCustom24h13"))
    with pytest.raises(DeckmarkError, match="classic"):
        export.to_opencv_dictionary(load_family("tagStandard41h12"))


def test_cli_export_formats_and_bad_family_file(tmp_path, capsys):
    from deckmark.cli import main

    assert main(["families", "export", "tag16h5", "--format", "opencv", "-o", str(tmp_path / "d.yml")]) == 0
    fs = cv2.FileStorage(str(tmp_path / "d.yml"), cv2.FILE_STORAGE_READ)
    d = cv2.aruco.Dictionary()
    d.readDictionary(fs.root())
    assert np.array_equal(d.bytesList, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_16h5).bytesList)
    assert main(["families", "export", "tagCustom48h12[0-3]", "--format", "c", "-o", str(tmp_path / "c")]) == 0
    assert (tmp_path / "c" / "tagCustom48h12_0_1_2_3_.c").exists()
    assert main(["families", "export", "tagCircle21h7", "--format", "json", "-o", str(tmp_path / "f.json")]) == 0
    assert json.loads((tmp_path / "f.json").read_text())["ncodes"] == 38

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"name": "x", "layout": "classic_8", "nbits": 16, "h": "five", "codes": []}))
    keep = tmp_path / "keep.json"
    keep.write_text("{}")
    capsys.readouterr()
    rc = main(["families", "export", str(bad), "--format", "json", "-o", str(keep)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "bad.json" in err[0] and "'h'" in err[0]
    assert keep.read_text() == "{}"  # nothing already written is lost
