"""mesh(): a closed surface around particles, as arrays; Mesh.write."""

import numpy as np
import pytest

import droplet


def lattice(n=12, spacing=0.02):
    axis = (np.arange(n) + 0.5) * spacing
    return np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)


def test_a_block_gives_a_closed_mesh_of_its_volume():
    positions = lattice()
    mesh = droplet.mesh(positions, 0.01)
    vertices, triangles = mesh
    assert vertices is not None and vertices.dtype == np.float32 and vertices.shape[1] == 3
    assert triangles.dtype == np.uint32 and triangles.shape[1] == 3
    assert mesh.normals.shape == vertices.shape
    assert triangles.max() < len(vertices)
    assert not vertices.flags.writeable
    # Closed: every edge is shared by exactly two triangles, in opposite directions.
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    forward = {tuple(e) for e in edges.tolist()}
    assert len(forward) == len(edges)
    assert all((b, a) in forward for a, b in forward)
    # Volume by the divergence theorem: about the block's (0.24 m)^3, rounded corners.
    v = vertices.astype(np.float64)[triangles]
    volume = np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6
    assert volume == pytest.approx(0.24**3, rel=0.1)


def test_the_radius_is_estimated_when_not_given():
    mesh = droplet.mesh(lattice().tolist())
    assert len(mesh.triangles) > 0


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="non-finite"):
        droplet.mesh(np.array([[0.0, 0.0, np.nan]] * 10), 0.01)
    with pytest.raises(ValueError, match="cube_size"):
        droplet.mesh(lattice(), 0.01, cube_size=0.0)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        droplet.mesh(np.zeros((4, 2)), 0.01)
    empty = droplet.mesh(np.zeros((0, 3)), 0.01)
    assert empty.vertices.shape == (0, 3) and empty.triangles.shape == (0, 3)


def test_write_picks_the_format_by_extension(tmp_path):
    mesh = droplet.mesh(lattice(6), 0.01)
    for ext in ["ply", "obj", "vtp"]:
        mesh.write(tmp_path / f"mesh.{ext}")
        assert (tmp_path / f"mesh.{ext}").stat().st_size > 0
    obj = (tmp_path / "mesh.obj").read_text()
    assert obj.count("\nf ") + obj.startswith("f ") == len(mesh.triangles)
    with pytest.raises(ValueError, match=r"\.ply, \.obj, \.vtp"):
        mesh.write(tmp_path / "mesh.stl")


def test_a_simulation_frame_meshes(block):
    sim = block.build(threads=1)
    mesh = droplet.mesh(sim.frame()["positions"], 0.01)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    # The block is 0.2 m wide: the surface encloses it, a particle radius or so out.
    assert (hi - lo > 0.19).all() and (hi - lo < 0.26).all()
