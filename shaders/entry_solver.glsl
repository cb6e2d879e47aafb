// Entry points of refracted sunlight (paper 2.2.3), solved without the quartic's false roots.
//
// In the plane of the light direction L and the exit normal n_e, a ray entering with
// incidence angle alpha on side s of the light axis (s = +1: the exit point's side) leaves
// at the signed angle s*g(alpha) from the back pole, where
//     g(alpha) = 2 asin(sin(alpha) / n) - alpha,      alpha in [0, pi/2].
// (The paper's quartic (1) in t = sin(beta) is the square of this relation and so carries
// false roots.) With psi = angle(n_e, L), the real paths are the roots of g = +psi (s = +1)
// and g = -psi (s = -1). g has one interior extremum, at cos^2(alpha) = (n^2 - 1)/3, for
// n < 2 (the caustic); each monotone piece is bracketed and solved by Newton with a
// bisection fallback. 0..3 roots, sorted by alpha.
// ENTRY_START_SECANT: the first solver (regula falsi start, stop at an ulp-sized step), to
// measure against.
#ifndef ENTRY_MAX_ITER
#define ENTRY_MAX_ITER 40
#endif

struct EntryPaths {
    int count;
    float alpha[3];   // incidence angle at the entry point
    float side[3];    // +1 entry on the exit point's side of the light axis, -1 across
    int iterations;   // the most any root took
};

// The residual, without asin (GL implementations approximate asin coarsely: llvmpipe's is
// off by ~3e-4 relative, and worse near 0, where the back-pole roots live): g(alpha) = y
// <=> sin(alpha) = n sin((alpha + y) / 2), since (alpha + y)/2 = beta stays in [0, pi/2).
// Its sign is the opposite of g - y's while (alpha + y)/2 < pi/2, i.e. for |y| < pi/2 (and
// no path exists beyond: |g| < pi/2), so the monotone pieces of g bracket it too.
// Written without cancellation: near the back pole at n = 2 the two terms agree in every
// float32 digit, and a root below alpha ~ 7e-4 was lost (n = 2, psi = 1e-11: alpha 3.3e-4
// for 4.3e-4). Exact identities: n sin B - sin a = (n - 2) sin B + 2 (sin B - sin(a/2))
// + (2 sin(a/2) - sin a), sin B - sin(a/2) = 2 cos((a/2 + B)/2) sin(y/4) and
// 2 sin(a/2) - sin a = 4 sin(a/2) sin^2(a/4). `scale`: the terms' size, the rounding level.
float entry_h(float a, float n, float y, out float scale) {
    float t1 = (n - 2.0) * sin(0.5 * (a + y));
    float t2 = 4.0 * cos(0.25 * (2.0 * a + y)) * sin(0.25 * y);
    float s4 = sin(0.25 * a);
    float t3 = 4.0 * sin(0.5 * a) * s4 * s4;
    scale = abs(t1) + abs(t2) + t3;
    return t1 + t2 + t3;
}
float entry_h(float a, float n, float y) { float s; return entry_h(a, n, y, s); }
// its derivative, alike: n/2 cos B - cos a = (n - 2)/2 cos B + (cos B - cos(a/2))
// + (cos(a/2) - cos a)
float entry_dh(float a, float n, float y) {
    return 0.5 * (n - 2.0) * cos(0.5 * (a + y)) - 2.0 * sin(0.25 * (2.0 * a + y)) * sin(0.25 * y)
           + 2.0 * sin(0.75 * a) * sin(0.25 * a);
}

// The start: g^-1 on the piece, a cubic Hermite in w through its end points with g's own
// slopes there. At the caustic end g is quadratic, so alpha is smooth in
// w = sqrt((g_c - y) / (g_c - g_o)), not in y; with no caustic (n >= 2) w is linear in y.
// The end values and slopes depend on n only (entry_paths computes them once); g itself,
// with asin, is used only there: the root is the residual's, without it.
float hermite(float t, float p0, float p1, float m0, float m1) {
    float t2 = t * t, t3 = t2 * t;
    return (2.0 * t3 - 3.0 * t2 + 1.0) * p0 + (t3 - 2.0 * t2 + t) * m0 +
           (3.0 * t2 - 2.0 * t3) * p1 + (t3 - t2) * m1;
}
// piece from the caustic (a0, g0, g'' there d2) to a1 (g1, g' there d1)
float seed_caustic(float y, float a0, float g0, float d2, float a1, float g1, float d1) {
    float w = sqrt(clamp((g0 - y) / (g0 - g1), 0.0, 1.0));
    float m0 = sign(a1 - a0) * sqrt(2.0 * abs(g0 - g1) / max(abs(d2), 1e-12));
    return hermite(w, a0, a1, m0, -2.0 * (g0 - g1) / d1);
}
// monotone piece from a0 (g0, slope d0) to a1 (g1, slope d1); g' -> 0 at n = 2 (the back
// pole), so the slopes of alpha are bounded
float seed_monotone(float y, float a0, float g0, float d0, float a1, float g1, float d1) {
    float u = clamp((y - g0) / (g1 - g0), 0.0, 1.0);
    float span = 4.0 * abs(a1 - a0), dg = g1 - g0;
    float m0 = abs(d0) * span > abs(dg) ? dg / d0 : sign(a1 - a0) * span;
    float m1 = abs(d1) * span > abs(dg) ? dg / d1 : sign(a1 - a0) * span;
    return hermite(u, a0, a1, m0, m1);
}

// With no caustic (n >= 2), the start near the back pole, where g ~ d0 a - c a^3 with
// d0 = 2/n - 1 <= 0 and c = (n^2 - 1) / (3 n^3): each term alone gives a root above the
// true one, the smaller within a factor 2 of it. (The Hermite start is linear in y: at
// n = 2 and psi = 1e-27 Newton needed more than 40 steps from it, for a = 2e-9.)
float seed_pole(float y, float n, float d0) {
    float c = (n * n - 1.0) / (3.0 * n * n * n);
    float lin = d0 < 0.0 ? abs(y) / -d0 : 1e30;
    return min(lin, pow(abs(y) / c, 1.0 / 3.0));
}

// Root of h on [lo, hi] where h changes sign (or vanishes at an end), from a start inside.
float entry_root(float lo, float hi, float flo, float fhi, float y, float n, float start,
                 inout int iters) {
    if (flo == 0.0) return lo;
    if (fhi == 0.0) return hi;
#ifdef ENTRY_START_SECANT
    float a = lo + (hi - lo) * clamp(flo / (flo - fhi), 0.0, 1.0);   // regula falsi start
#else
    float a = start > lo && start < hi ? start
                                       : lo + (hi - lo) * clamp(flo / (flo - fhi), 0.0, 1.0);
#endif
    int it = 0;
    for (; it < ENTRY_MAX_ITER; ++it) {
        float scale;
        float f = entry_h(a, n, y, scale);
#ifdef ENTRY_START_SECANT
        if (f == 0.0) break;
#else
        // at the residual's rounding level no step can improve a simple root. (Stopping
        // also when a Newton step does not lower |h| cut the caustic's p99 from 15 to 4
        // iterations but its accuracy 45-fold, and broke n = 2.)
        if (abs(f) <= 1.2e-7 * scale) break;
#endif
        if ((f < 0.0) == (flo < 0.0)) { lo = a; flo = f; } else { hi = a; fhi = f; }
        float d = entry_dh(a, n, y);
        float na = a - f / d;
        bool newton_ok = d != 0.0 && na > lo && na < hi;
        na = newton_ok ? na : 0.5 * (lo + hi);
        // converged: the step is below ~2 ulps of alpha (relative, so tiny roots near the
        // back pole keep their digits), or the bracket is that narrow
        if (abs(na - a) <= 2.5e-7 * abs(a) + 1e-37 || hi - lo <= 2.5e-7 * hi + 1e-37) {
            a = na; ++it; break;
        }
        a = na;
    }
    iters = max(iters, it);
    return a;
}

void entry_push(inout EntryPaths p, float a, float s) {
    if (p.count < 3) { p.alpha[p.count] = a; p.side[p.count] = s; p.count += 1; }
}

EntryPaths entry_paths(float n, float psi) {
    EntryPaths p;
    p.count = 0; p.iterations = 0;
    p.alpha[0] = p.alpha[1] = p.alpha[2] = 0.0;
    p.side[0] = p.side[1] = p.side[2] = 0.0;
    const float HALF_PI = 1.57079632679;
    // the extremum of g: tan^2(alpha_c) = (4 - n^2) / (n^2 - 1), by atan (accurate) not acos
    float a_c = n < 2.0 ? atan(sqrt(4.0 - n * n), sqrt(n * n - 1.0)) : HALF_PI;
    bool caustic = a_c < HALF_PI;
    // the seeds' end points: g(0) = 0, g'(0) = 2/n - 1, g'(pi/2) = -1, g'' at the caustic
    float s_c = sin(a_c), q_c = n * n - s_c * s_c;
    float g_c = 2.0 * asin(s_c / n) - a_c, g_e = 2.0 * asin(1.0 / n) - HALF_PI;
    float d_0 = 2.0 / n - 1.0, d2_c = 2.0 * s_c * (1.0 - n * n) / (q_c * sqrt(q_c));
    // pieces [0, a_c] and [a_c, pi/2]; targets +psi (s=+1) then -psi (s=-1; skip at psi = 0)
    for (int k = 0; k < 2; ++k) {
        float y = k == 0 ? psi : -psi;
        float s = k == 0 ? 1.0 : -1.0;
        if (k == 1 && psi == 0.0) break;
        // |g| < pi/2 always; and only for |y| < pi/2 does h keep the sign of y - g
        if (abs(y) >= HALF_PI) continue;
        float h0 = entry_h(0.0, n, y), hc = entry_h(a_c, n, y), h1 = entry_h(HALF_PI, n, y);
        float start = caustic ? seed_caustic(y, a_c, g_c, d2_c, 0.0, 0.0, d_0)
                              : seed_monotone(y, 0.0, 0.0, d_0, a_c, g_e, -1.0);
        float pole = caustic ? 1.0 : seed_pole(y, n, d_0);
        if (pole < 0.1) start = pole;         // where the series holds (to ~1 %)
        if (h0 * hc <= 0.0)
            entry_push(p, entry_root(0.0, a_c, h0, hc, y, n, start, p.iterations), s);
        if (caustic && hc * h1 <= 0.0 && hc != 0.0)
            entry_push(p, entry_root(a_c, HALF_PI, hc, h1, y, n,
                                     seed_caustic(y, a_c, g_c, d2_c, HALF_PI, g_e, -1.0),
                                     p.iterations), s);
    }
    // sort by alpha (at most 3 entries)
    for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 2 - i; ++j)
            if (j + 1 < p.count && p.alpha[j] > p.alpha[j + 1]) {
                float ta = p.alpha[j]; p.alpha[j] = p.alpha[j + 1]; p.alpha[j + 1] = ta;
                float ts = p.side[j]; p.side[j] = p.side[j + 1]; p.side[j + 1] = ts;
            }
    return p;
}
