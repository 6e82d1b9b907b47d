"""Decks and markers as users have them: paint, markings, wear, rust, the user's images (checked),
and a chain or fitting on the marker with its share in the ground truth."""

import math

import cv2
import numpy as np
import pytest

from deckmark.errors import DeckmarkError
from deckmark.markers.texture import array_texture
from deckmark.render import deck
from deckmark.render.frame import render_frame
from deckmark.render.geometry import scene_geometry
from deckmark.render.load import load_scene
from deckmark.render.output import read_exr
from deckmark.render.scene import load_marker

SMALL = {"width_px": 160, "height_px": 120}
# overhead, undistorted, no noise, uniform light: radiance = rho (E sin(e) + E_sky) / pi
TOP = {"seed": 5, "camera": {"preset": "jevois-60deg", **SMALL}, "sensor": {"noise": False},
       "pose": {"range_m": 1.2, "azimuth_deg": 180, "elevation_deg": 90}, "sea": {"surface": "diffuse"},
       "sun": {"elevation_deg": 60, "azimuth_deg": 90}, "render": {"spp": 8, "max_depth": 2}}


def _png(path, img):
    cv2.imwrite(str(path), img)
    return str(path)


def test_markings_wear_rust_and_non_skid_are_what_was_asked():
    base = load_scene({"deck": {"markings": ["circle", "lines", "H"], "marking_reflectance": 0.75}, "marker": None})
    m = deck.deck_reflectance_map(base)
    Ly, Lx = base.deck.size_m[1], base.deck.size_m[0]
    assert m.shape == (round(Ly / deck.TEXEL_M), round(Lx / deck.TEXEL_M))
    painted = m == np.float32(0.75)
    # the ring (radius 0.45 * 1.5 m, 4 cm wide) alone covers 2 pi r w of the deck
    ring = load_scene({"deck": {"markings": ["circle"]}, "marker": None})
    ring_area = float(np.mean(deck.deck_reflectance_map(ring) == np.float32(0.75))) * Lx * Ly
    assert ring_area == pytest.approx(2 * math.pi * 0.675 * 0.04, rel=0.03)
    # the H's cross bar sits on the deck's centre, the ring does not
    assert painted[m.shape[0] // 2, m.shape[1] // 2] and not painted[m.shape[0] // 2, m.shape[1] // 2 + 100]
    worn = deck.deck_reflectance_map(load_scene({"deck": {"markings": ["circle", "lines", "H"], "wear": 0.3},
                                                 "marker": None}))
    assert np.mean(worn == np.float32(0.75)) == pytest.approx(0.7 * painted.mean(), rel=0.02)
    rusty = deck.deck_reflectance_map(load_scene({"deck": {"rust": 0.1}, "marker": None}))
    rust = rusty == np.float32(deck.RUST_REFLECTANCE)
    assert rust.mean() == pytest.approx(0.1, abs=0.005)
    edge = np.zeros_like(rust)
    edge[:20], edge[-20:], edge[:, :20], edge[:, -20:] = True, True, True, True
    assert rust[edge].mean() > 2 * rust[~edge].mean()   # rust gathers at the edges
    grit = deck.deck_reflectance_map(load_scene({"deck": {"material": "non-skid", "reflectance": 0.3},
                                                 "marker": None}))
    assert grit.mean() == pytest.approx(0.3, rel=0.01)
    assert grit.std() / 0.3 == pytest.approx(deck.NONSKID_SIGMA, rel=0.05)   # per 4 mm texel, as drawn


def _grain_seen_by_a_pixel(P: float, level: int) -> float:
    """The grain's relative sigma in a pixel's mean: the pixel box-averages (box rfilter) a P x P
    footprint (m) of the map as drawn (texels of s = level x TEXEL_M, each the mean of level x level
    grain texels, sigma_s = deck.averaged_sigma) read bilinearly (a tent of width s about each
    texel). Per axis, texel i weighs w_i = (1/P) int_0^P tent((x + o) / s - i) dx at the pixel's
    offset o to the grid; the pixel's variance is sigma_s^2 (sum_ij w_i w_j rho_s(i - j))^2 (both
    axes alike), rho_s the drawn texels' correlation (that of block means of the grain), averaged
    over o."""
    k = level
    s = deck.TEXEL_M * k
    g = deck.NONSKID_GRAIN_M / deck.TEXEL_M / 2
    a, b = np.meshgrid(np.arange(k), np.arange(k))
    block = lambda m: float(np.sum(deck.grain_correlation(g, m * k + b - a)))
    rho_s = np.array([block(m) for m in range(4)]) / block(0)
    x = (np.arange(400) + 0.5) / 400 * P
    i = np.arange(-2, int(P / s) + 4)
    lag = np.abs(i[:, None] - i[None, :])
    R = np.where(lag < 4, rho_s[np.minimum(lag, 3)], 0.0)
    per_axis = [w @ R @ w for w in (np.clip(1 - np.abs((x[None] + o) / s - i[:, None]), 0, None).mean(axis=1)
                                    for o in (np.arange(64) + 0.5) / 64 * s)]
    return deck.averaged_sigma(deck.NONSKID_SIGMA, g, k) * float(np.mean(per_axis))


@pytest.mark.parametrize("range_m", [1.2, 3.0])
def test_non_skid_grain_as_a_pixel_sees_it(range_m):
    # overhead through an undistorted lens: a centre pixel sees a P = range / f square of deck;
    # at 1.2 m (8.7 mm) the map is drawn at 4 mm, at 3 m (21.7 mm) box-averaged to 8 mm texels
    from deckmark.render.frame import render_radiance
    from deckmark.render.variant import ensure_variant

    ensure_variant()
    s = load_scene({**TOP, "marker": None, "deck": {"material": "non-skid", "reflectance": 0.3},
                    "pose": {**TOP["pose"], "range_m": range_m}, "render": {"spp": 64, "max_depth": 2}})
    geo = scene_geometry(s)
    level = deck.prefilter_level(s, geo)
    assert level == (1 if range_m < 2 else 2)
    a, b = (render_radiance(x, geo, 64)[0].astype(np.float64)[45:75, 60:100]
            for x in (s, s.model_copy(update={"seed": 6, "world_seed": s.world_rng_seed})))
    m = (a + b) / 2
    seen = math.sqrt(np.var(m) - np.var(a - b) / 4) / m.mean()   # less the two renders' own noise
    assert seen == pytest.approx(_grain_seen_by_a_pixel(range_m / geo.camera.fx, level), rel=0.04)
    # (measured 0.0476 and 0.0200, the formula 0.0469 and 0.0202; at 3 m the 4 mm map would give
    # 0.0223: the prefilter takes a tenth off the grain a pixel sees) far under the 12 % of a texel
    assert seen < deck.NONSKID_SIGMA / 2


def test_user_deck_texture_renders_at_its_reflectance(tmp_path):
    img = np.full((100, 200), 128, np.uint8)
    img[:, :100] = 255
    f = _png(tmp_path / "deck.png", img)
    s = load_scene({**TOP, "marker": None, "deck": {"texture": {"file": f, "size_m": ["1m", "50cm"]}}})
    plain = load_scene({**TOP, "marker": None})
    L = read_exr(render_frame(s, tmp_path).exr_path).astype(np.float64)
    L0 = read_exr(render_frame(plain, tmp_path).exr_path).astype(np.float64)
    geo = scene_geometry(s)
    cam = geo.camera
    # the image's left half (deck x < 0: aft, the image's bottom from overhead with the bow up) is
    # white; sRGB 128 decodes to 0.2158 (IEC 61966-2-1)
    p_aft = cam.project((np.linalg.inv(geo.T_L_cam) @ np.array([-0.2, 0.0, -1e-4, 1.0]))[:3][None])[0]
    p_fore = cam.project((np.linalg.inv(geo.T_L_cam) @ np.array([0.2, 0.0, -1e-4, 1.0]))[:3][None])[0]
    # a changed image is a new frame, not the cached one
    first = render_frame(s, tmp_path).frame_id
    _png(tmp_path / "deck.png", 255 - img)
    assert render_frame(s, tmp_path).frame_id != first
    _png(tmp_path / "deck.png", img)
    for (u, v), rho in ((p_aft, 1.0), (p_fore, 0.2158)):
        ratio = np.median(L[int(v) - 2:int(v) + 3, int(u) - 2:int(u) + 3]) / np.median(L0[int(v) - 2:int(v) + 3,
                                                                                       int(u) - 2:int(u) + 3])
        assert ratio == pytest.approx(rho / s.deck.reflectance, rel=0.03)


def test_user_marker_image_of_the_print_renders_as_the_drawn_print(tmp_path):
    arr = load_marker(load_scene({"marker": {"array": "tag36h11_24in"}}))
    raster, A = array_texture(arr, 4)
    f = _png(tmp_path / "print.png", raster.astype(np.uint8))
    drawn = load_scene({**TOP, "marker": {"array": "tag36h11_24in"}})
    mine = load_scene({**TOP, "marker": {"array": "tag36h11_24in",
                                         "image": {"file": f, "size_m": [arr.width_m, arr.height_m]}}})
    a = read_exr(render_frame(drawn, tmp_path).exr_path).astype(np.float64)
    b = read_exr(render_frame(mine, tmp_path).exr_path).astype(np.float64)
    assert np.mean(np.abs(a - b)) < 0.02 * a.mean()


@pytest.mark.parametrize("case,field", [
    ("missing", "deck.texture.file"), ("jpeg", "deck.texture.file"), ("garbage", "deck.texture.file"),
    ("aspect", "deck.texture.size_m"), ("too-big", "deck.texture.size_m"), ("too-small", "deck.texture.size_m"), ("marker-size", "marker.image.size_m"),
    ("exr-range", "marker.image.file")])
def test_bad_images_give_one_clear_error(tmp_path, case, field):
    good = _png(tmp_path / "ok.png", np.full((50, 100), 200, np.uint8))
    tex = {"file": good, "size_m": [1.0, 0.5]}
    data = {"marker": None, "deck": {"texture": tex}}
    if case == "missing":
        tex["file"] = str(tmp_path / "nope.png")
    elif case == "jpeg":
        tex["file"] = str(tmp_path / "deck.jpg")
    elif case == "garbage":
        (tmp_path / "bad.png").write_bytes(b"not a png at all")
        tex["file"] = str(tmp_path / "bad.png")
    elif case == "aspect":
        tex["size_m"] = [1.0, 1.0]
    elif case == "too-big":
        tex["size_m"] = [4.0, 2.0]
    elif case == "too-small":
        tex["size_m"] = ["8mm", "4mm"]
    elif case == "marker-size":
        sq = _png(tmp_path / "sq.png", np.full((64, 64), 255, np.uint8))
        data = {"marker": {"array": "tag36h11_24in", "image": {"file": sq, "size_m": ["12in", "12in"]}}}
    elif case == "exr-range":
        import OpenEXR
        p = str(tmp_path / "hot.exr")
        with OpenEXR.File({"type": OpenEXR.scanlineimage}, {"Y": np.full((64, 64), 3.0, np.float32)}) as f:
            f.write(p)
        data = {"marker": {"array": "tag36h11_24in", "image": {"file": p, "size_m": ["24in", "24in"]}}}
    with pytest.raises(DeckmarkError) as exc:
        load_scene(data, source="my-scene.yaml")
    assert exc.value.field == field and exc.value.source == "my-scene.yaml"


@pytest.mark.parametrize("kind", ["chain", "fitting"])
def test_occluded_share_is_in_the_truth_and_hides_the_tags_under_it(tmp_path, kind):
    s = load_scene({**TOP, "marker": {"array": "thesis_48h12_24in", "occlusion": {"kind": kind, "fraction": 0.2}}})
    rec = render_frame(s, tmp_path)
    t = rec.truth
    assert t["marker_occlusion"]["occluded_fraction"] == pytest.approx(0.2, abs=0.01)
    tags = t["tags"]
    # seen from overhead, a tag's hidden share is what lies under the occluder
    for tag in tags:
        assert tag["visible_fraction"] == pytest.approx(1.0 - tag["occluded_fraction"], abs=0.08)
    assert any(tag["occluded_fraction"] > 0.3 for tag in tags)
    # the outermost tag spans almost the whole print: it loses about the print's share
    assert tags[0]["occluded_fraction"] == pytest.approx(0.2, abs=0.05)
    # and the render shows the dark occluder there: its footprint is darker than the print's white
    geo = scene_geometry(s)
    rect = deck.marker_occluder(s, geo)
    uv = geo.camera.project((np.linalg.inv(geo.T_L_cam) @ np.r_[rect.center, 1.0])[:3][None])[0]
    L = read_exr(rec.exr_path)
    E = s.sun.irradiance_w_m2 * math.sin(math.radians(60)) + s.sun.sky_irradiance_w_m2
    assert L[int(round(uv[1])), int(round(uv[0]))] == pytest.approx(0.08 * E / math.pi, rel=0.15)


# overhead at 2.5 m: the person (1.75 m) stands beside the print, outside the rays to it
PERSON = {**TOP, "pose": {**TOP["pose"], "range_m": 2.5}, "sun": {"elevation_deg": 50, "azimuth_deg": 20}}


def _print_mask(geo, shrink_px: int = 1) -> np.ndarray:
    cam = geo.camera
    W, H = geo.array.width_m, geo.array.height_m
    corners = np.array([[-W / 2, -H / 2, 0], [W / 2, -H / 2, 0], [W / 2, H / 2, 0], [-W / 2, H / 2, 0]])
    uv = cam.project((np.linalg.inv(geo.T_L_cam) @ geo.T_L_array @ np.c_[corners, np.ones(4)].T)[:3].T)
    mask = np.zeros((cam.height_px, cam.width_px), np.uint8)
    cv2.fillPoly(mask, [np.round(uv).astype(np.int32)], 1)
    return cv2.erode(mask, np.ones((2 * shrink_px + 1,) * 2, np.uint8)).astype(bool)


@pytest.mark.parametrize("fraction", [0.15, 0.4])
def test_a_persons_shadow_darkens_the_requested_share_of_the_print(tmp_path, fraction):
    marker = {"array": "thesis_48h12_24in"}
    s = load_scene({**PERSON, "marker": {**marker, "occlusion": {"kind": "person-shadow", "fraction": fraction}}})
    bare = load_scene({**PERSON, "marker": marker})
    rec = render_frame(s, tmp_path)
    L = read_exr(rec.exr_path).astype(np.float64)
    L0 = read_exr(render_frame(bare, tmp_path).exr_path).astype(np.float64)
    geo = scene_geometry(s)
    inside = _print_mask(geo)
    # in the shadow the print loses the sun's beam (E sin 50 deg of E sin 50 deg + E_sky), a lit
    # pixel keeps it (less the sky the person hides, a few %): half-way between the two splits them
    E_sun, E_sky = s.sun.irradiance_w_m2 * math.sin(math.radians(50)), s.sun.sky_irradiance_w_m2
    split = (1.0 + E_sky / (E_sun + E_sky)) / 2
    darker = (L / np.maximum(L0, 1e-9) < split)[inside]
    # the share of the print's pixels in shadow is the share asked for, to about one pixel's row
    # along the shadow's edges (the print is ~50 px across here)
    assert darker.mean() == pytest.approx(fraction, abs=0.03)
    t = rec.truth
    assert t["marker_occlusion"]["kind"] == "person-shadow"
    assert t["marker_occlusion"]["shadowed_fraction"] == pytest.approx(fraction, abs=0.005)
    assert t["shadow_fraction"] == pytest.approx(fraction, abs=0.01)
    # a shaded tag is still seen: shadow, not occlusion; seen from overhead the body hides none of it
    assert all(tag["visible_fraction"] == 1.0 and tag["occluded_fraction"] == 0.0 for tag in t["tags"])
    assert tags_in_shadow(t) > 0
    # the person is drawn where they stand: the middle of their side toward the print (which the
    # camera over the print sees, in the person's own shade), darker than the deck behind them
    box = deck.person(s, geo)
    side = box.center - box.R[:, 0] * box.half[0]       # R[:, 0] points toward the sun, away from the print
    uv = geo.camera.project((np.linalg.inv(geo.T_L_cam) @ np.r_[side, 1.0])[:3][None])[0]
    assert geo.camera.in_image(uv[None])[0]
    u, v = int(round(uv[0])), int(round(uv[1]))
    assert L[v, u] < 0.5 * L0[v, u]


def tags_in_shadow(truth) -> int:
    return sum(tag["shadow_fraction"] > 0 for tag in truth["tags"])


@pytest.mark.parametrize("case,field", [("too-much", "marker.occlusion.fraction"),
                                        ("sun-overhead", "marker.occlusion.kind"),
                                        ("off-deck", "marker.occlusion")])
def test_a_persons_shadow_that_cannot_be_placed_gives_one_clear_error(case, field):
    occ = {"kind": "person-shadow", "fraction": 0.3}
    data = {**PERSON, "marker": {"array": "thesis_48h12_24in", "occlusion": occ}}
    if case == "too-much":
        occ["fraction"] = 0.85          # a 0.45 m wide person cannot shade 85 % of a 0.61 m print
    elif case == "sun-overhead":
        data["sun"] = {"elevation_deg": 90, "azimuth_deg": 0}
    else:                               # the print at the deck's starboard edge, the sun to starboard
        data["marker"]["offset_m"] = [0.0, 0.44]
        data["sun"] = {"elevation_deg": 50, "azimuth_deg": 90}
    with pytest.raises(DeckmarkError) as exc:
        load_scene(data, source="my-scene.yaml")
    assert exc.value.field == field and exc.value.source == "my-scene.yaml"


def test_the_person_stands_still_on_a_moving_deck():
    # placed once on the deck at rest, they ride the deck: the same place in the deck's frame at
    # every time, feet on its top, the share shaded near the one asked (exact at rest; the
    # truth records each frame's)
    from deckmark.frames import invert_T, transform_points

    where, shares = [], []
    for t in (0.0, 0.7, 1.9):
        s = load_scene({**PERSON, "motion": {"sea_state": 5, "time_s": t},
                        "marker": {"array": "thesis_48h12_24in", "occlusion": {"kind": "person-shadow",
                                                                                "fraction": 0.3}}})
        geo = scene_geometry(s)
        box = deck.person(s, geo)
        feet_L = box.center + box.R[:, 2] * box.half[2]
        where.append(transform_points(invert_T(geo.T_L_deck), feet_L[None])[0])
        shares.append(deck.shaded_fraction(geo, box, n=200))
    assert np.allclose(where, where[0], atol=1e-9) and abs(where[0][2]) < 1e-9
    # the deck rolling 3 and pitching 6 degrees swings a 1.75 m person's shadow by some 10 cm
    # across the print: 0.24 to 0.38 of it here
    assert len(set(np.round(shares, 4))) > 1 and np.allclose(shares, 0.3, atol=0.1)


def test_a_fine_user_print_is_area_averaged_to_the_frames_footprint(tmp_path):
    # a 4096 px print of a 0.61 m array: 0.15 mm pixels, where a 160x120 frame's pixel covers
    # some 9 mm; averaged to a third of that, the print keeps its mean and its cells' values
    from deckmark.render.images import marker_image

    arr = load_marker(load_scene({"marker": {"array": "tag36h11_24in"}}))
    raster, _ = array_texture(arr, 1)
    big = cv2.resize(raster.astype(np.uint8), (4096, 4096), interpolation=cv2.INTER_NEAREST)
    f = _png(tmp_path / "print.png", big)
    s = load_scene({**TOP, "marker": {"array": "tag36h11_24in", "image": {"file": f, "size_m": [arr.width_m,
                                                                                                arr.height_m]}}})
    geo = scene_geometry(s)
    texel = deck.marker_texel_m(s, geo)
    assert texel == pytest.approx(deck.FOOTPRINT_SHARE * 1.2 / geo.camera.fx, rel=0.05)   # overhead, centre
    full, A_full = marker_image(s, arr)
    small, A = marker_image(s, arr, texel)
    k = round(texel / (arr.width_m / 4096))     # whole pixels of the image per texel
    assert k > 10 and small.shape == (round(4096 / k), round(4096 / k))
    assert small.mean() == pytest.approx(full.mean(), rel=1e-3)
    # the matrix still spans the array: the texture's outer edges on the print's
    for M, n in ((A_full, 4096), (A, small.shape[1])):
        assert M[0, 0] * n == pytest.approx(arr.width_m) and M[0, 2] - M[0, 0] / 2 == pytest.approx(-arr.width_m / 2)
