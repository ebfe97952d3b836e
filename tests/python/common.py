"""Shared by the Python read-back tests: the small scene they run and a quiet runner."""

import subprocess


def water_block_scene(frames_per_second=None):
    """A 0.3 x 0.5 x 0.5 m block of water at 3 cm spacing in the default box, as TOML.

    `frames_per_second` adds an [output] table (the Blender test reads it back as the
    scene's frame rate).
    """
    output = "" if frames_per_second is None else (
        f"[output]\nframes_per_second = {frames_per_second}\n"
    )
    return (
        "version = 1\n"
        "[simulation]\n"
        "particle_spacing = 0.03\n"
        "time_step = 4e-4\n"
        f"{output}"
        "[[fluid]]\n"
        'shape = "box"\n'
        "min = [-0.5, -0.5, -0.5]\n"
        "max = [-0.2, 0.0, 0.0]\n"
    )


def run(*args):
    """Runs a command (arguments converted to strings), failing on a non-zero exit."""
    subprocess.run([str(a) for a in args], check=True, stdout=subprocess.DEVNULL)
