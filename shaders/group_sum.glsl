// The sum over a work group of 64 threads (local_size_x = 64) of one vec3 each, by a tree in
// shared memory; every thread gets it. barrier() sits in uniform control flow: every thread
// of the group calls this.
shared vec3 part[64];

vec3 group_sum(vec3 v, uint tid) {
    part[tid] = v;
    barrier();
    for (uint w = 32u; w > 0u; w >>= 1u) {
        if (tid < w) part[tid] += part[tid + w];
        barrier();
    }
    vec3 total = part[0];
    barrier();                                   // part is free again
    return total;
}
