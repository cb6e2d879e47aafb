// Tessellation control: cull patches outside the frustum, pick the quad level from the
// droplet's angular size (one level for inner and outer, so the grid is regular).
#include "camera.glsl"
#include "lod.glsl"
layout(vertices = 1) out;
in vec4 v_droplet[];
flat in uint v_id[];
patch out vec4 p_droplet;     // per-patch data: the droplet and its index
patch out uint p_id;
#ifdef DROPLET_FLAT
in vec3 v_flat_color[];
in vec3 v_flat_transmit[];
patch out vec3 p_flat_color;
patch out vec3 p_flat_transmit;
#endif
#if defined(OCCLUDER_SHADOW) && !defined(DROPLET_FLAT)
in float v_sun_open[];
patch out float p_sun_open;
#endif
uniform float u_px_scale;     // pixels per unit tangent in the output image
uniform float u_lod_px;       // allowed error, output pixels
uniform int u_fixed_level;    // > 0: this level for every droplet (no LOD)

void main() {
    vec4 d = v_droplet[0];
    p_droplet = d;
    p_id = v_id[0];
#ifdef DROPLET_FLAT
    p_flat_color = v_flat_color[0];
    p_flat_transmit = v_flat_transmit[0];
#endif
#if defined(OCCLUDER_SHADOW) && !defined(DROPLET_FLAT)
    p_sun_open = v_sun_open[0];
#endif
    vec3 cv = (u_view * vec4(d.xyz, 1.0)).xyz;
    int L;
    if (outside_frustum(cv, d.w, u_frustum.x, u_frustum.y, u_frustum.z, u_frustum.w)) {
        L = 0;                                   // discards the patch
    } else if (u_fixed_level > 0) {
        L = min(u_fixed_level, gl_MaxTessGenLevel);
    } else {
        L = lod_level(lod_alpha0(d.w, lod_distance(cv), u_px_scale, u_lod_px),
                      gl_MaxTessGenLevel);
    }
    float l = float(L);
    gl_TessLevelOuter[0] = l; gl_TessLevelOuter[1] = l;
    gl_TessLevelOuter[2] = l; gl_TessLevelOuter[3] = l;
    gl_TessLevelInner[0] = l; gl_TessLevelInner[1] = l;
}
