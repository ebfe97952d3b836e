"""Shared scenes of the package's tests: small (a few hundred to a few thousand
particles), so that the suite runs in seconds."""

from pathlib import Path

import pytest

import droplet

REPO = Path(__file__).resolve().parents[3]
SCENES = REPO / "scenes"


def block_toml(
    *,
    spacing: float = 0.02,
    size: float = 0.2,
    bottom: float = -0.5,
    extra: str = "",
    gravity: str = 'mode = "fixed"\nvector = [0.0, -9.81, 0.0]',
) -> str:
    """A cube of water of edge `size` (m) resting on the floor of a 1 m box (1000
    particles at the defaults), with `extra` TOML tables appended."""
    half = size / 2
    return f"""version = 1
name = "test block"
[simulation]
particle_spacing = {spacing}
time_step = 5e-4
[gravity]
{gravity}
[[fluid]]
shape = "box"
min = [{-half}, {bottom}, {-half}]
max = [{half}, {bottom + size}, {half}]
{extra}
"""


@pytest.fixture
def block() -> droplet.Scene:
    """1000 particles on the floor of the box."""
    return droplet.Scene.from_toml(block_toml(), name="block.toml")


@pytest.fixture
def floating() -> droplet.Scene:
    """1000 particles in the middle of the box, gravity off: nothing touches a wall."""
    return droplet.Scene.from_toml(
        block_toml(bottom=-0.1, gravity='mode = "off"'), name="floating.toml"
    )


@pytest.fixture
def big_block() -> droplet.Scene:
    """About 8000 particles: steps long enough to observe threads and signals."""
    return droplet.Scene.from_toml(block_toml(spacing=0.0125, size=0.25), name="big.toml")
