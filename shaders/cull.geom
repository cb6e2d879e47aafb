// Culling pass, captured with transform feedback (the rasterizer is discarded): a droplet
// is written out, in the input's attribute format, only if it can still show
// (shaders/cull_test.glsl says when).
#include "cull_test.glsl"
layout(points) in;
layout(points, max_vertices = 1) out;
in vec4 v_droplet[];
flat in uint v_id[];
out vec4 o_droplet;
flat out uint o_id;

void main() {
    if (u_limit_by_input == 1 && uint(gl_PrimitiveIDIn) >= in_count) return;
    if (!cull_keep(v_droplet[0], v_id[0])) return;
    atomicAdd(out_count, 1u);
    o_droplet = v_droplet[0];
    o_id = v_id[0];
    EmitVertex();
    EndPrimitive();
}
