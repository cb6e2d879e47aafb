// Bakes shaders/sun_table.glsl's table with the renderers' own shading library: texel (j, k)
// is the average, over the projected disc of a droplet of radius r_k seen at angle theta_j
// (texel centre) from the sun's direction, of the light shade_droplet sends toward the eye
// from the sun (compiled without environment or local scene, so only the sun terms remain).
//
// The integrand is smooth except for glints: GGX lobes of roughness ~0.01 cover ~1e-4 of the
// disc, which uniform samples miss (tried: 9-52 % off at 8k-32k samples a texel). So the
// half disc (the integrand is symmetric about the plane of view and sun) is cut into
// COARSE x COARSE cells in (rho, phi), each valued at its midpoint; the REFINE cells that
// contribute most (a glint's peak and its heavy tails) are integrated again on a FINE x FINE
// midpoint grid, and replace their coarse value. One work group of 64 per texel.
#include "droplet_shading.glsl"
#include "group_sum.glsl"
#ifndef COARSE
#define COARSE 32
#endif
#ifndef REFINE
#define REFINE 32
#endif
#ifndef FINE
#define FINE 16
#endif
layout(local_size_x = 64) in;
layout(rgba32f, binding = 0) writeonly uniform image2D u_out;
uniform int u_angles;
uniform vec2 u_r_range;          // log(r_min), log(r_max)
uniform int u_bins;
shared vec3 cell[COARSE * COARSE];     // midpoint value x cell weight
shared float key[COARSE * COARSE];     // its luminance; -1 once refined
shared float best_v[64];
shared int best_i[64];

vec3 V, E1, E2;
float RAD;

// f(rho, phi) rho: the sun terms at the disc point, times the polar area element
vec3 f(float rho, float phi) {
    vec2 xy = rho * vec2(cos(phi), sin(phi));
    vec3 P = RAD * (xy.x * E1 + xy.y * E2 - sqrt(max(1.0 - rho * rho, 0.0)) * V);
    return shade_droplet(P, vec3(0.0), RAD, P - V).color * rho;   // eye on the ray: exactly V
}

void main() {
    int j = int(gl_WorkGroupID.x), k = int(gl_WorkGroupID.y);
    int tid = int(gl_LocalInvocationID.x);
    RAD = exp(u_bins > 1 ? mix(u_r_range.x, u_r_range.y, float(k) / float(u_bins - 1))
                         : u_r_range.x);
    vec3 L = u_sun_dir;
    vec3 e = normalize(cross(L, abs(L.y) < 0.9 ? vec3(0, 1, 0) : vec3(1, 0, 0)));
    float theta = PI * (float(j) + 0.5) / float(u_angles);
    V = cos(theta) * L + sin(theta) * e;                 // view direction
    E1 = normalize(L - dot(L, V) * V);                   // in the plane of view and sun
    E2 = cross(V, E1);
    const float DR = 1.0 / float(COARSE), DP = PI / float(COARSE);
    for (int c = tid; c < COARSE * COARSE; c += 64) {
        vec3 val = f((float(c % COARSE) + 0.5) * DR, (float(c / COARSE) + 0.5) * DP) * DR * DP;
        cell[c] = val;
        key[c] = val.r + val.g + val.b;
    }
    barrier();
    for (int n = 0; n < REFINE; ++n) {
        // the largest remaining cell (each thread scans its share, then a tree)
        float bv = -1.0;
        int bi = 0;
        for (int c = tid; c < COARSE * COARSE; c += 64)
            if (key[c] > bv) { bv = key[c]; bi = c; }
        best_v[tid] = bv;
        best_i[tid] = bi;
        barrier();
        for (int w = 32; w > 0; w >>= 1) {
            if (tid < w && best_v[tid + w] > best_v[tid]) {
                best_v[tid] = best_v[tid + w];
                best_i[tid] = best_i[tid + w];
            }
            barrier();
        }
        int c = best_i[0];
        if (best_v[0] <= 0.0) break;                    // nothing left that shows
        float r0 = float(c % COARSE) * DR, p0 = float(c / COARSE) * DP;
        vec3 s = vec3(0.0);
        for (int q = tid; q < FINE * FINE; q += 64)
            s += f(r0 + (float(q % FINE) + 0.5) * DR / float(FINE),
                   p0 + (float(q / FINE) + 0.5) * DP / float(FINE));
        vec3 total = group_sum(s, uint(tid));
        if (tid == 0) {
            cell[c] = total * DR * DP / float(FINE * FINE);
            key[c] = -1.0;
        }
        barrier();
    }
    vec3 sum = vec3(0.0);
    for (int c = tid; c < COARSE * COARSE; c += 64) sum += cell[c];
    vec3 total = group_sum(sum, uint(tid));
    // the half disc counted twice, over the disc's area pi
    if (tid == 0) imageStore(u_out, ivec2(j, k), vec4(2.0 * total / PI, 1.0));
}
