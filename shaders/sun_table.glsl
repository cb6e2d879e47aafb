// Shading level of detail (shade_lod_px): for a droplet of a few pixels, the sunlight it
// sends toward the eye is read from a table of the full model's average over the droplet's
// projected disc (shaders/sun_table.comp), instead of solving each refracted sun path per
// fragment. By symmetry that average depends only on the angle between the view direction
// and the sun's, and on the radius (absorption): one row per radius bin, log-spaced.
// Also read by the light between droplets (interdroplet.glsl): a droplet met along a ray.
#if defined(SUN_TABLE) || (defined(INTERDROPLET) && defined(HAS_SUN)) || defined(NEIGHBOUR_SUN)
uniform sampler2D u_sun_table;   // x: angle / pi (texel centres), y: radius bin
uniform vec2 u_sun_table_r;      // log(r_min), (bins - 1) / log(r_max / r_min), 0 for 1 bin
uniform int u_sun_table_bins;

vec3 sun_table(vec3 C, float R, vec3 eye) {
    float c = clamp(dot(normalize(C - eye), u_sun_dir), -1.0, 1.0);
    float k = clamp((log(R) - u_sun_table_r.x) * u_sun_table_r.y, 0.0,
                    float(u_sun_table_bins - 1));
    return texture(u_sun_table, vec2(acos(c) / PI, (k + 0.5) / float(u_sun_table_bins))).rgb;
}
#endif
