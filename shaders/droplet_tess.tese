// Tessellation evaluation: the front cap of the droplet (paper 2.1.2). ORIENT_PAPER: the
// hemisphere faces along the camera's view z, as in the paper; otherwise it faces the eye
// and spans exactly the visible cap (rim at cos(theta) = R/d, the true silhouette).
#include "camera.glsl"
#include "lod.glsl"
#include "optics.glsl"
layout(quads, equal_spacing, ccw) in;
patch in vec4 p_droplet;
patch in uint p_id;
out vec3 f_pos;
#ifdef COVERAGE_ANALYTIC
uniform float u_target_px_scale;   // render-target pixels per unit tangent
#endif
flat out vec4 f_droplet;
flat out uint f_id;
#ifdef DROPLET_FLAT
patch in vec3 p_flat_color;
patch in vec3 p_flat_transmit;
flat out vec3 f_flat_color;
flat out vec3 f_flat_transmit;
#endif
#if defined(OCCLUDER_SHADOW) && !defined(DROPLET_FLAT)
patch in float p_sun_open;
flat out float f_sun_open;
#endif

void main() {
    vec4 d = p_droplet;
    vec3 z, x, y;
    float sin_max;
#ifdef ORIENT_PAPER
    z = u_cam_back; x = u_cam_right; y = u_cam_up;
    sin_max = 1.0;
#else
    vec3 to_eye = u_eye - d.xyz;
    float dist = length(to_eye);
    z = to_eye / dist;
    basis_around(z, x, y);
    float k = min(d.w / dist, 1.0);
    sin_max = sqrt(max(1.0 - k * k, 0.0));
#endif
    vec3 p = cap_point(gl_TessCoord.xy, sin_max);
#ifdef COVERAGE_ANALYTIC
    // the cap is only the footprint here (coverage and shading come from the sphere itself):
    // grown so it holds the disc widened by a pixel's half-diagonal, at the level's polygon
    float de = lod_distance((u_view * vec4(d.xyz, 1.0)).xyz);
    if (de > 0.0) {
        float r_px = d.w * u_target_px_scale / de;
        p.xy *= (r_px + 0.75) / (r_px * cos(0.25 * PI / gl_TessLevelOuter[0]));
    }
#endif
    vec3 world = d.xyz + d.w * (p.x * x + p.y * y + p.z * z);
    f_pos = world;
    f_droplet = d;
    f_id = p_id;
#ifdef DROPLET_FLAT
    f_flat_color = p_flat_color;
    f_flat_transmit = p_flat_transmit;
#endif
#if defined(OCCLUDER_SHADOW) && !defined(DROPLET_FLAT)
    f_sun_open = p_sun_open;
#endif
    gl_Position = u_proj * u_view * vec4(world, 1.0);
}
