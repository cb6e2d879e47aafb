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
float entry_h(float a, float n, float y) { return n * sin(0.5 * (a + y)) - sin(a); }
float entry_dh(float a, float n, float y) { return 0.5 * n * cos(0.5 * (a + y)) - cos(a); }

// Root of h on [lo, hi] where h changes sign (or vanishes at an end).
float entry_root(float lo, float hi, float flo, float fhi, float y, float n, inout int iters) {
    if (flo == 0.0) return lo;
    if (fhi == 0.0) return hi;
    float a = lo + (hi - lo) * clamp(flo / (flo - fhi), 0.0, 1.0);   // regula falsi start
    int it = 0;
    for (; it < ENTRY_MAX_ITER; ++it) {
        float f = entry_h(a, n, y);
        if (f == 0.0) break;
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
    // pieces [0, a_c] and [a_c, pi/2]; targets +psi (s=+1) then -psi (s=-1; skip at psi = 0)
    for (int k = 0; k < 2; ++k) {
        float y = k == 0 ? psi : -psi;
        float s = k == 0 ? 1.0 : -1.0;
        if (k == 1 && psi == 0.0) break;
        // |g| < pi/2 always; and only for |y| < pi/2 does h keep the sign of y - g
        if (abs(y) >= HALF_PI) continue;
        float h0 = entry_h(0.0, n, y), hc = entry_h(a_c, n, y), h1 = entry_h(HALF_PI, n, y);
        if (h0 * hc <= 0.0)
            entry_push(p, entry_root(0.0, a_c, h0, hc, y, n, p.iterations), s);
        if (a_c < HALF_PI && hc * h1 <= 0.0 && hc != 0.0)
            entry_push(p, entry_root(a_c, HALF_PI, hc, h1, y, n, p.iterations), s);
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
