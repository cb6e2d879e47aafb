// Analytic pixel coverage of a sphere's projection (coverage = analytic).
//
// In the plane perpendicular to the silhouette cone's axis a (gnomonic coordinates
// q = (dir - a (dir.a)) / (dir.a)), the silhouette is exactly the circle |q| = tan(rho),
// sin(rho) = R / |C - eye|. Over one pixel the map from pixel offsets u in [-1/2, 1/2]^2 to q
// is affine to 1e-7 (q(u) = q0 + J u, J from the neighbouring pixels' rays), so the covered
// part of the pixel is the pixel square inside the ellipse |q0 + J u| < tan(rho):
//     area = integral over x of |[y_lo(x), y_hi(x)] intersected with [-1/2, 1/2]| dx,
// integrated by Gauss-Legendre in theta, x = xm + xw sin(theta) (the chord is then smooth,
// xw cos(theta) times a constant, up to the kinks where it meets the pixel's edges).
// Also returned: the covered part's centroid (mid), where the droplet is shaded.
#include "pixel_ray.glsl"
#include "ray_sphere.glsl"

struct Coverage { float area; vec2 mid; };   // mid: the centroid's offset from the pixel centre

const int COVERAGE_NODES = 8;
const float GL_X[8] = float[](-0.9602898565, -0.7966664774, -0.5255324099, -0.1834346425,
                               0.1834346425, 0.5255324099, 0.7966664774, 0.9602898565);
const float GL_W[8] = float[](0.1012285363, 0.2223810345, 0.3137066459, 0.3626837834,
                              0.3626837834, 0.3137066459, 0.2223810345, 0.1012285363);

vec2 gnomonic(vec3 dir, vec3 a, vec3 e1, vec3 e2) {
    return vec2(dot(dir, e1), dot(dir, e2)) / dot(dir, a);
}

Coverage pixel_coverage(vec2 frag, vec3 C, float R, vec3 eye) {
    Coverage cv = Coverage(0.0, vec2(0.0));
    vec3 oc = C - eye;
    float D = length(oc);
    if (D <= R) { cv.area = 1.0; return cv; }             // the eye inside the droplet
    vec3 a = oc / D;
    vec3 ref = abs(a.y) < 0.9 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0);
    vec3 e1 = normalize(cross(ref, a));
    vec3 e2 = cross(a, e1);
    float r = R / sqrt((D - R) * (D + R));                 // tan(rho)
    vec3 d0 = pixel_dir(frag, eye);
    if (dot(d0, a) <= 0.0) return cv;
    vec2 q0 = gnomonic(d0, a, e1, e2);
    vec2 jx = gnomonic(pixel_dir(frag + vec2(1.0, 0.0), eye), a, e1, e2) - q0;
    vec2 jy = gnomonic(pixel_dir(frag + vec2(0.0, 1.0), eye), a, e1, e2) - q0;
    // in pixel units: u^T M u + 2 b.u + c < 0, scaled by 1/r^2 to keep the numbers near 1
    vec2 p0 = q0 / r, px = jx / r, py = jy / r;
    float m00 = dot(px, px), m01 = dot(px, py), m11 = dot(py, py);
    float b0 = dot(px, p0), b1 = dot(py, p0), c = dot(p0, p0) - 1.0;
    float det = m00 * m11 - m01 * m01;
    // x-extent of the ellipse: the roots of the discriminant in x
    float A2 = -det, B2 = m01 * b1 - m11 * b0, C2 = b1 * b1 - m11 * c;
    float disc = B2 * B2 - A2 * C2;
    if (disc <= 0.0) return cv;
    float xm = -B2 / A2, xw = sqrt(disc) / det;
    float lo = max(xm - xw, -0.5), hi = min(xm + xw, 0.5);
    if (lo >= hi) return cv;
    float t_lo = asin(clamp((lo - xm) / xw, -1.0, 1.0));
    float t_hi = asin(clamp((hi - xm) / xw, -1.0, 1.0));
    float half_t = 0.5 * (t_hi - t_lo), mid_t = 0.5 * (t_hi + t_lo);
    float k = sqrt(det) / m11;                              // half chord = k xw cos(theta)
    float area = 0.0;
    vec2 moment = vec2(0.0);
    for (int i = 0; i < COVERAGE_NODES; ++i) {
        float th = mid_t + half_t * GL_X[i];
        float x = xm + xw * sin(th);
        float hc = k * xw * cos(th);
        float yc = -(m01 * x + b1) / m11;
        float y0 = max(yc - hc, -0.5), y1 = min(yc + hc, 0.5);
        float len = max(y1 - y0, 0.0);
        float w = GL_W[i] * half_t * xw * cos(th);          // dx = xw cos(theta) dtheta
        area += w * len;
        moment += w * len * vec2(x, 0.5 * (y0 + y1));
    }
    cv.area = clamp(area, 0.0, 1.0);
    cv.mid = area > 0.0 ? moment / area : vec2(0.0);
    return cv;
}

// Where a covered pixel is shaded: the view ray through its covered part's centroid meets
// the sphere there (rounding aside: then the sphere point nearest that ray).
vec3 coverage_point(Coverage cv, vec2 frag, vec3 C, float R, vec3 eye) {
    vec3 dir = pixel_dir(frag + cv.mid, eye);
    float t = ray_sphere_near(eye, dir, C, R);
    if (t > 0.0) return eye + t * dir;
    vec3 w = eye + dot(C - eye, dir) * dir - C;
    return C + R * normalize(w);
}
