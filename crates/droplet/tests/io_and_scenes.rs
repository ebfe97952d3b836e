//! Frame files read back with independent readers (ply-rs-bw for PLY, vtkio's XML parser
//! for ParaView's .vtp), and every shipped scene parses and builds.

use droplet::io;
use droplet::scene::Scene;
use std::path::Path;

fn small_sim() -> droplet::Simulation {
    let s = Scene::from_toml_str(
        "version = 1\n[simulation]\nparticle_spacing = 0.05\n[[fluid]]\nshape = \"sphere\"\ncenter = [0.1, 0.0, 0.0]\nradius = 0.12\nvelocity = [0.5, 0.0, 0.0]\n",
        "(test)",
    )
    .unwrap();
    let mut sim = s.build().unwrap();
    for _ in 0..5 {
        sim.step().unwrap();
    }
    sim
}

#[test]
fn ply_frames_read_back_with_a_ply_library() {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    let sim = small_sim();
    let frame = sim.frame();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("frame_000000.ply");
    io::ply::save_frame(&path, &frame).unwrap();
    let mut file = std::fs::File::open(&path).unwrap();
    let ply = Parser::<DefaultElement>::new().read_ply(&mut file).unwrap();
    let vertices = &ply.payload["vertex"];
    assert_eq!(vertices.len(), frame.positions.len());
    let names: Vec<&String> = ply.header.elements["vertex"].properties.keys().collect();
    assert_eq!(
        names,
        io::ply::PROPERTIES
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .iter()
            .collect::<Vec<_>>()
    );
    for (i, v) in vertices.iter().enumerate() {
        let get = |k: &str| match v[k] {
            Property::Float(f) => f,
            ref other => panic!("{k} is {other:?}"),
        };
        assert_eq!([get("x"), get("y"), get("z")], frame.positions[i]);
        assert_eq!([get("vx"), get("vy"), get("vz")], frame.velocities[i]);
        assert_eq!(get("density"), frame.densities[i]);
        assert_eq!(get("pressure"), frame.pressures[i]);
    }
    // Our own reader agrees too.
    assert_eq!(io::ply::read_positions(&path).unwrap(), frame.positions);
    // Nothing but the frame is left in the directory (the temporary file was renamed).
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn vtp_frames_read_back_with_a_vtk_reader() {
    use vtkio::model::{Attribute, DataSet, IOBuffer};
    let sim = small_sim();
    let frame = sim.frame();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("frame_000000.vtp");
    io::vtk::save_frame(&path, &frame).unwrap();
    io::vtk::save_collection(
        &dir.path().join("frames.pvd"),
        &[(0.0, "frame_000000.vtp".into())],
    )
    .unwrap();
    let vtk = vtkio::Vtk::import(&path).unwrap();
    let DataSet::PolyData { pieces, .. } = vtk.data else {
        panic!("not PolyData")
    };
    let piece = pieces[0].load_piece_data(None).unwrap();
    let IOBuffer::F32(points) = &piece.points else {
        panic!("points are not f32")
    };
    let flat: Vec<f32> = frame.positions.iter().flatten().copied().collect();
    assert_eq!(points, &flat);
    let names: Vec<String> = piece
        .data
        .point
        .iter()
        .map(|a| match a {
            Attribute::DataArray(d) => d.name.clone(),
            Attribute::Field { name, .. } => name.clone(),
        })
        .collect();
    assert_eq!(names, ["velocity", "density", "pressure"]);
    let pvd = std::fs::read_to_string(dir.path().join("frames.pvd")).unwrap();
    assert!(pvd.contains("file=\"frame_000000.vtp\""));
}

#[test]
fn every_shipped_scene_parses_and_builds() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let scene = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
            let sim = scene.build().unwrap_or_else(|e| panic!("{e}"));
            assert!(!sim.is_empty(), "{}", path.display());
            // The time step of every shipped scene respects the CFL bound at rest.
            assert!(
                sim.params.time_step <= sim.params.cfl_time_step(0.0),
                "{}",
                path.display()
            );
            count += 1;
        }
    }
    assert!(count >= 5, "only {count} scenes found");
    assert!(!Scene::default_scene().build().unwrap().is_empty());
}
