// The environment table (shaders/env_table.comp): a droplet's disc average of its environment
// terms, per polar angle of the view direction (the environment depends on elevation only)
// and radius bin. Read by the per-droplet level of detail (droplet_flat.glsl) and by the
// light between droplets (interdroplet.glsl: what a droplet behind looks like).
#include "droplet_table.glsl"
#if defined(DROPLET_FLAT) || defined(INTERDROPLET)
uniform sampler2D u_env_table;     // rgb: colour (environment terms)
uniform sampler2D u_env_table_t;   // rgb: transmittance (composite = transmit)
uniform vec2 u_env_table_r;        // droplet_table.glsl's radius bins
uniform int u_env_table_bins;

// cos_axis: the cosine of the view's angle from the table's axis (+y: the environment's)
vec2 env_table_uv(float cos_axis, float R) {
    return droplet_table_uv(cos_axis, R, u_env_table_r, u_env_table_bins);
}

// A droplet of radius R seen along v: the colour it sends and its transmittance.
void env_table(vec3 v, float R, out vec3 color, out vec3 transmit) {
    vec2 uv = env_table_uv(v.y, R);
    color = texture(u_env_table, uv).rgb;
    transmit = texture(u_env_table_t, uv).rgb;
}
#endif
