// Ray-cast sphere: the pixel's ray meets the droplet in float32 without cancellation, the
// exact front point is shaded, and its depth written; depth_greater keeps early depth tests.
// A droplet shaded once (DROPLET_FLAT, raster coverage) keeps the sprite's depth, its
// nearest point: writing gl_FragDepth was a quarter of such a 10^6 frame on llvmpipe.
#include "camera.glsl"
#include "droplet_shading.glsl"
#include "ray_sphere.glsl"
#include "coverage.glsl"
#include "abuffer.glsl"
#if !defined(DROPLET_FLAT) || defined(COVERAGE_ANALYTIC)
#define EXACT_DEPTH
layout(depth_greater) out float gl_FragDepth;
#endif
flat in vec4 f_droplet;
flat in uint f_id;
#ifdef DROPLET_FLAT
flat in vec3 f_flat_color;      // the droplet shaded once (droplet_flat.glsl)
flat in vec3 f_flat_transmit;
#endif
#if defined(OCCLUDER_SHADOW) && !defined(DROPLET_FLAT)
flat in float f_sun_open;       // the occluders' shadow, traced once per droplet
#endif
#ifdef SUN_SPLATS_PASSED
flat in vec4 f_splat_w[SUN_ENTRIES];    // the sun's splats, set up by the sprite's vertex stage
flat in float f_splat_u[SUN_ENTRIES];
flat in vec3 f_splat_e1;
#endif
layout(location = 0) out vec4 o_color;
#ifndef COMPOSITE_OPAQUE
layout(location = 1) out vec4 o_transmit;   // (opaque droplets pass 1 - coverage: layer.glsl)
#endif
#ifdef WRITE_ID
layout(location = 2) out uint o_id;
#endif
#include "opaque.glsl"
#include "peel_done.glsl"
#ifdef PEEL
uniform sampler2D u_prev_depth;
#endif

void main() {
#if defined(OCCLUDER_SHADOW) && !defined(DROPLET_FLAT)
    g_sun_open = f_sun_open;
#endif
#ifdef SUN_SPLATS_PASSED
    g_sun_splats = SunSplats(f_splat_w, f_splat_u, f_splat_e1);
#endif
#if defined(PEEL) && defined(ADAPTIVE_PEEL)
    if (peel_done(ivec2(gl_FragCoord.xy))) discard;
#endif
    float R = f_droplet.w;
#ifdef COVERAGE_ANALYTIC
    Coverage cv = pixel_coverage(gl_FragCoord.xy, f_droplet.xyz, R, u_eye);
    if (cv.area <= 0.0) discard;
    vec3 P = coverage_point(cv.mid, gl_FragCoord.xy, f_droplet.xyz, R, u_eye);
#else
    vec3 dir = pixel_dir(gl_FragCoord.xy, u_eye);
    float t = ray_sphere_near(u_eye, dir, f_droplet.xyz, R);
    if (t < 0.0) discard;
    vec3 P = u_eye + t * dir;
#endif
#ifdef EXACT_DEPTH
    vec4 clip = u_proj * u_view * vec4(P, 1.0);
    float z = 0.5 * clip.z / clip.w + 0.5;
#else
    float z = gl_FragCoord.z;
#endif
    if (z < 0.0 || z > 1.0) discard;                   // beyond the near/far planes
    ivec2 px = ivec2(gl_FragCoord.xy);
    if (z >= texelFetch(u_opaque_depth, px, 0).r) discard;
#ifdef PEEL
    if (z <= texelFetch(u_prev_depth, px, 0).r) discard;
#endif
#ifdef EXACT_DEPTH
    gl_FragDepth = z;
#endif
#ifdef COVERAGE_ANALYTIC
#ifdef DROPLET_FLAT
    DropletShade s = DropletShade(f_flat_color, f_flat_transmit);
#else
    DropletShade s = shade_covered(cv, gl_FragCoord.xy, f_droplet.xyz, R, u_eye);
#endif
#ifdef ABUFFER
    abuffer_insert(px, z, cv.area, cv.mask, s.color, s.transmit);
    discard;             // the node is the output (stores made before a discard stay)
#endif
    // premultiplied: the uncovered part of the pixel passes what lies behind
    o_color = vec4(cv.area * s.color, cv.area);
#ifndef COMPOSITE_OPAQUE
    o_transmit = vec4(1.0 - cv.area + cv.area * s.transmit, cv.area);
#endif
#else
#ifdef DROPLET_FLAT
    DropletShade s = DropletShade(f_flat_color, f_flat_transmit);
#else
    DropletShade s = shade_droplet(P, f_droplet.xyz, R, u_eye);
#endif
#ifdef ABUFFER
    abuffer_insert(px, z, 1.0, uvec2(~0u), s.color, s.transmit);
    discard;
#endif
    o_color = vec4(s.color, 1.0);
#ifndef COMPOSITE_OPAQUE
    o_transmit = vec4(s.transmit, 1.0);
#endif
#endif
#ifdef WRITE_ID
    o_id = f_id + 1u;
#endif
}
