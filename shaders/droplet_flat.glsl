// Shading level of detail, per droplet (shade_lod_env = table): a droplet of a few pixels is
// shaded once, in the vertex stage, by its sun table (sun_table.glsl) and the environment's
// share from a table of the full model's average over its projected disc
// (shaders/env_table.comp). The environment (scenes/environment.py) depends on elevation
// only, so that average depends on the view direction's polar angle (x) and on the radius
// (y, log-spaced bins, when the droplets absorb). With the local scene (local_env = screen,
// probe, trace), what it adds over the environment is integrated on a few points of the disc
// (FLAT_LOCAL, below); the light between droplets mixes in what droplets met send
// (medium_flat). The fragment stage then only decides coverage and depth. Included by the
// vertex stages (the fragment stage reads the result as flat inputs).
#include "droplet_shading.glsl"
#ifdef DROPLET_FLAT
#ifdef INTERDROPLET
// The light between droplets per droplet: the fraction of its rays that meet other droplets,
// 1 - T (T the mean transmittance along the view direction and four directions 35 degrees
// around it, where most of the light an opaque droplet refracts comes from), sees droplets
// everywhere: the medium's tables (backends/gl/env_table.py) hold the disc average of such a
// droplet, lit by their environment terms and by their sun.
uniform sampler2D u_medium_table;       // rgb: droplets met, their environment terms
#ifdef HAS_SUN
uniform sampler2D u_medium_table_sun;   // rgb: droplets met, their sun (unshadowed); its
                                        // axis is the sun's (symmetric about it)
#endif

float medium_transmittance(vec3 C, float R, vec3 v) {
    vec3 e1, e2;
    basis_around(v, e1, e2);
    const float c = 0.8191520443, s = 0.5735764364;        // cos, sin 35 degrees
    float T = exp(-optical_depth(C, R, C, v));
    T += exp(-optical_depth(C, R, C, c * v + s * e1));
    T += exp(-optical_depth(C, R, C, c * v - s * e1));
    T += exp(-optical_depth(C, R, C, c * v + s * e2));
    T += exp(-optical_depth(C, R, C, c * v - s * e2));
    return 0.2 * T;
}

vec3 medium_flat(vec3 C, float R, vec3 v, vec3 scene_color) {
    vec3 met = mix(g_medium_S, texture(u_medium_table, env_table_uv(v.y, R)).rgb, g_medium_T);
    vec3 col = mix(met, scene_color, medium_transmittance(C, R, v));
#ifdef HAS_SUN
    // the sun the droplets met send peaks toward the sun (their forward-refracted light):
    // those rays meet droplets as often as the sun's do, 1 - the sun shadow
    col += (1.0 - g_sun_shadow) * g_sun_shadow * SUN_OPEN *
           texture(u_medium_table_sun, env_table_uv(dot(v, u_sun_dir), R)).rgb;
#endif
    return col;
}
#endif
// The droplet at C (radius R) seen from eye: the colour it sends and, for the transmit
// composite, its transmittance, both averaged over its disc.
void droplet_flat(vec3 C, float R, vec3 eye, out vec3 color, out vec3 transmit) {
    env_table(normalize(C - eye), R, color, transmit);
#ifdef INTERDROPLET
    medium_at(C);
#endif
#ifdef OCCLUDER_SHADOW
    occluder_shadow_at(C);
#endif
#ifdef FLAT_LOCAL
    // the local scene's difference from the environment (a control variate: the table has
    // the environment's exact average, so where the local scene is the environment the
    // droplet is the table's), on 6 rings (Gauss for the weight 2 mu dmu) x 8 angles: the
    // difference jumps where refracted rays leave a wall: in front of one, 2 x 4 points were
    // 14 % off a 256-point rule, 6 x 8 within 1.5 % (tests/test_shading_lod.py)
    vec3 v = normalize(C - eye);
    vec3 e1, e2;
    basis_around(v, e1, e2);
    vec3 diff = vec3(0.0);
    for (int i = 0; i < 6; ++i)
        for (int j = 0; j < 8; ++j) {
            float phi = 0.2500000000 * PI * (float(j) + 0.5 * float(i & 1));
            vec3 P = C + R * (sqrt(1.0 - DISC_MU[i] * DISC_MU[i]) * (cos(phi) * e1 + sin(phi) * e2)
                              - DISC_MU[i] * v);
            g_env_only = false;
            vec3 local = shade_droplet(P, C, R, eye).color;
            g_env_only = true;
            diff += 0.1250000000 * DISC_W[i] * (local - shade_droplet(P, C, R, eye).color);
        }
    g_env_only = false;
    color = max(color + diff, vec3(0.0));
#endif
#ifdef INTERDROPLET
    color = medium_flat(C, R, normalize(C - eye), color);
#endif
#ifdef SUN_TABLE
    color += SUN_SHADOW * sun_table(C, R, eye);
#endif
}
#endif
