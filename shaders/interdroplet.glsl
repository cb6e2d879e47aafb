// Light between droplets (interdroplet = medium): the other droplets taken as a medium of
// their cross-sections, sigma = sum of pi r^2 per volume on a grid of cubic cells over the
// droplets' box (backends/gl/medium.py; droplets larger than a quarter cell are left out:
// they are not a medium). A ray leaving a droplet meets another with probability 1 - T,
// T = exp(-integral of sigma ds), the droplet's own share taken out of its cell; where it
// does, it sees that droplet's disc average along the ray (the environment table), lit
// partly by the cloud's own light (medium_source), and the sun it forwards (the sun table,
// dimmed by this droplet's sun shadow). The sun reaching a droplet is dimmed by the optical
// depth toward it (a droplet refracts the sun's beam away).
#if defined(INTERDROPLET) && !defined(MEDIUM_BAKE)
uniform sampler3D u_medium;      // sigma
uniform vec3 u_medium_lo;        // the grid's box
uniform float u_medium_h;        // cell side
uniform float u_medium_rmax;     // radii up to this are in the grid
float g_sun_shadow = 1.0;        // this droplet's sun shadow, set once per droplet

// Optical depth from o along d through the droplets other than the one at C (radius R):
// the exact integral of the grid's cell-constant sigma, cell by cell (Amanatides-Woo), the
// droplet's own share taken out of its cell. At most the sum of the grid's sides.
float optical_depth(vec3 C, float R, vec3 o, vec3 d) {
    ivec3 n = textureSize(u_medium, 0);
    float h = u_medium_h;
    vec3 inv = 1.0 / mix(d, vec3(1e-20), lessThan(abs(d), vec3(1e-20)));
    vec3 t0 = (u_medium_lo - o) * inv, t1 = (u_medium_lo + h * vec3(n) - o) * inv;
    vec3 tn = min(t0, t1), tf = max(t0, t1);
    float t = max(max(tn.x, tn.y), max(tn.z, 0.0));
    float b = min(tf.x, min(tf.y, tf.z));
    if (b <= t) return 0.0;
    vec3 p = (o + t * d - u_medium_lo) / h;                // cell units
    ivec3 q = clamp(ivec3(floor(p)), ivec3(0), n - 1);
    ivec3 step = ivec3(greaterThanEqual(d, vec3(0.0))) * 2 - 1;
    vec3 delta = abs(h * inv);
    vec3 tmax = t + (vec3(q) + vec3(greaterThanEqual(d, vec3(0.0))) - p) * h * inv;
    ivec3 own = ivec3(floor((C - u_medium_lo) / h));
    float self = R <= u_medium_rmax ? PI * R * R / (h * h * h) : 0.0;
    float tau = 0.0;
    for (int i = 0; i < n.x + n.y + n.z; ++i) {
        float tx = min(min(tmax.x, tmax.y), min(tmax.z, b));
        tau += (tx - t) * max(texelFetch(u_medium, q, 0).r - (q == own ? self : 0.0), 0.0);
        if (tx >= b) break;
        t = tx;
        if (tmax.x <= tmax.y && tmax.x <= tmax.z) { q.x += step.x; tmax.x += delta.x; }
        else if (tmax.y <= tmax.z) { q.y += step.y; tmax.y += delta.y; }
        else { q.z += step.z; tmax.z += delta.z; }
        if (any(lessThan(q, ivec3(0))) || any(greaterThanEqual(q, n))) break;
    }
    return tau;
}

// What a droplet of radius R passes on of the light that reaches it: 1 - what it absorbs on
// the way through (the Fresnel-transmitted part, Gauss for the disc's 2 mu dmu). The
// shading model's R + T^2 would also lose the internally reflected light, which the cloud
// passes on too.
vec3 droplet_albedo(float R) {
#ifdef HAS_ABSORPTION
    vec3 lost = vec3(0.0);
    for (int i = 0; i < 6; ++i) {
        float st = sqrt(1.0 - DISC_MU[i] * DISC_MU[i]) / u_ior;    // sin of the inside angle
        lost += DISC_W[i] * fresnel_T(DISC_MU[i], u_ior) *
                (1.0 - exp(-u_chi * 2.0 * R * sqrt(1.0 - st * st)));
    }
    return 1.0 - lost;
#else
    return vec3(1.0);
#endif
}

#if defined(HAS_LOCAL_SCENE) && defined(COMPOSITE_OPAQUE)
vec3 scene_seen(vec3 origin, vec3 d);     // (droplet_shading.glsl)

// The share of a droplet's light that it refracts through from behind: the disc average of
// T^2 and the absorption along the chord (Gauss for 2 mu dmu), for a droplet of radius R.
vec3 droplet_T(float R) {
    vec3 t = vec3(0.0);
    for (int i = 0; i < 6; ++i) {
        float st = sqrt(1.0 - DISC_MU[i] * DISC_MU[i]) / u_ior;
        float T = fresnel_T(DISC_MU[i], u_ior);
#ifdef HAS_ABSORPTION
        t += DISC_W[i] * T * T * exp(-u_chi * 2.0 * R * sqrt(1.0 - st * st));
#else
        t += vec3(DISC_W[i] * T * T);
#endif
    }
    return t;
}
#endif

// What the local scene changes in a droplet met along d (radius R) that the environment
// table lit by the sky alone: its refracted light comes mostly from around d, so the part
// it refracts through takes what lies beyond along d (far) instead of the environment there.
vec3 met_local(vec3 d, float R, vec3 far) {
#if defined(HAS_LOCAL_SCENE) && defined(COMPOSITE_OPAQUE)
#ifdef HAS_ENV
    return droplet_T(R) * (far - env(d));
#else
    return droplet_T(R) * far;
#endif
#else
    return vec3(0.0);
#endif
}

// The light inside the cloud at x: with T_k the transmittance toward 14 directions (the axes
// and the diagonals) and L_k what a droplet seen along d_k sends of the environment, the
// light the other droplets send, taken isotropic, is the S of S = <T L> + a (1 - <T>) S
// (each droplet passes on a fraction a of what reaches it from the cloud): bluer and darker
// the deeper the cloud, as water absorbs red. Baked per cell (shaders/medium_light.comp,
// radius R: the medium's median) with the sun's transmittance; read by each droplet.
#ifdef MEDIUM_FIELD_BAKE
vec4 medium_source(vec3 x, float R) {       // (a S, <T>)
    float sT = 0.0;
    vec3 sL = vec3(0.0);
    for (int k = 0; k < 14; ++k) {
        vec3 d = k < 6 ? vec3(k == 0 ? 1 : k == 1 ? -1 : 0, k == 2 ? 1 : k == 3 ? -1 : 0,
                              k == 4 ? 1 : k == 5 ? -1 : 0)
                       : normalize(vec3((k & 1) == 0 ? 1 : -1, (k & 2) == 0 ? 1 : -1,
                                        ((k - 6) & 4) == 0 ? 1 : -1));
        float T = exp(-optical_depth(x, 0.0, x, d));
        vec3 c, t;
        env_table(d, R, c, t);
#if defined(HAS_LOCAL_SCENE) && defined(COMPOSITE_OPAQUE)
        c += met_local(d, R, scene_seen(x, d));
#endif
        sT += T;
        sL += T * c;
    }
    float Tm = sT / 14.0;
    vec3 a = droplet_albedo(R);
    return vec4(a * (sL / 14.0) / max(1.0 - a * (1.0 - Tm), vec3(1e-3)), Tm);
}
#else
uniform sampler3D u_medium_light;     // rgb: a S, a: <T> (cell centres, read linearly)
uniform sampler3D u_medium_sun;       // r: the sun's transmittance
float g_medium_T = 1.0;               // <T> at this droplet
vec3 g_medium_S = vec3(0.0);          // what a droplet here passes on of the cloud's light

// The medium's light at the droplet at C: g_medium_S, g_medium_T and g_sun_shadow.
void medium_at(vec3 C) {
    vec3 uvw = (C - u_medium_lo) / (u_medium_h * vec3(textureSize(u_medium_light, 0)));
    vec4 m = texture(u_medium_light, uvw);
    g_medium_S = m.rgb;
    g_medium_T = m.a;
    g_sun_shadow = texture(u_medium_sun, uvw).r;
}
#endif

#ifndef MEDIUM_FIELD_BAKE
// A droplet of radius R seen along d, lit by the environment (through the cloud: a fraction
// g_medium_T directly, the rest the cloud's light) and (dimmed by the shadow at this
// droplet) the sun.
vec3 droplet_met(vec3 o, vec3 d, float R, vec3 far) {
    vec3 c, t;
    env_table(d, R, c, t);
    c = mix(g_medium_S, c + met_local(d, R, far), g_medium_T);
#ifdef HAS_SUN
    c += g_sun_shadow * SUN_OPEN * sun_table(o, R, o - d);   // (its occluder shadow: ours)
#endif
    return c + t * far;
}

// What a ray leaving the droplet at C (radius R) at o along d sees, given what it would see
// without other droplets (far).
vec3 between_droplets(vec3 C, float R, vec3 o, vec3 d, vec3 far) {
    return mix(droplet_met(o, d, R, far), far, exp(-optical_depth(C, R, o, d)));
}
#endif
#define SUN_SHADOW (g_sun_shadow * SUN_OPEN)
#if !defined(DROPLET_FLAT) && !defined(MEDIUM_FIELD_BAKE)
#define MEDIUM_PER_RAY           // per pixel: each ray leaving the droplet (droplet_flat.glsl
#endif                           // has the per-droplet rule)
#else
#define SUN_SHADOW SUN_OPEN
#endif
