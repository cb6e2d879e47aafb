// The near intersection of the ray eye + t dir (dir unit) with a sphere, in float32 without
// cancellation: h^2 = R^2 - |oc_perp|^2 instead of b^2 - (|oc|^2 - R^2), and the near root
// as (|oc|^2 - R^2) / (b + h). Returns t, or -1 when the ray misses.
float ray_sphere_near(vec3 eye, vec3 dir, vec3 C, float R) {
    vec3 oc = C - eye;
    float b = dot(dir, oc);
    vec3 perp = oc - b * dir;
    float h2 = R * R - dot(perp, perp);
    if (h2 < 0.0 || b <= 0.0) return -1.0;
    float L = length(oc);
    return (L - R) * (L + R) / (b + sqrt(h2));
}
