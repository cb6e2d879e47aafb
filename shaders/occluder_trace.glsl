// local_env = trace, sun_shadow = occluders: rays against the occluders' own triangles, in the
// BVH of backends/gl/occluder_trace.py (texels: node (min, first) (max, count); triangle
// (v0, occluder) (e1) (e2) (uv0, uv1) (uv2)). The occluders are unlit emitters, so what a ray
// meets is its texture, read as the opaque pass reads it (nearest).
#if defined(LOCAL_TRACE) || defined(OCCLUDER_SHADOW)
#ifndef OCCLUDER_TRACE_GLSL
#define OCCLUDER_TRACE_GLSL
uniform sampler2D u_occ_nodes;
uniform sampler2D u_occ_tris;
uniform sampler2DArray u_occ_tex;
uniform int u_occ_nodes_n;
#define OCC_W 1024        // texels a row: WIDTH in backends/gl/occluder_trace.py (a
#define OCC_STACK 32      // textureSize per fetch doubled the traced frame on llvmpipe)

vec4 occ_fetch(sampler2D s, int k) { return texelFetch(s, ivec2(k % OCC_W, k / OCC_W), 0); }

// Nearest hit along o + t d, t > 0 (both faces); first_hit: stop at the first.
// Returns the triangle (-1: none) with its t and barycentrics (u, v).
int occ_trace(vec3 o, vec3 d, bool first_hit, out float t_hit, out vec2 bary) {
    vec3 inv = 1.0 / mix(d, vec3(1e-30), lessThan(abs(d), vec3(1e-30)));
    int stack[OCC_STACK];
    int sp = 0, hit = -1;
    t_hit = 1e30;
    bary = vec2(0.0);
    if (u_occ_nodes_n > 0) stack[sp++] = 0;
    while (sp > 0) {
        int k = stack[--sp];
        vec4 a = occ_fetch(u_occ_nodes, 2 * k), b = occ_fetch(u_occ_nodes, 2 * k + 1);
        vec3 t0 = (a.xyz - o) * inv, t1 = (b.xyz - o) * inv;
        vec3 lo = min(t0, t1), hi = max(t0, t1);
        float tn = max(max(lo.x, lo.y), max(lo.z, 0.0));
        float tf = min(min(hi.x, hi.y), min(hi.z, t_hit));
        if (tn > tf) continue;
        int first = int(a.w), count = int(b.w);
        if (count == 0) {
            if (sp <= OCC_STACK - 2) { stack[sp++] = first + 1; stack[sp++] = first; }
            continue;
        }
        for (int i = first; i < first + count; ++i) {
            // Moller-Trumbore
            vec3 v0 = occ_fetch(u_occ_tris, 5 * i).xyz;
            vec3 e1 = occ_fetch(u_occ_tris, 5 * i + 1).xyz;
            vec3 e2 = occ_fetch(u_occ_tris, 5 * i + 2).xyz;
            vec3 p = cross(d, e2);
            float det = dot(p, e1);
            if (abs(det) < 1e-20) continue;
            float f = 1.0 / det;
            vec3 s = o - v0;
            float u = dot(s, p) * f;
            vec3 q = cross(s, e1);
            float v = dot(d, q) * f;
            float t = dot(e2, q) * f;
            if (u < 0.0 || v < 0.0 || u + v > 1.0 || t <= 0.0 || t >= t_hit) continue;
            t_hit = t;
            bary = vec2(u, v);
            hit = i;
            if (first_hit) return hit;
        }
    }
    return hit;
}

// What the ray o + t d meets of the occluders: true and its radiance, or false.
bool occluder_seen(vec3 o, vec3 d, out vec3 color) {
    float t;
    vec2 b;
    int i = occ_trace(o, d, false, t, b);
    color = vec3(0.0);
    if (i < 0) return false;
    vec4 t0 = occ_fetch(u_occ_tris, 5 * i), uv01 = occ_fetch(u_occ_tris, 5 * i + 3);
    vec2 uv2 = occ_fetch(u_occ_tris, 5 * i + 4).xy;
    vec2 uv = (1.0 - b.x - b.y) * uv01.xy + b.x * uv01.zw + b.y * uv2;
    color = texture(u_occ_tex, vec3(uv, t0.w)).rgb;
    return true;
}
#endif
#endif

#ifdef OCCLUDER_SHADOW
float g_sun_open = 1.0;         // 0: an occluder is between this droplet and the sun
// Set once per droplet, in the vertex stage (from its centre: droplets are small beside the
// occluders): droplet_flat.glsl, or passed flat to the fragment stage, which sets
// g_sun_open from it before shading.
void occluder_shadow_at(vec3 C) {
    float t;
    vec2 b;
    g_sun_open = occ_trace(C, -u_sun_dir, true, t, b) >= 0 ? 0.0 : 1.0;
}
#define SUN_OPEN g_sun_open
#else
#define SUN_OPEN 1.0
#endif
