"""The dam break's surge front against Martin & Moyce (1952), from Python.

Runs scenes/dam_break.toml (a column a = 0.25 m wide and 2a high across the depth of a
1 m box; 15,000 particles) up to T = t sqrt(2 g / a) = 3, records the front every
0.05 in T, writes the curve as CSV and plots it against the experiment with
matplotlib (imported only for the plot; `pip install matplotlib`, or use --no-plot).

    python examples/python/dam_break_front.py                # scenes/dam_break.toml
    python examples/python/dam_break_front.py --quick        # 0.025 m spacing, ~8,000 particles
    python examples/python/dam_break_front.py --out front    # front.csv, front.png

The front is the largest x among the particles within two spacings of the floor (so that
single droplets splashing above do not count), relative to the left wall, over a; the
engine's `droplet validate` measures it the same way.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

import droplet

REPO = Path(__file__).resolve().parents[2]
G = 9.81
WIDTH = 0.25  # a (m): the column's width in scenes/dam_break.toml


def quick_scene() -> droplet.Scene:
    """scenes/dam_break.toml at a coarser spacing (a smaller, faster version)."""
    return droplet.Scene.from_dict(
        {
            "version": 1,
            "name": "dam break (quick)",
            "simulation": {"particle_spacing": 0.025, "time_step": 3.5e-4},
            "material": {"rest_density": 1000.0, "stiffness": 1000.0, "viscosity": 5.0},
            "container": {"size": 1.0, "restitution": 0.2},
            "fluid": [
                {"shape": "box", "min": [-0.5, -0.5, -0.5], "max": [-0.5 + WIDTH, 0.0, 0.5]}
            ],
        }
    )


def front(sim: droplet.Simulation, spacing: float) -> float:
    """Z = x_front / a: the largest x near the floor, from the left wall, over a."""
    floor = sim.box_center[1] - sim.box_size / 2
    wall = sim.box_center[0] - sim.box_size / 2
    x = sim.positions
    near_floor = x[:, 1] < floor + 2 * spacing
    return (float(x[near_floor, 0].max()) - wall) / WIDTH


def run(scene: droplet.Scene, t_end: float, threads: int | None, progress: bool):
    """(T, Z) every 0.05 in T up to `t_end`."""
    sim = scene.build(threads=threads)
    t_scale = math.sqrt(2 * G / WIDTH)
    curve = [(0.0, front(sim, scene.particle_spacing))]
    sim.run(
        t_end / t_scale,
        every=0.05 / t_scale,
        callback=lambda s: curve.append((s.time * t_scale, front(s, scene.particle_spacing))),
        progress=progress,
    )
    return curve


def largest_error(curve) -> float:
    """The largest relative error of Z against Martin & Moyce for T <= min(2.5, the run)."""
    t, z = np.array(curve).T
    errors = [
        abs(np.interp(t_ref, t, z) - z_ref) / z_ref
        for t_ref, z_ref in droplet.MARTIN_MOYCE_FRONT
        if t_ref <= min(2.5, t[-1])
    ]
    return max(errors) if errors else math.nan


def plot(curve, path: Path, label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, z = np.array(curve).T
    t_ref, z_ref = np.array(droplet.MARTIN_MOYCE_FRONT).T
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(t, z, label=f"droplet: {label}")
    ax.plot(t_ref, z_ref, "o", label="Martin & Moyce (1952)")
    ax.set_xlabel("T = t sqrt(2 g / a)")
    ax.set_ylabel("Z = x_front / a")
    ax.set_title("Dam break: surge front")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", type=Path, default=REPO / "scenes" / "dam_break.toml")
    parser.add_argument("--quick", action="store_true", help="0.025 m spacing instead of the scene")
    parser.add_argument("--t-end", type=float, default=3.0, help="last T (default 3)")
    parser.add_argument("--threads", type=int, default=None, help="worker threads (default: one per core)")
    parser.add_argument("--out", type=Path, default=Path("dam_break_front"), help="writes OUT.csv and OUT.png")
    parser.add_argument("--no-plot", action="store_true", help="only the CSV (no matplotlib needed)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)

    scene = quick_scene() if args.quick else droplet.Scene.load(args.scene)
    label = scene.name or scene.origin
    curve = run(scene, args.t_end, args.threads, not args.no_progress)
    csv_path = args.out.with_suffix(".csv")
    with open(csv_path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["T", "Z"])
        writer.writerows((f"{t:.4f}", f"{z:.4f}") for t, z in curve)
    print(f"{label}: {len(curve)} samples to T = {curve[-1][0]:.2f} in {csv_path}")
    print(f"largest relative error against Martin & Moyce (T <= 2.5): {100 * largest_error(curve):.1f} %")
    if not args.no_plot:
        png = args.out.with_suffix(".png")
        plot(curve, png, label)
        print(f"plot: {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
