// Final colour = droplets over the opaque scene, box-filtered from k x k samples per pixel;
// alpha = the fraction of samples any droplet covers. The last peel layer is composed here
// (as compose.frag would: C + tau C_layer, tau tau_layer), saving a full-screen pass; with
// one layer (no HAS_ACC) there is no compose pass at all. Rows are written top row first
// (output row y holds image row H - 1 - y), so the read-back needs no flip on the CPU.
#include "layer.glsl"
in vec2 v_ndc;
layout(location = 0) out vec4 o_color;
layout(location = 1) out float o_coverage;       // alpha again, for a read-back of its own
uniform sampler2D u_acc_color, u_acc_transmit, u_layer_color, u_layer_transmit, u_opaque_color;
uniform int u_out_rows;
#ifndef SS
#define SS 1
#endif
// SS (k) and HAS_ACC are compiled in: llvmpipe pays for an untaken branch and a loop with a
// uniform bound (28 ms of this pass at 1280 x 720 when they were uniforms)
void main() {
    ivec2 out_px = ivec2(gl_FragCoord.xy);
    ivec2 base = ivec2(out_px.x, u_out_rows - 1 - out_px.y) * SS;
    vec3 sum = vec3(0.0);
    float cov = 0.0;
    for (int j = 0; j < SS; ++j)
        for (int i = 0; i < SS; ++i) {
            ivec2 p = base + ivec2(i, j);
            vec3 c = vec3(0.0), tau = vec3(1.0);
            float covered = 0.0;
#ifdef HAS_ACC
            c = texelFetch(u_acc_color, p, 0).rgb;
            vec4 t = texelFetch(u_acc_transmit, p, 0);
            tau = t.rgb;
            covered = t.a;
#endif
            vec4 lc = texelFetch(u_layer_color, p, 0);
            vec3 lt = layer_passes(u_layer_transmit, p, lc.a);
            c += tau * lc.rgb;
            tau *= lt;
            sum += c + tau * texelFetch(u_opaque_color, p, 0).rgb;
            cov += covered + lc.a - covered * lc.a;
        }
    o_color = vec4(sum, cov) / float(SS * SS);
    o_coverage = o_color.a;
}
