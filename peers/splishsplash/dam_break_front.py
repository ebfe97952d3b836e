"""Droplet's quick dam-break validation case in SPlisHSPlasH (pysplishsplash 2.19.0 wheel).

Scene, as crates/droplet/src/validation.rs, fn dam_break, Resolution::Quick: a closed
cube box of side 1 m centred at the origin; a water column x in [-0.5, -0.25],
y in [-0.5, 0.0], z in [-0.5, 0.5] (a = 0.25 m wide, 2a high, the full depth) on a cubic
lattice of spacing 0.025 m whose nodes are the cell centres (x = -0.4875 + 0.025 k,
10 x 20 x 40 = 8,000 particles); particle radius 0.0125 m, so support radius
h = 4 r = 0.05 m = 2 x spacing. Gravity -9.81 m/s^2 along y. DFSPH (maxError 0.1 %,
maxErrorV 0.1 %), fixed time step --dt (cflMethod 0; default 2e-3 s, Droplet's
maximum, at which its DFSPH run takes 170 steps). "Standard" viscosity with kinematic
viscosity nu = 0.001 m^2/s (Droplet's mu = 1 Pa s at rho_0 = 1000) on the fluid and on
the walls. Walls: one layer of Akinci 2012 boundary particles sampled on box.obj scaled
so that its faces sit --wall-gap spacings outside the 1 m box (default 0.5: at
+-0.5125 m, as resting_tank.py does).

Caveat (measured): with the default gap the initial lattice's bottom layer starts at
rho/rho_0 - 1 = +5.7 % on average (+6.4 % mid-depth, +10 % in the corners), so the first
pressure solve removes it in one step and shoots the toe out at ~4.5 m/s (9 m/s at
dt = 1 ms: the kick grows as 1/dt); the front then runs far ahead of Martin & Moyce.
With --wall-gap 0.75 the bottom layer starts at -9 % and there is no kick (max speed
after step 1 = g dt). The JSON's "first_step" records the bottom-layer and interior
density errors of the initial lattice and the max speed after the first step.

Run to t_end = 3 / sqrt(2 g / a) = 0.3385 s (steps = ceil(t_end / dt), as Droplet steps
while t < t_end). Front, as Droplet: after every step, the largest x among fluid
particles with y < -0.5 + 2 x spacing; Z = (front + 0.5) / a against T = t sqrt(2 g / a).
The series starts with (0, 1), as Droplet's does. Then, for each Martin & Moyce (1952)
point with T <= 2.51, Z linearly interpolated in T and its relative error, and the
largest relative error over T <= 2.5 (Droplet's metric).

Prints one JSON object on stdout (SPlisHSPlasH's own log goes to stderr). Run with
LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0 (see run.py); threads: OMP_NUM_THREADS.

usage: dam_break_front.py [--dt DT] [--nu NU] [--wall-gap SPACINGS]
"""

import argparse
import math
import time

import common

SPACING = 0.025
A = 0.25
G = 9.81
WALL_X = -0.5
FLUID = ([-0.5, -0.5, -0.5], [-0.5 + A, -0.5 + 2 * A, 0.5])  # Droplet's [[fluid]] box
BOX = 1.0
RHO_0 = 1000.0
T_SCALE = math.sqrt(2.0 * G / A)
T_END = 3.0 / T_SCALE
MARTIN_MOYCE = [(0.41, 1.11), (0.84, 1.22), (1.19, 1.44), (1.43, 1.67), (1.63, 1.89),
                (1.83, 2.11), (1.98, 2.33), (2.20, 2.56), (2.32, 2.78), (2.51, 3.00)]


def make_scene(nu, dt, wall_gap=0.5):
    block, counts, first = common.lattice_fluid_block(*FLUID, SPACING)  # 10, 20, 40
    # box.obj is the unit cube: faces at +-(0.5 + wall_gap x spacing) m
    wall = BOX + 2.0 * wall_gap * SPACING
    scene = {
        "Configuration": common.configuration(
            0.5 * SPACING, dt, 4, G, DFSPH=dict(common.DFSPH_SETTINGS)),  # DFSPH
        "Materials": [common.standard_viscosity_material(nu, RHO_0)],
        "RigidBodies": [common.wall_rigid_body(wall)],
        "FluidBlocks": [block],
    }
    return scene, counts, first


def interp(series, t):
    for (t0, z0), (t1, z1) in zip(series, series[1:]):
        if t0 <= t <= t1:
            return z0 + (t - t0) / max(t1 - t0, 1e-12) * (z1 - z0)
    return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dt", type=float, default=2e-3)
    ap.add_argument("--nu", type=float, default=1e-3, help="kinematic viscosity (m^2/s)")
    ap.add_argument("--wall-gap", type=float, default=0.5,
                    help="wall mesh faces this many spacings outside the 1 m box")
    args = ap.parse_args()
    scene, counts, first = make_scene(args.nu, args.dt, args.wall_gap)
    wall_face = 0.5 * scene["RigidBodies"][0]["scale"][0]

    # SPlisHSPlasH logs to C stdout: send that to stderr, keep stdout for the JSON
    json_out = common.json_stdout()

    import pysplishsplash as sph  # after the argument check: the import is slow

    base, out_dir, _ = common.init_simulator(sph, scene)
    sim, fluid, tm = common.current(sph)
    n, lattice, _ = common.initial_fluid(fluid, first, SPACING)

    init_pos = [[float(c) for c in fluid.getPosition(i)] for i in range(n)]
    init_y = [p[1] for p in init_pos]
    steps = math.ceil(T_END / args.dt - 1e-9)
    y_cut = -0.5 + 2.0 * SPACING
    dfsph = sim.getTimeStep()
    iterations = common.DfsphIterations(sph, dfsph)
    wall0 = time.perf_counter()
    state = {"series": [(0.0, 1.0)], "min_y": 1.0, "n_min": n}

    def on_step(k):
        iterations.add()
        m = fluid.numActiveParticles()
        state["n_min"] = min(state["n_min"], m)
        if k == 1:  # densities of the first step's start, i.e. of the initial lattice
            bottom = [float(fluid.getDensity(i)) / RHO_0 - 1.0 for i in range(m)
                      if abs(init_y[i] - first[1]) < 1e-4]
            interior = [float(fluid.getDensity(i)) / RHO_0 - 1.0 for i in range(m)
                        if all(f0 + 2.5 * SPACING < c < f0 + (nn - 3.5) * SPACING
                               for c, f0, nn in zip(init_pos[i], first, counts))]
            state["first_step"] = {
                "bottom_layer_rho_err_pct_mean": 100.0 * sum(bottom) / len(bottom),
                "interior_rho_err_pct_mean": 100.0 * sum(interior) / len(interior),
                "max_speed_after_step": max(
                    math.sqrt(sum(float(c) ** 2 for c in fluid.getVelocity(i)))
                    for i in range(m)),
            }
        front = -math.inf
        for i in range(m):
            p = fluid.getPosition(i)
            y = float(p[1])
            state["min_y"] = min(state["min_y"], y)
            if y < y_cut:
                front = max(front, float(p[0]))
        # t from the step count: SPlisHSPlasH's float32 clock drifts
        state["series"].append((k * args.dt * T_SCALE, (front - WALL_X) / A))

    taken = common.run_steps(sph, base, steps, on_step)
    wall_seconds = time.perf_counter() - wall0

    series = state["series"]
    table, worst = [], 0.0
    for t, z in MARTIN_MOYCE:
        zs = interp(series, t)
        err = None if zs is None else (zs - z) / z
        table.append({"T": t, "Z_mm": z, "Z": zs, "rel_err": err})
        if t <= 2.5:
            worst = max(worst, math.inf if err is None else abs(err))

    out = {
        "code": "splishsplash",
        "version": "pysplishsplash 2.19.0",
        "case": "dam_break quick",
        "dt": args.dt,
        "nu": args.nu,
        **common.viscosity_report(sph, fluid),
        **common.dfsph_report(sph, dfsph),
        "particles": n,
        "min_active_particles": state["n_min"],
        "lattice_counts": counts,
        **lattice,
        "wall_gap_spacings": args.wall_gap,
        "wall_face": wall_face,
        "boundary_particles": sim.getBoundaryModel(0).numberOfParticles(),
        "first_step": state.get("first_step"),
        **common.particle_report(sim, fluid),
        "steps": taken,
        "t_end": taken * args.dt,
        "t_end_clock": tm.getTime(),
        "min_fluid_y": state["min_y"],
        **iterations.means(taken),
        "threads": common.threads(),
        "wall_seconds": round(wall_seconds, 2),
        "largest_rel_err_T_le_2_5": worst,
        "martin_moyce": table,
        "dam_break_front": [[t, z] for t, z in series],
    }
    common.emit(base, out_dir, json_out, out)


if __name__ == "__main__":
    main()
