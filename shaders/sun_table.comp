// Bakes shaders/sun_table.glsl's table with the renderers' own shading library: texel (j, k)
// is the average, over the projected disc of a droplet of radius r_k seen at angle theta_j
// from the sun's direction, of the light shade_droplet sends toward the eye from the sun
// (compiled without environment or local scene, so only the sun terms remain). One work
// group per texel; its threads share the samples: a low-discrepancy set over the disc and over
// the texel's angular width (the table is read with linear filtering between texel centres).
#include "droplet_shading.glsl"
layout(local_size_x = 64) in;
layout(rgba32f, binding = 0) writeonly uniform image2D u_out;
uniform int u_angles;
uniform int u_samples;
uniform vec2 u_r_range;          // log(r_min), log(r_max)
uniform int u_bins;
shared vec3 partial[64];

void main() {
    int j = int(gl_WorkGroupID.x), k = int(gl_WorkGroupID.y);
    uint tid = gl_LocalInvocationID.x;
    float R = exp(u_bins > 1 ? mix(u_r_range.x, u_r_range.y, float(k) / float(u_bins - 1))
                             : u_r_range.x);
    vec3 L = u_sun_dir;
    vec3 e = normalize(cross(L, abs(L.y) < 0.9 ? vec3(0, 1, 0) : vec3(1, 0, 0)));
    vec3 sum = vec3(0.0);
    for (int s = int(tid); s < u_samples; s += 64) {
        // R3 sequence (Roberts) in 32-bit fixed point, exact for any sample count: disc
        // radius^2, disc angle, angle inside the texel
        uvec3 f = uint(s + 1) * uvec3(3518319155u, 2882110345u, 2360945575u) + 2147483648u;
        vec3 q = vec3(f) * (1.0 / 4294967296.0);
        float theta = PI * (float(j) + q.z) / float(u_angles);
        vec3 v = cos(theta) * L + sin(theta) * e;             // view direction
        vec3 e1 = normalize(cross(v, abs(v.y) < 0.9 ? vec3(0, 1, 0) : vec3(1, 0, 0)));
        vec3 e2 = cross(v, e1);
        float rho = sqrt(q.x), phi = 2.0 * PI * q.y;
        vec2 xy = rho * vec2(cos(phi), sin(phi));
        vec3 P = R * (xy.x * e1 + xy.y * e2 - sqrt(max(1.0 - rho * rho, 0.0)) * v);
        sum += shade_droplet(P, vec3(0.0), R, P - v).color;   // eye on the ray: exactly v
    }
    partial[tid] = sum;
    barrier();
    for (uint w = 32u; w > 0u; w >>= 1u) {
        if (tid < w) partial[tid] += partial[tid + w];
        barrier();
    }
    if (tid == 0u) imageStore(u_out, ivec2(j, k), vec4(partial[0] / float(u_samples), 1.0));
}
