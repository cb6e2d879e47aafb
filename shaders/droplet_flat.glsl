// Shading level of detail, per droplet (shade_lod_env = table): a droplet of a few pixels is
// shaded once, in the vertex stage, by its sun table (sun_table.glsl) and the environment's
// share from a table of the full model's average over its projected disc
// (shaders/env_table.comp). The environment (scenes/environment.py) depends on elevation
// only, so that average depends on the view direction's polar angle (x) and on the radius
// (y, log-spaced bins, when the droplets absorb). The fragment stage then only decides
// coverage and depth. Included by the vertex stages (the fragment stage reads the result
// as flat inputs).
#ifdef SUN_TABLE
uniform vec3 u_sun_dir;            // (in the fragment stage droplet_shading.glsl declares it)
#endif
#include "sun_table.glsl"
#ifdef DROPLET_FLAT
#ifndef PI
#define PI 3.14159265358979
#endif
uniform sampler2D u_env_table;     // rgb: colour (environment terms)
uniform sampler2D u_env_table_t;   // rgb: transmittance (composite = transmit)
uniform vec2 u_env_table_r;        // log(r_min), (bins - 1) / log(r_max / r_min), 0 for 1 bin
uniform int u_env_table_bins;

vec2 env_table_coord(vec3 v, float R) {
    float k = clamp((log(R) - u_env_table_r.x) * u_env_table_r.y, 0.0,
                    float(u_env_table_bins - 1));
    return vec2(acos(clamp(v.y, -1.0, 1.0)) / PI, (k + 0.5) / float(u_env_table_bins));
}

// The droplet at C (radius R) seen from eye: the colour it sends and, for the transmit
// composite, its transmittance, both averaged over its disc.
void droplet_flat(vec3 C, float R, vec3 eye, out vec3 color, out vec3 transmit) {
    vec2 uv = env_table_coord(normalize(C - eye), R);
    color = texture(u_env_table, uv).rgb;
    transmit = texture(u_env_table_t, uv).rgb;
#ifdef SUN_TABLE
    color += sun_table(C, R, eye);
#endif
}
#endif
