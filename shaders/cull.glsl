// Conservative visibility tests for droplet culling (paper 2.3, made exact for droplets
// that do not cross a surface): a droplet's nearest point is compared with the FARTHEST
// depth under its whole screen footprint, not with one pixel, so a partly hidden droplet is
// kept. Bounds of the projected sphere from its tangent planes (exact under perspective).
#include "lod.glsl"

// NDC bounds (xmin, ymin, xmax, ymax) of the sphere (view-space centre c, radius R);
// false when it reaches the eye plane (no finite bounds: keep it).
bool sphere_ndc_bounds(vec3 c, float R, float p00, float p11, out vec4 b) {
    if (-c.z - R <= 1e-6) return false;
    vec2 lo, hi;
    for (int axis = 0; axis < 2; ++axis) {
        vec2 q = vec2(axis == 0 ? c.x : c.y, c.z);        // (coordinate, view z < 0)
        float L2 = dot(q, q);
        float t = sqrt(max(L2 - R * R, 0.0));
        float L = sqrt(L2);
        float cs = t / L, sn = R / L;
        vec2 r1 = vec2(q.x * cs - q.y * sn, q.x * sn + q.y * cs);   // tangent directions
        vec2 r2 = vec2(q.x * cs + q.y * sn, -q.x * sn + q.y * cs);
        if (r1.y >= 0.0 || r2.y >= 0.0) return false;
        float s = axis == 0 ? p00 : p11;
        float a = s * r1.x / -r1.y, d = s * r2.x / -r2.y;
        if (axis == 0) { lo.x = min(a, d); hi.x = max(a, d); }
        else           { lo.y = min(a, d); hi.y = max(a, d); }
    }
    b = vec4(lo, hi);
    return true;
}

// Window depth (glDepthRange 0..1) of a view-space point.
float window_depth(vec3 p_view, mat4 proj) {
    vec4 cl = proj * vec4(p_view, 1.0);
    return 0.5 * cl.z / cl.w + 0.5;
}

// Texel rectangle (inclusive) covered by NDC bounds b on a size.x x size.y target.
ivec4 texel_rect(vec4 b, ivec2 size) {
    vec4 px = (b * 0.5 + 0.5) * vec4(size, size);
    ivec4 r = ivec4(floor(px.xy), ceil(px.zw) - 1.0);
    return ivec4(clamp(r.xy, ivec2(0), size - 1), clamp(r.zw, ivec2(0), size - 1));
}
