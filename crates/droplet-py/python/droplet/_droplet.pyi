"""Type stubs of the extension module (src/*.rs). Units are SI throughout; arrays are
float32 (positions, velocities, densities, pressures, mesh vertices) or uint32 (ids,
triangles). The full reference is docs/python.md."""

import os
from typing import Any, Callable, Dict, Iterator, List, Literal, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

_Path = Union[str, "os.PathLike[str]"]
_Vector = Union[Sequence[float], npt.ArrayLike]
_Float32Array = npt.NDArray[np.float32]
_UInt32Array = npt.NDArray[np.uint32]

__all__ = [
    "BlowUp",
    "FRAME_EXTENSIONS",
    "MARTIN_MOYCE_FRONT",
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
__version__: str
FRAME_EXTENSIONS: List[str]
"""Extensions `Simulation.write` takes: `.ply` (binary PLY), `.vtp` (VTK PolyData), `.usda`
(USD Points), `.bgeo.gz` (Houdini BGEO)."""
MARTIN_MOYCE_FRONT: List[Tuple[float, float]]
"""Martin & Moyce (1952) dam-break surge front: (T = t sqrt(2 g / a), Z = x_front / a)."""

class SceneError(ValueError):
    """A scene that does not parse or validate."""

    file: str
    """The file, or `<string>` / `<dict>` / the name given to `Scene.from_toml`."""
    line: int
    """1-based line of the offending key; 0 if the file could not be read."""
    key: str
    """Dotted key path, such as `material.stiffness` or `fluid[1].radius`."""
    message: str
    """What is wrong and what would be valid."""

class BlowUp(RuntimeError):
    """A step found the state broken; the simulation keeps the broken state."""

    step: int
    """The step that produced it (1-based)."""
    time: float
    """Simulated time (s)."""
    particle: int
    """Stable id of the first bad particle."""
    what: str
    """What is wrong with it."""
    cause: str
    """The likely cause."""

@final
class Scene:
    """A parsed and validated scene (docs/scene-format.md has every key)."""

    @staticmethod
    def load(path: _Path) -> Scene:
        """Reads and validates a scene file; relative paths in it are resolved against its folder."""
    @staticmethod
    def from_toml(text: str, *, name: Optional[str] = None, base_dir: Optional[_Path] = None) -> Scene:
        """Parses and validates scene TOML text (`name` labels it in errors)."""
    @staticmethod
    def from_dict(d: Dict[str, Any], *, base_dir: Optional[_Path] = None) -> Scene:
        """A scene from a dict shaped like the TOML file (None values are refused)."""
    @staticmethod
    def default() -> Scene:
        """The built-in default scene."""
    def build(self, threads: Optional[int] = None, backend: str = "cpu") -> Simulation:
        """A simulation on `backend`: "cpu" with `threads` workers (None: one per core),
        or "gpu" (wgpu compute; arrays in id order, no set_positions / set_velocities;
        unsupported methods raise ValueError, no adapter RuntimeError)."""
    @property
    def origin(self) -> str:
        """The file path, `<string>` (or the name given to `from_toml`), or `<dict>`."""
    @property
    def name(self) -> Optional[str]:
        """The scene's `name` key."""
    @property
    def toml(self) -> str:
        """The scene's TOML text (for `from_dict`, the TOML the dict became)."""
    @property
    def duration(self) -> float:
        """`simulation.duration` (s)."""
    @property
    def particle_spacing(self) -> float:
        """`simulation.particle_spacing` (m)."""
    @property
    def sampled_particles(self) -> int:
        """Fluid particles the scene samples (before obstacles remove any)."""

@final
class StepReport:
    """What one step measured."""

    step: int
    """Steps taken so far, this one included."""
    time: float
    """Simulated time after the step (s)."""
    dt: float
    """The time step used (s)."""
    max_density_error: float
    """Largest relative compression (rho - rho_0) / rho_0 at the start of the step."""
    average_density_error: float
    """Average relative compression at the start of the step."""
    max_speed: float
    """Largest particle speed after the step (m/s)."""
    cfl_exceeded: bool
    """Whether the time step exceeded the CFL bound of this step's speeds."""
    cfl_time_step: float
    """The CFL bound of this step (s)."""
    density_iterations: Optional[int]
    """Iterations of the density solve (DFSPH); None for the other solvers."""
    density_solve_error: Optional[float]
    """Average density error at the end of that solve."""
    divergence_iterations: Optional[int]
    """Iterations of DFSPH's divergence solve; None for the other solvers."""
    divergence_solve_error: Optional[float]
    """Average divergence error at the end of that solve."""
    converged: bool
    """Whether every solve of the step reached its tolerance (True without solves)."""
    boundary_corrections: int
    """Fluid particles put back out of obstacles by the safety net."""
    wall_clamps: int
    """Fluid particles clamped back into the box."""
    def as_dict(self) -> Dict[str, Any]:
        """The fields as a dict."""

@final
class Simulation:
    """A running simulation (make one with `Scene.build`). The state arrays are in the
    engine's current order (see `ids`), copied once per state and read-only; `frame()`
    is in particle-id order."""

    def step(self, n: int = 1) -> StepReport:
        """Advances `n` steps with the GIL released; Ctrl-C stops between steps."""
    def run(
        self,
        duration: float,
        every: Optional[float] = None,
        callback: Optional[Callable[[Simulation], Optional[bool]]] = None,
        progress: bool = True,
    ) -> StepReport:
        """Simulates `duration` more seconds; `callback(sim)` every `every` simulated
        seconds (every step if None; returning False stops); a progress bar on stderr."""
    @property
    def positions(self) -> _Float32Array:
        """(n, 3) positions (m), engine order, read-only."""
    @property
    def velocities(self) -> _Float32Array:
        """(n, 3) velocities (m/s), engine order, read-only."""
    @property
    def densities(self) -> _Float32Array:
        """(n,) densities (kg/m^3), engine order, read-only."""
    @property
    def pressures(self) -> _Float32Array:
        """(n,) pressures (Pa), engine order, read-only."""
    @property
    def ids(self) -> _UInt32Array:
        """(n,) stable ids: row k of the state arrays is particle ids[k]."""
    def frame(self) -> Dict[str, Any]:
        """positions, velocities, densities, pressures in id order; step; time (s)."""
    def set_positions(self, positions: npt.ArrayLike, *, by_id: bool = False) -> None:
        """Replaces the (n, 3) positions (m): engine order, or id order with by_id."""
    def set_velocities(self, velocities: npt.ArrayLike, *, by_id: bool = False) -> None:
        """Replaces the (n, 3) velocities (m/s): engine order, or id order with by_id."""
    def write(self, path: _Path) -> None:
        """Writes the frame, the format by extension (FRAME_EXTENSIONS)."""
    @property
    def last_report(self) -> StepReport:
        """The last step's report."""
    @property
    def time(self) -> float:
        """Simulated time (s)."""
    @property
    def step_count(self) -> int:
        """Steps taken."""
    @property
    def threads(self) -> int:
        """Worker threads."""
    def __len__(self) -> int:
        """Number of fluid particles."""
    @property
    def momentum(self) -> Tuple[float, float, float]:
        """Total momentum (kg m/s)."""
    @property
    def center_of_mass(self) -> Tuple[float, float, float]:
        """Centre of mass (m)."""
    @property
    def particles_outside(self) -> int:
        """Fluid particles outside the walls (0 unless something broke)."""
    @property
    def particle_mass(self) -> float:
        """Mass of each particle (kg)."""
    @property
    def params(self) -> Dict[str, Any]:
        """The parameters in effect (read-only)."""
    @property
    def gravity(self) -> List[float]:
        """The gravity vector of the next step (m/s^2)."""
    @property
    def gravity_mode(self) -> Literal["fixed", "off", "camera"]:
        """How gravity is set."""
    def set_gravity(
        self,
        vector: Optional[_Vector] = None,
        *,
        mode: Optional[Literal["fixed", "off", "camera"]] = None,
        magnitude: Optional[float] = None,
    ) -> None:
        """A fixed vector (m/s^2), mode="off", or mode="camera" (-magnitude * camera_up)."""
    @property
    def camera_up(self) -> List[float]:
        """The camera's up vector (normalised) that camera gravity follows."""
    @camera_up.setter
    def camera_up(self, up: _Vector) -> None: ...
    @property
    def box_rotation(self) -> List[float]:
        """The box's orientation, a unit quaternion (x, y, z, w)."""
    @box_rotation.setter
    def box_rotation(self, quaternion: Sequence[float]) -> None: ...
    @property
    def box_angular_velocity(self) -> List[float]:
        """The box's angular velocity (rad/s, world frame)."""
    @box_angular_velocity.setter
    def box_angular_velocity(self, omega: _Vector) -> None: ...
    @property
    def box_center(self) -> List[float]:
        """The box's centre (m)."""
    @property
    def box_size(self) -> float:
        """The box's edge length (m)."""
    @property
    def surface_tension(self) -> float:
        """Surface tension coefficient (N/m), >= 0."""
    @surface_tension.setter
    def surface_tension(self, value: float) -> None: ...
    @property
    def surface_tension_method(self) -> str:
        """akinci2013, color_field, color_field_conserving, zorilla2020, zorilla2020_conserving."""
    @surface_tension_method.setter
    def surface_tension_method(self, name: str) -> None: ...
    @property
    def viscosity(self) -> float:
        """Dynamic viscosity (Pa s), >= 0."""
    @viscosity.setter
    def viscosity(self, value: float) -> None: ...
    @property
    def stiffness(self) -> float:
        """Stiffness of the equation of state (m^2/s^2), > 0."""
    @stiffness.setter
    def stiffness(self, value: float) -> None: ...
    @property
    def time_step(self) -> float:
        """Time step (s), > 0; above the CFL bound it warns."""
    @time_step.setter
    def time_step(self, value: float) -> None: ...

@final
class Mesh:
    """A closed triangle mesh; unpacks as `vertices, triangles = mesh`."""

    @property
    def vertices(self) -> _Float32Array:
        """(m, 3) vertex positions (m), read-only."""
    @property
    def triangles(self) -> _UInt32Array:
        """(k, 3) vertex indices, counter-clockwise seen from outside, read-only."""
    @property
    def normals(self) -> _Float32Array:
        """(m, 3) unit outward vertex normals, read-only."""
    def write(self, path: _Path) -> None:
        """Writes the mesh, the format by extension: .ply, .obj, .vtp."""
    def __iter__(self) -> Iterator[npt.NDArray[Any]]:
        """vertices, then triangles."""

def mesh(
    positions: npt.ArrayLike,
    particle_radius: Optional[float] = None,
    *,
    smoothing_length: float = 2.0,
    cube_size: float = 0.5,
    iso_level: float = 0.6,
    decimate: bool = False,
    smoothing_iterations: int = 0,
    smoothing_beta: float = 0.5,
) -> Mesh:
    """The surface around (n, 3) positions (m) by marching cubes on the SPH density."""

@final
class Viewer:
    """A running live-viewer server (`view()`); stopped by `stop()` or when collected."""

    @property
    def url(self) -> str:
        """The page's address, http://127.0.0.1:PORT/."""
    @property
    def running(self) -> bool:
        """Whether the server still runs."""
    def stop(self) -> None:
        """Stops the server and its simulation (no-op when stopped)."""
    def wait(self) -> None:
        """Blocks until Ctrl-C (KeyboardInterrupt), then stops the server."""

def view(
    scene: Optional[_Path] = None,
    port: int = 0,
    threads: int = 0,
    speed: Optional[float] = None,
    open: bool = True,
) -> Viewer:
    """Starts the live viewer on a scene file (None: the built-in default scene), with the
    page built into the module; returns at once."""
