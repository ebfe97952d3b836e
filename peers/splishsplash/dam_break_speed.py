"""Time to solution of a 25,000-particle dam break in SPlisHSPlasH (pysplishsplash 2.19.0),
issue #13 item 3; peers/dam_break_speed.sh runs it next to Droplet.

Scene: a closed cube box of side 1 m centred at the origin; a water column x in [-0.5, 0],
y in [-0.5, 0.3], z in [-0.25, 0.25] on a cubic lattice of spacing 0.02 m with nodes at
the cell centres (25 x 40 x 25 = 25,000 particles); particle radius 0.01 m, support
radius 0.04 m. DFSPH, both solvers to 0.1 % (minIterations 2), "Standard" viscosity
nu = 0.001 m^2/s (Droplet's mu = 1 Pa s) on fluid and walls. One layer of Akinci 2012
wall particles with the faces 0.75 spacings outside the box (no first-step kick, see
dam_break_front.py). Adaptive step with BK17's rule as Droplet's default:
cflMethod 1 with cflFactor 1, i.e. dt = 0.4 d / max|v + a dt| (d = 2 r = the spacing),
at most 5 ms, starting at 1 ms. Runs until t >= --duration (default 1 s).

Prints one JSON object on stdout: steps, wall seconds of the stepping (not the set-up),
simulated seconds per wall second, seconds per step, mean iterations, largest density
error at the end. Run with LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0;
threads: OMP_NUM_THREADS.

usage: dam_break_speed.py [--duration S] [--cfl-factor F]
"""

import argparse
import time

import common

SPACING = 0.02
FLUID = ([-0.5, -0.5, -0.25], [0.0, 0.3, 0.25])
RHO_0 = 1000.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--cfl-factor", type=float, default=1.0,
                    help="SPlisHSPlasH's cflFactor: 1 is 0.4 d / v (BK17), its default 0.5")
    args = ap.parse_args()
    block, counts, first = common.lattice_fluid_block(*FLUID, SPACING)
    scene = {
        "Configuration": common.configuration(
            0.5 * SPACING, 1e-3, 4, 9.81,
            cflMethod=1, cflFactor=args.cfl_factor, cflMaxTimeStepSize=5e-3,
            cflMinTimeStepSize=1e-5, DFSPH=dict(common.DFSPH_SETTINGS)),
        "Materials": [common.standard_viscosity_material(1e-3, RHO_0)],
        "RigidBodies": [common.wall_rigid_body(1.0 + 2.0 * 0.75 * SPACING)],
        "FluidBlocks": [block],
    }
    json_out = common.json_stdout()
    import pysplishsplash as sph  # after the argument check: the import is slow

    base, out_dir, _ = common.init_simulator(sph, scene)
    sim, fluid, tm = common.current(sph)
    n = fluid.numActiveParticles()
    iterations = common.DfsphIterations(sph, sim.getTimeStep())
    taken = [0]

    def callback():
        taken[0] += 1
        iterations.add()
        if tm.getTime() >= args.duration:
            base.setValueFloat(base.STOP_AT, tm.getTime() * 0.5)

    base.setTimeStepCB(callback)
    wall0 = time.perf_counter()
    base.runSimulation()
    wall = time.perf_counter() - wall0
    m = fluid.numActiveParticles()
    max_err = max(float(fluid.getDensity(i)) / RHO_0 - 1.0 for i in range(m))
    out = {
        "code": "splishsplash",
        "particles": n,
        "lattice_counts": counts,
        "cfl_factor": args.cfl_factor,
        "steps": taken[0],
        "simulated": tm.getTime(),
        "wall_seconds": round(wall, 3),
        "sim_seconds_per_wall_second": tm.getTime() / wall,
        "seconds_per_step": wall / max(1, taken[0]),
        **iterations.means(taken[0]),
        "max_density_error_end_pct": 100.0 * max_err,
        "threads": common.threads(),
    }
    common.emit(base, out_dir, json_out, out)


if __name__ == "__main__":
    main()
