// One droplet -> one point sprite over its impostor rectangle (impostor_bounds.glsl), with no
// geometry shader: the square sprite is centred on the rectangle (clamped to the screen, so
// its centre is never clipped) and as wide as its longer side plus the driver's point-size
// granularity; the fragment shader discards what misses the sphere. Droplets whose sprite
// could exceed the driver's largest point are drawn as quads instead (gl_impostor.py).
#include "impostor_bounds.glsl"
#include "droplet_flat.glsl"
layout(location = 0) in vec4 in_droplet;   // xyz centre, w radius
layout(location = 1) in uint in_id;
flat out vec4 f_droplet;
flat out uint f_id;
#ifdef DROPLET_FLAT
flat out vec3 f_flat_color;     // the droplet shaded once (droplet_flat.glsl)
flat out vec3 f_flat_transmit;
#endif
#if defined(OCCLUDER_SHADOW) && !defined(DROPLET_FLAT)
flat out float f_sun_open;      // the occluders' shadow, traced once per droplet
#endif
#ifdef SUN_SPLATS_PASSED
flat out vec4 f_splat_w[SUN_ENTRIES];   // the sun's splats, set up once per droplet
flat out float f_splat_u[SUN_ENTRIES];
flat out vec3 f_splat_e1;
#endif
uniform float u_point_margin_px;

void main() {
    f_droplet = in_droplet;
    f_id = in_id;
    vec4 b;
    float z_ndc;
    gl_PointSize = 1.0;
    gl_Position = vec4(0.0, 0.0, 2.0, 1.0);             // outside the clip volume: dropped
    if (!impostor_rect(in_droplet, b, z_ndc)) return;
#if defined(OCCLUDER_SHADOW) && !defined(DROPLET_FLAT)
    occluder_shadow_at(in_droplet.xyz);
    f_sun_open = g_sun_open;
#endif
    vec2 side = 0.5 * (b.zw - b.xy) * vec2(u_size);
    gl_PointSize = max(side.x, side.y) + u_point_margin_px;
    gl_Position = vec4(0.5 * (b.xy + b.zw), z_ndc, 1.0);
#ifdef DROPLET_FLAT
    droplet_flat(in_droplet.xyz, in_droplet.w, u_eye, f_flat_color, f_flat_transmit);
#endif
#ifdef SUN_SPLATS_PASSED
    SunSplats sp = sun_splat_setup(in_droplet.xyz, in_droplet.w, u_eye);
    f_splat_w = sp.w;
    f_splat_u = sp.u;
    f_splat_e1 = sp.e1;
#endif
}
