// Background: the environment seen along each pixel's view ray.
in vec2 v_ndc;
out vec4 o_color;
uniform mat4 u_inv_view_proj;
uniform vec3 u_eye;
#ifdef HAS_ENV
uniform samplerCube u_env;
#endif
void main() {
#ifdef HAS_ENV
    vec4 p = u_inv_view_proj * vec4(v_ndc, 1.0, 1.0);
    vec3 d = normalize(p.xyz / p.w - u_eye);
    o_color = vec4(texture(u_env, d).rgb, 1.0);
#else
    o_color = vec4(0.0, 0.0, 0.0, 1.0);
#endif
}
