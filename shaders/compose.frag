// Front-to-back compositing of one peel layer with RGB transmittance:
// C += tau * C_layer; tau *= tau_layer. A layer texel no droplet wrote (alpha 0) passes all.
// The transmittance's alpha accumulates droplet coverage (a fraction with coverage =
// analytic, where layer colours come premultiplied by it).
#include "layer.glsl"
in vec2 v_ndc;
layout(location = 0) out vec4 o_color;
layout(location = 1) out vec4 o_transmit;
uniform sampler2D u_acc_color, u_acc_transmit, u_layer_color, u_layer_transmit;
// FIRST (the first layer composed: nothing accumulated yet) is compiled in, not a uniform
// branch: llvmpipe pays for an untaken branch.
void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec3 c = vec3(0.0), tau = vec3(1.0);
    float covered = 0.0;
#ifndef FIRST
    c = texelFetch(u_acc_color, px, 0).rgb;
    vec4 t = texelFetch(u_acc_transmit, px, 0);
    tau = t.rgb;
    covered = t.a;
#endif
    vec4 lc = texelFetch(u_layer_color, px, 0);
    vec3 lt = layer_passes(u_layer_transmit, px, lc.a);
    o_color = vec4(c + tau * lc.rgb, 1.0);
    o_transmit = vec4(tau * lt, covered + lc.a - covered * lc.a);   // 1 - (1-a)(1-b)
}
