// Final colour = droplets over the opaque scene, box-filtered from k x k samples per pixel;
// alpha = the fraction of samples any droplet covers.
in vec2 v_ndc;
out vec4 o_color;
uniform sampler2D u_acc_color, u_acc_transmit, u_opaque_color;
uniform int u_ss;
void main() {
    ivec2 base = ivec2(gl_FragCoord.xy) * u_ss;
    vec3 sum = vec3(0.0);
    float cov = 0.0;
    for (int j = 0; j < u_ss; ++j)
        for (int i = 0; i < u_ss; ++i) {
            ivec2 p = base + ivec2(i, j);
            vec4 t = texelFetch(u_acc_transmit, p, 0);
            sum += texelFetch(u_acc_color, p, 0).rgb + t.rgb * texelFetch(u_opaque_color, p, 0).rgb;
            cov += t.a;
        }
    o_color = vec4(sum, cov) / float(u_ss * u_ss);
}
