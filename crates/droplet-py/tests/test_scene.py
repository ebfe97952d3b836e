"""Scene: the three constructors, the default scene, build, and SceneError's
attributes."""

import numpy as np
import pytest

import droplet
from conftest import SCENES, block_toml


def test_load_reads_a_shipped_scene():
    scene = droplet.Scene.load(SCENES / "dam_break.toml")
    assert scene.name == "dam break"
    assert scene.origin.endswith("dam_break.toml")
    assert scene.duration == 2.0
    assert scene.particle_spacing == pytest.approx(0.02)
    assert "particle_spacing = 0.02" in scene.toml
    # A column 0.25 x 0.5 x 1 m at 0.02 m spacing: a 12 x 25 x 50 lattice.
    assert scene.sampled_particles == 12 * 25 * 50


def test_every_shipped_scene_loads():
    paths = sorted(SCENES.glob("*.toml"))
    assert len(paths) >= 5
    for path in paths:
        assert droplet.Scene.load(str(path)).sampled_particles > 0, path


def test_from_dict_is_the_same_scene_as_its_toml():
    d = {
        "version": 1,
        "simulation": {"particle_spacing": 0.02, "time_step": 5e-4},
        "gravity": {"mode": "fixed", "vector": np.array([0.0, -9.81, 0.0])},
        "material": {"clamp_negative_pressure": True, "viscosity": 0.5},
        "fluid": [
            {"shape": "box", "min": (-0.1, -0.5, -0.1), "max": [0.1, -0.3, np.float64(0.1)]}
        ],
    }
    from_dict = droplet.Scene.from_dict(d)
    assert from_dict.origin == "<dict>"
    from_toml = droplet.Scene.from_toml(from_dict.toml)
    assert from_dict.sampled_particles == from_toml.sampled_particles == 1000
    a, b = from_dict.build(threads=1), from_toml.build(threads=1)
    a.step(5)
    b.step(5)
    np.testing.assert_array_equal(a.frame()["positions"], b.frame()["positions"])


def test_default_scene_builds():
    sim = droplet.Scene.default().build(threads=1)
    assert len(sim) > 0
    assert sim.time == 0.0 and sim.step_count == 0


def test_a_misspelt_key_is_a_scene_error_with_file_line_and_key():
    text = block_toml(extra="[material]\nstifness = 10.0\n")
    with pytest.raises(droplet.SceneError) as info:
        droplet.Scene.from_toml(text, name="typo.toml")
    e = info.value
    assert isinstance(e, ValueError)
    assert e.file == "typo.toml"
    assert e.key == "material.stifness"
    lines = text.splitlines()
    assert lines[e.line - 1].startswith("stifness")
    assert "stiffness" in e.message  # what would be valid
    assert str(e) == f"typo.toml:{e.line}: material.stifness: {e.message}"


def test_a_bad_value_is_a_scene_error_at_its_key():
    text = block_toml(extra="[material]\nstiffness = -5.0\n")
    with pytest.raises(droplet.SceneError) as info:
        droplet.Scene.from_toml(text)
    e = info.value
    assert (e.file, e.key) == ("<string>", "material.stiffness")
    assert text.splitlines()[e.line - 1] == "stiffness = -5.0"


def test_a_missing_file_is_a_scene_error_at_line_zero(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(droplet.SceneError) as info:
        droplet.Scene.load(path)
    e = info.value
    assert (e.file, e.line, e.key) == (str(path), 0, "(file)")
    assert "cannot read" in e.message


def test_a_bad_dict_names_its_key():
    with pytest.raises(droplet.SceneError) as info:
        droplet.Scene.from_dict(
            {"version": 1, "fluid": [{"shape": "sphere", "center": [0, 0, 0]}]}
        )
    assert info.value.key.startswith("fluid[0]")
    with pytest.raises(ValueError, match=r"material\.viscosity: None is not a scene value"):
        droplet.Scene.from_dict({"version": 1, "material": {"viscosity": None}})
    with pytest.raises(TypeError, match="keys must be strings"):
        droplet.Scene.from_dict({"version": 1, "material": {1: 2.0}})
    with pytest.raises(TypeError, match=r"simulation\.time_step: object is not a scene value"):
        droplet.Scene.from_dict({"version": 1, "simulation": {"time_step": object()}})


def test_build_takes_an_explicit_thread_count(block):
    assert block.build(threads=1).threads == 1
    assert block.build(threads=2).threads == 2
    assert block.build().threads >= 1
    with pytest.raises(ValueError, match="at least 1"):
        block.build(threads=0)
