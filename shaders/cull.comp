// Culling pass as a compute shader (cull_stage = compute): the test of the transform-feedback
// pass (shaders/cull_test.glsl) per droplet record, the kept ones appended to the output with
// an atomic counter (the indirect draw command's count, as there). Records are
// droplet_records' 5 words (centre, radius as float bits; index). The order of the kept
// records is the order threads reach the counter, not the input's.
#include "cull_test.glsl"
#define GROUP 256
layout(local_size_x = GROUP) in;
layout(std430, binding = 2) readonly buffer Src { uint src[]; };
layout(std430, binding = 3) writeonly buffer Dst { uint dst[]; };
uniform uint u_n;                  // records in the input buffer

void main() {
    uint i = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * GROUP
             + gl_LocalInvocationID.x;
    if (i >= u_n || (u_limit_by_input == 1 && i >= in_count)) return;
    uint o = 5u * i;
    vec4 d = vec4(uintBitsToFloat(src[o]), uintBitsToFloat(src[o + 1u]),
                  uintBitsToFloat(src[o + 2u]), uintBitsToFloat(src[o + 3u]));
    if (!cull_keep(d, src[o + 4u])) return;
    uint k = 5u * atomicAdd(out_count, 1u);
    for (uint j = 0u; j < 5u; ++j) dst[k + j] = src[o + j];
}
