// Opaque occluders are unlit emitters: their texture is their radiance.
in vec2 v_uv;
out vec4 o_color;
uniform sampler2D u_tex;
void main() { o_color = vec4(texture(u_tex, v_uv).rgb, 1.0); }
