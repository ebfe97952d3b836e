"""Reads droplet's outputs back with the readers ParaView and Blender users rely on:
VTK's own XML PolyData, PLY and OBJ readers (the `vtk` wheel) and `plyfile`.

Usage: python tests/python/readback.py path/to/droplet
Run by scripts/test.sh in a virtual environment with `vtk` and `plyfile`.
"""

import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import plyfile
import vtk
from common import run, water_block_scene
from formats import check_formats

SCENE = water_block_scene()


def main():
    droplet = Path(sys.argv[1]).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scene = tmp / "scene.toml"
        scene.write_text(SCENE)
        ply_dir, vtk_dir, mesh_dir = tmp / "ply", tmp / "vtk", tmp / "mesh"
        run(droplet, "run", scene, "--steps", "40", "--every", "20", "--out", ply_dir)
        run(droplet, "run", scene, "--steps", "40", "--every", "20", "--format", "vtk", "--out", vtk_dir)

        # Particle frames: plyfile sees the eight float properties, VTK the same count.
        frame = ply_dir / "frame_000002.ply"
        data = plyfile.PlyData.read(str(frame))
        vertex = data["vertex"]
        names = [p.name for p in vertex.properties]
        assert names == ["x", "y", "z", "vx", "vy", "vz", "density", "pressure"], names
        n = vertex.count
        assert n == 10 * 16 * 16, n
        reader = vtk.vtkPLYReader()
        reader.SetFileName(str(frame))
        reader.Update()
        assert reader.GetOutput().GetNumberOfPoints() == n

        vtp = vtk.vtkXMLPolyDataReader()
        vtp.SetFileName(str(vtk_dir / "frame_000002.vtp"))
        vtp.Update()
        poly = vtp.GetOutput()
        assert poly.GetNumberOfPoints() == n, poly.GetNumberOfPoints()
        assert poly.GetNumberOfVerts() == n
        for array in ("velocity", "density", "pressure"):
            assert poly.GetPointData().GetArray(array) is not None, array
        assert poly.GetPointData().GetArray("velocity").GetNumberOfComponents() == 3
        pvd = ET.parse(vtk_dir / "frames.pvd").getroot()
        files = [d.get("file") for d in pvd.iter("DataSet")]
        assert files == ["frame_000000.vtp", "frame_000001.vtp", "frame_000002.vtp"], files

        # Meshes: closed triangle surfaces through VTK's PLY, OBJ and XML readers.
        for fmt, ext, make in (
            ("ply", "ply", vtk.vtkPLYReader),
            ("obj", "obj", vtk.vtkOBJReader),
            ("vtk", "vtp", vtk.vtkXMLPolyDataReader),
        ):
            out = mesh_dir / fmt
            run(droplet, "mesh", frame, "--out", out, "--format", fmt)
            r = make()
            r.SetFileName(str(out / f"mesh_000002.{ext}"))
            r.Update()
            mesh = r.GetOutput()
            assert mesh.GetNumberOfPolys() > 100, (fmt, mesh.GetNumberOfPolys())
            edges = vtk.vtkFeatureEdges()
            edges.SetInputData(mesh)
            edges.BoundaryEdgesOn()
            edges.NonManifoldEdgesOn()
            edges.FeatureEdgesOff()
            edges.ManifoldEdgesOff()
            edges.Update()
            assert edges.GetOutput().GetNumberOfCells() == 0, (fmt, "open or non-manifold edges")
        mesh_ply = plyfile.PlyData.read(str(mesh_dir / "ply" / "mesh_000002.ply"))
        assert mesh_ply["face"].count > 100

        # USD (usd-core) and BGEO (bgeo.py): every value equal to the PLY frame's.
        check_formats(droplet, scene, tmp, ply_dir, ["--steps", "40", "--every", "20"],
                      spacing=0.03, seconds_per_frame=20 * 4e-4)
    print("readback: PLY, VTK (.vtp, .pvd) and mesh files read back with vtk and plyfile; "
          "the USD stage, its clips and meshes with usd-core; BGEO with tests/python/bgeo.py")


if __name__ == "__main__":
    main()
