"""Density profile of resting akinci2013 drops: the mean rho / rho_0 of the particles in
shells of one spacing by their distance from the drop's centre, for each solver, after
DURATION seconds at rest in zero gravity (the drops of akinci_pressure.py).

usage: drop_profile.py SPACING RADIUS [DURATION] [SOLVER...]   (VISCOSITY in Pa s from the
environment, default 0.5; solvers default: wcsph dfsph). Needs the droplet Python module.
"""

import os
import sys
import numpy as np
import droplet
from drops import drop_scene

if len(sys.argv) < 3:
    sys.exit(__doc__)
s = float(sys.argv[1]); R = float(sys.argv[2])
T = float(sys.argv[3]) if len(sys.argv) > 3 else 3.0
solvers = sys.argv[4:] or ["wcsph", "dfsph"]
VISCOSITY = float(os.environ.get("VISCOSITY", "0.5"))
shells = {}
for solver in solvers:
    text = drop_scene(solver, s, R, 1.0, VISCOSITY)
    sim = droplet.Scene.from_toml(text).build(threads=2)
    while sim.time < T:
        sim.step(20)
    x = sim.positions.astype(np.float64)
    rho = sim.densities.astype(np.float64) / 1000.0
    r = np.linalg.norm(x - x.mean(0), axis=1)
    k = np.floor(r / s).astype(int)
    shells[solver] = [(rho[k == i].mean(), int((k == i).sum())) for i in range(k.max() + 1)]
print(f"mean rho / rho_0 by shell of {s} m from the centre (particles), R = {R} m, "
      f"{VISCOSITY} Pa s, after {T} s:")
print("| shell (m) | " + " | ".join(solvers) + " |")
print("|---|" + "---|" * len(solvers))
for i in range(max(len(v) for v in shells.values())):
    cells = [f"{v[i][0]:.4f} ({v[i][1]})" if i < len(v) else "-" for v in shells.values()]
    print(f"| {i * s:.4f}-{(i + 1) * s:.4f} | " + " | ".join(cells) + " |")
