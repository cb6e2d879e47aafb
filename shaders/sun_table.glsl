// Shading level of detail (shade_lod_px): for a droplet of a few pixels, the sunlight it
// sends toward the eye is read from a table of the full model's average over the droplet's
// projected disc (shaders/sun_table.comp), instead of solving each refracted sun path per
// fragment. By symmetry that average depends only on the angle between the view direction
// and the sun's, and on the radius (absorption): one row per radius bin, log-spaced.
// Also read by the light between droplets (interdroplet.glsl): a droplet met along a ray.
// sun_model = physical (SUN_SPLATS): the table is a sphere's scattering by order
// (backends/gl/sun_phase.py), and a resolved droplet shows each order's light as a splat at the
// point it leaves the sphere, a fixed point for a given view and sun.
#include "droplet_table.glsl"
#include "camera.glsl"
#if defined(SUN_TABLE) || defined(SUN_SPLATS) || defined(NEIGHBOUR_SUN) || \
    (defined(INTERDROPLET) && defined(HAS_SUN))
uniform sampler2D u_sun_table;   // droplet_table.glsl's layout, axis: the sun's
uniform vec2 u_sun_table_r;
uniform int u_sun_table_bins;

vec3 sun_table(vec3 C, float R, vec3 eye) {
    return texture(u_sun_table, droplet_table_uv(dot(normalize(C - eye), u_sun_dir), R,
                                                 u_sun_table_r, u_sun_table_bins)).rgb;
}
#endif

#ifdef SUN_SPLATS
#define SUN_ENTRIES 7            // p = 0, 1, the two branches of p = 2 and of p = 3, p >= 4
uniform sampler2D u_sun_orders;  // (angles, bins x entries): each entry's sun_table
uniform sampler2D u_sun_exit;    // (angles, entries): where it leaves, toward the light's
                                 // travel across the view, and its spread (radii)
// The splat's least spread, in render pixels: samples of a Gaussian this wide sum to its
// integral within 0.2 % wherever its centre falls, so each order keeps its energy.
const float SPLAT_PX = 0.6;

// Phi(x), the standard normal's distribution (Abramowitz & Stegun 7.1.26, within 1.5e-7).
float normal_cdf(float x) {
    float z = abs(x) / sqrt(2.0);
    float t = 1.0 / (1.0 + 0.3275911 * z);
    float erfc_z = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027
                   + t * 1.061405429)))) * exp(-z * z);
    return x >= 0.0 ? 1.0 - 0.5 * erfc_z : 0.5 * erfc_z;
}

// The sun's light from the droplet (C, R) at its front point P: each order's intensity
// (pi R^2 times its table value) spread over a Gaussian about its exit point. Split in two:
// what depends on the droplet only (sun_splat_setup: 21 table reads, once per droplet where
// a vertex stage can pass it on, SUN_SPLATS_FLAT) and the Gaussians at P (sun_splat_at).
struct SunSplats {
    vec4 w[SUN_ENTRIES];         // rgb: the order's light / (2 pi s^2 inside); a: 1 / (2 s^2)
    float u[SUN_ENTRIES];        // its exit point's offset along e1 (world units)
    vec3 e1;                     // across the view, toward the sun
};

SunSplats sun_splat_setup(vec3 C, float R, vec3 eye) {
    SunSplats o;
    vec3 V = normalize(C - eye);
    float cv = dot(V, u_sun_dir);
    vec3 e1 = u_sun_dir - cv * V;
    float l = length(e1);
    o.e1 = l > 1e-6 ? e1 / l : normalize(cross(V, abs(V.y) < 0.9 ? vec3(0, 1, 0) : vec3(1, 0, 0)));
    float px = dot(C - eye, -u_cam_back) * 2.0 * u_frustum.y / float(u_size.y);
    float k = clamp((log(R) - u_sun_table_r.x) * u_sun_table_r.y, 0.0,
                    float(u_sun_table_bins - 1));
    int k0 = int(k);
    int k1 = min(k0 + 1, u_sun_table_bins - 1);
    float x = acos(clamp(cv, -1.0, 1.0)) / PI;
    float rows = float(u_sun_table_bins * SUN_ENTRIES);
    for (int e = 0; e < SUN_ENTRIES; ++e) {
        vec2 ex = texture(u_sun_exit, vec2(x, (float(e) + 0.5) / float(SUN_ENTRIES))).rg;
        vec3 I = mix(texture(u_sun_orders, vec2(x, (float(k0 * SUN_ENTRIES + e) + 0.5) / rows)).rgb,
                     texture(u_sun_orders, vec2(x, (float(k1 * SUN_ENTRIES + e) + 0.5) / rows)).rgb,
                     k - float(k0));
        float s2 = SPLAT_PX * SPLAT_PX * px * px + ex.y * ex.y * R * R;
        float sd = sqrt(s2);
        // a splat at the limb would lose what falls off the drawn disc: its centre is kept
        // one width inside and it is scaled by the share of it inside (the limb as a line)
        float edge = max(R - sd, 0.0);
        o.u[e] = clamp(ex.x * R, -edge, edge);
        float inside = normal_cdf((R - abs(o.u[e])) / sd);
        o.w[e] = vec4(PI * R * R * I / (2.0 * PI * s2 * inside), 0.5 / s2);
    }
    return o;
}

vec3 sun_splat_at(SunSplats sp, vec3 P, vec3 C, vec3 eye) {
    // where the eye's ray through P crosses the plane through C across the view: there a
    // pixel is the same size everywhere (the point itself sits nearer the eye, by up to R)
    vec3 V = normalize(C - eye);
    vec3 ray = normalize(P - eye);
    vec3 off = eye + ray * (dot(C - eye, V) / dot(ray, V)) - C;
    vec3 sum = vec3(0.0);
    for (int e = 0; e < SUN_ENTRIES; ++e) {
        vec3 d = off - sp.u[e] * sp.e1;
        sum += sp.w[e].rgb * exp(-dot(d, d) * sp.w[e].a);
    }
    return sum;
}

#if defined(SUN_SPLATS_FLAT) && !defined(DROPLET_FLAT) && !defined(SUN_TABLE)
#define SUN_SPLATS_PASSED        // the vertex stage sets them up, the fragment stage reads them
SunSplats g_sun_splats;          // set by the fragment stage from its vertex stage's, per droplet
vec3 sun_splats(vec3 P, vec3 C, float R, vec3 eye) {
    return sun_splat_at(g_sun_splats, P, C, eye);
}
#else
vec3 sun_splats(vec3 P, vec3 C, float R, vec3 eye) {
    return sun_splat_at(sun_splat_setup(C, R, eye), P, C, eye);
}
#endif
#endif
