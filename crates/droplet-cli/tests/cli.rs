//! End-to-end tests of the `droplet` binary.

mod common;

use common::{SMALL, droplet, write};

#[test]
fn run_writes_frames_and_a_summary() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "small.toml", SMALL);
    let out = dir.path().join("out");
    let status = droplet()
        .args([
            "run",
            scene.to_str().unwrap(),
            "--steps",
            "20",
            "--every",
            "10",
            "--out",
            out.to_str().unwrap(),
        ])
        .status()
        .unwrap();
    assert!(status.success());
    for k in 0..3 {
        let frame = out.join(format!("frame_{k:06}.ply"));
        let positions = droplet::io::ply::read_positions(&frame).unwrap();
        assert_eq!(positions.len(), 1000);
    }
    assert!(!out.join("frame_000003.ply").exists());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "particles",
        "steps",
        "simulated_time",
        "wall_seconds",
        "particle_steps_per_second",
        "max_density_error",
        "max_speed",
        "particles_lost",
    ] {
        assert!(summary.get(key).is_some(), "summary lacks {key}");
    }
    assert_eq!(summary["particles"], 1000);
    assert_eq!(summary["steps"], 20);
    assert_eq!(summary["particles_lost"], 0);
    // No temporary files are left behind.
    assert!(
        std::fs::read_dir(&out).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .ends_with(".tmp"))
    );
}

#[test]
fn run_writes_vtk_with_a_collection() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "small.toml", SMALL);
    let out = dir.path().join("vtk");
    let status = droplet()
        .args([
            "run",
            scene.to_str().unwrap(),
            "--steps",
            "4",
            "--every",
            "2",
            "--format",
            "vtk",
            "--out",
        ])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let pvd = std::fs::read_to_string(out.join("frames.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 3);
    let vtp = std::fs::read_to_string(out.join("frame_000002.vtp")).unwrap();
    assert!(vtp.contains("<VTKFile") && vtp.contains("PolyData"));
    // `droplet mesh` reads the VTK frames too: the same mesh as from the PLY of the same
    // state would be, so here a closed, non-empty surface.
    let frame = out.join("frame_000002.vtp");
    let meshes = dir.path().join("meshes");
    let status = droplet()
        .arg("mesh")
        .arg(&frame)
        .arg("--out")
        .arg(&meshes)
        .status()
        .unwrap();
    assert!(status.success());
    let mesh = std::fs::read(meshes.join("mesh_000002.ply")).unwrap();
    assert!(mesh.len() > 1000, "a mesh of {} bytes", mesh.len());
}

#[test]
fn a_blow_up_stops_with_a_diagnosis_and_keeps_the_frames() {
    let dir = tempfile::tempdir().unwrap();
    // A time step 40 x above the CFL bound.
    let scene = write(
        dir.path(),
        "unstable.toml",
        &SMALL.replace("time_step = 5e-4", "time_step = 0.05"),
    );
    let out = dir.path().join("out");
    let result = droplet()
        .args([
            "run",
            scene.to_str().unwrap(),
            "--steps",
            "200",
            "--every",
            "1",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("blew up at step"), "{stderr}");
    assert!(stderr.contains("particle"), "{stderr}");
    assert!(stderr.contains("CFL"), "{stderr}");
    assert!(out.join("frame_000000.ply").exists());
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("blew up"));
}

#[test]
fn a_bad_scene_names_file_line_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(
        dir.path(),
        "typo.toml",
        &SMALL.replace("time_step = 5e-4", "time_stp = 5e-4"),
    );
    let result = droplet()
        .args(["run", scene.to_str().unwrap(), "--steps", "1"])
        .output()
        .unwrap();
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("typo.toml:5"), "{stderr}");
    assert!(stderr.contains("time_stp"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn help_explains_every_option() {
    let out = droplet().args(["run", "--help"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    for option in [
        "--steps",
        "--duration",
        "--out",
        "--overwrite",
        "--format",
        "--every",
        "--threads",
        "--backend",
    ] {
        assert!(text.contains(option), "run --help lacks {option}");
    }
    let out = droplet().args(["bench", "--help"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    for option in [
        "--threads",
        "--particles",
        "--steps",
        "--json",
        "--solver",
        "--walls",
        "--backend",
    ] {
        assert!(text.contains(option), "bench --help lacks {option}");
    }
}

/// `droplet bench` on 3,000 particles for 1 + 3 steps with `extra` options, its JSON.
fn bench_json(extra: &[&str]) -> serde_json::Value {
    let out = droplet()
        .args([
            "bench",
            "--particles",
            "3000",
            "--steps",
            "3",
            "--warmup",
            "1",
            "--json",
        ])
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn bench_reports_json() {
    let v = bench_json(&[]);
    let case = &v[0];
    assert!(case["particle_steps_per_second"].as_f64().unwrap() > 0.0);
    let neighbours = case["average_neighbours"].as_f64().unwrap();
    assert!((20.0..60.0).contains(&neighbours), "{neighbours}");
    // The seed's solver has no iterations to report.
    assert!(case["density_iterations_per_step"].is_null());
    let steps = case["steps"].as_f64().unwrap();
    let simulated = case["average_time_step"].as_f64().unwrap() * steps;
    assert!(simulated > 0.0);
}

#[test]
fn bench_reports_dfsph_iterations_on_particle_walls() {
    let v = bench_json(&["--solver", "dfsph", "--walls", "particles"]);
    let case = &v[0];
    assert_eq!(case["solver"], "dfsph");
    assert_eq!(case["walls"], "particles");
    // The density solve runs at least its minimum of 2 iterations, the divergence solve 1.
    assert!(case["density_iterations_per_step"].as_f64().unwrap() >= 2.0);
    assert!(case["divergence_iterations_per_step"].as_f64().unwrap() >= 1.0);
    assert!(case["simulated_seconds_per_wall_second"].as_f64().unwrap() > 0.0);
}

/// Whether a GPU run's failure is only the missing adapter (then the test skips, unless
/// DROPLET_REQUIRE_GPU_ADAPTER=1, as scripts/test.sh sets).
fn no_gpu_adapter(stderr: &str) -> bool {
    let missing = stderr.contains("no GPU adapter");
    if missing {
        assert_ne!(
            std::env::var("DROPLET_REQUIRE_GPU_ADAPTER").as_deref(),
            Ok("1"),
            "DROPLET_REQUIRE_GPU_ADAPTER=1 but: {stderr}"
        );
        eprintln!("skipped: {stderr}");
    }
    missing
}

/// `droplet run` of `text` (a 1000-particle scene) on the GPU backend for 10 steps, one
/// frame: checks the frame's particle count and the summary, and returns the run's stderr;
/// `None` where the test skips for want of an adapter.
fn run_on_the_gpu(text: &str) -> Option<String> {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "scene.toml", text);
    let out = dir.path().join("out");
    let result = droplet()
        .args([
            "run",
            scene.to_str().unwrap(),
            "--backend",
            "gpu",
            "--steps",
            "10",
        ])
        .args(["--every", "10", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&result.stderr).to_string();
    if !result.status.success() && no_gpu_adapter(&stderr) {
        return None;
    }
    assert!(result.status.success(), "{stderr}");
    let positions = droplet::io::ply::read_positions(&out.join("frame_000001.ply")).unwrap();
    assert_eq!(positions.len(), 1000);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "completed");
    assert_eq!(summary["particles_lost"], 0);
    Some(stderr)
}

#[test]
fn run_on_the_gpu_backend_writes_every_particle() {
    if let Some(stderr) = run_on_the_gpu(SMALL) {
        assert!(stderr.contains("gpu backend"), "{stderr}");
    }
}

#[test]
fn the_gpu_backend_refuses_what_it_lacks_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(
        dir.path(),
        "walls.toml",
        &format!("{SMALL}[boundary]\nwalls = \"particles\"\n"),
    );
    let result = droplet()
        .args([
            "run",
            scene.to_str().unwrap(),
            "--backend",
            "gpu",
            "--steps",
            "1",
        ])
        .args(["--out", dir.path().join("out").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(
        stderr.contains("the gpu backend does not support walls \"particles\""),
        "{stderr}"
    );
}

#[test]
fn dfsph_runs_and_benches_on_the_gpu_backend() {
    if run_on_the_gpu(&format!("{SMALL}[solver]\npressure = \"dfsph\"\n")).is_none() {
        return;
    }
    // The bench reports the solves' iterations (the density solve runs at least its
    // min_iterations = 2 per step, the divergence solve at least 1).
    let bench = droplet()
        .args(["bench", "--backend", "gpu", "--solver", "dfsph"])
        .args([
            "--particles",
            "2000",
            "--steps",
            "3",
            "--warmup",
            "1",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        bench.status.success(),
        "{}",
        String::from_utf8_lossy(&bench.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&bench.stdout).unwrap();
    assert!(v[0]["density_iterations_per_step"].as_f64().unwrap() >= 2.0);
    assert!(v[0]["divergence_iterations_per_step"].as_f64().unwrap() >= 1.0);
}

#[test]
fn bench_on_the_gpu_backend_reports_device_stage_times_and_memory() {
    let out = droplet()
        .args([
            "bench",
            "--backend",
            "gpu",
            "--particles",
            "3000",
            "--steps",
            "3",
        ])
        .args(["--warmup", "1", "--json"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() && no_gpu_adapter(&stderr) {
        return;
    }
    assert!(out.status.success(), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let case = &v[0];
    assert_eq!(case["backend"], "gpu");
    assert!(case["device"].as_str().is_some_and(|d| !d.is_empty()));
    assert!(case["particle_steps_per_second"].as_f64().unwrap() > 0.0);
    // The same neighbourhood as the CPU's bench (20-60 with the self term).
    let neighbours = case["average_neighbours"].as_f64().unwrap();
    assert!((20.0..60.0).contains(&neighbours), "{neighbours}");
    // 120 B of particle buffers plus the grid's share (~8 B a cell).
    let memory = case["gpu_memory_bytes_per_particle"].as_f64().unwrap();
    assert!((120.0..1000.0).contains(&memory), "{memory}");
    let stages = case["stage_times"].as_str().unwrap();
    if stages == "gpu timestamps" {
        let s = &case["ns_per_particle"];
        for stage in ["grid_and_sort", "density", "forces"] {
            assert!(s[stage].as_f64().unwrap() > 0.0, "{stage}: {s}");
        }
    } else {
        assert!(stages.starts_with("unavailable"), "{stages}");
    }
}

/// Started by an MPI launcher with several processes (its environment says so), a command
/// this build would not split between them is refused instead of every process computing
/// the whole scene: any command without the `mpi` feature, any but `run` with it.
#[test]
fn several_mpi_processes_without_decomposition_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "small.toml", SMALL);
    let scene = scene.to_str().unwrap();
    let command: &[&str] = if cfg!(feature = "mpi") {
        &[
            "bench",
            "--steps",
            "1",
            "--warmup",
            "0",
            "--particles",
            "100",
        ]
    } else {
        &["run", scene, "--steps", "1"]
    };
    for var in ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"] {
        let out = droplet()
            .args(command)
            .current_dir(dir.path())
            .env(var, "2")
            .output()
            .unwrap();
        assert!(!out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr);
        let expected = if cfg!(feature = "mpi") {
            "only `droplet run` is decomposed"
        } else {
            "built without the `mpi` feature"
        };
        assert!(stderr.contains(expected), "{var}: {stderr}");
        assert!(!dir.path().join("out").exists(), "{var}: it ran");
    }
}
