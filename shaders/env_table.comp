// Bakes shaders/droplet_flat.glsl's table with the renderers' own shading library: texel
// (j, k) is the average, over the projected disc of a droplet of radius r_k seen along a
// direction at polar angle theta_j from +y (texel centre), of what shade_droplet returns
// when compiled without the sun and the local scene (the environment's reflection and, for
// the opaque composite, its refraction through the droplet) and of the transmittance.
// The integrand is smooth (the environment seen through a sphere) except where Fresnel
// reflection climbs to 1 at the rim, so the rings are equally spaced in mu = cos(incidence)
// = sqrt(1 - rho^2), weighted by the area element mu dmu: the rim is resolved. A midpoint
// rule of RINGS x SECTORS points; one work group of 64 threads per texel.
#include "droplet_shading.glsl"
#include "group_sum.glsl"
#ifndef RINGS
#define RINGS 32
#endif
#ifndef SECTORS
#define SECTORS 32
#endif
layout(local_size_x = 64) in;
layout(rgba32f, binding = 0) writeonly uniform image2D u_out;
layout(rgba32f, binding = 1) writeonly uniform image2D u_out_t;
uniform ivec2 u_texels;          // polar angles, radius bins
uniform vec2 u_r_range;          // log(r_min), log(r_max)

void main() {
    ivec2 id = ivec2(gl_WorkGroupID.xy);
    int tid = int(gl_LocalInvocationID.x);
    int bins = u_texels.y;
    float R = exp(bins > 1 ? mix(u_r_range.x, u_r_range.y, float(id.y) / float(bins - 1))
                           : u_r_range.x);
    float pol = PI * (float(id.x) + 0.5) / float(u_texels.x);
    vec3 V = vec3(sin(pol), cos(pol), 0.0);      // view direction (any azimuth: the same)
    vec3 E1, E2;
    basis_around(V, E1, E2);
    vec3 s = vec3(0.0), st = vec3(0.0);
    for (int c = tid; c < RINGS * SECTORS; c += 64) {
        float mu = (float(c % RINGS) + 0.5) / float(RINGS);
        float rho = sqrt(1.0 - mu * mu);
        float phi = 2.0 * PI * (float(c / RINGS) + 0.5) / float(SECTORS);
        vec3 P = R * (rho * (cos(phi) * E1 + sin(phi) * E2) - mu * V);
        DropletShade d = shade_droplet(P, vec3(0.0), R, P - V);   // eye on the ray: exactly V
        s += mu * d.color;                       // d(rho^2) = 2 mu dmu
        st += mu * d.transmit;
    }
    vec3 total = group_sum(s, uint(tid)), total_t = group_sum(st, uint(tid));
    if (tid == 0) {
        float n = 0.5 * float(RINGS * SECTORS);   // sum of the weights mu
        imageStore(u_out, id, vec4(total / n, 1.0));
        imageStore(u_out_t, id, vec4(total_t / n, 1.0));
    }
}
