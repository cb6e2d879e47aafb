"""`dropletpath`, a Mitsuba integrator plugin, registered on import (translate.py imports it once
a variant is set): a unidirectional path tracer (emitter sampling with MIS, Russian roulette:
Mitsuba's `path`) that applies Beer-Lambert absorption inside droplets analytically.

Why not `volpath` with an albedo-0 homogeneous medium: it estimates a segment's
transmittance exp(-chi t) by sampling a free-flight distance and killing the path on a
collision, a Bernoulli estimate whose relative variance (1 - T) / T per sample grows fast
with chi * t (red, chi = 20/m, through a 16 cm drop: T = 0.04, relative std 5 per sample) --
measured: large absorbing droplets stay grainy at thousands of spp. Here the throughput is
multiplied by exp(-chi t) exactly, so absorption adds no variance at all.

Valid for the scenes dropbench builds: droplets are closed, non-overlapping dielectric
surfaces in air with one absorption coefficient chi; a path is inside a droplet after an odd
number of transmissions (other surfaces are black-BSDF emitters: a path ends there). Shadow
rays never cross a droplet's interior (its far wall blocks them), so emitter sampling needs
no transmittance."""
from __future__ import annotations

# Imported by register() once a variant is set: mi.SamplingIntegrator is the current
# variant's class, and dr.syntax reads module globals (not closures), hence module level.
import drjit as dr
import mitsuba as mi


def mis_weight(a, b):                                        # power heuristic
    a2, b2 = dr.square(a), dr.square(b)
    w = a2 / (a2 + b2)
    return dr.detach(dr.select(dr.isfinite(w), w, 0))


ABLATIONS = ("none", "envonly", "isolated")


class DropletPath(mi.SamplingIntegrator):
    """ablation (what the GL model leaves out, removed from the physics to measure it):
    'none' -- the full scene; 'envonly' -- once the camera ray has hit a droplet, the path goes
    on in the scene without occluders (no local scene in reflection or refraction, no sun
    shadow from the occluders); 'isolated' -- as envonly, and a ray leaving a droplet sees
    only the environment, not other droplets (what composite=opaque models). The occluder-free
    scene is set as `bounce_scene` after loading (backend.py does)."""

    def __init__(self, props):
        super().__init__(props)
        self.max_depth = props.get("max_depth", 32)
        self.rr_depth = props.get("rr_depth", 5)
        self.chi = mi.Color3f(props.get("chi_r", 0.0), props.get("chi_g", 0.0),
                              props.get("chi_b", 0.0))
        self.ablation = props.get("ablation", "none")
        self.bounce_scene = None
        # sun = nee (sun_nee.py): paths that met only their first droplet and reach the sun
        # after at most sun_orders chords in it are the estimator's, so they get no sun here;
        # sun_emitter (the sun's disc alone, set after loading) says how much of the
        # environment's radiance in a direction is the sun's. -1: every path gets the sun.
        self.sun_orders = props.get("sun_orders", -1)
        self.sun_emitter = None
        # ... and the sun through every droplet a path enters later (sun_nee.FarField), whose
        # paths get no sun here either
        self.far_field = None

    def sample(self, scene, sampler, ray, medium=None, active=True):
        if self.ablation == "none":
            return self.trace(scene, sampler, ray, active, False, 0)
        # the camera ray's first hit decides: a droplet (no emitter) -> the rest of the path
        # in the occluder-free scene, where that droplet is still the first hit
        first = scene.ray_intersect(ray, ray_flags=mi.RayFlags.Minimal, coherent=True,
                                    active=active)
        droplet = mi.Bool(active) & first.is_valid() & (first.shape.emitter() == None)  # noqa
        L1, v1, _ = self.trace(scene, sampler, ray, mi.Bool(active) & ~droplet, False, 0)
        L2, v2, _ = self.trace(self.bounce_scene, sampler, ray, droplet,
                               self.ablation == "isolated", 1)
        return dr.select(droplet, L2, L1), dr.select(droplet, v2, v1), []

    @dr.syntax
    def trace(self, scene, sampler, ray, active, isolated, which):
        """which: 0 for the rendered scene, 1 for the bounce scene (FarField's order)."""
        ctx = mi.BSDFContext()
        ray = mi.Ray3f(ray)
        depth = mi.UInt32(0)
        L = mi.Spectrum(0)
        beta = mi.Spectrum(1)
        eta = mi.Float(1)
        inside = mi.Bool(False)
        active = mi.Bool(active)
        prev_si = dr.zeros(mi.SurfaceInteraction3f)
        prev_pdf = mi.Float(1.0)
        prev_delta = mi.Bool(True)
        on_drop = mi.Bool(False)         # every vertex since the path entered a droplet on it
        entered = mi.UInt32(0)           # the depth at which it entered
        prev_no_sun = mi.Bool(False)     # the vertex the ray left is the estimator's
        while dr.hint(active, max_iterations=self.max_depth, label="dropletpath"):
            # isolated: a ray that has left a droplet meets nothing but the environment (it
            # cannot meet its own convex droplet again); inside, it meets its own surface
            look = active & ~(isolated & (depth > 0) & ~inside) if isolated else active
            si = scene.ray_intersect(ray, ray_flags=mi.RayFlags.All,
                                     coherent=(depth == 0), active=look)
            # a camera ray that starts inside a droplet (the near plane cuts it) meets the
            # droplet's surface from behind: its first segment was inside
            arrived_inside = inside
            from_inside = (depth == 0) & si.is_valid() & (dr.dot(si.n, ray.d) > 0)
            inside |= from_inside
            # the segment just travelled: exact transmittance inside a droplet (a ray
            # that leaves a droplet without a hit is a leak: it carries nothing)
            tr = dr.select(si.is_valid(), dr.exp(-self.chi * dr.select(si.is_valid(), si.t, 0)),
                           0)
            beta = dr.select(inside, beta * tr, beta)
            bsdf = si.bsdf(ray)
            # emitter hit by the BSDF-sampled ray, MIS-weighted against emitter sampling
            ds = mi.DirectionSample3f(scene, si=si, ref=prev_si)
            mis = mis_weight(prev_pdf, scene.pdf_emitter_direction(prev_si, ds, ~prev_delta))
            L += beta * mis * self.escape_less_sun(si, ds.emitter.eval(si, active),
                                                   active & prev_no_sun)
            on_drop, entered, no_sun, later = self.estimators_vertex(
                si, depth, on_drop, entered, arrived_inside, from_inside)
            if self.far_field is not None:
                L += beta * self.far_field.radiance(which, si, ray.o, active & later)
            active_next = (depth + 1 < self.max_depth) & si.is_valid()
            L += beta * self.emitter_sample(scene, si, bsdf, ctx, sampler, isolated,
                                            active_next, no_sun)
            # continue the path
            bs, w = bsdf.sample(ctx, si, sampler.next_1d(), sampler.next_2d(), active_next)
            ray = si.spawn_ray(si.to_world(bs.wo))
            eta *= bs.eta
            beta *= w
            inside ^= active_next & mi.has_flag(bs.sampled_type, mi.BSDFFlags.Transmission)
            prev_si = dr.detach(si, True)
            prev_pdf = bs.pdf
            prev_delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
            prev_no_sun = no_sun
            beta, active_next = self.roulette(beta, eta, depth, sampler, active_next)
            depth[si.is_valid()] += 1
            active = active_next
        return L, depth != 0, []

    def emitter_sample(self, scene, si, bsdf, ctx, sampler, isolated, active, no_sun):
        """Emitter sampling, MIS-weighted (isolated: a shadow ray leaving the droplet is never
        blocked, one into it is blocked by the droplet's far wall)."""
        active_em = active & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
        ds, em_w = scene.sample_emitter_direction(si, sampler.next_2d(), not isolated,
                                                  active_em)
        em_w = dr.select(dr.dot(ds.d, si.n) > 0, em_w, 0) if isolated else em_w
        active_em &= ds.pdf != 0.0
        em_w = self.sample_less_sun(si, ds, em_w, active_em & no_sun)
        val, pdf = bsdf.eval_pdf(ctx, si, si.to_local(ds.d), active_em)
        mis_em = dr.select(ds.delta, 1, mis_weight(ds.pdf, pdf))
        return dr.select(active_em, mis_em * val * em_w, 0)

    def roulette(self, beta, eta, depth, sampler, active):
        bmax = dr.max(beta)
        active &= bmax != 0
        rr_prob = dr.minimum(bmax * dr.square(eta), 0.95)
        rr = depth >= self.rr_depth
        beta = dr.select(rr, beta * dr.rcp(rr_prob), beta)
        return beta, active & (~rr | (sampler.next_1d() < rr_prob))

    # -- sun = nee: the paths that are the estimator's get no sun ---------------------------
    def estimators_vertex(self, si, depth, on_drop, entered, arrived_inside, from_inside):
        """(on a droplet since the path entered it, the depth it entered at, is this vertex
        the estimator's, did the path enter a droplet here after its first vertex): a path
        stays on a droplet while it travels inside it (a camera inside one is left to the
        path tracer); sunlight reaching it here has crossed depth - entered chords."""
        droplet = si.is_valid() & (si.shape.emitter() == None)               # noqa: E711
        enters = droplet & ~arrived_inside & ~from_inside
        on_drop = dr.select(enters, True, on_drop & arrived_inside & si.is_valid())
        entered = dr.select(enters, depth, entered)
        if self.sun_orders < 0:
            return on_drop, entered, mi.Bool(False), mi.Bool(False)
        no_sun = on_drop & (depth - entered <= self.sun_orders)
        if self.far_field is None:                   # the first droplet's paths only
            no_sun &= entered == 0
        return on_drop, entered, no_sun, enters & (depth > 0)

    def escape_less_sun(self, si, Le, no_sun):
        """A BSDF sample that left the estimator's vertex and escaped: its environment
        radiance less the sun's disc (the same texels: exact)."""
        if self.sun_emitter is None:
            return Le
        cut = no_sun & ~si.is_valid()
        return dr.select(cut, dr.maximum(Le - self.sun_emitter.eval(si, cut), 0), Le)

    def sample_less_sun(self, si, ds, em_w, no_sun):
        """An emitter sample from the estimator's vertex: the environment's less the sun."""
        if self.sun_emitter is None:
            return em_w
        env = mi.has_flag(ds.emitter.flags(), mi.EmitterFlags.Infinite)
        cut = no_sun & env & (dr.max(em_w) > 0)
        less = em_w - self.sun_emitter.eval_direction(si, ds, cut) / ds.pdf
        return dr.select(cut, dr.maximum(less, 0), em_w)

    def aov_names(self):
        return []

    def to_string(self):
        return f"DropletPath[max_depth={self.max_depth}, ablation={self.ablation}]"


class DropletCoverage(mi.SamplingIntegrator):
    """1 where the camera ray's first hit is an emitter (in the coverage scene: a droplet),
    from either side -- an area emitter shines only forwards, and a camera inside a droplet
    sees its back."""

    def sample(self, scene, sampler, ray, medium=None, active=True):
        si = scene.ray_intersect(ray, ray_flags=mi.RayFlags.Minimal, coherent=True)
        hit = si.is_valid() & (si.shape.emitter() != None)            # noqa: E711
        return mi.Spectrum(dr.select(hit, 1.0, 0.0)), si.is_valid(), []

    def aov_names(self):
        return []


VARIANT = mi.variant()
mi.register_integrator("dropletpath", lambda props: DropletPath(props))
mi.register_integrator("dropletcoverage", lambda props: DropletCoverage(props))
