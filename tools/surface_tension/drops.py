"""The resting akinci2013 drop of the scripts here (akinci_pressure.py, drop_profile.py):
a lattice ball of radius R in zero gravity, WCSPH with sound_speed = 10 or another solver."""


def drop_scene(solver, spacing, radius, sigma, viscosity):
    """Scene TOML of the drop: support radius 2 spacings, 0.5 ms steps (at most 2 ms)."""
    h = 2 * spacing
    return f"""version = 1
[simulation]
particle_spacing = {spacing}
support_radius = {h}
time_step = 5e-4
[material]
stiffness = 100.0
viscosity = {viscosity}
surface_tension = {sigma}
surface_tension_method = "akinci2013"
surface_threshold = {0.3/h}
[solver]
pressure = "{solver}"
sound_speed = 10.0
max_time_step = 2e-3
[container]
size = {max(0.6, 4*radius)}
[gravity]
mode = "off"
[[fluid]]
shape = "sphere"
center = [0.0, 0.0, 0.0]
radius = {radius}
"""
