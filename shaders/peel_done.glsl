// Adaptive peeling (peel_epsilon): a pixel whose transmittance through the layers in front of
// it is below u_peel_tau takes no more layers — nothing behind can add more than epsilon of
// the scene's brightest radiance there. At layer k the accumulator holds layers 0..k-2 (layer
// k-1 is composed after layer k is drawn, the last one in the resolve), so the previous
// layer's transmittance is multiplied in here.
#include "layer.glsl"
#ifdef ADAPTIVE_PEEL
uniform sampler2D u_acc_transmit;
uniform sampler2D u_layer_color;
uniform sampler2D u_layer_transmit;
uniform int u_has_acc;
uniform float u_peel_tau;

bool peel_done(ivec2 px) {
    vec3 tau = u_has_acc != 0 ? texelFetch(u_acc_transmit, px, 0).rgb : vec3(1.0);
    tau *= layer_passes(u_layer_transmit, px, texelFetch(u_layer_color, px, 0).a);
    return max(tau.r, max(tau.g, tau.b)) < u_peel_tau;
}
#endif
