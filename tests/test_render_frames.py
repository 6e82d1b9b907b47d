"""Real Mitsuba renders at 160x120: orientation, ground-truth agreement, caching, determinism."""

from pathlib import Path

import apriltag
import cv2
import numpy as np
import pytest

from deckmark.render.frame import render_frame
from deckmark.render.load import load_scene
from deckmark.render.output import read_exr

ROOT = Path(__file__).resolve().parents[1]
FACEON = ROOT / "scenarios/render/thesis-faceon.yaml"
SMALL = {"camera.width_px": 160, "camera.height_px": 120}


def rec_exposure(scene):
    from deckmark.render.sensor import exposure_for

    return exposure_for(scene)


def _detect(png: Path, family: str) -> dict:
    img = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    # libapriltag puts pixel (0, 0)'s centre at (0.5, 0.5); the ground truth uses OpenCV's (0, 0)
    return {d["id"]: (d["hamming"], np.array(d["lb-rb-rt-lt"]) - 0.5) for d in apriltag.apriltag(family).detect(img)}


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("render")


def test_face_on_pinhole_decodes_with_corners_within_0_3_px(out):
    # 60-degree pinhole at 0.8 m: the outer tag spans about 100 px, 10 px per cell
    s = load_scene(FACEON, overrides={**SMALL, "camera.preset": "jevois-60deg", "pose.range_m": 0.8, "render.spp": 8})
    rec = render_frame(s, out)
    found = _detect(rec.png_path, "tagCustom48h12")
    assert 0 in found, "the tag did not decode: texture mirrored or flipped?"
    hamming, corners = found[0]
    assert hamming == 0
    gt = np.array(rec.truth["tags"][0]["corners_px"])
    assert np.max(np.abs(corners - gt)) < 0.3
    assert rec.truth["tags"][0]["px_per_cell"] == pytest.approx(np.mean(np.linalg.norm(gt - np.roll(gt, -1, 0), axis=1)) / 6)


def test_face_on_distorted_corners_within_0_3_px(out):
    # thesis Table 3.2 lens (k1 = -0.428) at 160x120, 0.5 m: tag 1 (the second level) is ~10 px per cell
    s = load_scene(FACEON, overrides={**SMALL, "pose.range_m": 0.5, "render.spp": 8})
    rec = render_frame(s, out)
    assert s.camera_model().has_distortion
    found = _detect(rec.png_path, "tagCustom48h12")
    assert 1 in found and found[1][0] == 0
    gt = np.array(rec.truth["tags"][1]["corners_px"])
    assert np.max(np.abs(found[1][1] - gt)) < 0.3
    # and through OpenCV: undistort the image with the same model, detect, compare with the pinhole projection
    cam = s.camera_model()
    img = cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE)
    map1, map2 = cv2.initUndistortRectifyMap(cam.K, cam.dist, None, cam.K, (cam.width_px, cam.height_px), cv2.CV_32FC1)
    flat = cv2.remap(img, map1, map2, cv2.INTER_LINEAR)
    dets = {d["id"]: np.array(d["lb-rb-rt-lt"]) - 0.5 for d in apriltag.apriltag("tagCustom48h12").detect(flat)}
    assert 1 in dets
    pinhole = cam.undistort_to_pixels(gt)
    assert np.max(np.abs(dets[1] - pinhole)) < 0.35


def test_cache_and_determinism(out, tmp_path):
    s = load_scene(FACEON, overrides={**SMALL, "render.spp": 4, "sensor.noise": True})
    a = render_frame(s, out)
    again = render_frame(s, out)
    assert again.frame_id == a.frame_id and not again.rendered
    b = render_frame(s, tmp_path)           # a fresh folder: rendered again
    assert b.rendered and b.frame_id == a.frame_id
    assert a.exr_path.read_bytes() == b.exr_path.read_bytes()
    assert a.png_path.read_bytes() == b.png_path.read_bytes()
    other_seed = render_frame(s.model_copy(update={"seed": s.seed + 1}), tmp_path)
    assert other_seed.frame_id != a.frame_id
    assert not np.array_equal(read_exr(other_seed.exr_path), read_exr(a.exr_path)) or \
        cv2.imread(str(other_seed.png_path)).tobytes() != cv2.imread(str(a.png_path)).tobytes()
    truth = a.truth
    for key in ("scene", "camera", "sensor", "T_cam_deck", "T_cam_array", "T_deck_array", "range_m", "height_m",
                "view_angle_deg", "tilt_deg", "spray_density_m3", "shadow_fraction", "haze_visibility_m",
                "sun_elevation_deg", "sea_state", "array_name", "seed", "tags"):
        assert key in truth, key
    for tag in truth["tags"]:
        assert set(tag) >= {"family", "id", "level", "size_at_border_m", "corners_px", "corners_in_image",
                            "visible_fraction", "shadow_fraction", "px_per_cell"}


def test_negative_frame_renders(out):
    s = load_scene({"marker": None, "deck": {"clutter": 8}, "camera": {"width_px": 160, "height_px": 120},
                    "pose": {"range_m": 3.0, "elevation_deg": 45}, "render": {"spp": 4}})
    rec = render_frame(s, out)
    img = cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (120, 160) and img.std() > 1.0
    assert rec.truth["tags"] == [] and rec.truth["array_name"] is None


def test_rolling_shutter_and_motion_blur_agree_with_ground_truth(out):
    # The camera flies at 2 m/s along the bow axis (image x) while a rolling shutter reads 120
    # rows at 100 us each: the tag (rows 28-92) is sheared by about 2 px top to bottom.
    base = {**SMALL, "camera.preset": "jevois-60deg", "pose.range_m": 0.8, "render.spp": 8,
            "motion.camera_velocity_mps": [2.0, 0.0, 0.0], "sensor.shutter": "rolling", "sensor.line_time_s": 100e-6}
    rolling = load_scene(FACEON, overrides=base)
    rec = render_frame(rolling, out)
    found = _detect(rec.png_path, "tagCustom48h12")
    assert 0 in found
    gt = np.array(rec.truth["tags"][0]["corners_px"])
    assert np.max(np.abs(found[0][1] - gt)) < 0.3
    glob = load_scene(FACEON, overrides={**base, "sensor.shutter": "global"})
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.groundtruth import ground_truth

    gt_global = np.array(ground_truth(glob, scene_geometry(glob))["tags"][0]["corners_px"])
    shift = (gt - gt_global)[:, 0]
    top, bottom = gt[:, 1] < 60, gt[:, 1] > 60
    # the rolling-shutter effect is real (opposite shifts above and below the middle row), and the renderer shows it
    assert np.all(np.abs(shift) > 0.8) and np.sign(shift[top]).tolist() == [-np.sign(shift[bottom][0])] * 2
    # Motion blur over a global exposure of about 1 ms (a dim scene: sunlight / 100, auto
    # exposure): blurred symmetrically about mid-exposure, so the corners stay where the truth
    # puts them.
    blur = load_scene(FACEON, overrides={**base, "sensor.shutter": "global", "sun.irradiance_w_m2": 5.0,
                                         "sun.sky_irradiance_w_m2": 1.0, "motion.camera_velocity_mps": [5.0, 0.0, 0.0]})
    assert 5e-4 < rec_exposure(blur) < 2e-3
    rec = render_frame(blur, out)
    found = _detect(rec.png_path, "tagCustom48h12")
    assert 0 in found
    gt = np.array(rec.truth["tags"][0]["corners_px"])
    assert np.max(np.abs(found[0][1] - gt)) < 0.3
    # blurred along x only: at 20 m/s the 0.9 ms exposure smears 18 mm, 3 px at 0.8 m
    fast = render_frame(blur.model_copy(update={"motion": blur.motion.model_copy(update={"camera_velocity_mps": (20.0, 0.0, 0.0)})}), out)
    still = render_frame(blur.model_copy(update={"motion": blur.motion.model_copy(update={"camera_velocity_mps": (0.0, 0.0, 0.0)})}), out)
    im_fast, im_still = (cv2.imread(str(r.png_path), cv2.IMREAD_GRAYSCALE).astype(float)[30:90, 30:130] for r in (fast, still))
    energy = lambda im, axis: float(np.mean(np.diff(im, axis=axis) ** 2))  # noqa: E731
    assert energy(im_fast, 1) < 0.7 * energy(im_still, 1)
    assert energy(im_fast, 0) == pytest.approx(energy(im_still, 0), rel=0.1)


def test_wet_deck_and_gloss_laminate_render_and_still_decode(out):
    base = {**SMALL, "camera.preset": "jevois-60deg", "pose.range_m": 0.8, "pose.elevation_deg": 70, "render.spp": 8,
            "pose.camera_yaw_deg": 0.0, "sun.elevation_deg": 65}
    side_sun = {**base, "sun.azimuth_deg": 90.0}
    matte = render_frame(load_scene(FACEON, overrides=side_sun), out)
    wet = render_frame(load_scene(FACEON, overrides={**side_sun, "deck.wet": {"roughness": 0.05}, "marker.finish": "gloss"}), out)
    a, b = read_exr(matte.exr_path), read_exr(wet.exr_path)
    assert not np.allclose(a, b, rtol=0.02)
    found = _detect(wet.png_path, "tagCustom48h12")
    assert 0 in found and found[0][0] == 0
    assert np.max(np.abs(found[0][1] - np.array(wet.truth["tags"][0]["corners_px"]))) < 0.3
    # Sun ahead, camera astern at nearly the mirror angle: the water film shows the sun's glint.
    ahead = {**base, "sun.azimuth_deg": 0.0}
    glint = render_frame(load_scene(FACEON, overrides={**ahead, "deck.wet": {"roughness": 0.05}}), out)
    dry = render_frame(load_scene(FACEON, overrides=ahead), out)
    assert cv2.imread(str(glint.png_path), cv2.IMREAD_GRAYSCALE).max() == 255
    assert cv2.imread(str(dry.png_path), cv2.IMREAD_GRAYSCALE).max() < 200


def test_frame_files_round_trip_exactly(tmp_path):
    # EXR (ZIP, compressed by OpenEXR's threads) and PNG (level 1, rows unfiltered) are lossless
    from deckmark.render.output import read_exr, write_exr, write_png

    rng = np.random.default_rng(3)
    radiance = (rng.gamma(2.0, 10.0, (97, 131)) * (rng.random((97, 131)) > 0.2)).astype(np.float32)
    image = rng.integers(0, 256, (97, 131), dtype=np.uint8)
    image[20:60, 30:90] = 200
    write_exr(tmp_path / "a.exr", radiance)
    write_png(tmp_path / "a.png", image)
    assert np.array_equal(read_exr(tmp_path / "a.exr"), radiance)
    assert np.array_equal(cv2.imread(str(tmp_path / "a.png"), cv2.IMREAD_UNCHANGED), image)


def test_random_texture_panels_for_false_positive_frames(tmp_path):
    # Negative frames carry printed panels of random cells: the panel count changes the
    # image, zero panels is the scene without them, and the same seed gives the same panels.
    import cv2
    import numpy as np
    from deckmark.render import load_scene, render_frame
    base = {"camera": {"preset": "jevois-ar0135-125deg", "width_px": 160, "height_px": 120},
            "marker": None, "pose": {"range_m": 2.0, "azimuth_deg": 180.0, "elevation_deg": 90.0},
            "sun": {"elevation_deg": 60.0, "azimuth_deg": 135.0}, "render": {"spp": 4}}
    plain = render_frame(load_scene(base), tmp_path / "a")
    zero = render_frame(load_scene(base, overrides={"deck.random_textures": 0}), tmp_path / "b")
    panels = render_frame(load_scene(base, overrides={"deck.random_textures": 8}), tmp_path / "c")
    again = render_frame(load_scene(base, overrides={"deck.random_textures": 8}), tmp_path / "d")
    read = lambda r: cv2.imread(str(r.png_path), cv2.IMREAD_GRAYSCALE).astype(float)
    assert np.array_equal(read(plain), read(zero))
    assert np.array_equal(read(panels), read(again))
    diff = np.abs(read(panels) - read(plain))
    # the panels cover part of the deck (not the whole frame) with black/white cells
    assert 0.01 < (diff > 10).mean() < 0.5
    assert panels.truth["tags"] == []
