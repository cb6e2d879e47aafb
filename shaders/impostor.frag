// Ray-cast sphere: the pixel's ray meets the droplet in float32 without cancellation, the
// exact front point is shaded, and its depth written; depth_greater keeps early depth tests.
#include "camera.glsl"
#include "droplet_shading.glsl"
#include "ray_sphere.glsl"
layout(depth_greater) out float gl_FragDepth;
flat in vec4 f_droplet;
flat in uint f_id;
layout(location = 0) out vec4 o_color;
layout(location = 1) out vec4 o_transmit;
layout(location = 2) out uint o_id;
uniform sampler2D u_opaque_depth;
#ifdef PEEL
uniform sampler2D u_prev_depth;
#endif
uniform mat4 u_inv_view_proj;
uniform ivec2 u_size;

void main() {
    vec2 ndc = gl_FragCoord.xy / vec2(u_size) * 2.0 - 1.0;
    vec4 far_p = u_inv_view_proj * vec4(ndc, 1.0, 1.0);
    vec3 dir = normalize(far_p.xyz / far_p.w - u_eye);
    float R = f_droplet.w;
    float t = ray_sphere_near(u_eye, dir, f_droplet.xyz, R);
    if (t < 0.0) discard;
    vec3 P = u_eye + t * dir;
    vec4 clip = u_proj * u_view * vec4(P, 1.0);
    float z = 0.5 * clip.z / clip.w + 0.5;
    if (z < 0.0 || z > 1.0) discard;                   // beyond the near/far planes
    ivec2 px = ivec2(gl_FragCoord.xy);
    if (z >= texelFetch(u_opaque_depth, px, 0).r) discard;
#ifdef PEEL
    if (z <= texelFetch(u_prev_depth, px, 0).r) discard;
#endif
    gl_FragDepth = z;
    DropletShade s = shade_droplet(P, f_droplet.xyz, R, u_eye);
    o_color = vec4(s.color, 1.0);
    o_transmit = vec4(s.transmit, 1.0);
    o_id = f_id + 1u;
}
