// The view ray through a point of the render target (window coordinates, pixels).
#include "camera.glsl"
uniform mat4 u_inv_view_proj;

vec3 pixel_dir(vec2 xy, vec3 eye) {
    vec2 ndc = xy / vec2(u_size) * 2.0 - 1.0;
    vec4 far_p = u_inv_view_proj * vec4(ndc, 1.0, 1.0);
    return normalize(far_p.xyz / far_p.w - eye);
}
