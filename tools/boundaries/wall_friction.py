"""Wall friction per fluid particle next to a wall, Droplet's walls against SPlisHSPlasH's.

The "Standard" viscosity (Ihmsen et al. 2014; Droplet's `ihmsen2014`) between a fluid
particle i and boundary particles k gives, for a tangential velocity u of i, the
acceleration a_x = -10 nu_b u F with
F = sum_k V_k dx^2 (-W'(r)) / (r (r^2 + 0.01 h^2)) (cubic spline, h = 2 s, units of s).
This script evaluates F and the boundary's share of i's density sum, sum_k V_k W_ik:

- Droplet: two lattice layers continuing the fluid's lattice, 0.5 s and 1.5 s beyond the
  wall plane, V_k = s^3; the first fluid layer 0.5 s inside.
- SPlisHSPlasH (Akinci et al. 2012, regular triangle sampling at 1.5 r = 0.75 s, one
  layer on the plane): V_k = 1 / sum_l W_kl; its fluid sits where the density sum is
  rho_0, i.e. where the boundary's share equals Droplet's. The table by distance shows where.

usage: python wall_friction.py   (numpy)
"""
import numpy as np

s = 1.0
h = 2 * s


def W(r):
    q = r / h
    k = 8 / (np.pi * h**3)
    return np.where(q <= 0.5, k * (6 * q**3 - 6 * q**2 + 1),
                    np.where(q <= 1, k * 2 * (1 - q)**3, 0.0))


def dW(r):
    q = r / h
    k = 8 / (np.pi * h**3)
    return np.where(q <= 0.5, k * (18 * q**2 - 12 * q) / h,
                    np.where(q <= 1, -k * 6 * (1 - q)**2 / h, 0.0))


def friction(pts, V, xi):
    """(F, density share) of particle xi against points pts of volume V."""
    d = xi - pts
    r = np.linalg.norm(d, axis=1)
    m = (r > 0) & (r < h)
    d, r = d[m], r[m]
    V = np.full(m.sum(), V)
    F = np.sum(V * d[:, 0]**2 * (-dW(r)) / (r * (r**2 + 0.01 * h * h)))
    return F, np.sum(V * W(r))


R = np.arange(-6, 7)
droplet = np.array([(x + 0.5, y + 0.5, z) for x in R for y in R for z in (-0.5, -1.5)], float)
for off in [(0.5, 0.5), (0.0, 0.0)]:
    F, share = friction(droplet, 1.0, np.array([off[0], off[1], 0.5]))
    print(f"Droplet, fluid 0.5 s inside at xy {off}: F {F:.4f}, boundary density share {share:.4f}")
a = 0.75 * s
tri = np.array([(a * (i + 0.5 * j), a * np.sqrt(3) / 2 * j, 0.0)
                for i in range(-20, 21) for j in range(-20, 21)])
Vb = 1.0 / np.sum(W(np.linalg.norm(tri, axis=1)))
print(f"SPlisHSPlasH layer: V_k = {Vb:.4f} s^3")
for z in np.arange(0.8, 1.31, 0.05):
    F, share = friction(tri, Vb, np.array([0.1, 0.1, z]))
    print(f"SPlisHSPlasH, fluid {z:.2f} s from the plane: F {F:.4f}, boundary density share {share:.4f}")
