"""Simulation: stepping, reports, the state arrays (order, copies, read-only), frames,
setters, files and blow-ups."""

import numpy as np
import pytest

import droplet
from conftest import block_toml


def test_step_returns_the_last_steps_report(block):
    sim = block.build(threads=1)
    report = sim.step(10)
    assert isinstance(report, droplet.StepReport)
    assert report.step == sim.step_count == 10
    assert report.dt == pytest.approx(5e-4)
    assert report.time == pytest.approx(10 * 5e-4) and sim.time == report.time
    assert 0.0 <= report.max_density_error < 0.1
    assert report.max_speed > 0.0  # it falls
    # The seed's solver does not iterate.
    assert report.density_iterations is None and report.divergence_iterations is None
    assert report.as_dict()["step"] == 10
    assert sim.last_report.step == 10
    with pytest.raises(ValueError, match="at least 1"):
        sim.step(0)


def test_dfsph_reports_its_solver_iterations():
    scene = droplet.Scene.from_toml(block_toml(extra='[solver]\npressure = "dfsph"\n'))
    report = scene.build(threads=1).step(3)
    assert report.density_iterations is not None and report.density_iterations >= 1
    assert report.divergence_iterations is not None
    assert report.density_solve_error is not None and report.density_solve_error >= 0


def test_state_arrays_have_the_documented_shapes_and_types(block):
    sim = block.build(threads=1)
    n = len(sim)
    assert n == 1000
    for name, shape, dtype in [
        ("positions", (n, 3), np.float32),
        ("velocities", (n, 3), np.float32),
        ("densities", (n,), np.float32),
        ("pressures", (n,), np.float32),
        ("ids", (n,), np.uint32),
    ]:
        a = getattr(sim, name)
        assert a.shape == shape and a.dtype == dtype, name
        assert a.flags.c_contiguous, name
        assert not a.flags.writeable, name
        with pytest.raises(ValueError):
            a[0] = 0
    # The sampled lattice starts at rest density inside (its surface is below it).
    assert sim.densities.max() == pytest.approx(1000.0, rel=0.05)
    assert (sim.densities > 0).all() and (sim.pressures >= 0).all()


def test_reads_between_steps_share_one_copy_and_a_step_leaves_it_alone(block):
    sim = block.build(threads=1)
    sim.step()
    first = sim.positions
    second = sim.positions
    assert np.shares_memory(first, second)
    assert np.shares_memory(sim.densities, sim.densities)
    kept = first.copy()
    falling = sim.frame()["positions"]
    sim.step(5)
    after = sim.positions
    assert not np.shares_memory(first, after)
    np.testing.assert_array_equal(first, kept)  # the old read is a snapshot
    assert (sim.frame()["positions"][:, 1] < falling[:, 1]).any()  # the new one moved on


def test_arrays_are_in_engine_order_and_frame_in_id_order(block):
    sim = block.build(threads=1)
    sim.step(20)
    ids = sim.ids
    n = len(sim)
    assert np.array_equal(np.sort(ids), np.arange(n))
    frame = sim.frame()
    assert frame["step"] == 20 and frame["time"] == pytest.approx(sim.time)
    np.testing.assert_array_equal(frame["positions"][ids], sim.positions)
    np.testing.assert_array_equal(frame["velocities"][ids], sim.velocities)
    np.testing.assert_array_equal(frame["densities"][ids], sim.densities)
    np.testing.assert_array_equal(frame["pressures"][ids], sim.pressures)
    assert not frame["positions"].flags.writeable
    # Particles are re-sorted by grid cell: the engine's order is not the id order.
    assert not np.array_equal(ids, np.arange(n))


def test_a_run_keeps_every_particle_finite_and_in_the_box(block):
    sim = block.build(threads=2)
    n = len(sim)
    sim.run(0.1, progress=False)
    assert len(sim) == n == len(sim.positions) == len(sim.frame()["positions"])
    assert np.isfinite(sim.positions).all()
    assert sim.particles_outside == 0
    half = sim.box_size / 2
    assert (np.abs(sim.positions - np.array(sim.box_center)) <= half + 1e-4).all()


def test_one_and_two_threads_give_the_same_frames(block):
    one, two = block.build(threads=1), block.build(threads=2)
    one.step(30)
    two.step(30)
    np.testing.assert_array_equal(one.frame()["positions"], two.frame()["positions"])


def test_set_positions_takes_engine_order_or_id_order(floating):
    sim = floating.build(threads=1)
    sim.step(3)
    shift = np.array([0.05, -0.1, 0.02], dtype=np.float32)
    before = sim.frame()["positions"]
    sim.set_positions(sim.positions + shift)
    np.testing.assert_allclose(sim.frame()["positions"], before + shift, atol=1e-6)
    # In id order, from float64 input.
    target = before.astype(np.float64) * 0.5
    sim.set_positions(target, by_id=True)
    np.testing.assert_allclose(sim.frame()["positions"], target, atol=1e-6)
    # Squeezed to half the spacing, the densities were recomputed: far above rest.
    assert sim.densities.max() > 4000.0
    sim.step()  # still usable


def test_set_velocities_moves_the_momentum(floating):
    sim = floating.build(threads=1)
    v = np.tile([0.5, 0.0, -0.25], (len(sim), 1))
    sim.set_velocities(v, by_id=True)
    total_mass = sim.particle_mass * len(sim)
    np.testing.assert_allclose(sim.momentum, (0.5 * total_mass, 0.0, -0.25 * total_mass), rtol=1e-5)
    # Without gravity or walls the pair forces conserve it.
    sim.step(20)
    np.testing.assert_allclose(sim.momentum, (0.5 * total_mass, 0.0, -0.25 * total_mass), rtol=1e-3, atol=1e-6)
    com = sim.center_of_mass
    sim.step(20)
    assert sim.center_of_mass[0] > com[0] and sim.center_of_mass[2] < com[2]


def test_bad_state_arrays_are_refused_without_a_change(block):
    sim = block.build(threads=1)
    before = sim.frame()["positions"]
    with pytest.raises(ValueError, match="one row per particle: got 3 rows for 1000"):
        sim.set_positions(np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"\(n, 3\) array, got shape \[1000, 2\]"):
        sim.set_positions(np.zeros((1000, 2)))
    with pytest.raises(ValueError, match=r"\(n, 3\) array, got shape \[3000\]"):
        sim.set_velocities(np.zeros(3000))
    bad = sim.positions.copy()
    bad[10, 1] = np.nan
    with pytest.raises(ValueError, match="slot 10 .* is not finite"):
        sim.set_positions(bad)
    with pytest.raises(ValueError, match="array of numbers"):
        sim.set_positions([["a", "b", "c"]] * 1000)
    np.testing.assert_array_equal(sim.frame()["positions"], before)


def test_write_picks_the_format_by_extension(block, tmp_path):
    sim = block.build(threads=1)
    sim.step(2)
    sim.write(tmp_path / "frame.ply")
    sim.write(str(tmp_path / "frame.vtp"))
    ply = (tmp_path / "frame.ply").read_bytes()
    assert ply.startswith(b"ply\nformat binary_little_endian 1.0\n")
    assert b"element vertex 1000\n" in ply
    vtp = (tmp_path / "frame.vtp").read_text(errors="replace")
    assert "PolyData" in vtp and 'NumberOfPoints="1000"' in vtp
    # Every format the engine lists is written (formats added to the engine flow in).
    assert {".ply", ".vtp", ".usda", ".bgeo.gz"} <= set(droplet.FRAME_EXTENSIONS)
    for ext in droplet.FRAME_EXTENSIONS:
        path = tmp_path / f"every{ext}"
        sim.write(path)
        assert path.stat().st_size > 0, ext
    with pytest.raises(ValueError) as info:
        sim.write(tmp_path / "frame.xyz")
    for ext in droplet.FRAME_EXTENSIONS:
        assert ext in str(info.value)
    assert not (tmp_path / "frame.xyz").exists()
    with pytest.raises(OSError):
        sim.write(tmp_path / "no" / "such" / "dir" / "frame.ply")


def test_a_blow_up_raises_blowup_with_its_report():
    # Ten times the CFL bound at rest (0.4 h / sqrt(k) = 5e-4 s).
    text = block_toml().replace("time_step = 5e-4", "time_step = 5e-3")
    sim = droplet.Scene.from_toml(text).build(threads=1)
    with pytest.raises(droplet.BlowUp) as info:
        sim.step(2000)
    e = info.value
    assert isinstance(e, RuntimeError)
    assert 1 <= e.step <= 2000 and e.time > 0
    assert 0 <= e.particle < len(sim)
    assert e.what and "CFL" in e.cause
    assert f"step {e.step}" in str(e)


def gpu_or_skip(scene):
    """The scene on the GPU backend, or a skip where this machine has no adapter (unless
    DROPLET_REQUIRE_GPU_ADAPTER=1, as scripts/test.sh sets)."""
    import os

    try:
        return scene.build(backend="gpu")
    except RuntimeError as e:
        if os.environ.get("DROPLET_REQUIRE_GPU_ADAPTER") == "1":
            raise
        pytest.skip(f"no GPU backend here: {e}")


def test_the_gpu_backend_steps_the_same_physics_as_the_cpu(block):
    cpu = block.build(threads=1)
    gpu = gpu_or_skip(block)
    assert len(gpu) == len(cpu) == 1000
    for sim in (cpu, gpu):
        sim.step(20)
    # On the GPU the arrays are in id order.
    assert np.array_equal(gpu.ids, np.arange(1000, dtype=np.uint32))
    assert gpu.positions.shape == (1000, 3) and gpu.positions.dtype == np.float32
    assert not gpu.positions.flags.writeable
    # 20 steps of a falling block: the same positions by id to f32 round-off of the sums
    # (0.1 mm, a two-hundredth of the spacing; lavapipe agrees to ~1e-6 m).
    fc, fg = cpu.frame(), gpu.frame()
    assert np.abs(fc["positions"] - fg["positions"]).max() < 1e-4
    assert np.allclose(fc["densities"], fg["densities"], rtol=1e-3)
    assert gpu.last_report.dt == cpu.last_report.dt


def test_the_gpu_backend_runs_dfsph_and_refuses_what_it_lacks():
    scene = droplet.Scene.from_toml(block_toml(extra='[solver]\npressure = "dfsph"\n'))
    gpu = gpu_or_skip(scene)
    report = gpu.step(3)
    assert report.density_iterations is not None and report.density_iterations >= 2
    with pytest.raises(NotImplementedError, match="set_positions.*gpu backend"):
        gpu.set_positions(gpu.positions)
    walls = droplet.Scene.from_toml(block_toml(extra='[boundary]\nwalls = "particles"\n'))
    with pytest.raises(ValueError, match='walls "particles"'):
        walls.build(backend="gpu")
    with pytest.raises(ValueError, match='backend="tpu" is not one of'):
        scene.build(backend="tpu")
