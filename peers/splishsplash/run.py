"""Time SPlisHSPlasH (pysplishsplash wheel) on a dam break laid out like `droplet bench`.

Scene: a fluid column 0.4 x 0.8 x 1 m in the corner of a closed 1 m box, lattice
spacing from the particle count (the same 18 x 36 x 45 = 29,160 lattice as Droplet for
--particles 31000), fixed time step (no CFL), no export, no GUI. Walls: particle-sampled
box mesh (Akinci et al. 2012), placed half a spacing outside the 1 m box, like the
salva bench. SPlisHSPlasH's support radius is fixed at 4 x particle radius = 2 x spacing.

Runs --warmup untimed steps, then --steps timed calls of SimulatorBase.timeStepNoGUI(),
and prints one JSON line with particle-steps per second.

The wheel's bundled libGLdispatch crashes on import next to the system libGLX
(segfault in __glDispatchInit); run with
    LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0
(bench.sh does). Threads: OMP_NUM_THREADS.

usage: run.py [--method wcsph|dfsph] [--particles N] [--steps S] [--warmup W]
              [--dt DT] [--no-extras] [--kernel default|muller]
              [--scene-out FILE]
"""

import argparse
import json
import math
import os
import sys
import time

import common

METHODS = {"wcsph": 0, "dfsph": 4}  # SPlisHSPlasH simulationMethod numbers


def lattice_counts(spacing):
    return [math.floor(length / spacing) for length in (0.4, 0.8, 1.0)]


def make_scene(method, particles, dt, extras):
    spacing = (0.4 * 0.8 * 1.0 / particles) ** (1.0 / 3.0)
    r = spacing / 2.0
    h = 4.0 * r  # fixed in SPlisHSPlasH
    if dt is None:
        # droplet bench's step: 0.3 of 0.4 h / (c + 4), c = sqrt(1000), h = 2.1 spacing
        dt = 0.3 * 0.4 * (2.1 * spacing) / (math.sqrt(1000.0) + 4.0)
    nx, ny, nz = lattice_counts(spacing)
    # SPlisHSPlasH's regular block sampling (denseMode 0) puts round(L/d) - 1 particles
    # per axis starting one diameter d inside the block; choose the block so the first
    # particle sits at -0.5 + r (a cell centre, as in Droplet and salva) and each axis
    # gets exactly the lattice count.
    lo = -0.5 + r - spacing
    block_min = [lo, lo, lo]
    block_max = [lo + (n + 1) * spacing for n in (nx, ny, nz)]
    # NOTE: 2.19 reads per-method settings only nested under Configuration.<method>; see resting_tank.py
    config = common.configuration(r, dt, METHODS[method])
    if method == "wcsph":
        # linear EOS p = B (rho/rho0 - 1) with B = k rho0 equals Droplet's p = k (rho - rho0)
        # with k = 1000 (c = sqrt(1000) m/s).
        config.update({"stiffness": 1000.0 * 1000.0, "exponent": 1.0})
    else:
        config.update(
            {
                "maxIterations": 100,
                "maxError": 0.01,
                "enableDivergenceSolver": True,
                "maxIterationsV": 100,
                "maxErrorV": 0.1,
            }
        )
    material = {"id": "Fluid", "density0": 1000.0}
    if extras:
        # Standard (Laplacian) viscosity, kinematic 3e-4 m^2/s (Droplet: mu = 0.3 Pa s);
        # Becker & Teschner 2007 cohesion surface tension (closest to a colour field).
        material.update(
            {
                "viscosityMethod": 1,
                "viscosity": 3.0e-4,
                "surfaceTensionMethod": 1,
                "surfaceTension": 0.2,
            }
        )
    else:
        material.update({"viscosityMethod": 0, "surfaceTensionMethod": 0})
    wall = 1.0 + spacing  # walls at +-(0.5 + r)
    scene = {
        "Configuration": config,
        "Materials": [material],
        "RigidBodies": [common.wall_rigid_body(wall)],
        "FluidBlocks": [common.fluid_block(block_min, block_max)],
    }
    return scene, spacing, h, dt, nx * ny * nz


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--method", choices=sorted(METHODS), default="wcsph")
    ap.add_argument("--particles", type=int, default=31000)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--dt", type=float, default=None)
    ap.add_argument("--no-extras", action="store_true")
    ap.add_argument("--kernel", choices=["default", "muller"], default="default")
    ap.add_argument("--scene-out", default=None, help="write the scene JSON here and exit")
    args = ap.parse_args()

    scene, spacing, h, dt, expected = make_scene(
        args.method, args.particles, args.dt, not args.no_extras
    )
    if args.scene_out:
        # for a scene file kept next to box.obj: path relative to the scene file
        rel = os.path.relpath(
            common.BOX_OBJ, os.path.dirname(os.path.abspath(args.scene_out)))
        scene["RigidBodies"][0]["geometryFile"] = rel
        with open(args.scene_out, "w") as f:
            json.dump(scene, f, indent=2)
            f.write("\n")
        return

    import pysplishsplash as sph  # after the argument check: the import is slow

    base, _, t_init = common.init_simulator(sph, scene)

    # The callback stamps every step; the run ends after warmup + steps + 1 of them.
    tm = sph.TimeManager.getCurrent()
    stamps = []

    def on_step(k):
        stamps.append((time.perf_counter(), tm.getTime()))

    if args.kernel == "muller":
        # poly6 density / spiky gradient, as Droplet; the scene's "kernel" keys are
        # overwritten by buildModel(), so set them here, before the first step.
        sim = sph.Simulation.getCurrent()
        sim.setValueInt(sim.KERNEL_METHOD, 2)
        sim.setValueInt(sim.GRAD_KERNEL_METHOD, 3)
    common.run_steps(sph, base, args.warmup + args.steps + 1, on_step)
    (t0, s0), (t1, s1) = stamps[args.warmup], stamps[args.warmup + args.steps]
    wall = t1 - t0
    sim_time = s1 - s0

    sim = sph.Simulation.getCurrent()
    fluid = sim.getFluidModel(0)
    n = fluid.numActiveParticles()
    kernel = sim.getValueInt(sim.KERNEL_METHOD)
    grad_kernel = sim.getValueInt(sim.GRAD_KERNEL_METHOD)

    # Average neighbours (fluid-fluid, itself included to match droplet bench's count).
    total = 0
    for i in range(n):
        total += sim.numberOfNeighbors(0, 0, i)
    avg_neigh = total / n + 1.0
    boundary = sim.getBoundaryModel(0)
    nb = boundary.numberOfParticles() if hasattr(boundary, "numberOfParticles") else None

    pos = [fluid.getPosition(i) for i in range(0, n, max(1, n // 1000))]
    bad = sum(1 for p in pos if not all(math.isfinite(c) and abs(c) < 0.6 for c in p))
    threads = common.threads()
    rate = n * args.steps / wall
    print(
        json.dumps(
            {
                "code": "SPlisHSPlasH (pysplishsplash 2.19.0)",
                "solver": args.method.upper(),
                "extras": not args.no_extras,
                "particles": n,
                "expected_lattice": expected,
                "boundary_particles": nb,
                "spacing": spacing,
                "h": h,
                "dt": dt,
                "time_step_after": tm.getTimeStepSize(),
                "simulated_seconds_timed": sim_time,
                "kernel_enum": kernel,
                "grad_kernel_enum": grad_kernel,
                "warmup": args.warmup,
                "steps": args.steps,
                "threads": threads,
                "init_seconds": round(t_init, 3),
                "seconds": round(wall, 4),
                "particle_steps_per_second": round(rate),
                "particle_steps_per_second_per_thread": round(rate / threads),
                "average_neighbours_end": round(avg_neigh, 2),
                "sampled_particles_outside_or_nan": bad,
            }
        )
    )
    sys.stdout.flush()
    base.cleanup()


if __name__ == "__main__":
    main()
