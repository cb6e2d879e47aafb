// Level of detail (paper 2.1.1) and the front-cap mapping (2.1.2), with the corrections of
// docs/design.md: ceil not floor, 4 asin(sqrt(x/2)) for 2 acos(1 - x), d <= 0 handled.
#ifndef PI
#define PI 3.14159265358979
#endif

// Sector angle alpha0 for a droplet of radius R at effective distance d_eff, with
// px_scale = pixels per unit tangent (0.5 * max(sx * w, sy * h)) and allowed error dp px.
// x = 2 dp d / (R max(sx,sy) max(w,h)) of the paper; x >= 2 (tiny or far): any detail does.
float lod_alpha0(float R, float d_eff, float px_scale, float dp) {
    if (d_eff <= 0.0) return 0.0;             // at or behind the eye plane: full detail
    float x = dp * d_eff / (R * px_scale);
    // 4 asin(s) written as 4 atan(s, sqrt(1 - s^2)): GL implementations approximate asin
    // coarsely (llvmpipe: ~3e-4 relative, measured), atan well
    float h = min(0.5 * x, 1.0);
    return 4.0 * atan(sqrt(h), sqrt(1.0 - h));
}

// Quad tess level L for the paper's mapping: its widest rim sector is 2 atan(1/L), so
// L = ceil(1 / tan(alpha0 / 2)) keeps every rim chord within dp. Clamped to [1, max_level].
int lod_level(float alpha0, int max_level) {
    if (alpha0 >= 0.5 * PI) return 1;
    if (alpha0 <= 0.0) return max_level;
    float L = ceil(1.0 / tan(0.5 * alpha0) - 1e-4);   // tolerance for exact integers
    return int(clamp(L, 1.0, float(max_level)));
}

// Effective distance for the projected size: a sphere off the axis at angle theta projects
// stretched by 1/cos^2(theta) radially, so use d cos^2(theta) = z^2 / d (z = view depth).
float lod_distance(vec3 c_view) {
    float z = -c_view.z;
    return z <= 0.0 ? 0.0 : z * z / length(c_view);
}

// Point of the unit front cap for tess coordinate uv, with the cap rim at sin(theta_max):
// (u', v') = 2 uv - 1, r = max(|u'|, |v'|), direction (u', v')/|(u', v')| (0 at the centre,
// where the paper's formula is 0/0). Returns (x, y, z) with z toward the viewer.
vec3 cap_point(vec2 uv, float sin_max) {
    vec2 p = 2.0 * uv - 1.0;
    float r = max(abs(p.x), abs(p.y));
    float l = length(p);
    vec2 dir = l > 0.0 ? p / l : vec2(0.0);
    float s = r * sin_max;
    return vec3(s * dir, sqrt(max(1.0 - s * s, 0.0)));
}

// Sphere (view-space centre c, radius R) entirely outside the symmetric frustum with
// half-angle tangents tx, ty and near/far planes?
bool outside_frustum(vec3 c, float R, float tx, float ty, float near, float far) {
    float z = -c.z;
    if (z + R < near || z - R > far) return true;
    if ((c.x - tx * z) * inversesqrt(1.0 + tx * tx) > R) return true;
    if ((-c.x - tx * z) * inversesqrt(1.0 + tx * tx) > R) return true;
    if ((c.y - ty * z) * inversesqrt(1.0 + ty * ty) > R) return true;
    if ((-c.y - ty * z) * inversesqrt(1.0 + ty * ty) > R) return true;
    return false;
}
