// What a peel layer passes of what lies behind it at texel p (its colour's alpha a is the
// droplet coverage there): its transmittance, or everything where no droplet is. Opaque
// droplets (COMPOSITE_OPAQUE) pass only the uncovered part, 1 - a, so their layers write no
// transmittance target at all.
vec3 layer_passes(sampler2D transmit, ivec2 p, float a) {
#ifdef COMPOSITE_OPAQUE
    return vec3(1.0 - a);
#else
    return a > 0.0 ? texelFetch(transmit, p, 0).rgb : vec3(1.0);
#endif
}
