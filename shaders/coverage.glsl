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
#include "droplet_shading.glsl"

#ifndef SHADE_GRID
#define SHADE_GRID 1
#endif
#define SHADE_SAMPLES (SHADE_GRID * SHADE_GRID)
// mid: the centroid's offset from the pixel centre; at[k], wt[k]: SHADE_SAMPLES points of
// the covered part (a SHADE_GRID x SHADE_GRID Gauss rule in (theta, y)) and their weights
// mask (depth_order = abuffer): which of the pixel's 8 x 8 points, (i + 1/2) / 8 - 1/2 along
// x and y, bit 8 y + x (x, y = 0..7; rows 4-7 in the second word), lie inside the disc
struct Coverage { float area; vec2 mid; vec2 at[SHADE_SAMPLES]; float wt[SHADE_SAMPLES];
                  uvec2 mask; };
#if SHADE_GRID == 2
const float SG_X[2] = float[](-0.5773502692, 0.5773502692);
const float SG_W[2] = float[](1.0, 1.0);
#elif SHADE_GRID == 3
const float SG_X[3] = float[](-0.7745966692, 0.0, 0.7745966692);
const float SG_W[3] = float[](0.5555555556, 0.8888888889, 0.5555555556);
#endif

const int COVERAGE_NODES = 8;
const float GL_X[8] = float[](-0.9602898565, -0.7966664774, -0.5255324099, -0.1834346425,
                               0.1834346425, 0.5255324099, 0.7966664774, 0.9602898565);
const float GL_W[8] = float[](0.1012285363, 0.2223810345, 0.3137066459, 0.3626837834,
                              0.3626837834, 0.3137066459, 0.2223810345, 0.1012285363);

// The ellipse in pixel offsets, x = xm + xw sin(theta): at theta, its chord's x and its
// y-interval clipped to the pixel, (x, y0, y1).
struct Ellipse { float xm, xw, k, m01, b1, m11; };

vec3 chord(Ellipse e, float th) {
    float x = e.xm + e.xw * sin(th);
    float hc = e.k * e.xw * cos(th);
    float yc = -(e.m01 * x + e.b1) / e.m11;
    return vec3(x, max(yc - hc, -0.5), min(yc + hc, 0.5));
}

vec2 gnomonic(vec3 dir, vec3 a, vec3 e1, vec3 e2) {
    return vec2(dot(dir, e1), dot(dir, e2)) / dot(dir, a);
}

Coverage pixel_coverage(vec2 frag, vec3 C, float R, vec3 eye) {
    Coverage cv;
    cv.area = 0.0;
    cv.mid = vec2(0.0);
    cv.mask = uvec2(0u);
    for (int k = 0; k < SHADE_SAMPLES; ++k) { cv.at[k] = vec2(0.0); cv.wt[k] = 1.0 / float(SHADE_SAMPLES); }
    vec3 oc = C - eye;
    float D = length(oc);
    if (D <= R) { cv.area = 1.0; cv.mask = uvec2(~0u); return cv; }   // the eye inside it
    vec3 a = oc / D;
    vec3 e1, e2;
    basis_around(a, e1, e2);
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
    Ellipse e = Ellipse(xm, xw, sqrt(det) / m11, m01, b1, m11);   // half chord: k xw cos
    float area = 0.0;
    vec2 moment = vec2(0.0);
    for (int i = 0; i < COVERAGE_NODES; ++i) {
        float th = mid_t + half_t * GL_X[i];
        vec3 c = chord(e, th);
        float len = max(c.z - c.y, 0.0);
        float w = GL_W[i] * half_t * xw * cos(th);          // dx = xw cos(theta) dtheta
        area += w * len;
        moment += w * len * vec2(c.x, 0.5 * (c.y + c.z));
    }
    cv.area = clamp(area, 0.0, 1.0);
    cv.mid = area > 0.0 ? moment / area : vec2(0.0);
#ifdef ABUFFER
    // the 64 points tested without a branch (a loop with one, setting bits of a component
    // picked at run time, cost a SIMD rasteriser a third of the droplet pass)
    uint m_lo = 0u, m_hi = 0u;
    for (int j = 0; j < 4; ++j) {
        vec2 r0 = p0 + py * ((float(j) + 0.5) / 8.0 - 0.5), r1 = r0 + 0.5 * py;
        for (int i = 0; i < 8; ++i) {
            vec2 q0 = r0 + px * ((float(i) + 0.5) / 8.0 - 0.5), q1 = q0 + (r1 - r0);
            m_lo |= uint(dot(q0, q0) < 1.0) << uint(8 * j + i);
            m_hi |= uint(dot(q1, q1) < 1.0) << uint(8 * j + i);
        }
    }
    cv.mask = uvec2(m_lo, m_hi);
#endif
#if SHADE_GRID > 1
    float total = 0.0;
    for (int j = 0; j < SHADE_GRID; ++j) {
        float th = mid_t + half_t * SG_X[j];
        vec3 c = chord(e, th);
        float len = max(c.z - c.y, 0.0);
        for (int i = 0; i < SHADE_GRID; ++i) {
            int n = SHADE_GRID * j + i;
            cv.at[n] = vec2(c.x, 0.5 * (c.y + c.z) + 0.5 * len * SG_X[i]);
            cv.wt[n] = SG_W[j] * SG_W[i] * len * cos(th);
            total += cv.wt[n];
        }
    }
    for (int n = 0; n < SHADE_SAMPLES; ++n) {
        cv.wt[n] = total > 0.0 ? cv.wt[n] / total : 1.0 / float(SHADE_SAMPLES);
        if (total <= 0.0) cv.at[n] = cv.mid;
    }
#else
    cv.at[0] = cv.mid;
#endif
    return cv;
}

// Where a covered pixel is shaded: the view ray through a point of its covered part meets
// the sphere there (rounding aside: then the sphere point nearest that ray).
vec3 coverage_point(vec2 at, vec2 frag, vec3 C, float R, vec3 eye) {
    vec3 dir = pixel_dir(frag + at, eye);
    float t = ray_sphere_near(eye, dir, C, R);
    if (t > 0.0) return eye + t * dir;
    vec3 w = eye + dot(C - eye, dir) * dir - C;
    return C + R * normalize(w);
}

// The droplet's light over the covered part of the pixel: the weighted mean of its
// SHADE_SAMPLES shaded points (one: the centroid).
DropletShade shade_covered(Coverage cv, vec2 frag, vec3 C, float R, vec3 eye) {
    DropletShade o;
    o.color = vec3(0.0);
    o.transmit = vec3(0.0);
    for (int k = 0; k < SHADE_SAMPLES; ++k) {
        DropletShade s = shade_droplet(coverage_point(cv.at[k], frag, C, R, eye), C, R, eye);
        o.color += cv.wt[k] * s.color;
        o.transmit += cv.wt[k] * s.transmit;
    }
    return o;
}
