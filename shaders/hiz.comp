// One level of the max-depth pyramid: each texel is the max of the 2x2 (3 at odd edges)
// texels under it in the level below; level 0 copies the depth texture.
layout(local_size_x = 8, local_size_y = 8) in;
layout(r32f, binding = 0) uniform readonly image2D u_src;
layout(r32f, binding = 1) uniform writeonly image2D u_dst;
uniform sampler2D u_depth;
uniform int u_from_depth;
void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    ivec2 ds = imageSize(u_dst);
    if (p.x >= ds.x || p.y >= ds.y) return;
    if (u_from_depth == 1) { imageStore(u_dst, p, vec4(texelFetch(u_depth, p, 0).r)); return; }
    ivec2 ss = imageSize(u_src);
    ivec2 q = 2 * p;
    // odd source sizes: the last texel of a level also covers the leftover row/column
    ivec2 e = ivec2(p.x == ds.x - 1 && (ss.x & 1) == 1 ? 2 : 1,
                    p.y == ds.y - 1 && (ss.y & 1) == 1 ? 2 : 1);
    float m = 0.0;
    for (int y = 0; y <= e.y; ++y)
        for (int x = 0; x <= e.x; ++x)
            m = max(m, imageLoad(u_src, min(q + ivec2(x, y), ss - 1)).r);
    imageStore(u_dst, p, vec4(m));
}
