// depth_order = abuffer: each sample pixel's list (abuffer.glsl) taken in depth order, its
// nearest ABUF_DEPTH nodes composed front to back over the opaque scene, box-filtered from k x k
// samples per pixel as resolve.frag does; the pixel's head is cleared for the next frame.
//   opaque droplets: a node shows the part of its coverage no nearer node's mask covers,
//     f = area * |mask & open| / |mask| (a disc too small to hold a mask point: area times
//     the open share), and hides its mask's points from the nodes behind;
//   transmit: C += tau * area * colour, tau *= 1 - area + area * T, as the peel layers compose.
#define ABUFFER
#include "abuffer.glsl"
in vec2 v_ndc;
layout(location = 0) out vec4 o_color;
layout(location = 1) out float o_coverage;
uniform sampler2D u_opaque_color;
uniform int u_out_rows;
#ifndef SS
#define SS 1
#endif
// the nearest nodes a pixel composes (a longer list's farther ones are left out); the host
// sets it (abuffer.DEPTH)
#ifndef ABUF_DEPTH
#define ABUF_DEPTH 32
#endif

void main() {
    ivec2 out_px = ivec2(gl_FragCoord.xy);
    ivec2 base = ivec2(out_px.x, u_out_rows - 1 - out_px.y) * SS;
    vec3 sum = vec3(0.0);
    float cov = 0.0;
    for (int j = 0; j < SS; ++j)
        for (int i = 0; i < SS; ++i) {
            ivec2 p = base + ivec2(i, j);
            uint head = p.y * u_abuf_width + p.x;
            uint at = abuf_head[head];
            if (at != 0u) abuf_head[head] = 0u;
            vec3 c = vec3(0.0);
            float covered = 0.0;
#ifdef COMPOSITE_OPAQUE
            uvec2 open = uvec2(~0u);
#else
            vec3 tau = vec3(1.0);
#endif
            // the list walked once per node taken, for the nearest after the last taken
            // (ties by node): no local arrays, which a SIMD rasteriser indexes slowly
            float z_last = -1.0;
            uint last = 0u;
            int length = 0;                      // the list's, counted on the first walk
            int taken = 0;
            for (int k = 0; k < ABUF_DEPTH && (k == 0 || k < length); ++k) {
                uint best = 0u;
                float z_best = 2.0;
                for (uint a = at; a != 0u; ) {
                    uvec4 b = abuf_node[ABUF_NODE * (a - 1u) + 1u];
                    float z = uintBitsToFloat(b.x);
                    if ((z > z_last || (z == z_last && a > last))
                        && (z < z_best || (z == z_best && a < best))) { z_best = z; best = a; }
                    a = b.y;
                    if (k == 0) ++length;
                }
                if (best == 0u) break;
                z_last = z_best;
                last = best;
                uint node = ABUF_NODE * (best - 1u);
                vec4 col = uintBitsToFloat(abuf_node[node]);
#ifdef COMPOSITE_OPAQUE
                uvec2 mask = abuf_node[node + 1u].zw;
                int bits = bitCount(mask.x) + bitCount(mask.y);
                int seen = bitCount(mask.x & open.x) + bitCount(mask.y & open.y);
                float share = bits > 0 ? float(seen) / float(bits)
                                       : float(bitCount(open.x) + bitCount(open.y)) / 64.0;
                float f = min(col.a * share, 1.0 - covered);
                c += f * col.rgb;
                covered += f;
                open &= ~mask;
                ++taken;
                // every mask point covered: a node behind shows nothing (share 0)
                if (open == uvec2(0u) || covered >= 1.0) break;
#else
                vec3 t = uintBitsToFloat(abuf_node[node + 2u].xyz);
                c += tau * col.a * col.rgb;
                tau *= 1.0 - col.a + col.a * t;
                covered += col.a - covered * col.a;
                ++taken;
#endif
            }
            // nodes left out while the pixel could still show them
            if (taken == ABUF_DEPTH && length > ABUF_DEPTH)
                atomicAdd(abuf_deep, uint(length - ABUF_DEPTH));
#ifdef COMPOSITE_OPAQUE
            sum += c + (1.0 - covered) * texelFetch(u_opaque_color, p, 0).rgb;
#else
            sum += c + tau * texelFetch(u_opaque_color, p, 0).rgb;
#endif
            cov += covered;
        }
    o_color = vec4(sum, cov) / float(SS * SS);
    o_coverage = o_color.a;
}
