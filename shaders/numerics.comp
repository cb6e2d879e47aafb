// Evaluates one shading-library function on arrays of inputs (harness/numerics.py), from
// the very sources the renderers include. FUNC selects it; 4 inputs and 8 outputs a case.
#include "entry_solver.glsl"
#include "lod.glsl"
#include "optics.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer In { vec4 inputs[]; };
layout(std430, binding = 1) writeonly buffer Out { float outputs[]; };
uniform uint u_count;

void put(uint i, float a, float b, float c, float d, float e, float f, float g, float h) {
    outputs[8u * i] = a; outputs[8u * i + 1u] = b; outputs[8u * i + 2u] = c;
    outputs[8u * i + 3u] = d; outputs[8u * i + 4u] = e; outputs[8u * i + 5u] = f;
    outputs[8u * i + 6u] = g; outputs[8u * i + 7u] = h;
}

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= u_count) return;
    vec4 x = inputs[i];
#if FUNC == 0
    // entry paths: (n, psi) -> count, t1..t3 (= sin(alpha)/n), side1..3, iterations
    EntryPaths p = entry_paths(x.x, x.y);
    float t[3], s[3];
    for (int k = 0; k < 3; ++k) {
        t[k] = k < p.count ? sin(p.alpha[k]) / x.x : -1.0;
        s[k] = k < p.count ? p.side[k] : 0.0;
    }
    put(i, float(p.count), t[0], t[1], t[2], s[0], s[1], s[2], float(p.iterations));
#elif FUNC == 1
    // level of detail: (R, d_eff, px_scale, dp) -> alpha0, level, d from a view centre
    float a0 = lod_alpha0(x.x, x.y, x.z, x.w);
    put(i, a0, float(lod_level(a0, gl_MaxTessGenLevel)), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
#elif FUNC == 2
    // front-cap mapping: (u, v, sin_max) -> point
    vec3 q = cap_point(x.xy, x.z);
    put(i, q.x, q.y, q.z, length(q), 0.0, 0.0, 0.0, 0.0);
#elif FUNC == 3
    // Fresnel: (cos outside, eta) -> T, R
    put(i, fresnel_T(x.x, x.y), fresnel_R(x.x, x.y), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
#elif FUNC == 4
    // lod distance: view centre -> z^2 / d
    put(i, lod_distance(x.xyz), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
#endif
}
