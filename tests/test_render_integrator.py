"""``deckpath`` (render/integrator.py): the same image as Mitsuba's ``path``, with less noise where the sky lights it.

Real renders at 160x120 on the active variant. The reference is Mitsuba's own ``path`` on the
same scene dictionary; "the same image" is judged against the difference ``path`` shows with
itself between two seeds, so the bound is Monte Carlo noise, not a guess.
"""

from pathlib import Path

import numpy as np
import pytest

from deckmark.render import dome, integrator
from deckmark.render.build import scene_dict
from deckmark.render.geometry import scene_geometry
from deckmark.render.load import load_scene
from deckmark.render.samples import noise_ratio
from deckmark.render.variant import ensure_variant

SCENES = Path(__file__).resolve().parents[1] / "scenarios" / "render"
SMALL = {"camera.width_px": 160, "camera.height_px": 120}


@pytest.fixture(scope="module")
def jit():
    if ensure_variant().startswith("scalar"):
        pytest.skip("deckpath is used on the JIT variants only (a Python integrator is one call per sample on scalar)")


def _render(spec, spp, *, seed, reference=False):
    import drjit as dr
    import mitsuba as mi

    geo = scene_geometry(spec)
    d = scene_dict(spec, geo)
    if reference:
        d["integrator"] = {"type": "path", "max_depth": dome.path_depth(spec), "hide_emitters": False}
    img = np.array(mi.render(mi.load_dict(d), seed=seed, spp=spp))
    dr.sync_thread()
    return (img[..., 0] if img.ndim == 3 else img), geo


def _blocks(img, n=8):
    h, w = img.shape
    return img[: h // n * n, : w // n * n].reshape(h // n, n, w // n, n).mean(axis=(1, 3))


def test_the_integrator_follows_the_sky_and_the_haze(jit):
    def kind(**over):
        spec = load_scene(SCENES / "thesis-hover.yaml", overrides={**SMALL, **over})
        d = scene_dict(spec, scene_geometry(spec))["integrator"]
        return d["type"] if d["type"] != integrator.DISTANCE_NAME else "distance/" + d["radiance"]["type"]

    assert kind() == integrator.NAME                      # the Perez sky of the ready scenes
    assert kind(**{"sky.model": "cie-overcast"}) == integrator.NAME
    assert kind(**{"sky.model": "uniform"}) == "path"     # a BSDF sample is the uniform sky's best already
    assert kind(**{"haze.visibility_m": 20, "haze.model": "volume"}) == "volpath"
    assert kind(**{"haze.visibility_m": 20}) == "distance/" + integrator.NAME     # Koschmieder, the default
    # the scene's own choice stands
    assert kind(**{"render.integrator": "path"}) == "path"
    assert kind(**{"render.integrator": "deckpath", "sky.model": "uniform"}) == integrator.NAME


@pytest.mark.parametrize("scene", ["thesis-hover", "thesis-hover-spray"], ids=["water-sky", "spray-drops"])
def test_deckpath_renders_what_path_renders(jit, scene):
    # the spray frame's drops are delta BSDFs (followed by their BSDF sample alone)
    spec = load_scene(SCENES / f"{scene}.yaml", overrides=SMALL)
    ours, _ = _render(spec, 64, seed=1)
    ref, _ = _render(spec, 64, seed=2, reference=True)
    ref2, _ = _render(spec, 64, seed=3, reference=True)
    assert abs(ours.mean() / ref.mean() - 1.0) < 2e-3
    own_noise = np.sqrt(np.mean((_blocks(ref) - _blocks(ref2)) ** 2))      # path against itself
    gap = np.sqrt(np.mean((_blocks(ours) - _blocks(ref)) ** 2))
    # a dropped light or a double-counted one moves every block of the deck by far more
    assert gap < 1.5 * own_noise, (gap, own_noise)
    assert not np.allclose(ours, ref)                    # the two really are different estimators


def test_deckpath_has_less_noise_where_the_sky_lights_the_sea(jit):
    # the farthest hover frame, mostly sea: 0.615 against 0.471 at 640x480, 16 spp; 0.765 against
    # 0.661 here (at a small frame's large pixels the print's and deck's edges weigh more)
    spec = load_scene(SCENES / "thesis-hover.yaml", overrides={**SMALL, "pose.range_m": 5.0})

    def ratio(reference):
        a, geo = _render(spec, 16, seed=11, reference=reference)
        b, _ = _render(spec, 16, seed=12, reference=reference)
        return noise_ratio(a, b, spec, geo.exposure_s)

    path_ratio, ours = ratio(True), ratio(False)
    assert ours < 0.93 * path_ratio, (ours, path_ratio)


def test_the_frame_truth_names_the_integrator(jit, tmp_path):
    from deckmark.render.frame import render_frame

    for over, name in (({}, integrator.NAME), ({"sky.model": "uniform"}, "path")):
        spec = load_scene(SCENES / "thesis-hover.yaml", overrides={**SMALL, **over, "render.spp": 2})
        assert render_frame(spec, tmp_path).truth["render"]["integrator"] == name


@pytest.mark.parametrize("sky", ["uniform", "perez"])   # wrapping path, and wrapping deckpath
def test_the_distance_wrapper_films_what_mitsubas_aov_integrator_films(jit, sky):
    # Koschmieder haze's radiance and distance channels through deckdistance and through
    # Mitsuba's aov integrator with a depth AOV (which doubled the render): the same numbers
    import drjit as dr
    import mitsuba as mi

    spec = load_scene(SCENES / "thesis-hover.yaml", overrides={**SMALL, "sky.model": sky, "haze.visibility_m": 20,
                                                              "haze.model": "koschmieder"})
    geo = scene_geometry(spec)
    films = {}
    for kind in (integrator.DISTANCE_NAME, "aov"):
        d = scene_dict(spec, geo)
        assert d["integrator"]["type"] == integrator.DISTANCE_NAME
        if kind == "aov":
            d["integrator"] = {"type": "aov", "aovs": "dd:depth", "radiance": d["integrator"]["radiance"]}
        films[kind] = np.array(mi.render(mi.load_dict(d), seed=3, spp=4))
        dr.sync_thread()
    ours, theirs = films[integrator.DISTANCE_NAME], films["aov"]
    assert ours.shape == theirs.shape == (120, 160, 2)
    assert (theirs[..., -1] > 0).mean() > 0.5            # the distance channel, the last, is there
    np.testing.assert_allclose(ours, theirs, rtol=1e-5, atol=1e-6)
