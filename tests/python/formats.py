"""Reads `droplet run --format usd` and `--format bgeo` back with independent readers: Pixar's
USD (`usd-core`) for the stage of value clips, the BGEO reader in bgeo.py for Houdini's
format. Each value is compared with the PLY frame of the same step (runs are deterministic).
Called by readback.py."""

import numpy as np
import plyfile
from bgeo import VECTOR, read_bgeo
from common import run
from pxr import Sdf, Usd, UsdGeom


def ply_frame(path):
    """A PLY frame as a dict of float32 arrays, plus its step and simulated time."""
    data = plyfile.PlyData.read(str(path))
    v = data["vertex"]
    words = next(c for c in data.comments if c.startswith("droplet step")).split()
    return {
        "P": np.stack([v["x"], v["y"], v["z"]], axis=1),
        "v": np.stack([v["vx"], v["vy"], v["vz"]], axis=1),
        "density": np.asarray(v["density"]),
        "pressure": np.asarray(v["pressure"]),
        "step": int(words[2]),
        "time": float(words[4]),
    }


def check_usd(droplet, scene, tmp, ply_frames, run_args, spacing, seconds_per_frame):
    out = tmp / "usd"
    run(droplet, "run", scene, *run_args, "--format", "usd", "--mesh", "--mesh-format", "usd",
        "--out", out)
    stage = Usd.Stage.Open(str(out / "frames.usda"))
    assert stage is not None
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/Fluid")
    frames = len(ply_frames)
    assert stage.GetStartTimeCode() == 0 and stage.GetEndTimeCode() == frames - 1
    assert abs(stage.GetTimeCodesPerSecond() * seconds_per_frame - 1) < 1e-6, \
        stage.GetTimeCodesPerSecond()

    prim = stage.GetPrimAtPath("/Fluid/Particles")
    assert prim.IsA(UsdGeom.Points), prim.GetTypeName()
    points = UsdGeom.Points(prim)
    primvars = UsdGeom.PrimvarsAPI(prim)
    density, pressure = primvars.GetPrimvar("density"), primvars.GetPrimvar("pressure")
    for primvar in (density, pressure):
        assert primvar and primvar.GetInterpolation() == UsdGeom.Tokens.vertex
    assert points.GetWidthsInterpolation() == UsdGeom.Tokens.vertex
    for attr in (points.GetPointsAttr(), points.GetVelocitiesAttr(), points.GetWidthsAttr(),
                 density.GetAttr(), pressure.GetAttr(), prim.GetAttribute("droplet:time")):
        samples = attr.GetTimeSamples()
        assert samples == list(range(frames)), (attr.GetName(), samples)
    for t, ply in enumerate(ply_frames):
        p = np.array(points.GetPointsAttr().Get(t), dtype=np.float32)
        assert p.shape == ply["P"].shape, p.shape
        assert np.array_equal(p, ply["P"]), ("points", t)
        assert np.array_equal(np.array(points.GetVelocitiesAttr().Get(t)), ply["v"]), t
        assert np.array_equal(np.array(density.Get(t)), ply["density"]), t
        assert np.array_equal(np.array(pressure.Get(t)), ply["pressure"]), t
        widths = np.array(points.GetWidthsAttr().Get(t))
        assert widths.shape == (len(p),) and np.all(widths == np.float32(spacing)), widths[:3]
        extent = np.array(points.GetExtentAttr().Get(t))
        assert np.array_equal(extent, [p.min(axis=0), p.max(axis=0)]), extent
        assert prim.GetAttribute("droplet:step").Get(t) == ply["step"]
        assert abs(prim.GetAttribute("droplet:time").Get(t) - ply["time"]) < 1e-12

    surface = stage.GetPrimAtPath("/Fluid/Surface")
    assert surface.IsA(UsdGeom.Mesh), surface.GetTypeName()
    mesh = UsdGeom.Mesh(surface)
    assert mesh.GetPointsAttr().GetTimeSamples() == list(range(frames))
    assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex
    for t in range(frames):
        counts = np.array(mesh.GetFaceVertexCountsAttr().Get(t))
        indices = np.array(mesh.GetFaceVertexIndicesAttr().Get(t)).reshape(-1, 3)
        vertices = np.array(mesh.GetPointsAttr().Get(t))
        assert len(counts) > 100 and np.all(counts == 3) and len(indices) == len(counts)
        assert indices.max() < len(vertices)
        assert len(np.array(mesh.GetNormalsAttr().Get(t))) == len(vertices)
        # Closed: every edge is shared by exactly two triangles.
        edges = np.sort(np.concatenate([indices[:, [0, 1]], indices[:, [1, 2]],
                                        indices[:, [2, 0]]]), axis=1)
        _, uses = np.unique(edges, axis=0, return_counts=True)
        assert np.all(uses == 2), ("open surface", t)

    # A frame layer is a stage of its own too.
    alone = Usd.Stage.Open(str(out / "frame.000001.usda"))
    one = UsdGeom.Points(alone.GetPrimAtPath("/Fluid/Particles"))
    assert one.GetPointsAttr().GetTimeSamples() == [1.0]
    assert np.array_equal(np.array(one.GetPointsAttr().Get(1), dtype=np.float32),
                          ply_frames[1]["P"])


def check_bgeo(droplet, scene, tmp, ply_frames, run_args):
    out = tmp / "bgeo"
    run(droplet, "run", scene, *run_args, "--format", "bgeo", "--out", out)
    for k, ply in enumerate(ply_frames):
        geo = read_bgeo(out / f"frame_{k:06d}.bgeo.gz")
        n = len(ply["P"])
        assert geo["header"] == (5, n, 0, 0, 0, 4, 0, 0, 0), geo["header"]
        names = [(name, kind, size) for name, kind, size in geo["definitions"]]
        assert names == [("v", VECTOR, 3), ("density", 0, 1), ("pressure", 0, 1), ("id", 1, 1)], \
            names
        assert np.array_equal(geo["P"], ply["P"]), k
        assert np.all(geo["w"] == 1)
        for name in ("v", "density", "pressure"):
            assert np.array_equal(geo[name], ply[name]), (name, k)
        assert np.array_equal(geo["id"], np.arange(n)), k


def check_formats(droplet, scene, tmp, ply_dir, run_args, spacing, seconds_per_frame):
    ply_frames = [ply_frame(p) for p in sorted(ply_dir.glob("frame_*.ply"))]
    assert len(ply_frames) >= 2
    check_usd(droplet, scene, tmp, ply_frames, run_args, spacing, seconds_per_frame)
    check_bgeo(droplet, scene, tmp, ply_frames, run_args)
