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

float entry_g(float a, float n) { return 2.0 * asin(sin(a) / n) - a; }

float entry_dg(float a, float n) {
    float s = sin(a);
    return 2.0 * cos(a) / sqrt(n * n - s * s) - 1.0;
}

// Root of g(a) - y on [lo, hi] where g - y changes sign (or vanishes at an end).
float entry_root(float lo, float hi, float glo, float ghi, float y, float n, inout int iters) {
    float flo = glo - y, fhi = ghi - y;
    if (flo == 0.0) return lo;
    if (fhi == 0.0) return hi;
    float a = lo + (hi - lo) * clamp(flo / (flo - fhi), 0.0, 1.0);   // regula falsi start
    int it = 0;
    for (; it < ENTRY_MAX_ITER; ++it) {
        float f = entry_g(a, n) - y;
        if (f == 0.0) break;
        if ((f < 0.0) == (flo < 0.0)) { lo = a; flo = f; } else { hi = a; fhi = f; }
        float d = entry_dg(a, n);
        float na = a - f / d;
        bool newton_ok = d != 0.0 && na > lo && na < hi;
        na = newton_ok ? na : 0.5 * (lo + hi);
        if (abs(na - a) <= 1e-7 * max(a, 1e-3) || hi - lo <= 2e-7 * max(hi, 1e-3)) {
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
    float a_c = n < 2.0 ? acos(sqrt((n * n - 1.0) / 3.0)) : HALF_PI;
    float g0 = 0.0, gc = entry_g(a_c, n), g1 = entry_g(HALF_PI, n);
    // pieces [0, a_c] and [a_c, pi/2]; targets +psi (s=+1) then -psi (s=-1; skip at psi = 0)
    for (int k = 0; k < 2; ++k) {
        float y = k == 0 ? psi : -psi;
        float s = k == 0 ? 1.0 : -1.0;
        if (k == 1 && psi == 0.0) break;
        if (min(g0, gc) <= y && y <= max(g0, gc))
            entry_push(p, entry_root(0.0, a_c, g0, gc, y, n, p.iterations), s);
        if (a_c < HALF_PI && min(gc, g1) <= y && y <= max(gc, g1) && y != gc)
            entry_push(p, entry_root(a_c, HALF_PI, gc, g1, y, n, p.iterations), s);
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
