"""Optional, slow: brings a droplet mesh sequence, and a run's USD stage (particles and
surface), into Blender with the `bpy` module (Blender 5.0 from PyPI) and checks what
Blender sees.

Usage: python tests/python/blender_import.py path/to/droplet
Run by `DROPLET_TEST_BLENDER=1 scripts/test.sh` (downloads bpy, about 370 MB, into
target/bpyenv); not part of the default suite.
"""

import sys
import tempfile
from pathlib import Path

import bpy  # first: the bpy module provides bmesh
import bmesh  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "blender"))
import import_sequence  # noqa: E402
from common import run, water_block_scene  # noqa: E402

SCENE = water_block_scene(frames_per_second=50)


def ply_counts(path):
    """Vertex and face counts from the PLY header."""
    counts = {}
    with open(path, "rb") as f:
        for line in f:
            line = line.decode("ascii").strip()
            if line.startswith("element"):
                _, name, n = line.split()
                counts[name] = int(n)
            if line == "end_header":
                return counts["vertex"], counts["face"]
    raise AssertionError(f"{path}: no end_header")


def check_mesh(obj, vertices, faces, what):
    mesh = obj.data
    assert len(mesh.vertices) == vertices, (what, len(mesh.vertices), vertices)
    assert len(mesh.polygons) == faces, (what, len(mesh.polygons), faces)
    bm = bmesh.new()
    bm.from_mesh(mesh)
    assert all(e.is_manifold for e in bm.edges), (what, "non-manifold edges")
    volume = bm.calc_volume(signed=True)
    bm.free()
    # Outward normals give a positive volume; the dam-break column is ~0.3 x 0.5 x 0.5 m.
    assert 0.01 < volume < 0.2, (what, volume)
    # y-up files arrive z-up: the fluid is wider than tall in Blender's x-y plane... its
    # height (file y from -0.5 to ~0) is along Blender z.
    zs = [v.co.z for v in mesh.vertices]
    assert -0.55 < min(zs) < -0.4 and max(zs) < 0.1, (what, min(zs), max(zs))
    return volume


def usd_counts(path, attribute):
    """The number of values of `attribute`'s time sample in a droplet clip layer."""
    text = path.read_text()
    line = text.split(f"{attribute}.timeSamples = {{\n", 1)[1].splitlines()[0]
    values = line.split(":", 1)[1].strip().rstrip(",")
    return 0 if values == "[]" else values.count(",") + 1


def check_usd(droplet, tmp):
    """`run --format usd --mesh --mesh-format usd`: frames.usda imports as an animated point
    cloud and an animated mesh, with the counts of the clip layers at each frame."""
    out = tmp / "usd"
    run(droplet, "run", tmp / "scene.toml", "--steps", "100", "--every", "50", "--format", "usd",
        "--mesh", "--mesh-format", "usd", "--out", out)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.usd_import(filepath=str(out / "frames.usda"))
    objects = {o.name: o for o in bpy.data.objects}
    points = next(o for o in objects.values() if o.type == "POINTCLOUD")
    surface = next(o for o in objects.values() if o.type == "MESH")
    scene = bpy.context.scene
    for frame in range(3):
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        cloud = points.evaluated_get(depsgraph).data
        n = usd_counts(out / f"frame.{frame:06d}.usda", "widths")
        assert len(cloud.points) == n, (frame, len(cloud.points), n)
        assert "density" in cloud.attributes and "pressure" in cloud.attributes, \
            list(cloud.attributes.keys())
        mesh = surface.evaluated_get(depsgraph).data
        faces = usd_counts(out / f"mesh.{frame:06d}.usda", "faceVertexCounts")
        assert len(mesh.polygons) == faces, (frame, len(mesh.polygons), faces)
    return len(cloud.points)


def main():
    droplet = Path(sys.argv[1]).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "scene.toml").write_text(SCENE)
        frames, meshes = tmp / "frames", tmp / "meshes"
        run(droplet, "run", tmp / "scene.toml", "--steps", "100", "--every", "50", "--out", frames)
        frame_files = sorted(frames.glob("frame_*.ply"))
        assert len(frame_files) == 3, frame_files
        run(droplet, "mesh", *frame_files, "--out", meshes / "ply", "--format", "ply")
        run(droplet, "mesh", *frame_files, "--out", meshes / "obj", "--format", "obj")

        bpy.ops.wm.read_factory_settings(use_empty=True)
        objects = import_sequence.import_sequence(meshes / "ply", fps=50)
        assert len(objects) == 3
        volumes = []
        for obj, path in zip(objects, sorted((meshes / "ply").glob("mesh_*.ply"))):
            v, f = ply_counts(path)
            volumes.append(check_mesh(obj, v, f, path.name))
        # Only one frame is visible at a time.
        scene = bpy.context.scene
        for frame in range(3):
            scene.frame_set(frame)
            shown = [o.name for o in objects if not o.hide_render]
            assert shown == [objects[frame].name], (frame, shown)
        assert scene.render.fps == 50

        # The same meshes as OBJ give the same volumes.
        bpy.ops.wm.read_factory_settings(use_empty=True)
        obj_objects = import_sequence.import_sequence(meshes / "obj")
        for obj, vol in zip(obj_objects, volumes):
            bm = bmesh.new()
            bm.from_mesh(obj.data)
            v = bm.calc_volume(signed=True)
            bm.free()
            assert abs(v - vol) < 1e-4 * vol, (obj.name, v, vol)

        # Saved and reopened as a .blend file.
        blend = tmp / "droplet.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(blend))
        bpy.ops.wm.open_mainfile(filepath=str(blend))
        assert sum(o.name.startswith("droplet mesh_") for o in bpy.data.objects) == 3

        particles = check_usd(droplet, tmp)
    print(f"blender_import: Blender {bpy.app.version_string} imported 3 PLY and 3 OBJ meshes "
          f"(closed, manifold, volumes {', '.join(f'{v:.4f}' for v in volumes)} m^3) and a "
          f"run's USD stage ({particles} points and the surface at each of 3 frames)")


if __name__ == "__main__":
    main()
