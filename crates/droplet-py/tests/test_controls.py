"""Controls: gravity, camera up, the box pose and the live parameters (the viewer's
set), each checked and each reaching the engine."""

import math
import warnings

import numpy as np
import pytest

import droplet


def test_gravity_modes(block):
    sim = block.build(threads=1)
    assert sim.gravity_mode == "fixed" and sim.gravity == [0.0, -9.81, 0.0]
    sim.set_gravity(mode="off")
    assert sim.gravity_mode == "off" and sim.gravity == [0.0, 0.0, 0.0]
    sim.set_gravity(mode="fixed")  # back to the last fixed vector
    assert sim.gravity == [0.0, -9.81, 0.0]
    sim.set_gravity((1.0, 0.0, 0.0))
    assert sim.gravity_mode == "fixed" and sim.gravity == [1.0, 0.0, 0.0]
    sim.set_gravity(mode="camera", magnitude=5.0)
    assert sim.gravity_mode == "camera"
    np.testing.assert_allclose(sim.gravity, [0.0, -5.0, 0.0])
    sim.camera_up = (3.0, 0.0, 4.0)
    np.testing.assert_allclose(sim.camera_up, [0.6, 0.0, 0.8], rtol=1e-6)
    np.testing.assert_allclose(sim.gravity, [-3.0, 0.0, -4.0], rtol=1e-6)


def test_bad_gravity_is_refused(block):
    sim = block.build(threads=1)
    with pytest.raises(ValueError, match="unknown gravity mode"):
        sim.set_gravity(mode="sideways")
    with pytest.raises(ValueError, match="give a gravity vector"):
        sim.set_gravity()
    with pytest.raises(ValueError, match="not mode=\"off\""):
        sim.set_gravity((0, 1, 0), mode="off")
    with pytest.raises(ValueError, match="finite"):
        sim.set_gravity((0, math.inf, 0))
    with pytest.raises(ValueError, match="three numbers"):
        sim.set_gravity((0, 1))
    with pytest.raises(ValueError, match="magnitude"):
        sim.set_gravity(mode="camera", magnitude=-1.0)
    with pytest.raises(ValueError, match="not be zero"):
        sim.camera_up = (0, 0, 0)
    assert sim.gravity == [0.0, -9.81, 0.0]


def test_gravity_reaches_the_engine(floating):
    off = floating.build(threads=1)
    on = floating.build(threads=1)
    on.set_gravity((0.0, -9.81, 0.0))
    off.step(40)
    on.step(40)
    # 20 ms of free fall: the centre of mass drops g t^2 / 2 = 2 mm.
    drop = off.center_of_mass[1] - on.center_of_mass[1]
    assert drop == pytest.approx(0.5 * 9.81 * 0.02**2, rel=0.1)


def test_the_box_pose(block):
    sim = block.build(threads=1)
    assert sim.box_rotation == [0.0, 0.0, 0.0, 1.0]
    assert sim.box_size == 1.0 and sim.box_center == [0.0, 0.0, 0.0]
    sim.box_rotation = (0.0, 0.0, 2.0, 2.0)  # normalised: 90 degrees about z
    np.testing.assert_allclose(sim.box_rotation, [0, 0, math.sqrt(0.5), math.sqrt(0.5)], rtol=1e-6)
    sim.box_rotation = (0.0, 0.0, 0.0, 1.0)
    sim.box_angular_velocity = (0.0, 0.0, 1.0)
    assert sim.box_angular_velocity == [0.0, 0.0, 1.0]
    sim.step(100)  # 0.05 s at 1 rad/s: 0.05 rad about z
    x, y, z, w = sim.box_rotation
    assert 2 * math.atan2(z, w) == pytest.approx(0.05, rel=1e-3)
    for bad in [(0, 0, 0, 0), (math.nan, 0, 0, 1)]:
        with pytest.raises(ValueError, match="not all zero"):
            sim.box_rotation = bad
    with pytest.raises(ValueError, match="finite"):
        sim.box_angular_velocity = (0, math.inf, 0)


def test_live_parameters(block):
    sim = block.build(threads=1)
    sim.viscosity = 2.0
    sim.surface_tension = 0.5
    sim.time_step = 2.5e-4  # first: 5e-4 s is above the CFL bound of k = 3000
    sim.stiffness = 3000.0
    sim.surface_tension_method = "zorilla2020"
    assert (sim.viscosity, sim.surface_tension, sim.stiffness, sim.time_step) == (2.0, 0.5, 3000.0, 2.5e-4)
    assert sim.surface_tension_method == "zorilla2020"
    params = sim.params
    assert params["viscosity"] == 2.0 and params["surface_tension_method"] == "zorilla2020"
    assert params["rest_density"] == 1000.0 and params["pressure_solver"] == "muller2003"
    assert sim.step().dt == 2.5e-4


def test_bad_parameters_are_refused_without_a_change(block):
    sim = block.build(threads=1)
    for name, value in [
        ("viscosity", -1.0),
        ("surface_tension", math.nan),
        ("stiffness", 0.0),
        ("time_step", -1e-4),
        ("time_step", math.inf),
    ]:
        before = getattr(sim, name)
        with pytest.raises(ValueError, match=f"{name} = .* is not valid"):
            setattr(sim, name, value)
        assert getattr(sim, name) == before
    with pytest.raises(ValueError, match="akinci2013") as info:
        sim.surface_tension_method = "smooth"
    assert "color_field" in str(info.value)
    assert sim.surface_tension_method == "akinci2013"


def test_a_time_step_above_the_cfl_bound_warns(block):
    sim = block.build(threads=1)
    with pytest.warns(RuntimeWarning, match="above the CFL bound"):
        sim.time_step = 5e-3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sim.time_step = 1e-4
