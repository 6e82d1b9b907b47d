"""The edge pass (render/refine.py): more samples where the noise is, the same image in the mean.

Real renders at 160x120 on the active variant (the pass needs a JIT one). "The same image" is
judged against the seed-to-seed spread of the plain render, so the bound is Monte Carlo noise.
"""

from pathlib import Path

import numpy as np
import pytest

from deckmark.errors import DeckmarkError
from deckmark.render import refine
from deckmark.render.frame import measured_noise_ratio, render_frame, render_with_edges
from deckmark.render.geometry import scene_geometry
from deckmark.render.load import load_scene
from deckmark.render.samples import EDGE_MIN_FIRST_SPP, edge_allocation
from deckmark.render.variant import ensure_variant

SCENES = Path(__file__).resolve().parents[1] / "scenarios" / "render"
SMALL = {"camera.width_px": 160, "camera.height_px": 120}
# today's scene of issue 16 (sea diffuse, sky uniform): nearly all its noise is on edges
LIGHT = {**SMALL, "sea.surface": "diffuse", "sky.model": "uniform", "render.max_depth": 3}


@pytest.fixture(scope="module")
def jit():
    if ensure_variant().startswith("scalar"):
        pytest.skip("the edge pass traces one wavefront: JIT variants only")


def test_a_pixel_is_chosen_by_its_neighbours_never_by_itself():
    rng = np.random.default_rng(3)
    base = rng.uniform(0.5, 1.0, (40, 50)).astype(np.float32)
    base[:, 25:] += 4.0                                  # one vertical edge
    chosen = refine.edge_pixels(base)
    assert chosen[:, 24:26].all() and not chosen[:, 5:20].any() and not chosen[:, 30:45].any()
    for y, x in ((10, 24), (10, 25), (20, 10), (30, 40)):
        for value in (0.0, 100.0):                       # whatever the pixel's own samples gave
            moved = base.copy()
            moved[y, x] = value
            assert refine.edge_pixels(moved, noise_factor=0.0)[y, x] == refine.edge_pixels(base, noise_factor=0.0)[y, x]
    # the range itself leaves the centre out: a lone bright pixel is not its own edge
    spike = np.ones((5, 5), np.float32)
    spike[2, 2] = 50.0
    assert refine.neighbour_range(spike)[2, 2] == 0.0 and refine.neighbour_range(spike)[1, 1] == 49.0


def test_noise_on_a_noisy_first_pass_is_not_taken_for_edges():
    rng = np.random.default_rng(4)
    noisy = rng.normal(1.0, 0.3, (60, 80)).astype(np.float32).clip(0.01)
    assert refine.edge_pixels(noisy).mean() < 0.02       # 10 % contrast alone would take most of it
    assert refine.edge_pixels(noisy, noise_factor=0.0).mean() > 0.5


@pytest.mark.parametrize("haze", [{}, {"haze.visibility_m": 20, "haze.model": "koschmieder"}])
def test_the_edge_pass_renders_what_a_plain_render_renders(jit, haze):
    # in Koschmieder haze the pass refines each edge pixel's distance channel with its radiance
    spec = load_scene(SCENES / "thesis-hover.yaml", overrides={**LIGHT, **haze, "render.spp": 2, "render.edge_spp": 18})
    plain = spec.model_copy(update={"render": spec.render.model_copy(update={"edge_spp": None, "spp": 64})})
    geo = scene_geometry(spec)
    ours, masks = [], []
    for seed in range(8):
        img, _, mask = render_with_edges(spec.model_copy(update={"seed": 100 + seed}), geo, 2)
        ours.append(img)
        masks.append(mask)
    ours = np.mean(ours, axis=0)                       # 8 frames of 2 + 16 at edges
    ref = render_with_edges(plain.model_copy(update={"seed": 1}), geo, 64)[0]
    ref2 = render_with_edges(plain.model_copy(update={"seed": 2}), geo, 64)[0]
    edges = np.any(masks, axis=0)
    assert 0.01 < edges.mean() < 0.3                   # the print's and the board's edges, not the frame
    own = np.sqrt(np.mean((ref - ref2)[edges] ** 2))   # the plain render against itself, where it differs most
    gap = np.sqrt(np.mean((ours - ref)[edges] ** 2))
    assert gap < 1.5 * own, (gap, own)
    # in the mean over the edge pixels: a pixel that chose itself would lean one way here
    bias = abs(float(np.mean((ours - ref)[edges])))
    assert bias < 3 * own / np.sqrt(edges.sum()) + 1e-3 * abs(float(ref[edges].mean())), (bias, own)
    assert abs(ours.mean() / ref.mean() - 1.0) < 2e-3


def test_the_edge_pass_lowers_the_noise_for_its_samples(jit):
    # 640x480 at 5 m, 2 spp with 18 at edges: 0.31 (2.5 % of pixels, 2.4 samples a pixel in all)
    # against 0.34 at 12 on every pixel
    spec = load_scene(SCENES / "thesis-hover.yaml", overrides={**LIGHT, "pose.range_m": 3.0})
    at = lambda spp, edge: spec.model_copy(update={"render": spec.render.model_copy(update={"spp": spp, "edge_spp": edge})})  # noqa: E731
    refined = measured_noise_ratio(at(2, 18), 2)
    _, _, mask = render_with_edges(at(2, 18), scene_geometry(spec), 2)
    mean_spp = 2 + mask.mean() * 16
    uniform = measured_noise_ratio(at(int(np.ceil(mean_spp)) + 1, None), int(np.ceil(mean_spp)) + 1)
    assert refined < 0.8 * uniform, (refined, uniform, mean_spp)


def test_the_allocation_puts_samples_where_the_noise_is():
    # (edge variance, rest variance, sensor variance, edge share) at the 4-spp pilot
    edges_only = [(4.0, 0.05, 4.0, 0.03)]
    n, m = edge_allocation(edges_only, 4, 0.4)
    # the rest would allow 1 spp, too rough a first pass to pick edges from
    assert n == EDGE_MIN_FIRST_SPP and m >= 12
    everywhere = [(0.1, 4.0, 4.0, 0.5)]                # the noise is spread: no pass pays
    n, m = edge_allocation(everywhere, 4, 0.4)
    assert m == n and n > 4
    # every probe is held to the target, the worst one decides
    n2, m2 = edge_allocation(edges_only + [(8.0, 0.05, 4.0, 0.03)], 4, 0.4)
    assert m2 > m or n2 > n
    assert edge_allocation([(1e6, 1e6, 1.0, 0.1)], 4, 0.4, max_spp=16) == (16, 16)


def test_the_truth_records_the_edge_pass(jit, tmp_path):
    spec = load_scene(SCENES / "thesis-hover.yaml", overrides={**LIGHT, "render.spp": 2, "render.edge_spp": 8})
    r = render_frame(spec, tmp_path).truth["render"]
    assert r["spp"] == 2 and r["edge_spp"] == 8 and 0 < r["edge_pixel_fraction"] < 0.3
    assert r["mean_spp"] == pytest.approx(2 + 6 * r["edge_pixel_fraction"], abs=1e-3)
    hazy = {**LIGHT, "render.spp": 2, "render.edge_spp": 8, "haze.visibility_m": 20}
    r = render_frame(load_scene(SCENES / "thesis-hover.yaml", overrides={**hazy, "haze.model": "koschmieder"}),
                     tmp_path).truth["render"]
    assert r["edge_spp"] == 8 and 0 < r["edge_pixel_fraction"] < 0.3
    # a volume haze has no edge pass: the truth says so rather than naming a count not traced
    r = render_frame(load_scene(SCENES / "thesis-hover.yaml", overrides={**hazy, "haze.model": "volume"}),
                     tmp_path).truth["render"]
    assert r["edge_spp"] is None and r["mean_spp"] == 2.0


def test_spp_auto_chooses_an_edge_pass_on_a_sunlit_deck(jit, tmp_path):
    spec = load_scene(SCENES / "thesis-hover.yaml", overrides={**LIGHT, "render.spp": "auto"})
    r = render_frame(spec, tmp_path).truth["render"]
    assert r["edge_spp"] is not None and r["edge_spp"] > r["spp"]
    assert r["spp_auto"]["noise_ratio"] <= 0.4


@pytest.mark.parametrize("edge_spp", [1, 2, 9])   # not above spp 2; 7 more is not a grid the sampler traces
def test_an_edge_count_the_sampler_cannot_trace_is_refused(edge_spp):
    with pytest.raises(DeckmarkError, match="edge_spp") as err:
        load_scene(SCENES / "thesis-hover.yaml", overrides={**SMALL, "render.spp": 2, "render.edge_spp": edge_spp})
    assert err.value.field == "render.edge_spp", err.value.field     # the field named once, as written


def test_one_sample_a_pixel_is_too_rough_to_pick_edges_from(jit):
    # why a pass's first pass has at least samples.EDGE_MIN_FIRST_SPP: on a single sample the
    # picked share is several times what it is at 2 or more, where it settles
    # (320x240, pinhole: 20 % at 1 spp, 6.9 % at 2, 8.3 % at 8; 640x480: 18 %, 4.3 %, 5.8 %)
    spec = load_scene(SCENES / "thesis-hover.yaml", overrides={**LIGHT, "camera.width_px": 320,
                                                              "camera.height_px": 240, "camera.distortion": False})
    geo = scene_geometry(spec)
    share = {spp: refine.edge_pixels(render_with_edges(spec, geo, spp)[0]).mean() for spp in (1, 2, 8)}
    assert share[1] > 2.0 * share[2], share
    assert share[8] < 2.0 * share[2], share
