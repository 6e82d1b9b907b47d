"""A path tracer sampling the sun at every vertex and the sky at the first, not one of the two.

Mitsuba's ``path`` integrator picks one emitter per vertex. Under a sunlit sky that is a
Bernoulli choice between the sun's whole light and the sky's: any share of the picks given to
the sky leaves the sun out of those samples (thesis-hover's noise rose from 0.375 to 0.54-0.71
of the sensor's at 16 spp, ``bench/speed/noise_sources.py``), so ``environment`` gives the sun
nearly all of them, and the sky then reaches a surface only through BSDF samples: the sea's
Fresnel interface takes one of its two lobes per sample (the reflected sky or the water body,
which the sky lights too), and a Perez sky's gradient rides on that choice.

``deckpath`` takes one sample of each emitter at a vertex (the sun, a delta direction, and the
sky by its importance map, each with its own shadow ray), and combines the sky's sample
with the BSDF's by multiple importance sampling (the power heuristic; no emitter-selection
probability, since each is sampled). The sky gets its sample at the first vertex only
(:data:`SKY_SAMPLED_VERTICES`): a second one at the next vertex changed the noise by nothing
measurable (0.471 and 0.470 at 5 m, 0.301 at 0.5 m) and cost 10-20 % of the frame (at 3 m 1.15
against 0.94 s, medians of 3, load 1.5). The expected image is the same as ``path``'s: the same
radiance, estimated with less variance where the sky's light matters. Measured (640x480, 16 spp,
thesis-hover with water and Perez sky, llvm_ad_mono; ratio of Monte Carlo noise to the
sensor's): 0.615 to 0.471 at 5 m, 0.375 to 0.301 at 3 m, 0.293 to 0.301 at 0.5 m; time per
frame against ``path`` at the same spp (medians of 3, interleaved, load 1.2-1.5): thesis-hover
1.17-1.18x, thesis-hover-spray 1.34x, negative-deck 1.09x. Under a uniform sky, where a BSDF sample is already
the sky's best sampling, it is worse (0.256 to 0.287 at 5 m), so ``build`` uses it for an
envmap sky only (see :func:`wanted`); a scene's ``render.integrator`` (``path`` or ``deckpath``)
overrides that, e.g. for a sequence at a fixed sample count, where ``deckpath`` costs more per
frame for its lower noise.

Surfaces only: a volume (haze) keeps Mitsuba's ``volpath``. No Russian roulette (the depths
here are 3 to 6). Delta BSDFs (the spray's and the dome's water) are followed by their BSDF
sample alone, as in ``path``.

``deckdistance`` (:data:`DISTANCE_NAME`) wraps a frame's integrator for Koschmieder haze: the
nested integrator's radiance and each sample's distance to the first surface (0 where the ray
meets nothing) as one AOV channel, the film's last. Mitsuba's ``aov`` integrator with a
``depth`` AOV gives the same two channels bit for bit, but builds a full surface interaction for
its AOVs and films the nested integrator's radiance again as four more channels: it doubled the
render (thesis hover, 640x480, 16 spp, sea diffuse, sky uniform: 1.54 s against 0.79 s,
medians of 3 interleaved, llvm_ad_mono). The scalar variant keeps ``aov`` (a Python integrator
there is one call per sample).
"""

from __future__ import annotations

NAME = "deckpath"
DISTANCE_NAME = "deckdistance"
# the vertices (from the camera) at which the sky and any other non-delta light get their own
# sample; deeper ones sample the sun and reach the sky by their BSDF sample alone (MIS weight 1)
SKY_SAMPLED_VERTICES = 1


def resolved(spec) -> str:
    """The Mitsuba integrator a scene renders with: :data:`NAME` where :func:`wanted`, else
    ``volpath`` in a volume haze, else ``path`` (written to the frame's truth)."""
    volume = spec.haze is not None and spec.haze.model == "volume"
    if wanted(spec, volume):
        return NAME
    return "volpath" if volume else "path"


def wanted(spec, haze_volume: bool) -> bool:
    """Whether a scene renders with :data:`NAME`: its ``render.integrator``; ``auto``: an envmap
    sky (Perez or CIE), no volume, a JIT variant (on the scalar one a Python integrator is one
    call per sample)."""
    import mitsuba as mi

    choice = spec.render.integrator
    if choice != "auto":
        return choice == NAME
    return not haze_volume and spec.sky.model != "uniform" and not mi.variant().startswith("scalar")


def _mis(a, b):
    import drjit as dr

    a2 = a * a
    return dr.select(a > 0, a2 / (a2 + b * b), 0.0)


def plugin_class():
    """The integrator's class for the active variant (``variant.py`` registers it as :data:`NAME`)."""
    import drjit as dr
    import mitsuba as mi

    class DeckPath(mi.SamplingIntegrator):
        """Unidirectional path tracing, every emitter sampled at every vertex, ``max_depth`` as ``path``'s."""

        def __init__(self, props):
            super().__init__(props)
            self.max_depth = int(props.get("max_depth", 3))
            if self.max_depth < 1:
                raise ValueError(f"{NAME}: max_depth must be at least 1, got {self.max_depth}")

        def sample(self, scene, sampler, ray, medium=None, active=True):
            ctx = mi.BSDFContext()
            emitters = scene.emitters()
            L = mi.Spectrum(0.0)
            beta = mi.Spectrum(1.0)
            active = mi.Bool(active)
            prev_si = dr.zeros(mi.SurfaceInteraction3f)
            prev_pdf = mi.Float(1.0)
            prev_delta = mi.Bool(True)
            ray = mi.Ray3f(ray)
            # max_depth is small: the vertices are unrolled, not a symbolic loop
            for depth in range(self.max_depth):
                si = scene.ray_intersect(ray, ray_flags=mi.RayFlags.All, coherent=(depth == 0), active=active)
                # an emitter reached by the last BSDF sample (or seen from the camera)
                ds = mi.DirectionSample3f(scene, si=si, ref=prev_si)
                hit = active & (ds.emitter != None)  # noqa: E711 (a Dr.Jit pointer array)
                if depth == 0:
                    w = mi.Float(1.0)
                elif depth > SKY_SAMPLED_VERTICES:   # from a vertex whose sky was not sampled: BSDF alone
                    w = mi.Float(1.0)
                else:
                    p_em = ds.emitter.pdf_direction(prev_si, ds, hit & ~prev_delta)
                    w = dr.select(prev_delta, 1.0, _mis(prev_pdf, p_em))
                L += dr.select(hit, beta * w * ds.emitter.eval(si, hit), 0.0)
                if depth + 1 >= self.max_depth:
                    break
                active &= si.is_valid()
                bsdf = si.bsdf(ray)
                smooth = active & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
                for emitter in emitters:       # each light once: no choice between sun and sky
                    if depth >= SKY_SAMPLED_VERTICES and not mi.has_flag(emitter.flags(), mi.EmitterFlags.Delta):
                        continue
                    ds_e, w_e = emitter.sample_direction(si, sampler.next_2d(smooth), smooth)
                    ok = smooth & (ds_e.pdf != 0)
                    ok &= ~scene.ray_test(si.spawn_ray_to(ds_e.p), ok)
                    f, pdf_b = bsdf.eval_pdf(ctx, si, si.to_local(ds_e.d), ok)
                    w_mis = dr.select(ds_e.delta, 1.0, _mis(ds_e.pdf, pdf_b))
                    L += dr.select(ok, beta * f * w_e * w_mis, 0.0)
                bs, bw = bsdf.sample(ctx, si, sampler.next_1d(active), sampler.next_2d(active), active)
                beta *= bw
                active &= dr.max(mi.unpolarized_spectrum(beta)) > 0
                prev_si = dr.detach(si, True)
                prev_pdf = bs.pdf
                prev_delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
                ray = si.spawn_ray(si.to_world(bs.wo))
            return L, mi.Bool(True), []

        def aov_names(self):
            return []

        def to_string(self):
            return f"DeckPath[max_depth={self.max_depth}]"

    return DeckPath


def distance_plugin_class():
    """The ``deckdistance`` wrapper's class for the active variant (see the module's docstring)."""
    import drjit as dr
    import mitsuba as mi

    class DeckDistance(mi.SamplingIntegrator):
        """A nested integrator's radiance, and each sample's distance to the first surface as an AOV."""

        def __init__(self, props):
            super().__init__(props)
            nested = [props[k] for k in props.keys() if isinstance(props[k], mi.SamplingIntegrator)]
            if len(nested) != 1:
                raise ValueError(f"{DISTANCE_NAME}: expected one nested sampling integrator, got {len(nested)}")
            self.nested = nested[0]

        def sample(self, scene, sampler, ray, medium=None, active=True):
            # only the distance: a preliminary intersection, no surface interaction built
            first = scene.ray_intersect_preliminary(mi.Ray3f(ray), coherent=True, active=active)
            distance = dr.select(first.is_valid(), first.t, 0.0)
            L, valid, aovs = self.nested.sample(scene, sampler, ray, medium, active)
            return L, valid, list(aovs) + [distance]

        def aov_names(self):
            return list(self.nested.aov_names()) + ["dd.T"]

        def to_string(self):
            return f"DeckDistance[{self.nested}]"

    return DeckDistance
