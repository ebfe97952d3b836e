"""Mechanical pressure inside resting akinci2013 drops, against Laplace's 2 sigma / R.

Where pair forces act, the SPH pressure is not the mechanical pressure: the interior of an
Akinci drop sits at several hundred pascal of SPH pressure that balances the cohesion's
pull. The mechanical (Irving-Kirkwood) pressure of a region is the kinetic term of its
particles' motion, (1 / 3V) sum_i m |v_i - v_mean|^2, plus the virial of all pair forces on
its particles, (1 / 6V) sum_i sum_j x_ij . F_ij: here the pressure force of the solver plus
akinci2013's cohesion and curvature, recomputed from the state in numpy (brute force over
pairs). The kinetic term is negligible in a calm drop (mm/s) and several pascal in an
inviscid one (0.1 m/s of particle noise: rho v^2 / 3 = 3 Pa). A resting drop in vacuum has
p = 2 sigma_m / R inside, which gives the model's mechanical surface tension sigma_m.

usage: akinci_pressure.py SOLVER SIGMA SPACING R1,R2,... [DURATION [WINDOW]]
  DURATION (default 1.5 s) at rest, the virials averaged over the last WINDOW (default
  0.5 s), one sample every 100 steps.
  VISCOSITY (environment, Pa s, default 2.0) of the drops.
  SOLVER wcsph (consistent), dfsph or muller2003 (their pressure fields do not balance the
  cohesion to better than tens of pascal, see docs/surface-tension.md). Needs the droplet
  Python module (pip install ./crates/droplet-py) and numpy.
"""

import sys
import numpy as np
import droplet
from drops import drop_scene

if len(sys.argv) < 5:
    sys.exit(__doc__)
solver = sys.argv[1]; sigma = float(sys.argv[2]); s = float(sys.argv[3]); radii = [float(r) for r in sys.argv[4].split(',')]
T = float(sys.argv[5]) if len(sys.argv) > 5 else 1.5
W = float(sys.argv[6]) if len(sys.argv) > 6 else 0.5
# The engine's akinci2013::SURFACE_STRESS_PER_ENERGY: gamma = sigma / (2.93 e) since
# 2026-12-18 (this script measured the factor with gamma = sigma / e before).
STRESS_PER_ENERGY = 2.93
# Dynamic viscosity of the drops (Pa s; environment VISCOSITY, default 2.0): with it the
# settled packing locks (docs/surface-tension.md, "The cause"); 0 leaves it fluid.
import os
VISCOSITY = float(os.environ.get("VISCOSITY", "2.0"))
h = 2 * s; rho0 = 1000.0
def poly6_grad(d, r2):
    q = np.clip(h*h - r2, 0, None)
    return (-6 * 315 / (64 * np.pi * h**9)) * (q**2)[..., None] * d
def C(r):
    norm = 32 / (np.pi * h**9)
    c = (h - r)**3 * r**3
    out = np.where(2*r > h, c, 2*c - h**6/64) * norm
    return np.where((r > 0) & (r <= h), out, 0.0)
for R in radii:
    text = drop_scene(solver, s, R, sigma, VISCOSITY)
    sim = droplet.Scene.from_toml(text).build(threads=2)
    m = sim.particle_mass
    nu = rho0 / m
    # gamma = sigma / (2.93 e) (the engine's calibration), e by the midpoint rule
    n = 4000; dr = h / n; rr = (np.arange(n)[::-1] + 0.5) * dr
    phi = -m * m * np.cumsum(C(rr)) * dr
    e = -np.pi * nu * nu / 2 * np.sum(phi * rr**3 * dr)
    gamma = sigma / (STRESS_PER_ENERGY * e)
    samples = []
    while sim.time < T:
        sim.step(20)
        if sim.time > T - W and sim.step_count % 100 == 0:
            x = sim.positions.astype(np.float64); rho = sim.densities.astype(np.float64); p = sim.pressures.astype(np.float64)
            v = sim.velocities.astype(np.float64)
            c = x.mean(0); rad = np.linalg.norm(x - c, axis=1)
            inner = np.where(rad < 0.6 * R)[0]
            V = m / rho
            # normals for all (brute force in blocks)
            N = len(x); nrm = np.zeros((N, 3))
            for a in range(0, N, 512):
                d = x[a:a+512, None, :] - x[None, :, :]
                r2 = (d**2).sum(-1)
                nrm[a:a+512] = h * (poly6_grad(d, r2) * V[None, :, None]).sum(1)
            d = x[inner, None, :] - x[None, :, :]
            r2 = (d**2).sum(-1); r = np.sqrt(r2)
            K = 2 * rho0 / (rho[inner, None] + rho[None, :])
            with np.errstate(invalid='ignore', divide='ignore'):
                coh = np.where(r[..., None] > 0, m * C(r)[..., None] * d / r[..., None], 0.0)
            curv = (nrm[inner, None, :] - nrm[None, :, :]) * (r[..., None] <= h)
            F_coh = m * (-gamma) * K[..., None] * coh
            F_cur = m * (-gamma) * K[..., None] * curv
            if solver == "muller2003":
                with np.errstate(invalid='ignore', divide='ignore'):
                    gs = np.where((r > 0) & (r < h), -45 / (np.pi * h**6) * (h - r)**2 / r, 0.0)[..., None] * d
                F_p = -(m / rho[inner, None, None]) * (0.5 * (p[inner, None] + p[None, :]) * V[None, :])[..., None] * gs
            elif solver == "dfsph":
                q = r / h
                k8 = 8 / (np.pi * h**3)
                with np.errstate(invalid='ignore', divide='ignore'):
                    dw = np.where(q <= 0.5, k8 * (18 * q**2 - 12 * q) / h, k8 * (-6 * (1 - q)**2) / h)
                    gc = np.where((r > 0) & (q < 1), dw / r, 0.0)[..., None] * d
                F_p = -m * m * (p[inner, None] / rho[inner, None]**2 + p[None, :] / rho[None, :]**2)[..., None] * gc
            else:
                gp = poly6_grad(d, r2)
                F_p = -m * m * (p[inner, None] / rho[inner, None]**2 + p[None, :] / rho[None, :]**2)[..., None] * gp
            Vol = V[inner].sum()
            vir = lambda F: 0.5 * (d * F).sum() / (3 * Vol)
            u = v[inner] - v[inner].mean(0)
            kinetic = m * (u * u).sum() / (3 * Vol)
            samples.append((p[inner].mean(), kinetic, vir(F_p), vir(F_coh), vir(F_cur)))
    a = np.array(samples).mean(0)
    pm = a[1] + a[2] + a[3] + a[4]
    sd = np.array(samples)[:, 1:].sum(1).std() / np.sqrt(len(samples))
    print(f"{solver} R={R} n={len(sim.positions)}: p_SPH={a[0]:.1f} kinetic {a[1]:.2f}, virials: pressure {a[2]:.1f}, cohesion {a[3]:.1f}, curvature {a[4]:.1f} -> mechanical {pm:.2f} Pa (+- {sd:.2f}, {len(samples)} samples); 2 sigma/R = {2*sigma/R:.2f} ({pm/(2*sigma/R):.2f})", flush=True)
