"""The oscillating drop of `droplet validate oscillating_drop` in SPlisHSPlasH
(pysplishsplash 2.19.0 wheel), on Droplet's own initial particles.

Scene, as crates/droplet/examples/zorilla_drop.rs (`ring` mode): a free ball of water,
R = 0.1 m, zero gravity, no walls (the box of Droplet's scene is never reached), starting
with the mode-2 potential flow v = eps (-x, -y, 2z), eps = --eps (0.5 1/s unless given); Akinci et al. 2013 surface
tension (cohesion + curvature) with the coefficient --gamma (Droplet prints its gamma for
sigma = 1 N/m at this h: `akinci2013 gamma ...` on the first line of its `ring` output),
"Standard" viscosity --nu, DFSPH (0.1 % both solves) or WCSPH, the time step fixed
(--dt).

The particles are Droplet's: --positions names the file that `DUMP_POSITIONS=FILE
zorilla_drop ring ...` writes (one "x y z" per line, a cubic lattice clipped to the
ball). Each lattice row along x becomes one FluidBlock of regular sampling, so that
SPlisHSPlasH starts from exactly these positions: one regular block of the lattice cube
around the ball is sampled (blocks must be boxes), its first particles are moved onto
Droplet's positions and the others parked 10 m away on a lattice of twice the support
radius, where each is alone (no neighbour, no force).

Prints one JSON line per sample (every --every s): t and the deformation
<z^2> - (<x^2> + <y^2>) / 2 about the centre of mass (m^2), the centre of mass and the
r.m.s. speed; then a summary line ("summary": true) with the zero crossings of the
deformation above the noise floor of `droplet validate` (and all of them) and the period
from them (twice their mean spacing), against Rayleigh's
T = 2 pi / sqrt(8 sigma / (rho R^3)) for --sigma.

Run with LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0 (see run.py); threads:
OMP_NUM_THREADS.

usage: oscillating_drop.py --positions FILE [--method dfsph|wcsph] [--gamma G] [--nu NU]
                           [--duration S] [--dt DT] [--every S] [--sigma S]
"""

import argparse
import json
import math
import sys
import time

import common

RHO_0 = 1000.0
RADIUS = 0.1
METHODS = {"wcsph": 0, "dfsph": 4}


def read_positions(path):
    with open(path) as f:
        return [tuple(float(c) for c in line.split()) for line in f if line.strip()]


def cube_block(positions, spacing):
    """A regular FluidBlock of the lattice cube around `positions` (SPlisHSPlasH's blocks
    are boxes of at least two particles per axis): at least as many particles as the
    ball; the first len(positions) are then moved onto it and the rest parked apart."""
    half = 0.5 * spacing
    lo = [min(p[a] for p in positions) - half for a in range(3)]
    hi = [max(p[a] for p in positions) + half for a in range(3)]
    block, counts, _ = common.lattice_fluid_block(lo, hi, spacing)
    return block, counts


def parked(k, support):
    """Where extra particle k waits: on a lattice of spacing 2 h from x = 10 m on, alone
    (no neighbour within the support radius), far from the drop."""
    side = 40
    return [10.0 + 2.0 * support * (k % side), 2.0 * support * ((k // side) % side),
            2.0 * support * (k // (side * side))]


def spacing_of(positions):
    xs = sorted({round(p[0], 7) for p in positions})
    return min(b - a for a, b in zip(xs, xs[1:]))


def make_scene(blocks, spacing, method, gamma, nu, dt):
    material = common.standard_viscosity_material(nu, RHO_0)
    material.update({
        "surfaceTensionMethod": 2,  # Akinci 2013 (checked against the enum below)
        # 2.16+ reads a method's parameters from a block named after it
        "Akinci et al. 2013": {"surfaceTension": gamma, "surfaceTensionBoundary": 0.0},
    })
    config = common.configuration(0.5 * spacing, dt, METHODS[method], gravity=0.0)
    if method == "dfsph":
        config["DFSPH"] = dict(common.DFSPH_SETTINGS)
    else:
        # Tait with Droplet's sound speed of the case, c = 10 m/s: B = rho_0 c^2 / 7.
        config["WCSPH"] = {"stiffness": RHO_0 * 10.0 ** 2 / 7.0, "exponent": 7}
    return {"Configuration": config, "Materials": [material], "FluidBlocks": blocks}


CROSSING_FLOOR = 0.1  # droplet::validation::CROSSING_FLOOR


EXTREMA_HYSTERESIS = 0.1  # droplet::validation::EXTREMA_HYSTERESIS


def oscillation_extrema(series, hysteresis):
    """Times of the alternating extrema, by peak detection with hysteresis (a move back
    by `hysteresis` of the largest |value - first value|), as
    droplet::validation::oscillation_extrema: works about a drifting offset."""
    if not series:
        return []
    first = series[0][1]
    band = hysteresis * max(abs(v - first) for _, v in series)
    out, cand, rising = [], series[0], None
    for t, v in series[1:]:
        if rising is None:
            if abs(v - first) > band:
                rising, cand = v > first, (t, v)
        elif (rising and v > cand[1]) or (not rising and v < cand[1]):
            cand = (t, v)
        elif abs(cand[1] - v) > band:
            out.append(cand[0])
            rising, cand = not rising, (t, v)
    return out


def oscillation_crossings(series, floor):
    """The rule of droplet::validation::oscillation_crossings: the zero crossings from
    where the series first reaches max(floor, 0.05) of its largest |value|, up to the
    first lobe below floor times the first lobe's largest |value| (the last lobe, cut by
    the end, counts while it still grows)."""
    largest = max((abs(d) for _, d in series), default=0.0)
    start = next((k for k, (_, d) in enumerate(series)
                  if abs(d) >= max(floor, 0.05) * largest), len(series))
    series = series[start:]
    crossings, lobes = [], [abs(series[0][1])] if series else [0.0]
    for (t0, d0), (t1, d1) in zip(series, series[1:]):
        if d0 > 0.0 >= d1 or d0 < 0.0 <= d1:
            crossings.append(t0 + (t1 - t0) * d0 / (d0 - d1))
            lobes.append(0.0)
        lobes[-1] = max(lobes[-1], abs(d1))
    growing = len(series) >= 2 and abs(series[-1][1]) >= abs(series[-2][1])
    kept = 0
    for k in range(1, len(lobes)):
        if lobes[k] >= floor * lobes[0] or (k == len(lobes) - 1 and growing):
            kept += 1
        else:
            break
    return crossings[:kept]


def deformation(fluid, n):
    xs = [tuple(float(c) for c in fluid.getPosition(i)) for i in range(n)]
    c = [sum(p[a] for p in xs) / n for a in range(3)]
    zz = sum((p[2] - c[2]) ** 2 for p in xs) / n
    xy = sum(0.5 * ((p[0] - c[0]) ** 2 + (p[1] - c[1]) ** 2) for p in xs) / n
    return zz - xy, c


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--positions", required=True)
    ap.add_argument("--method", choices=sorted(METHODS), default="dfsph")
    ap.add_argument("--gamma", type=float, default=0.182924,
                    help="Akinci 2013 coefficient (Droplet's for sigma = 1 N/m, h = 0.025 m)")
    ap.add_argument("--sigma", type=float, default=1.0, help="for Rayleigh's period only")
    ap.add_argument("--nu", type=float, default=2e-4, help="kinematic viscosity (m^2/s)")
    ap.add_argument("--eps", type=float, default=0.5,
                    help="strain rate of the mode-2 flow (1/s; 0.1 is the validation's small swing)")
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--every", type=float, default=0.05)
    ap.add_argument("--settle", type=float, default=0.0,
                    help="seconds at rest before the flow starts (as SETTLE in Droplet's "
                         "example); times are then counted from the start of the flow")
    args = ap.parse_args()
    positions = read_positions(args.positions)
    spacing = spacing_of(positions)
    block, counts = cube_block(positions, spacing)
    scene = make_scene([block], spacing, args.method, args.gamma, args.nu, args.dt)

    import pysplishsplash as sph  # after the argument check: the import is slow

    json_out = common.json_stdout()
    base, out_dir, _ = common.init_simulator(sph, scene)
    sim, fluid, tm = common.current(sph)
    total = fluid.numActiveParticles()
    n = len(positions)
    assert total >= n, (total, n)
    methods = {e.name: e.id for e in fluid.getEnumValues(fluid.SURFACE_TENSION_METHOD)}
    assert methods.get("Akinci et al. 2013") == 2, methods
    gamma_read = fluid.getSurfaceTensionBase().getValueFloat(
        sph.SurfaceTension_Akinci2013.SURFACE_TENSION)
    assert abs(gamma_read - args.gamma) <= 1e-6 * args.gamma, (gamma_read, args.gamma)
    support = sim.getSupportRadius()
    for i in range(total):
        if i < n:
            x, y, z = positions[i]
            fluid.setPosition(i, [x, y, z])
            e = args.eps
            flow = [-e * x, -e * y, 2 * e * z] if args.settle <= 0.0 else [0.0, 0.0, 0.0]
            fluid.setVelocity(i, flow)
        else:
            fluid.setPosition(i, parked(i - n, support))
            fluid.setVelocity(i, [0.0, 0.0, 0.0])

    settle = round(args.settle / args.dt)
    steps = settle + round(args.duration / args.dt)
    every = max(1, round(args.every / args.dt))
    series = [] if settle else [(0.0, deformation(fluid, n)[0])]
    wall0 = time.perf_counter()

    def on_step(k):
        if settle and k == settle:
            # The mode-2 flow about the centre of mass, added to the settled velocities.
            d, c = deformation(fluid, n)
            for i in range(n):
                x, y, z = (float(q) - c0 for q, c0 in zip(fluid.getPosition(i), c))
                v = [float(q) for q in fluid.getVelocity(i)]
                e = args.eps
                fluid.setVelocity(i, [v[0] - e * x, v[1] - e * y, v[2] + 2 * e * z])
            series.append((0.0, d))
            json_out.write(json.dumps({"code": "splishsplash", "settled": args.settle,
                                       "deformation": d}) + "\n")
        elif k > settle and ((k - settle) % every == 0 or k == steps):
            d, c = deformation(fluid, n)
            t = round((k - settle) * args.dt, 9)
            series.append((t, d))
            v2 = sum(sum(float(q) ** 2 for q in fluid.getVelocity(i)) for i in range(n)) / n
            json_out.write(json.dumps({"code": "splishsplash", "method": args.method,
                                       "t": t, "deformation": d, "com": c,
                                       "rms": math.sqrt(v2)}) + "\n")
            json_out.flush()

    taken = common.run_steps(sph, base, steps, on_step)
    wall_seconds = time.perf_counter() - wall0
    every_crossing = oscillation_crossings(series, 0.0)
    crossings = oscillation_crossings(series, CROSSING_FLOOR)
    period = (2.0 * (crossings[-1] - crossings[0]) / (len(crossings) - 1)
              if len(crossings) >= 2 else None)
    extrema = oscillation_extrema(series, EXTREMA_HYSTERESIS)
    extrema_period = (2.0 * (extrema[-1] - extrema[0]) / (len(extrema) - 1)
                      if len(extrema) >= 3 else None)
    rayleigh = 2.0 * math.pi / math.sqrt(8.0 * args.sigma / (RHO_0 * RADIUS ** 3))
    peak = max(series, key=lambda s: s[1])
    record = {
        "code": "splishsplash", "version": "pysplishsplash 2.19.0", "summary": True,
        "method": args.method, "particles": n, "parked_particles": total - n,
        "spacing": spacing,
        "surface_tension_method": fluid.getSurfaceTensionMethod(),
        "surface_tension_methods": methods, "gamma": args.gamma, "nu": args.nu,
        "settle": args.settle,
        **common.particle_report(sim, fluid), "dt": args.dt, "steps": taken,
        "peak": {"t": peak[0], "deformation": peak[1]},
        "zero_crossings": crossings, "all_zero_crossings": every_crossing,
        "period": period, "rayleigh_period": rayleigh, "eps": args.eps,
        "extrema": extrema, "extrema_period": extrema_period,
        "threads": common.threads(), "wall_seconds": round(wall_seconds, 2),
    }
    common.emit(base, out_dir, json_out, record)


if __name__ == "__main__":
    main()
