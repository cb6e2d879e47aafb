// Optics shared by every GL backend: Fresnel (direct transmittance forms), refraction,
// GGX Cook-Torrance terms. All directions are unit vectors.
#ifndef PI
#define PI 3.14159265358979
#endif

// Gauss rule over a droplet's projected disc in mu = cos(incidence), weight 2 mu dmu on (0, 1)
// (the area element d(rho^2)): 6 nodes, the weights sum to 1
const float DISC_MU[6] = float[](0.0730543287, 0.2307661380, 0.4413284812, 0.6630153097,
                                 0.8519214003, 0.9706835728);
const float DISC_W[6] = float[](0.0174766036, 0.0879103311, 0.1973223018, 0.2815851076,
                                0.2710849945, 0.1446206615);

// An orthonormal pair (e1, e2) perpendicular to the unit vector a, with e2 = a x e1.
void basis_around(vec3 a, out vec3 e1, out vec3 e2) {
    e1 = normalize(cross(abs(a.y) < 0.9 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0), a));
    e2 = cross(a, e1);
}

// Unpolarized Fresnel transmittance for light crossing from index 1 into eta (or back, the
// same value by reciprocity), given the cosine on the outside. Direct form, not 1 - R, which
// loses every digit at grazing incidence.
float fresnel_T(float cos_o, float eta) {
    float ci = clamp(cos_o, 0.0, 1.0);
    // cosine inside; (eta - 1)(eta + 1), not eta^2 - 1, keeps digits for eta near 1
    float ct = sqrt(max((eta - 1.0) * (eta + 1.0) + ci * ci, 0.0)) / eta;
    float a = ci + eta * ct, b = eta * ci + ct;
    float k = 4.0 * eta * ci * ct;
    return 0.5 * (k / (a * a) + k / (b * b));
}

// Reflectance, computed directly too: R_s = ((ci - eta ct)/(ci + eta ct))^2 etc.
float fresnel_R(float cos_o, float eta) {
    float ci = clamp(cos_o, 0.0, 1.0);
    float ct = sqrt(max((eta - 1.0) * (eta + 1.0) + ci * ci, 0.0)) / eta;
    float rs = (ci - eta * ct) / (ci + eta * ct);
    float rp = (eta * ci - ct) / (eta * ci + ct);
    return 0.5 * (rs * rs + rp * rp);
}

// Refraction of direction d entering a medium of relative index eta through a surface with
// outward normal n (dot(d, n) <= 0). Never fails going in.
vec3 refract_in(vec3 d, vec3 n, float eta) {
    float ci = clamp(-dot(d, n), 0.0, 1.0);
    float k = 1.0 / eta;
    float ct = sqrt(max(1.0 - k * k * (1.0 - ci * ci), 0.0));
    return normalize(k * d + (k * ci - ct) * n);
}

// Leaving a sphere: d inside, n outward at the exit point (dot(d, n) >= 0). For a sphere the
// inside angle never exceeds the critical angle, so this exists; clamped for rounding.
vec3 refract_out(vec3 d, vec3 n, float eta) {
    float ci = clamp(dot(d, n), 0.0, 1.0);
    float st2 = eta * eta * (1.0 - ci * ci);
    float ct = sqrt(max(1.0 - st2, 0.0));
    return normalize(eta * (d - ci * n) + ct * n);
}

float ggx_D(float nh, float a) {
    float a2 = a * a;
    float t = nh * nh * (a2 - 1.0) + 1.0;
    return a2 / (PI * t * t);
}

float smith_G1(float nx, float a) {
    float a2 = a * a;
    return 2.0 * nx / (nx + sqrt(a2 + (1.0 - a2) * nx * nx));
}

// Cook-Torrance specular radiance per unit irradiance, without the Fresnel factor (Table 1
// of the paper supplies the Fresnel weights): D G / (4 (m.l)(m.o)) * (m.l).
float ct_specular(vec3 m, vec3 l, vec3 o, float a) {
    float ml = dot(m, l), mo = dot(m, o);
    if (ml <= 0.0 || mo <= 0.0) return 0.0;
    vec3 h = normalize(l + o);
    return ggx_D(max(dot(m, h), 0.0), a) * smith_G1(ml, a) * smith_G1(mo, a) / (4.0 * mo);
}
