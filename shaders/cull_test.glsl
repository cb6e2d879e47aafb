// The culling test every culling pass runs (shaders/cull.geom: transform feedback, the
// paper; shaders/cull.comp: a compute shader). A droplet is kept only if it can still show:
//  OCCLUSION: its nearest point is in front of the farthest opaque depth under it (a
//             footprint of at most MAX_FOOTPRINT^2 texels is read texel by texel; larger
//             droplets are kept) -- or, with HIZ, of one max-depth mip level (2x2 texels).
//  CASCADE:   before peel layer k, it may still have an unpeeled fragment: some pixel of
//             its footprint where its sphere is hit, the previous layer is not this droplet,
//             and the sphere's far side lies behind the previous layer (there a fragment of
//             it, always inside the sphere, could still be deeper than that layer).
//             With ADAPTIVE_PEEL, pixels that take no more layers do not count.
//  SMALL_PX:  its radius in pixels, by the level-of-detail estimate, is >= u_small_px.
// Every kept droplet bumps the draw count of an indirect command, so the next draw needs no
// CPU round trip.
#include "camera.glsl"
#include "cull.glsl"
#include "peel_done.glsl"
#ifndef MAX_FOOTPRINT
#define MAX_FOOTPRINT 8
#endif
layout(std430, binding = 0) buffer OutCmd { uint out_count; uint out_inst; uint out_first; uint out_base; };
layout(std430, binding = 1) buffer InCmd { uint in_count; uint in_inst; uint in_first; uint in_base; };
uniform sampler2D u_opaque_depth;
uniform sampler2D u_hiz;           // max-depth pyramid of the opaque depth
uniform int u_hiz_levels;
uniform sampler2D u_prev_depth;
uniform usampler2D u_prev_id;
uniform mat4 u_inv_proj;
uniform float u_px_scale;
uniform float u_small_px;
uniform int u_limit_by_input;      // 1: the input holds only in_count valid droplets

float footprint_max(sampler2D t, ivec4 r) {
    float m = 0.0;
    for (int y = r.y; y <= r.w; ++y)
        for (int x = r.x; x <= r.z; ++x) m = max(m, texelFetch(t, ivec2(x, y), 0).r);
    return m;
}

// Could the droplet (view centre c, radius R, index id) still have an unpeeled fragment?
bool may_remain(vec3 c, float R, uint id, ivec4 r) {
    for (int y = r.y; y <= r.w; ++y)
        for (int x = r.x; x <= r.z; ++x) {
            ivec2 p = ivec2(x, y);
            if (texelFetch(u_prev_id, p, 0).r == id + 1u) continue;   // peeled right there
#ifdef ADAPTIVE_PEEL
            if (peel_done(p)) continue;                    // the pixel takes no more layers
#endif
            vec2 ndc = (vec2(p) + 0.5) / vec2(u_size) * 2.0 - 1.0;
            vec4 q = u_inv_proj * vec4(ndc, -1.0, 1.0);
            vec3 dir = normalize(q.xyz / q.w);                       // view ray of the pixel
            float b = dot(dir, c);
            vec3 off = c - b * dir;                  // no cancellation: R^2 - |c_perp|^2
            float disc = R * R - dot(off, off);
            if (disc < 0.0) continue;                                  // misses the sphere
            float t_far = b + sqrt(disc);
            if (window_depth(t_far * dir, u_proj) > texelFetch(u_prev_depth, p, 0).r)
                return true;
        }
    return false;
}

// Is the droplet d (xyz centre, w radius; scene index id) kept?
bool cull_keep(vec4 d, uint id) {
    vec3 c = (u_view * vec4(d.xyz, 1.0)).xyz;
    if (outside_frustum(c, d.w, u_frustum.x, u_frustum.y, u_frustum.z, u_frustum.w)) return false;
#ifdef SMALL_PX
    float dist = lod_distance(c);
    if (dist > 0.0 && d.w * u_px_scale / dist < u_small_px) return false;
#endif
    vec4 b;
    bool bounded = sphere_ndc_bounds(c, d.w, u_proj[0][0], u_proj[1][1], b);
    if (bounded) {
        ivec4 r = texel_rect(b, u_size);
        ivec2 ext = r.zw - r.xy + 1;
        // the least window depth on the sphere: at view depth z - R (the point nearest the
        // eye, as the paper says, is deeper than that off the axis)
        float z_near = window_depth(c + vec3(0.0, 0.0, d.w), u_proj);
#ifdef OCCLUSION
#ifdef HIZ
        int level = int(ceil(log2(float(max(ext.x, ext.y)))));
        level = clamp(level, 0, u_hiz_levels - 1);
        ivec2 ls = max(u_size >> level, ivec2(1));     // the GL mip sizes
        ivec4 lr = ivec4(r.xy >> level, min(r.zw >> level, ls - 1));
        float far_d = 0.0;
        for (int y = lr.y; y <= lr.w; ++y)
            for (int x = lr.x; x <= lr.z; ++x)
                far_d = max(far_d, texelFetch(u_hiz, ivec2(x, y), level).r);
        if (z_near >= far_d) return false;
#else
        if (ext.x <= MAX_FOOTPRINT && ext.y <= MAX_FOOTPRINT
            && z_near >= footprint_max(u_opaque_depth, r)) return false;
#endif
#endif
#ifdef CASCADE
        if (ext.x <= MAX_FOOTPRINT && ext.y <= MAX_FOOTPRINT && !may_remain(c, d.w, id, r))
            return false;
#endif
    }
    return true;
}
