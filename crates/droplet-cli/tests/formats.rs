//! `droplet run --format usd | bgeo` and USD meshes, end to end (the files' contents are
//! read back with usd-core and a BGEO reader in tests/python/readback.py).

mod common;

use common::SMALL;
use std::io::Read;
use std::path::Path;

/// Runs `droplet` with `args` and `--out out`; returns whether it succeeded and its stderr.
fn droplet(args: &[&str], out: &Path) -> (bool, String) {
    let output = common::droplet()
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

fn names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    names
}

#[test]
fn run_writes_usd_clips_and_one_stage_for_frames_and_meshes() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("small.toml");
    std::fs::write(&scene, SMALL).unwrap();
    let out = dir.path().join("usd");
    let scene = scene.to_str().unwrap();
    let args = [
        "run",
        scene,
        "--steps",
        "4",
        "--every",
        "2",
        "--format",
        "usd",
        "--mesh",
        "--mesh-format",
        "usd",
    ];
    let (ok, stderr) = droplet(&args, &out);
    assert!(ok, "{stderr}");
    assert_eq!(
        names(&out),
        [
            "frame.000000.usda",
            "frame.000001.usda",
            "frame.000002.usda",
            "frames.manifest.usda",
            "frames.usda",
            "mesh.000000.usda",
            "mesh.000001.usda",
            "mesh.000002.usda",
            "meshes.manifest.usda",
            "summary.json",
        ]
    );
    let stage = std::fs::read_to_string(out.join("frames.usda")).unwrap();
    assert!(stage.contains("string templateAssetPath = \"./frame.######.usda\""));
    assert!(stage.contains("string templateAssetPath = \"./mesh.######.usda\""));
    assert_eq!(stage.matches("double templateEndTime = 2\n").count(), 2);
    // 4 steps of 5e-4 s, a frame every 2: 1000 frames per simulated second.
    assert!(stage.contains("timeCodesPerSecond = 1000\n"), "{stage}");
    let frame = std::fs::read_to_string(out.join("frame.000001.usda")).unwrap();
    assert!(frame.contains("point3f[] points.timeSamples = {\n            1: [("));
    assert!(frame.contains("custom int64 droplet:step.timeSamples = {\n            1: 2,"));
    let mesh = std::fs::read_to_string(out.join("mesh.000002.usda")).unwrap();
    assert!(mesh.contains("int[] faceVertexIndices.timeSamples = {\n            2: [0"));

    // The USD files are a run's outputs: refused without --overwrite, replaced with it.
    let (ok, stderr) = droplet(&args, &out);
    assert!(!ok);
    assert!(stderr.contains("3 frame files, 3 mesh files, frames.usda, frames.manifest.usda, meshes.manifest.usda and summary.json"), "{stderr}");
    let again = [
        "run",
        scene,
        "--steps",
        "4",
        "--every",
        "2",
        "--format",
        "bgeo",
        "--overwrite",
    ];
    let (ok, stderr) = droplet(&again, &out);
    assert!(ok, "{stderr}");
    assert!(
        names(&out).iter().all(|n| !n.ends_with(".usda")),
        "{:?}",
        names(&out)
    );
}

#[test]
fn run_writes_gzipped_bgeo_frames() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("small.toml");
    std::fs::write(&scene, SMALL).unwrap();
    let out = dir.path().join("bgeo");
    let args = [
        "run",
        scene.to_str().unwrap(),
        "--steps",
        "2",
        "--every",
        "2",
        "--format",
        "bgeo",
    ];
    let (ok, stderr) = droplet(&args, &out);
    assert!(ok, "{stderr}");
    assert_eq!(
        names(&out),
        [
            "frame_000000.bgeo.gz",
            "frame_000001.bgeo.gz",
            "summary.json"
        ]
    );
    let gz = std::fs::read(out.join("frame_000001.bgeo.gz")).unwrap();
    let mut bytes = Vec::new();
    flate2::read::GzDecoder::new(&gz[..])
        .read_to_end(&mut bytes)
        .unwrap();
    assert_eq!(&bytes[..5], b"BgeoV");
    assert_eq!(&bytes[9..13], &1000i32.to_be_bytes(), "1000 points");
    // `droplet mesh` says what it reads instead of failing on the bytes.
    let frame = out.join("frame_000001.bgeo.gz");
    let (ok, stderr) = droplet(&["mesh", frame.to_str().unwrap()], &dir.path().join("m"));
    assert!(!ok);
    assert!(
        stderr.contains("droplet mesh reads PLY and VTK"),
        "{stderr}"
    );
}

#[test]
fn mesh_writes_a_usd_stage_of_listed_clips() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("small.toml");
    std::fs::write(&scene, SMALL).unwrap();
    let frames = dir.path().join("frames");
    let (ok, stderr) = droplet(
        &[
            "run",
            scene.to_str().unwrap(),
            "--steps",
            "4",
            "--every",
            "2",
        ],
        &frames,
    );
    assert!(ok, "{stderr}");
    let meshes = dir.path().join("meshes");
    let (ok, stderr) = droplet(
        &[
            "mesh",
            frames.join("frame_000000.ply").to_str().unwrap(),
            frames.join("frame_000002.ply").to_str().unwrap(),
            "--format",
            "usd",
        ],
        &meshes,
    );
    assert!(ok, "{stderr}");
    assert_eq!(
        names(&meshes),
        [
            "mesh.000000.usda",
            "mesh.000002.usda",
            "meshes.manifest.usda",
            "meshes.usda"
        ]
    );
    let stage = std::fs::read_to_string(meshes.join("meshes.usda")).unwrap();
    assert!(
        stage.contains("double2[] active = [(0, 0), (2, 1)]"),
        "{stage}"
    );
    assert!(stage.contains("asset[] assetPaths = [@./mesh.000000.usda@, @./mesh.000002.usda@]"));
    // Frames 0 and 2 are 2 ms apart: 1000 time codes per second.
    assert!(stage.contains("timeCodesPerSecond = 1000\n"), "{stage}");
}
