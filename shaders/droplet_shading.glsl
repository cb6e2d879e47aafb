// Droplet shading (paper 2.2): Snell refraction of the view ray, Lambert + Cook-Torrance for
// the sun on the front and back points (directly or through the droplet), the Fresnel
// weights of Table 1, Bouguer absorption, cubemap reflection / refraction. With SUN_SPLATS
// (sun_model = physical) the sun's light is a sphere's instead (sun_table.glsl).
// Switches (compiled in only when the scene needs them): HAS_SUN, HAS_DIFFUSE,
// HAS_ABSORPTION, HAS_ENV, COMPOSITE_OPAQUE, PATHS_FIRST, LOCAL_SCREEN, LOCAL_PROBE,
// LOCAL_TRACE, OCCLUDER_SHADOW (occluder_trace.glsl), and
// SUN_TABLE (the shading level of detail: the sun terms from sun_table.glsl), INTERDROPLET
// (light between droplets, interdroplet.glsl).
#include "optics.glsl"
#include "entry_solver.glsl"

uniform float u_ior;
uniform float u_rough;
#if defined(MEDIUM_BAKE) && MEDIUM_BAKE == 2
#define NEIGHBOUR_SUN        // the medium's bake of the sun that droplets met send
#endif
#if defined(HAS_SUN) || defined(NEIGHBOUR_SUN)
uniform vec3 u_sun_dir;      // direction the light travels
#endif
#ifdef HAS_SUN
uniform vec3 u_sun_E;        // irradiance
#endif
#ifdef HAS_DIFFUSE
uniform float u_diffuse;
#endif
#ifdef HAS_ABSORPTION
uniform vec3 u_chi;          // 1/length
#endif
#ifdef HAS_ENV
uniform samplerCube u_env;
vec3 env(vec3 d) { return texture(u_env, d).rgb; }
#endif
#if defined(LOCAL_SCREEN) || defined(LOCAL_PROBE) || defined(LOCAL_TRACE)
#define HAS_LOCAL_SCENE
#endif
#include "screen_trace.glsl"
#include "probe.glsl"
#include "occluder_trace.glsl"
#include "sun_table.glsl"
#include "env_table.glsl"
#include "interdroplet.glsl"
#if defined(HAS_ENV) || defined(HAS_LOCAL_SCENE) || defined(INTERDROPLET)
#define HAS_LOCAL_ENV
#if defined(DROPLET_FLAT) && defined(HAS_LOCAL_SCENE)
#define FLAT_LOCAL
bool g_env_only = false;     // droplet_flat.glsl: the environment alone, for its difference
#endif
// What a ray leaving the droplet at origin along d sees: the occluder it meets (local_env =
// trace), or the opaque scene where a screen trace finds it (screen, probe+screen), else the
// probe of the local scene (probe, probe+screen), else the environment cubemap (the paper).
vec3 scene_seen(vec3 origin, vec3 d) {
#ifdef LOCAL_TRACE
    vec3 c;
    if (occluder_seen(origin, d, c)) return c;
#endif
#ifdef LOCAL_SCREEN
    vec3 c;
    if (screen_trace(origin, d, c)) return c;
#endif
#ifdef LOCAL_PROBE
    return probe_lookup(origin, d);
#elif defined(HAS_ENV)
    return env(d);
#else
    return vec3(0.0);
#endif
}

// The same through the other droplets (interdroplet.glsl); C, R: the droplet the ray leaves.
vec3 local_env(vec3 C, float R, vec3 origin, vec3 d) {
#ifdef MEDIUM_BAKE
    // the medium's tables (backends/gl/env_table.py): every ray meets a droplet, which sends
    // its environment terms (1) or the sun (2)
#ifdef NEIGHBOUR_SUN
    return sun_table(origin, R, origin - d);
#else
    vec3 c, t;
    env_table(d, R, c, t);
    return c + t * scene_seen(origin, d);
#endif
#endif
#ifdef FLAT_LOCAL
#ifdef HAS_ENV
    if (g_env_only) return env(d);
#else
    if (g_env_only) return vec3(0.0);
#endif
#endif
#ifdef MEDIUM_PER_RAY
    return between_droplets(C, R, origin, d, scene_seen(origin, d));
#else
    return scene_seen(origin, d);
#endif
}
#endif

vec3 absorb(float len) {
#ifdef HAS_ABSORPTION
    return exp(-u_chi * len);
#else
    return vec3(1.0);
#endif
}

#ifdef HAS_SUN
// One sun lobe at a surface point with normal m (on the side where light and viewer are):
// l toward the light, o toward the viewer; kd, ks the Table 1 factors.
vec3 sun_lobe(vec3 m, vec3 l, vec3 o, float kd, float ks) {
    float spec = ct_specular(m, l, o, u_rough) * ks;
#ifdef HAS_DIFFUSE
    spec += u_diffuse / PI * max(dot(m, l), 0.0) * kd;
#endif
    return SUN_SHADOW * u_sun_E * spec;
}

// Light leaving a surface (normal m) along D is shaded as a reflection of a virtual light at
// the mirror image of D, so its lobe peaks when D points at the viewer.
vec3 mirror_of(vec3 D, vec3 m) { return 2.0 * dot(D, m) * m - D; }

// Sunlight refracted into the droplet that reaches point X (outward normal nx) from inside:
// for each real path, the entry normal, the inside direction F, the transmittance Tin at
// entry (equal to the exit one at any other point of a sphere), Rf = 1 - T computed
// directly, and the inside path length.
struct InPath { vec3 F; float T; float Rf; float len; };

int inside_paths(vec3 nx, float R, out InPath paths[3]) {
    vec3 L = u_sun_dir;
    float cpsi = clamp(dot(nx, L), -1.0, 1.0);
    vec3 perp = nx - cpsi * L;
    float sp = length(perp);
    float psi = atan(sp, cpsi);
    vec3 e2 = sp > 1e-7 ? perp / sp : normalize(cross(L, abs(L.y) < 0.9 ? vec3(0, 1, 0)
                                                                          : vec3(1, 0, 0)));
    EntryPaths ep = entry_paths(u_ior, psi);
#ifdef PATHS_FIRST
    ep.count = min(ep.count, 1);
#endif
    for (int i = 0; i < ep.count; ++i) {
        float a = ep.alpha[i];
        vec3 ni = -cos(a) * L + ep.side[i] * sin(a) * e2;
        paths[i].F = refract_in(L, ni, u_ior);
        paths[i].T = fresnel_T(cos(a), u_ior);
        paths[i].Rf = fresnel_R(cos(a), u_ior);   // internal reflectance at the same angle
        paths[i].len = 2.0 * R * sqrt(max(1.0 - sin(a) * sin(a) / (u_ior * u_ior), 0.0));
    }
    return ep.count;
}
#endif

struct DropletShade { vec3 color; vec3 transmit; };

// P: front surface point (world), C/R: the droplet, eye: camera position.
DropletShade shade_droplet(vec3 P, vec3 C, float R, vec3 eye) {
    vec3 v = normalize(P - eye);
    vec3 nf = normalize(P - C);
    float eta = u_ior;
    float Tv = fresnel_T(-dot(v, nf), eta);
    vec3 col = vec3(0.0);
#ifdef MEDIUM_PER_RAY
    medium_at(C);
#endif
#ifdef HAS_LOCAL_ENV
    col += fresnel_R(-dot(v, nf), eta) * local_env(C, R, P, reflect(v, nf));
#endif
    // view ray inside, to the exact back point of the sphere (no cancellation: b < 0)
    vec3 t = refract_in(v, nf, eta);
    vec3 pc = P - C;
    float b = dot(pc, t);
    float chord = max(-b + sqrt(max(b * b - (dot(pc, pc) - R * R), 0.0)), 0.0);
    vec3 B = P + chord * t;
    vec3 nb = normalize(B - C);
    vec3 a_view = absorb(chord);
#ifdef SUN_TABLE
    col += SUN_SHADOW * sun_table(C, R, eye);    // the sun terms' footprint average
#elif defined(SUN_SPLATS)
    col += SUN_SHADOW * sun_splats(P, C, R, eye);    // the sphere's orders at their exits
#elif defined(HAS_SUN)
    vec3 L = u_sun_dir;
    vec3 back = vec3(0.0);
    InPath paths[3];
    // front point
    if (dot(L, nf) < 0.0) {                      // direct: kd 1, ks 1 - Tf
        col += sun_lobe(nf, -L, -v, 1.0, 1.0 - fresnel_T(-dot(L, nf), eta));
    } else {                                     // refracted: kd Tf, ks Tf^2
        int np = inside_paths(nf, R, paths);
        for (int i = 0; i < np; ++i) {
            vec3 D = refract_out(paths[i].F, nf, eta);
            col += absorb(paths[i].len) *
                   sun_lobe(nf, mirror_of(D, nf), -v, paths[i].T, paths[i].T * paths[i].T);
        }
    }
    // back point, seen from inside along -t; m = -nb faces the viewer's side
    if (dot(L, nb) < 0.0) {                      // direct: kd T, ks Tb T
        vec3 Fb = refract_in(L, nb, eta);
        back += sun_lobe(-nb, mirror_of(Fb, -nb), -t, 1.0, fresnel_T(-dot(L, nb), eta));
    } else {                                     // refracted: kd Tb T, ks Tb (1 - Tb) T
        int np = inside_paths(nb, R, paths);
        for (int i = 0; i < np; ++i)
            back += absorb(paths[i].len) *
                    sun_lobe(-nb, -paths[i].F, -t, paths[i].T, paths[i].T * paths[i].Rf);
    }
    col += Tv * a_view * back;
#endif
#if defined(HAS_LOCAL_ENV) && ENV_ORDERS > 1
    // orders p = 2 ... ENV_ORDERS of what the droplet sees (the paper stops at p = 1): the
    // view ray reflected inside at B and at each point after it; a sphere keeps the angle
    // and the chord, so order p weighs Tv^2 Rv^(p-1) a_view^p and leaves at the p-th point.
    // Unpolarised Fresnel at each interface, as the reference's RGB path tracer. Of a water
    // droplet's light p = 2 is 4.4 %, p = 3 0.6 %, p >= 4 0.3 %.
    {
        float Rv = fresnel_R(-dot(v, nf), eta);
        vec3 d = t, Q = B, n = nb, w = Tv * Tv * a_view;
        for (int p = 2; p <= ENV_ORDERS; ++p) {
            d = reflect(d, n);
            Q += chord * d;
            n = normalize(Q - C);
            w *= Rv * a_view;
            col += w * local_env(C, R, Q, refract_out(d, n, eta));
        }
    }
#endif
    DropletShade o;
    o.transmit = Tv * Tv * a_view;               // exit transmittance equals entry (symmetry)
#ifdef COMPOSITE_OPAQUE
#ifdef HAS_LOCAL_ENV
    col += o.transmit * local_env(C, R, B, refract_out(t, nb, eta));
#endif
    o.transmit = vec3(0.0);
#endif
    o.color = col;
    return o;
}
