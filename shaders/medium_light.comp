// Bakes the light between droplets' fields (shaders/interdroplet.glsl) over the medium's grid:
// per cell centre, the cloud's light a droplet there passes on and the mean transmittance
// (medium_source), and the sun's transmittance. One thread per cell.
#include "droplet_shading.glsl"
layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;
layout(std430, binding = 0) writeonly buffer Light { vec4 light[]; };   // x fastest
layout(std430, binding = 1) writeonly buffer Sun { float sun[]; };
uniform float u_radius;          // the medium's median droplet radius

void main() {
    ivec3 q = ivec3(gl_GlobalInvocationID), n = textureSize(u_medium, 0);
    if (any(greaterThanEqual(q, n))) return;
    vec3 x = u_medium_lo + (vec3(q) + 0.5) * u_medium_h;
    int i = q.x + n.x * (q.y + n.y * q.z);
    light[i] = medium_source(x, u_radius);
#ifdef HAS_SUN
    sun[i] = exp(-optical_depth(x, 0.0, x, -u_sun_dir));
#else
    sun[i] = 1.0;
#endif
}
