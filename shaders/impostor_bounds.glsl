// The screen rectangle an impostor covers (NDC xmin, ymin, xmax, ymax) and its depth, shared
// by the geometry-shader quad and the point sprite: the exact bounds of the projected sphere
// (tangent planes; a close off-axis droplet projects to an ellipse inside them), clamped to
// the screen, at the sphere's least depth so the fragment's true depth is never smaller
// (conservative depth).
#include "camera.glsl"
#include "cull.glsl"

// false: the droplet is outside the view frustum (draw nothing)
bool impostor_rect(vec4 d, out vec4 b, out float z_ndc) {
    vec3 c = (u_view * vec4(d.xyz, 1.0)).xyz;
    z_ndc = 0.0;
    b = vec4(0.0);
    if (outside_frustum(c, d.w, u_frustum.x, u_frustum.y, u_frustum.z, u_frustum.w)) return false;
    if (!sphere_ndc_bounds(c, d.w, u_proj[0][0], u_proj[1][1], b)) b = vec4(-1.0, -1.0, 1.0, 1.0);
#ifdef COVERAGE_ANALYTIC
    // every pixel whose square meets the disc gets a fragment: its centre lies within half a
    // pixel of the bounds (and a sub-pixel droplet covers at least one pixel centre)
    vec2 g = 0.55 * 2.0 / vec2(u_size);
    b += vec4(-g, g);
#endif
    b = clamp(b, -1.0, 1.0);
    float zq = min(c.z + d.w, -u_frustum.z);            // nearest view depth, not before near
    vec4 q = u_proj * vec4(0.0, 0.0, zq, 1.0);
    z_ndc = q.z / q.w;
    return true;
}
