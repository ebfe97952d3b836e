"""Droplet: a fast, validated SPH fluid simulator, from Python.

>>> import droplet
>>> scene = droplet.Scene.load("scenes/dam_break.toml")    # doctest: +SKIP
>>> sim = scene.build()                                     # doctest: +SKIP
>>> sim.run(0.5)                                            # doctest: +SKIP
>>> sim.frame()["positions"]                                # doctest: +SKIP

The API reference is docs/python.md in the repository; every class and function has a
docstring and type stubs (``_droplet.pyi``).
"""

from ._droplet import (
    FRAME_EXTENSIONS,
    MARTIN_MOYCE_FRONT,
    BlowUp,
    Mesh,
    Scene,
    SceneError,
    Simulation,
    StepReport,
    Viewer,
    __version__,
    mesh,
    view,
)

__all__ = [
    "FRAME_EXTENSIONS",
    "MARTIN_MOYCE_FRONT",
    "BlowUp",
    "Mesh",
    "Scene",
    "SceneError",
    "Simulation",
    "StepReport",
    "Viewer",
    "__version__",
    "mesh",
    "view",
]
