// Shading level of detail (shade_lod_px): for a droplet of a few pixels, the sunlight it
// sends toward the eye is read from a table of the full model's average over the droplet's
// projected disc (shaders/sun_table.comp), instead of solving each refracted sun path per
// fragment. By symmetry that average depends only on the angle between the view direction
// and the sun's, and on the radius (absorption): one row per radius bin, log-spaced.
// Also read by the light between droplets (interdroplet.glsl): a droplet met along a ray.
#include "droplet_table.glsl"
#if defined(SUN_TABLE) || (defined(INTERDROPLET) && defined(HAS_SUN)) || defined(NEIGHBOUR_SUN)
uniform sampler2D u_sun_table;   // droplet_table.glsl's layout, axis: the sun's
uniform vec2 u_sun_table_r;
uniform int u_sun_table_bins;

vec3 sun_table(vec3 C, float R, vec3 eye) {
    return texture(u_sun_table, droplet_table_uv(dot(normalize(C - eye), u_sun_dir), R,
                                                 u_sun_table_r, u_sun_table_bins)).rgb;
}
#endif
