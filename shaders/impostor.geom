// One droplet -> one quad over the exact screen bounds of its projected sphere (tangent
// planes; a close off-axis droplet projects to an ellipse inside them), placed at the
// sphere's least depth so the fragment's true depth is never smaller (conservative depth).
#include "camera.glsl"
#include "cull.glsl"
layout(points) in;
layout(triangle_strip, max_vertices = 4) out;
in vec4 v_droplet[];
flat in uint v_id[];
flat out vec4 f_droplet;
flat out uint f_id;
uniform vec4 u_frustum;
#ifdef COVERAGE_ANALYTIC
uniform ivec2 u_size;
#endif

void main() {
    vec4 d = v_droplet[0];
    vec3 c = (u_view * vec4(d.xyz, 1.0)).xyz;
    if (outside_frustum(c, d.w, u_frustum.x, u_frustum.y, u_frustum.z, u_frustum.w)) return;
    vec4 b;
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
    float z_ndc = q.z / q.w;
    vec2 corners[4] = vec2[](b.xy, vec2(b.z, b.y), vec2(b.x, b.w), b.zw);
    for (int i = 0; i < 4; ++i) {
        f_droplet = d;
        f_id = v_id[0];
        gl_Position = vec4(corners[i], z_ndc, 1.0);
        EmitVertex();
    }
    EndPrimitive();
}
