// depth_order = abuffer: every droplet fragment goes into its pixel's list (Yang et al. 2010:
// an atomic node counter, an atomic exchange on the pixel's head), to be sorted and composed
// in abuffer_resolve.frag, instead of one depth-peeling pass per layer. With coverage =
// analytic each node carries an 8 x 8 mask of the pixel points its disc covers (Carpenter's
// A-buffer, 1984), so droplets that cover the same part of a pixel hide each other there
// rather than being composed as if their coverage were independent.
// A node: uvec4 (colour rgb, coverage area), uvec4 (depth, next node + 1, mask lo, mask hi)
// and, for transmit, uvec4 (transmittance rgb, 0). Bindings 4-6 are the A-buffer's alone.
#ifdef ABUFFER
#ifdef COMPOSITE_OPAQUE
#define ABUF_NODE 2
#else
#define ABUF_NODE 3
#endif
layout(std430, binding = 4) coherent buffer AbufHeads { uint abuf_head[]; };  // 0: empty
layout(std430, binding = 5) buffer AbufNodes { uvec4 abuf_node[]; };
// abuf_count: fragments counted; abuf_deep: nodes beyond ABUF_DEPTH, dropped by the resolve
layout(std430, binding = 6) coherent buffer AbufCount { uint abuf_count; uint abuf_deep; };
uniform int u_abuf_width;        // sample pixels per row
uniform uint u_abuf_capacity;    // nodes; the host grows it when a frame counts more

void abuffer_insert(ivec2 px, float z, float area, uvec2 mask, vec3 color, vec3 transmit) {
    uint n = atomicAdd(abuf_count, 1u);
    if (n >= u_abuf_capacity) return;            // counted: the host sees the overflow
    uint next = atomicExchange(abuf_head[px.y * u_abuf_width + px.x], n + 1u);
    abuf_node[ABUF_NODE * n] = floatBitsToUint(vec4(color, area));
    abuf_node[ABUF_NODE * n + 1u] = uvec4(floatBitsToUint(z), next, mask);
#ifndef COMPOSITE_OPAQUE
    abuf_node[ABUF_NODE * n + 2u] = uvec4(floatBitsToUint(transmit), 0u);
#endif
}
#endif
