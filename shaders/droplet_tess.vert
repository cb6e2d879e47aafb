// One patch vertex per droplet: centre and radius, and its index (for the cascade); with the
// per-droplet level of detail, the droplet shaded once (droplet_flat.glsl).
#include "camera.glsl"
#include "droplet_flat.glsl"
layout(location = 0) in vec4 in_droplet;   // xyz centre, w radius
layout(location = 1) in uint in_id;
out vec4 v_droplet;
flat out uint v_id;
#ifdef DROPLET_FLAT
out vec3 v_flat_color;
out vec3 v_flat_transmit;
#endif
#if defined(OCCLUDER_SHADOW) && !defined(DROPLET_FLAT)
out float v_sun_open;           // the occluders' shadow, traced once per droplet
#endif
void main() {
    v_droplet = in_droplet;
    v_id = in_id;
#ifdef DROPLET_FLAT
    droplet_flat(in_droplet.xyz, in_droplet.w, u_eye, v_flat_color, v_flat_transmit);
#endif
#if defined(OCCLUDER_SHADOW) && !defined(DROPLET_FLAT)
    occluder_shadow_at(in_droplet.xyz);
    v_sun_open = g_sun_open;
#endif
}
