"""The resting layer of issue #13 in SPlisHSPlasH (pysplishsplash 2.19.0 wheel).

Scene, as crates/droplet/examples/resting_tank.rs: a closed cube box of side 0.5 m
centred at the origin; water filling x, z in [-0.23, 0.23], y in [-0.25, 0.01] on a cubic
lattice of spacing 0.02 m whose nodes are the cell centres (x = -0.22 + 0.02 k, 23 x 13 x
23 = 6,877 particles); particle radius 0.01 m, so support radius h = 4 r = 0.04 m.
DFSPH (maxError 0.1 %, maxErrorV 0.1 %), fixed time step (no CFL), gravity -9.81 m/s^2
along y, "Standard" viscosity with kinematic viscosity --nu on the fluid and the walls.
Walls: one layer of Akinci 2012 boundary particles sampled on a box mesh whose faces
sit half a spacing outside the 0.5 m box (at +-0.26 m), as run.py does.

Every 0.25 s prints one JSON line (r.m.s. and max speed, mean and max of rho/rho_0 - 1
in %, centre-of-mass height), then a summary line with "summary": true. Densities are
those the step computed at its start, as in Droplet's report.

Run with LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0 (see run.py); threads:
OMP_NUM_THREADS.

usage: resting_tank.py [--nu NU] [--duration S] [--dt DT] [--every S]
"""

import argparse
import json
import math
import sys
import time

import common

SPACING = 0.02
FLUID = ([-0.23, -0.25, -0.23], [0.23, 0.01, 0.23])  # Droplet's [[fluid]] box
# --filled: the same water from wall to wall (25 x 11 x 25), as FILLED=1 in Droplet's example
FILLED = ([-0.25, -0.25, -0.25], [0.25, -0.03, 0.25])
BOX = 0.5
RHO_0 = 1000.0


def make_scene(nu, dt, fluid=FLUID):
    block, counts, first = common.lattice_fluid_block(*fluid, SPACING)  # 23, 13, 23
    wall = BOX + SPACING  # box.obj is the unit cube: faces at +-(0.25 + 0.01) m
    scene = {
        "Configuration": common.configuration(
            0.5 * SPACING, dt, 4,  # DFSPH
            # 2.16+ reads each solver's parameters from a block named after it
            DFSPH=dict(common.DFSPH_SETTINGS)),
        "Materials": [common.standard_viscosity_material(nu, RHO_0)],
        "RigidBodies": [common.wall_rigid_body(wall)],
        "FluidBlocks": [block],
    }
    return scene, counts, first


def scales(fluid, n):
    """The r.m.s. speed split as Droplet's example splits it (`SCALES=1`): the flow's (the
    mean velocity of 8 cm cells from the box's corner at -0.25 m) and the particles' own
    (about that mean)."""
    def cell(p):
        return tuple(min(6, max(0, math.floor((float(c) + 0.25) / 0.08))) for c in p)
    keys = [cell(fluid.getPosition(i)) for i in range(n)]
    vs = [[float(c) for c in fluid.getVelocity(i)] for i in range(n)]
    sums = {}
    for k, v in zip(keys, vs):
        s, m = sums.get(k, ([0.0, 0.0, 0.0], 0))
        sums[k] = ([a + b for a, b in zip(s, v)], m + 1)
    flow = own = 0.0
    # Own motion by region as the example's own_top / own_wall / own_bulk: the top 4 cm,
    # the rest within h = 0.04 m of a side wall or the floor, the others.
    ps = [[float(c) for c in fluid.getPosition(i)] for i in range(n)]
    top = max(p[1] for p in ps) - 0.04
    regions = [[0.0, 0], [0.0, 0], [0.0, 0]]
    for k, v, p in zip(keys, vs, ps):
        s, m = sums[k]
        mean = [a / m for a in s]
        flow += sum(a * a for a in mean)
        own_i = sum((a - b) ** 2 for a, b in zip(v, mean))
        own += own_i
        wall = min(0.25 - abs(p[0]), 0.25 - abs(p[2]), p[1] + 0.25)
        r = 0 if p[1] > top else (1 if wall < 0.04 else 2)
        regions[r][0] += own_i
        regions[r][1] += 1
    by_region = [(math.sqrt(a / max(c, 1)), c) for a, c in regions]
    return math.sqrt(flow / n), math.sqrt(own / n), by_region


def measure(fluid, n):
    v2 = [sum(float(c) ** 2 for c in fluid.getVelocity(i)) for i in range(n)]
    err = [float(fluid.getDensity(i)) / RHO_0 - 1.0 for i in range(n)]
    flow, own, by_region = scales(fluid, n)
    return {
        "rms": math.sqrt(sum(v2) / n),
        "rms_flow": flow,
        "rms_own": own,
        "own_top": by_region[0][0], "own_wall": by_region[1][0], "own_bulk": by_region[2][0],
        "n_top": by_region[0][1], "n_wall": by_region[1][1], "n_bulk": by_region[2][1],
        "max": math.sqrt(max(v2)),
        "mean_rho_err_pct": 100.0 * sum(err) / n,
        "max_rho_err_pct": 100.0 * max(err),
        "com_y": sum(float(fluid.getPosition(i)[1]) for i in range(n)) / n,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--nu", type=float, default=0.0, help="kinematic viscosity (m^2/s)")
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--every", type=float, default=0.25, help="sample interval (s)")
    ap.add_argument("--filled", action="store_true",
                    help="water from wall to wall (0.5 x 0.22 x 0.5 m) instead of the "
                         "0.46 x 0.26 x 0.46 m block that slumps into its 3 cm gaps")
    args = ap.parse_args()
    scene, counts, first = make_scene(args.nu, args.dt, FILLED if args.filled else FLUID)

    import pysplishsplash as sph  # after the argument check: the import is slow

    base, out_dir, _ = common.init_simulator(sph, scene)
    sim, fluid, tm = common.current(sph)
    n, lattice, methods = common.initial_fluid(fluid, first, SPACING)

    steps = round(args.duration / args.dt)
    every = round(args.every / args.dt)
    dfsph = sim.getTimeStep()
    iterations = common.DfsphIterations(sph, dfsph)
    wall0 = time.perf_counter()

    def on_step(k):
        iterations.add()
        if k % every == 0 or k == steps:
            # t from the step count: SPlisHSPlasH's float32 clock drifts (2.00004 s)
            row = {"code": "splishsplash", "nu": args.nu, "t": round(k * args.dt, 9),
                   "filled": args.filled}
            row.update(measure(fluid, n))
            print(json.dumps(row))
            sys.stdout.flush()

    taken = common.run_steps(sph, base, steps, on_step)
    wall_seconds = time.perf_counter() - wall0

    summary = {
        "code": "splishsplash",
        "version": "pysplishsplash 2.19.0",
        "summary": True,
        "nu": args.nu,
        "viscosity_method": fluid.getViscosityMethod(),
        "viscosity_methods": methods,
        **common.viscosity_report(sph, fluid),
        **common.dfsph_report(sph, dfsph),
        "dfsph_max_iterations": dfsph.getValueInt(sph.TimeStepDFSPH.MAX_ITERATIONS),
        "particles": n,
        "lattice_counts": counts,
        **lattice,
        "boundary_particles": sim.getBoundaryModel(0).numberOfParticles(),
        **common.particle_report(sim, fluid),
        "kernel": sim.getValueInt(sim.KERNEL_METHOD),
        "grad_kernel": sim.getValueInt(sim.GRAD_KERNEL_METHOD),
        "dt": tm.getTimeStepSize(),
        "steps": taken,
        **iterations.means(taken),
        "t_end": tm.getTime(),
        "threads": common.threads(),
        "wall_seconds": round(wall_seconds, 2),
    }
    print(json.dumps(summary))
    sys.stdout.flush()
    common.finish(base, out_dir)


if __name__ == "__main__":
    main()
