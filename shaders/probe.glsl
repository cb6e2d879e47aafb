// local_env = probe: the opaque scene as a cube map from the droplets' centroid, six faces
// in a 3 x 2 atlas (backends/gl/probe.py), looked up parallax-corrected against a proxy
// sphere: the ray origin + t d is followed to the sphere |x - c| = radius, and the cube is
// read toward that point (radius 0: no proxy, read along d).
uniform sampler2D u_probe;
uniform vec3 u_probe_center;
uniform float u_probe_radius;
uniform int u_probe_n;
uniform vec3 u_probe_right[6];
uniform vec3 u_probe_up[6];
uniform vec3 u_probe_fwd[6];

vec3 probe_lookup(vec3 origin, vec3 d) {
    vec3 dir = d;
    if (u_probe_radius > 0.0) {
        vec3 oc = origin - u_probe_center;
        float b = dot(oc, d);
        float disc = b * b - (dot(oc, oc) - u_probe_radius * u_probe_radius);
        if (disc >= 0.0) {
            float t = -b + sqrt(disc);                     // the far root: leaving the sphere
            if (t > 0.0) dir = normalize(oc + t * d);
        }
    }
    vec3 a = abs(dir);
    int f = (a.x >= a.y && a.x >= a.z) ? (dir.x > 0.0 ? 0 : 1)
          : (a.y >= a.z) ? (dir.y > 0.0 ? 2 : 3) : (dir.z > 0.0 ? 4 : 5);
    float k = dot(dir, u_probe_fwd[f]);
    vec2 ndc = vec2(dot(dir, u_probe_right[f]), dot(dir, u_probe_up[f])) / k;
    float h = 0.5 / float(u_probe_n);                      // stay inside the tile
    vec2 uv = (vec2(f % 3, f / 3) + clamp(ndc * 0.5 + 0.5, h, 1.0 - h)) / vec2(3.0, 2.0);
    return textureLod(u_probe, uv, 0.0).rgb;
}
