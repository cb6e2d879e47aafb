"""A sphere's light under a distant sun, from physics alone (float64, nothing of dropbench's):
geometric optics by Debye order (van de Hulst) and Mie theory (miepython). Intensities are per
unit irradiance and per unit radius squared (W/sr / (W/m^2) / m^2), against the scattering
angle between the light's travel direction and the direction it leaves in."""
from __future__ import annotations

import math

import numpy as np


def fresnel(i, n):
    """Reflectances R_s, R_p at incidence i from outside (the same at r from inside)."""
    ci = np.cos(i)
    ct = np.sqrt(1 - (np.sin(i) / n) ** 2)
    rs = ((ci - n * ct) / (ci + n * ct)) ** 2
    rp = ((n * ci - ct) / (n * ci + ct)) ** 2
    return rs, rp


def order_weight(p, i, n, polarised=True):
    """|epsilon_p|^2: Fresnel of order p's interfaces, per polarisation and averaged (or, with
    polarised=False, each interface averaged first: what an RGB renderer computes)."""
    rs, rp = fresnel(i, n)
    if not polarised:
        rs = rp = 0.5 * (rs + rp)
    if p == 0:
        return 0.5 * (rs + rp)
    return 0.5 * ((1 - rs) ** 2 * rs ** (p - 1) + (1 - rp) ** 2 * rp ** (p - 1))


def deflection(p, i, n):
    r = np.arcsin(np.sin(i) / n)
    return math.pi - 2 * i if p == 0 else 2 * (i - r) + (p - 1) * (math.pi - 2 * r)


def geometric_optics(edges_rad, p, n, polarised=True, samples=400_000, absorb=0.0):
    """Order p's intensity in each scattering-angle bin [edges[k], edges[k+1]): the power of a
    unit-irradiance beam on the unit disc (impact parameter b = sin i, power 2 pi b db)
    binned by where it leaves, over the bin's solid angle. Histogramming integrates the
    rainbow's caustic, where the divergence factor is infinite. absorb: chi r, the medium's
    attenuation over the radius (order p crosses p chords of 2 r cos(refracted angle))."""
    i = (np.arange(samples) + 0.5) / samples * (math.pi / 2)
    di = math.pi / 2 / samples
    power = 2 * math.pi * np.sin(i) * np.cos(i) * di * order_weight(p, i, n, polarised)
    if absorb:
        power *= np.exp(-absorb * 2 * p * np.sqrt(1 - (np.sin(i) / n) ** 2))
    theta = np.arccos(np.cos(deflection(p, i, n)))
    hist, _ = np.histogram(theta, edges_rad, weights=power)
    solid = 2 * math.pi * (np.cos(edges_rad[:-1]) - np.cos(edges_rad[1:]))
    return hist / solid


def mie(theta_rad, n, x):
    """Mie intensity per unit irradiance and radius^2: (|S1|^2 + |S2|^2) / (2 x^2)."""
    import miepython
    s1, s2 = miepython.S1_S2(n, x, np.cos(theta_rad), norm="wiscombe")
    return (np.abs(s1) ** 2 + np.abs(s2) ** 2) / (2 * x * x)


def smooth(theta_rad, values, width_rad):
    """A moving average over +-width (the sun's disc and a band of wavelengths blur Mie's
    ripple this way)."""
    out = np.empty_like(values)
    for k, t in enumerate(theta_rad):
        m = np.abs(theta_rad - t) <= width_rad
        out[k] = values[m].mean()
    return out


def mie_band(theta_rad, n, x550, sun_radius_rad, wavelengths_nm=np.linspace(450, 650, 9)):
    """Mie over a band of wavelengths (x = x550 * 550 / lambda) and the sun's disc: what a
    sensor integrates, so the interference ripple of a large drop averages out (its period,
    ~1/x rad, is far below the disc and the band's spread)."""
    m = np.mean([mie(theta_rad, n, x550 * 550 / lam) for lam in wavelengths_nm], 0)
    return smooth(theta_rad, m, 2 * sun_radius_rad)


def geometric_optics_disc(theta_rad, n, sun_radius_rad, orders=8, step_deg=0.05, absorb=0.0,
                          samples=1_000_000):
    """All orders' intensity at each of theta_rad, seen under a sun of that angular radius:
    geometric optics on a fine grid convolved with the disc's profile across the scattering
    angle (a half circle), as a sensor integrates it."""
    edges = np.radians(np.arange(0, 180 + step_deg / 2, step_deg))
    centres = 0.5 * (edges[1:] + edges[:-1])
    go = sum(geometric_optics(edges, p, n, samples=samples, absorb=absorb)
             for p in range(orders))
    x = np.arange(-sun_radius_rad, sun_radius_rad + 1e-12, math.radians(step_deg))
    ker = np.sqrt(np.maximum(sun_radius_rad ** 2 - x * x, 0))
    return np.interp(theta_rad, centres, np.convolve(go, ker / ker.sum(), mode="same"))
