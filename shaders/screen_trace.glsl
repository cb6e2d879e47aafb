// local_env = screen: a refracted or reflected ray traced in screen space against the opaque
// scene's depth, returning the opaque colour where it first passes behind a surface. The
// segment from the ray's origin (clipped to the near plane and a far distance) is projected,
// clipped to the render target, marched in SCREEN_STEPS equal screen steps with depth
// interpolated as 1/z, and the crossing refined by bisection. A crossing deeper than
// SCREEN_THICKNESS x the surface's distance is not a hit (the ray passed behind an object);
// a ray that leaves the screen or meets no surface is a miss (the caller falls back).
#include "camera.glsl"
#include "pixel_ray.glsl"
#include "opaque.glsl"
#ifndef SCREEN_STEPS
#define SCREEN_STEPS 48
#endif
#define SCREEN_THICKNESS 0.25

float view_depth(float window_z) {          // window depth -> view-space z (< 0)
    float z_ndc = 2.0 * window_z - 1.0;
    return u_proj[3][2] / (-z_ndc - u_proj[2][2]);
}

vec3 to_target(vec3 p_view) {               // view point -> (pixel x, pixel y, 1 / z)
    vec4 c = u_proj * vec4(p_view, 1.0);
    return vec3((c.xy / c.w * 0.5 + 0.5) * vec2(u_size), 1.0 / p_view.z);
}

ivec2 target_texel(vec3 q) { return clamp(ivec2(q.xy), ivec2(0), u_size - 1); }

// Is the ray point q (pixel x, pixel y, 1 / z) behind the opaque surface there? (1: the sky)
bool behind(vec3 q) {
    float w = texelFetch(u_opaque_depth, target_texel(q), 0).r;
    return w < 1.0 && 1.0 / q.z < view_depth(w);
}

bool screen_trace(vec3 origin, vec3 dir, out vec3 color) {
    vec3 o = (u_view * vec4(origin, 1.0)).xyz;
    vec3 d = mat3(u_view) * dir;
    float t1 = u_frustum.w;
    if (d.z > 0.0) t1 = min(t1, (-u_frustum.z * 1.01 - o.z) / d.z);   // stay before near
    if (t1 <= 0.0 || o.z >= -u_frustum.z) return false;
    vec3 a = to_target(o), b = to_target(o + t1 * d);
    // clip the screen segment to the target (parameter s along it)
    vec2 ab = b.xy - a.xy, size = vec2(u_size);
    float s1 = 1.0;
    for (int k = 0; k < 2; ++k) {
        if (ab[k] > 0.0) s1 = min(s1, (size[k] - a[k]) / ab[k]);
        if (ab[k] < 0.0) s1 = min(s1, -a[k] / ab[k]);
    }
    if (s1 <= 0.0) return false;
    float prev = 0.0;
    for (int i = 1; i <= SCREEN_STEPS; ++i) {
        float s = s1 * float(i) / float(SCREEN_STEPS);
        if (behind(mix(a, b, s))) {
            float lo = prev, hi = s;
            for (int j = 0; j < 5; ++j) {
                float m = 0.5 * (lo + hi);
                if (behind(mix(a, b, m))) hi = m;
                else lo = m;
            }
            vec3 qh = mix(a, b, hi);
            ivec2 ph = target_texel(qh);
            float zh = view_depth(texelFetch(u_opaque_depth, ph, 0).r);
            if (zh - 1.0 / qh.z > SCREEN_THICKNESS * -zh) return false;   // behind an object
            color = texelFetch(u_opaque_color, ph, 0).rgb;
            return true;
        }
        prev = s;
    }
    return false;
}
