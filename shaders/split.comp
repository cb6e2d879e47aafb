// Split one kept-droplet count into several indirect draw commands of at most u_batch
// droplets each (see GLDropletBackend.patch_batch), on the GPU: no CPU round trip.
// Commands are 20 bytes apart: moderngl's render_indirect draws with that stride.
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Count { uint count; uint c1; uint c2; uint c3; };
layout(std430, binding = 1) writeonly buffer Cmds { uint cmds[]; };
uniform uint u_batch;
uniform uint u_commands;
void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= u_commands) return;
    uint first = i * u_batch;
    uint n = count > first ? min(u_batch, count - first) : 0u;
    cmds[5u * i] = n;
    cmds[5u * i + 1u] = 1u;
    cmds[5u * i + 2u] = first;
    cmds[5u * i + 3u] = 0u;
    cmds[5u * i + 4u] = 0u;
}
