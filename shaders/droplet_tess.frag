// Droplet fragments of one depth-peeling layer: keep the nearest surface behind the
// previous layer and in front of the opaque scene, shade it, write colour + transmittance.
#include "camera.glsl"
#include "droplet_shading.glsl"
#include "ray_sphere.glsl"
in vec3 f_pos;
flat in vec4 f_droplet;
flat in uint f_id;
layout(location = 0) out vec4 o_color;
layout(location = 1) out vec4 o_transmit;
layout(location = 2) out uint o_id;         // droplet index + 1 (0: none), for the cascade
uniform sampler2D u_opaque_depth;
#ifdef PEEL
uniform sampler2D u_prev_depth;
#endif

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    if (gl_FragCoord.z >= texelFetch(u_opaque_depth, px, 0).r) discard;
#ifdef PEEL
    if (gl_FragCoord.z <= texelFetch(u_prev_depth, px, 0).r) discard;
#endif
    vec3 P = f_pos;                 // the paper: the facet point, its normal interpolated
#ifdef SHADE_ON_SPHERE
    // the view ray's own hit on the sphere (facets only decide coverage)
    vec3 dir = normalize(f_pos - u_eye);
    float t = ray_sphere_near(u_eye, dir, f_droplet.xyz, f_droplet.w);
    if (t > 0.0) P = u_eye + t * dir;
#endif
    DropletShade s = shade_droplet(P, f_droplet.xyz, f_droplet.w, u_eye);
    o_color = vec4(s.color, 1.0);
    o_transmit = vec4(s.transmit, 1.0);
    o_id = f_id + 1u;
}
