// One droplet -> one quad over its impostor rectangle (impostor_bounds.glsl).
#include "impostor_bounds.glsl"
layout(points) in;
layout(triangle_strip, max_vertices = 4) out;
in vec4 v_droplet[];
flat in uint v_id[];
flat out vec4 f_droplet;
flat out uint f_id;
#ifdef DROPLET_FLAT
in vec3 v_flat_color[];
in vec3 v_flat_transmit[];
flat out vec3 f_flat_color;
flat out vec3 f_flat_transmit;
#endif
#if defined(OCCLUDER_SHADOW) && !defined(DROPLET_FLAT)
in float v_sun_open[];
flat out float f_sun_open;
#endif

void main() {
    vec4 b;
    float z_ndc;
    if (!impostor_rect(v_droplet[0], b, z_ndc)) return;
    vec2 corners[4] = vec2[](b.xy, vec2(b.z, b.y), vec2(b.x, b.w), b.zw);
    for (int i = 0; i < 4; ++i) {
        f_droplet = v_droplet[0];
        f_id = v_id[0];
#ifdef DROPLET_FLAT
        f_flat_color = v_flat_color[0];
        f_flat_transmit = v_flat_transmit[0];
#endif
#if defined(OCCLUDER_SHADOW) && !defined(DROPLET_FLAT)
        f_sun_open = v_sun_open[0];
#endif
        gl_Position = vec4(corners[i], z_ndc, 1.0);
        EmitVertex();
    }
    EndPrimitive();
}
