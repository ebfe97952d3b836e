"""Shared pieces of the SPlisHSPlasH (pysplishsplash 2.19.0 wheel) drivers.

run.py, resting_tank.py and dam_break_front.py build the same kind of scene (a fixed
step, Akinci 2012 wall particles sampled on box.obj, one regular FluidBlock) and drive
SimulatorBase the same way: write the scene JSON to a temporary directory, init,
initSimulation, then runSimulation() with a per-step callback that ends the run after a
given number of steps. This module holds those parts and the read-outs the validation
drivers share.

The functions that touch SPlisHSPlasH take the imported module as `sph`: the scripts
import pysplishsplash themselves, after the argument check (the import is slow) and, in
dam_break_front.py, after redirecting the C stdout.
"""

import json
import math
import os
import shutil
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
BOX_OBJ = os.path.join(HERE, "box.obj")  # the unit cube, faces at +-0.5

# DFSPH with both solvers to 0.1 % (2.16+ reads these from Configuration.DFSPH)
DFSPH_SETTINGS = {
    "minIterations": 2,
    "maxIterations": 100,
    "maxError": 0.1,  # %
    "enableDivergenceSolver": True,
    "maxIterationsV": 100,
    "maxErrorV": 0.1,  # %
}


def configuration(particle_radius, dt, method, gravity=9.81, **extra):
    """The scene's "Configuration": fixed step (no CFL), gravity along -y, Akinci 2012
    boundary particles, no exports, no z-sort; `extra` keys come after these."""
    config = {
        "particleRadius": particle_radius,
        "timeStepSize": dt,
        "cflMethod": 0,
        "simulationMethod": method,
        "gravitation": [0.0, -gravity, 0.0],
        "boundaryHandlingMethod": 0,  # Akinci 2012 particles
        "enableZSort": False,
        "enablePartioExport": False,
        "enableVTKExport": False,
        "enableRigidBodyExport": False,
        "enableStateExport": False,
        "numberOfStepsPerRenderUpdate": 1,
        "pause": False,
    }
    config.update(extra)
    return config


def standard_viscosity_material(nu, rho_0):
    """The fluid's material: "Standard" viscosity nu on the fluid and the walls, no
    surface tension, vorticity, drag or elasticity."""
    return {
        "id": "Fluid",
        "density0": rho_0,
        "viscosityMethod": 1,  # Standard (checked by standard_viscosity_methods)
        "Standard viscosity": {"viscosity": nu, "viscosityBoundary": nu},
        "surfaceTensionMethod": 0,
        "vorticityMethod": 0,
        "dragMethod": 0,
        "elasticityMethod": 0,
    }


def wall_rigid_body(scale):
    """The closed box: a static wall sampled (regular triangle sampling) on box.obj
    scaled by `scale`, so that its faces sit at +-scale / 2."""
    return {
        "geometryFile": BOX_OBJ,
        "translation": [0.0, 0.0, 0.0],
        "rotationAxis": [1.0, 0.0, 0.0],
        "rotationAngle": 0.0,
        "scale": [scale, scale, scale],
        "isDynamic": False,
        "isWall": True,
        "samplingMode": 1,  # regular triangle sampling
    }


def fluid_block(start, end):
    """A regularly sampled (denseMode 0) FluidBlock of the "Fluid" material."""
    return {
        "id": "Fluid",
        "denseMode": 0,
        "start": start,
        "end": end,
        "translation": [0.0, 0.0, 0.0],
        "scale": [1.0, 1.0, 1.0],
    }


def lattice_fluid_block(lo, hi, spacing):
    """Droplet's lattice for the fluid box [lo, hi]: nodes at the cell centres,
    lo + (k + 1/2) spacing, round((hi - lo) / spacing) per axis, as a FluidBlock.

    SPlisHSPlasH's regular block sampling (denseMode 0) puts particles at
    start + d, start + 2 d, ..., end - d with d = 2 r = spacing: start one spacing
    before the first node and end one spacing after the last.
    Returns (block, counts, first node)."""
    counts = [round((b - a) / spacing) for a, b in zip(lo, hi)]
    first = [a + 0.5 * spacing for a in lo]  # cell centres, as Droplet
    start = [f - spacing for f in first]
    end = [f + n * spacing for f, n in zip(first, counts)]
    return fluid_block(start, end), counts, first


def init_simulator(sph, scene):
    """Write `scene` to scene.json in a new temporary directory (also the output
    directory), create a SimulatorBase without GUI on it and initialise the simulation.
    Returns (base, out_dir, seconds spent in initSimulation())."""
    out_dir = tempfile.mkdtemp(prefix="droplet-peers-sph-")
    scene_file = os.path.join(out_dir, "scene.json")
    with open(scene_file, "w") as f:
        json.dump(scene, f, indent=2)
    base = sph.Exec.SimulatorBase()
    base.init(
        sceneFile=scene_file,
        useCache=False,
        outputDir=out_dir,
        initialPause=False,
        useGui=False,
        stopAt=1.0e9,
    )
    t_init = time.perf_counter()
    base.initSimulation()
    return base, out_dir, time.perf_counter() - t_init


def run_steps(sph, base, steps, on_step):
    """Run the simulation for `steps` steps, calling on_step(k) after step k = 1, 2, ...

    runSimulation() does the deferred boundary initialisation, then calls
    timeStepNoGUI() until stopAt; after step `steps` the callback ends the run by moving
    stopAt below the current time. Returns the number of steps taken."""
    tm = sph.TimeManager.getCurrent()
    taken = [0]

    def callback():
        taken[0] += 1
        k = taken[0]
        on_step(k)
        if k == steps:  # end the run: runSimulation() stops once time > stopAt
            base.setValueFloat(base.STOP_AT, tm.getTime() * 0.5)

    base.setTimeStepCB(callback)
    base.runSimulation()
    return taken[0]


def current(sph):
    """The current Simulation, its fluid model 0 and the TimeManager."""
    sim = sph.Simulation.getCurrent()
    return sim, sim.getFluidModel(0), sph.TimeManager.getCurrent()


def initial_fluid(fluid, first, spacing):
    """After initSimulation(): the number of fluid particles, lattice_report() and the
    checked viscosity-method enum (standard_viscosity_methods())."""
    n = fluid.numActiveParticles()
    return n, lattice_report(fluid, n, first, spacing), standard_viscosity_methods(fluid)


def finish(base, out_dir):
    base.cleanup()
    shutil.rmtree(out_dir, ignore_errors=True)


def threads():
    return int(os.environ.get("OMP_NUM_THREADS", os.cpu_count() or 1))


def standard_viscosity_methods(fluid):
    """The wheel's viscosity-method enum, checked to have "Standard viscosity" = 1."""
    methods = {e.name: e.id for e in fluid.getEnumValues(fluid.VISCOSITY_METHOD)}
    assert methods.get("Standard viscosity") == 1, methods
    return methods


def lattice_report(fluid, n, first, spacing):
    """Where the initial particles are, and does the block land exactly on Droplet's
    lattice (largest distance of a coordinate from its lattice node)?"""
    lattice_offset = max(
        abs((float(p) - f0) / spacing - round((float(p) - f0) / spacing))
        for i in range(n)
        for p, f0 in zip(fluid.getPosition(i), first)
    ) * spacing
    return {
        "lattice_min": [min(float(fluid.getPosition(i)[a]) for i in range(n))
                        for a in range(3)],
        "lattice_max": [max(float(fluid.getPosition(i)[a]) for i in range(n))
                        for a in range(3)],
        "max_offset_from_droplet_lattice": lattice_offset,
    }


def viscosity_report(sph, fluid):
    visc = fluid.getViscosityBase()
    return {
        "viscosity": visc.getValueFloat(sph.Viscosity_Standard.VISCOSITY_COEFFICIENT),
        "viscosity_boundary": visc.getValueFloat(
            sph.Viscosity_Standard.VISCOSITY_COEFFICIENT_BOUNDARY),
    }


def dfsph_report(sph, dfsph):
    return {
        "dfsph_max_error_pct": dfsph.getValueFloat(sph.TimeStepDFSPH.MAX_ERROR),
        "dfsph_max_error_v_pct": dfsph.getValueFloat(sph.TimeStepDFSPH.MAX_ERROR_V),
    }


def particle_report(sim, fluid):
    return {
        "particle_radius": sim.getValueFloat(sim.PARTICLE_RADIUS),
        "support_radius": sim.getSupportRadius(),
        "particle_mass": float(fluid.getMass(0)),
    }


class DfsphIterations:
    """Sums DFSPH's density and divergence solver iterations over the steps."""

    def __init__(self, sph, dfsph):
        self.sph, self.dfsph = sph, dfsph
        self.iters = self.iters_v = 0

    def add(self):
        self.iters += self.dfsph.getValueInt(self.sph.TimeStepDFSPH.SOLVER_ITERATIONS)
        self.iters_v += self.dfsph.getValueInt(self.sph.TimeStepDFSPH.SOLVER_ITERATIONS_V)

    def means(self, steps):
        return {
            "mean_density_iterations": self.iters / max(1, steps),
            "mean_divergence_iterations": self.iters_v / max(1, steps),
        }


def json_stdout():
    """SPlisHSPlasH logs to the C stdout: point that at stderr and return a writer on the
    original stdout, which then carries only the script's JSON."""
    sys.stdout.flush()
    out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    return out


def emit(base, out_dir, json_out, record):
    """Clean up the simulator and write `record` as one JSON line on `json_out`."""
    finish(base, out_dir)
    sys.stdout.flush()
    json_out.write(json.dumps(record) + "\n")
    json_out.flush()
