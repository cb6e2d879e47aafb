// Where a droplet table (sun_table.glsl, env_table.glsl) is read: x the angle of the view
// from the table's axis over pi (texel centres), y the radius's bin (log-spaced; r: log(r_min),
// (bins - 1) / log(r_max / r_min), 0 for one bin; backends/gl/sun_table.radius_bins).
vec2 droplet_table_uv(float cos_axis, float R, vec2 r, int bins) {
    float k = clamp((log(R) - r.x) * r.y, 0.0, float(bins - 1));
    return vec2(acos(clamp(cos_axis, -1.0, 1.0)) / PI, (k + 0.5) / float(bins));
}
