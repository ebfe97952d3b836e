//! Outputs survive crashes (issue #16): `droplet run` is killed with SIGKILL at
//! pseudo-random moments while it writes frames (PLY, VTK with `frames.pvd`), meshes
//! (`--mesh`) and summary.json; every file left behind must read back whole. A restart into
//! the same directory must refuse without `--overwrite` (touching nothing) and, with it,
//! leave exactly the new run's outputs.
//!
//! Run with `-- --nocapture` to see the figures (kills, frames checked, torn files).
#![cfg(unix)]

use std::collections::BTreeMap;
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime};

/// 10 x 10 x 10 = 1000 particles.
const SCENE: &str = "version = 1\nname = \"crash\"\n[simulation]\nparticle_spacing = 0.05\ntime_step = 5e-4\n\
[[fluid]]\nshape = \"box\"\nmin = [-0.5, -0.5, -0.5]\nmax = [0.0, 0.0, 0.0]\n";
const PARTICLES: usize = 1000;

fn droplet() -> Command {
    Command::new(env!("CARGO_BIN_EXE_droplet"))
}

/// Fixed-seed linear congruential generator (Knuth's MMIX constants).
struct Lcg(u64);

impl Lcg {
    fn below(&mut self, n: u64) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 33) % n
    }

    fn between(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.below(hi - lo + 1)
    }
}

/// What a run writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// PLY frames.
    Ply,
    /// VTK frames and frames.pvd.
    Vtk,
    /// PLY frames and PLY meshes (`--mesh`).
    Mesh,
}

impl Kind {
    fn args(self) -> &'static [&'static str] {
        match self {
            Kind::Ply => &[],
            Kind::Vtk => &["--format", "vtk"],
            Kind::Mesh => &["--mesh"],
        }
    }

    fn frame_extension(self) -> &'static str {
        match self {
            Kind::Vtk => "vtp",
            Kind::Ply | Kind::Mesh => "ply",
        }
    }
}

/// Tallies of the files checked.
#[derive(Default, Debug)]
struct Tally {
    frames: usize,
    meshes: usize,
    collections: usize,
    summaries: usize,
    temporary: usize,
    /// Files that did not read back whole, with the reason.
    torn: Vec<String>,
}

/// A PLY element: name, count, property lines (without `property`).
type Element = (String, usize, Vec<String>);

/// The header of a binary PLY: its elements, and the byte offset of the body.
fn ply_header(bytes: &[u8]) -> Result<(Vec<Element>, usize), String> {
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .ok_or("no end_header")?;
    let text = std::str::from_utf8(&bytes[..end]).map_err(|_| "header is not text")?;
    let mut lines = text.lines();
    if lines.next() != Some("ply") {
        return Err("no ply magic".into());
    }
    if lines.next() != Some("format binary_little_endian 1.0") {
        return Err("not binary_little_endian 1.0".into());
    }
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["element", name, n] => elements.push((
                name.to_string(),
                n.parse().map_err(|_| format!("bad count in {line:?}"))?,
                Vec::new(),
            )),
            ["property", ..] => elements
                .last_mut()
                .ok_or("property before element")?
                .2
                .push(words[1..].join(" ")),
            ["comment", ..] => {}
            _ => return Err(format!("unexpected header line {line:?}")),
        }
    }
    Ok((elements, end + 11))
}

/// A particle frame: 1000 vertices of 8 floats, body exactly vertex count x stride; also
/// through droplet's reader. Returns the step in the header comment.
fn check_ply_frame(path: &Path) -> Result<u64, String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let (elements, body) = ply_header(&bytes)?;
    let [(name, n, props)] = elements.as_slice() else {
        return Err(format!("{} elements, expected one", elements.len()));
    };
    if name != "vertex" || *n != PARTICLES {
        return Err(format!("element {name} {n}, expected vertex {PARTICLES}"));
    }
    if props.len() != 8 || props.iter().any(|p| !p.starts_with("float ")) {
        return Err(format!("properties {props:?}"));
    }
    let stride = 4 * props.len();
    if bytes.len() - body != n * stride {
        return Err(format!(
            "body is {} bytes, header says {n} x {stride} = {}",
            bytes.len() - body,
            n * stride
        ));
    }
    let positions = droplet::io::ply::read_positions(path).map_err(|e| e.to_string())?;
    if positions.len() != PARTICLES || positions.iter().flatten().any(|x| !x.is_finite()) {
        return Err(format!("read_positions gave {} positions", positions.len()));
    }
    let header = String::from_utf8_lossy(&bytes[..body]);
    let step = header
        .lines()
        .find_map(|l| l.strip_prefix("comment droplet step "))
        .and_then(|rest| rest.split_whitespace().next()?.parse().ok())
        .ok_or("no `comment droplet step`")?;
    Ok(step)
}

/// A mesh: vertices of 6 floats, triangles (uchar 3, uint indices below the vertex count),
/// body exactly as long as the header says.
fn check_mesh_ply(path: &Path) -> Result<(), String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let (elements, body) = ply_header(&bytes)?;
    let [(vertex, v, vprops), (face, f, fprops)] = elements.as_slice() else {
        return Err(format!(
            "{} elements, expected vertex and face",
            elements.len()
        ));
    };
    if vertex != "vertex" || face != "face" || vprops.len() != 6 {
        return Err(format!("elements {vertex} {vprops:?}, {face} {fprops:?}"));
    }
    if fprops.as_slice() != ["list uchar uint vertex_indices"] {
        return Err(format!("face properties {fprops:?}"));
    }
    let body = &bytes[body..];
    if body.len() != v * 24 + f * 13 {
        return Err(format!(
            "body is {} bytes, header says {v} x 24 + {f} x 13 = {}",
            body.len(),
            v * 24 + f * 13
        ));
    }
    for face in body[v * 24..].chunks_exact(13) {
        let index = |k: usize| u32::from_le_bytes(face[1 + 4 * k..5 + 4 * k].try_into().unwrap());
        if face[0] != 3 || (0..3).any(|k| index(k) as usize >= *v) {
            return Err("a face is not a triangle of existing vertices".into());
        }
    }
    let positions = droplet::io::ply::read_positions(path).map_err(|e| e.to_string())?;
    if positions.len() != *v {
        return Err(format!(
            "read_positions gave {} of {v} vertices",
            positions.len()
        ));
    }
    Ok(())
}

/// A VTK frame: parses with vtkio, PolyData with 1000 points.
fn check_vtp_frame(path: &Path) -> Result<(), String> {
    use vtkio::model::DataSet;
    let vtk = vtkio::Vtk::import(path).map_err(|e| format!("vtkio: {e}"))?;
    let DataSet::PolyData { pieces, .. } = vtk.data else {
        return Err("not PolyData".into());
    };
    let [piece] = pieces.as_slice() else {
        return Err(format!("{} pieces", pieces.len()));
    };
    let piece = piece
        .clone()
        .load_piece_data(None)
        .map_err(|e| format!("vtkio: {e}"))?;
    if piece.num_points() != PARTICLES {
        return Err(format!(
            "{} points, expected {PARTICLES}",
            piece.num_points()
        ));
    }
    Ok(())
}

/// `frames.pvd`: well-formed XML with one `VTKFile` root; returns the files it lists.
fn pvd_files(path: &Path) -> Result<Vec<String>, String> {
    use quick_xml::events::{BytesStart, Event};
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let mut reader = quick_xml::Reader::from_str(&text);
    let (mut depth, mut roots, mut files) = (0usize, Vec::new(), Vec::new());
    let mut element = |e: &BytesStart, depth: usize| -> Result<(), String> {
        let name = String::from_utf8_lossy(e.name().as_ref()).into_owned();
        if depth == 0 {
            roots.push(name.clone());
        }
        for attribute in e.attributes() {
            let attribute = attribute.map_err(|e| format!("xml: {e}"))?;
            if name == "DataSet" && attribute.key.as_ref() == b"file" {
                let value = attribute
                    .unescape_value()
                    .map_err(|e| format!("xml: {e}"))?;
                files.push(value.into_owned());
            }
        }
        Ok(())
    };
    loop {
        match reader.read_event().map_err(|e| format!("xml: {e}"))? {
            Event::Start(e) => {
                element(&e, depth)?;
                depth += 1;
            }
            Event::Empty(e) => element(&e, depth)?,
            Event::End(_) => depth = depth.checked_sub(1).ok_or("xml: unbalanced end tag")?,
            Event::Eof => break,
            _ => {}
        }
    }
    if depth != 0 || roots != ["VTKFile"] {
        return Err(format!(
            "xml: {depth} open elements at the end, roots {roots:?}"
        ));
    }
    Ok(files)
}

/// `summary.json`: valid JSON; returns it.
fn summary(path: &Path) -> Result<serde_json::Value, String> {
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    serde_json::from_str(&text).map_err(|e| format!("json: {e}"))
}

/// Checks every file in `dir` (see the module doc), adding to `tally`.
fn check_outputs(dir: &Path, tally: &mut Tally) {
    let mut frames = 0u64;
    let mut summary_frames = None;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let result = if name == "notes.txt" {
            Ok(()) // the user's file planted by `restart`
        } else if name.starts_with('.') && name.ends_with(".tmp") {
            tally.temporary += 1;
            Ok(())
        } else if name.starts_with("frame_") && name.ends_with(".ply") {
            tally.frames += 1;
            frames += 1;
            check_ply_frame(&path).map(|_| ())
        } else if name.starts_with("frame_") && name.ends_with(".vtp") {
            tally.frames += 1;
            frames += 1;
            check_vtp_frame(&path)
        } else if name.starts_with("mesh_") && name.ends_with(".ply") {
            tally.meshes += 1;
            check_mesh_ply(&path)
        } else if name == "frames.pvd" {
            tally.collections += 1;
            pvd_files(&path).and_then(|files| match files.iter().find(|f| !dir.join(f).exists()) {
                Some(missing) => Err(format!("lists {missing}, which does not exist")),
                None => Ok(()),
            })
        } else if name == "summary.json" {
            tally.summaries += 1;
            summary(&path).map(|s| summary_frames = s["frames"].as_u64())
        } else {
            Err("unexpected file".into())
        };
        if let Err(why) = result {
            tally.torn.push(format!("{}: {why}", path.display()));
        }
    }
    // A summary is written last, by a run that ended: it counts the frames there.
    if let Some(n) = summary_frames
        && n != frames
    {
        let path = dir.join("summary.json");
        tally.torn.push(format!(
            "{}: frames {n}, {frames} frame files",
            path.display()
        ));
    }
}

/// Name -> (length, modification time) of the files in `dir`.
fn snapshot(dir: &Path) -> BTreeMap<String, (u64, SystemTime)> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|entry| {
            let entry = entry.unwrap();
            let meta = entry.metadata().unwrap();
            let name = entry.file_name().to_string_lossy().into_owned();
            (name, (meta.len(), meta.modified().unwrap()))
        })
        .collect()
}

/// `droplet run SCENE --steps STEPS --every 1 --threads 1 (the kind's flags) --out OUT`.
fn run_command(scene: &Path, out: &Path, kind: Kind, steps: u64) -> Command {
    let mut command = droplet();
    command
        .arg("run")
        .arg(scene)
        .args([
            "--steps",
            &steps.to_string(),
            "--every",
            "1",
            "--threads",
            "1",
        ])
        .args(kind.args())
        .arg("--out")
        .arg(out);
    command
}

/// Restarts into the killed run's `out`: refused without --overwrite (nothing touched),
/// then a clean run of `steps` steps with it. Returns the frames of the new run.
fn restart(scene: &Path, out: &Path, kind: Kind, steps: u64) -> usize {
    // A file of the user's, and a temporary file as a killed run leaves them.
    std::fs::write(out.join("notes.txt"), "not droplet's").unwrap();
    let stale_tmp = format!(".frame_999999.{}.tmp", kind.frame_extension());
    std::fs::write(out.join(&stale_tmp), "half a frame").unwrap();
    let run = |overwrite: bool| {
        let mut command = run_command(scene, out, kind, steps);
        if overwrite {
            command.arg("--overwrite");
        }
        command.output().unwrap()
    };

    let before = snapshot(out);
    let refused = run(false);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success(),
        "a restart without --overwrite ran: {stderr}"
    );
    for needle in [
        &out.display().to_string(),
        "already holds",
        "frame file",
        "from an earlier run",
        "--overwrite",
        "--out",
    ] {
        assert!(
            stderr.contains(needle),
            "the refusal lacks {needle:?}: {stderr}"
        );
    }
    assert_eq!(
        snapshot(out),
        before,
        "a refused restart touched {}",
        out.display()
    );

    let result = run(true);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(result.status.success(), "--overwrite run failed: {stderr}");
    assert!(stderr.contains("--overwrite: removed"), "{stderr}");
    let frames = steps as usize + 1;
    let ext = kind.frame_extension();
    let mut expected: Vec<String> = (0..frames).map(|k| format!("frame_{k:06}.{ext}")).collect();
    if kind == Kind::Mesh {
        expected.extend((0..frames).map(|k| format!("mesh_{k:06}.ply")));
    }
    if kind == Kind::Vtk {
        expected.push("frames.pvd".into());
    }
    expected.extend(["notes.txt".to_string(), "summary.json".to_string()]);
    expected.sort();
    let found: Vec<String> = snapshot(out).into_keys().collect();
    assert_eq!(
        found,
        expected,
        "after --overwrite {} holds other files",
        out.display()
    );
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "not droplet's"
    );
    let summary = summary(&out.join("summary.json")).unwrap();
    assert_eq!(summary["frames"].as_u64(), Some(frames as u64));
    assert_eq!(summary["status"], "completed");
    assert_eq!(summary["particles"].as_u64(), Some(PARTICLES as u64));
    let mut tally = Tally::default();
    check_outputs(out, &mut tally);
    assert!(tally.torn.is_empty(), "{:#?}", tally.torn);
    if kind != Kind::Vtk {
        for k in 0..frames {
            let step = check_ply_frame(&out.join(format!("frame_{k:06}.ply"))).unwrap();
            assert_eq!(step, k as u64, "frame {k} is not the new run's");
        }
    } else {
        let files = pvd_files(&out.join("frames.pvd")).unwrap();
        assert_eq!(files, expected[..frames], "frames.pvd");
    }
    frames
}

/// Kills `kills` runs of `kind`, each `delay` ms (from the LCG, in [50, 1500]) after it
/// starts and once its first frame exists. Every fourth run has a pseudo-random step count
/// in `short_steps`, so that some finish (and write summary.json) around their kill; the
/// others run a million steps and are always killed. Every killed run's directory is then
/// restarted into (see [`restart`]) with `restart_steps` steps.
fn crash(kind: Kind, kills: usize, seed: u64, short_steps: (u64, u64), restart_steps: u64) {
    let started = Instant::now();
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("crash.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let mut lcg = Lcg(seed);
    let mut tally = Tally::default();
    let (mut killed, mut finished, mut restart_frames, mut attempt) = (0, 0, 0, 0);
    while killed < kills {
        let out = tmp.path().join(format!("out_{attempt:02}"));
        let delay = Duration::from_millis(lcg.between(50, 1500));
        let steps = match attempt % 4 {
            3 => lcg.between(short_steps.0, short_steps.1),
            _ => 1_000_000,
        };
        attempt += 1;
        let mut child = run_command(&scene, &out, kind, steps)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        let first = out.join(format!("frame_000000.{}", kind.frame_extension()));
        while !first.exists() {
            if let Some(status) = child.try_wait().unwrap() {
                panic!("droplet run exited ({status}) before its first frame");
            }
            assert!(t0.elapsed() < Duration::from_secs(30), "no first frame");
            std::thread::sleep(Duration::from_millis(2));
        }
        if let Some(rest) = delay.checked_sub(t0.elapsed()) {
            std::thread::sleep(rest);
        }
        child.kill().unwrap();
        let status = child.wait().unwrap();
        match status.signal() {
            Some(9) => killed += 1,
            _ => {
                assert!(status.success(), "droplet run failed: {status}");
                finished += 1;
            }
        }
        check_outputs(&out, &mut tally);
        if status.signal() == Some(9) {
            restart_frames += restart(&scene, &out, kind, restart_steps);
        }
        std::fs::remove_dir_all(&out).unwrap();
    }
    eprintln!(
        "crash {kind:?}: {killed} kills at 50-1500 ms (runs that finished first: {finished}); \
         checked {} frames, {} meshes, {} frames.pvd, {} summary.json, {} left-over .tmp files \
         (ignored); torn or inconsistent files: {}; {killed} restarts refused without --overwrite, \
         then {restart_frames} frames of clean --overwrite runs; {:.1} s",
        tally.frames,
        tally.meshes,
        tally.collections,
        tally.summaries,
        tally.temporary,
        tally.torn.len(),
        started.elapsed().as_secs_f64()
    );
    assert!(tally.torn.is_empty(), "torn files: {:#?}", tally.torn);
    assert!(tally.frames > 0);
    if kind == Kind::Mesh {
        assert!(tally.meshes > 0);
    }
}

#[test]
fn ply_frames_survive_kill_9() {
    crash(Kind::Ply, 10, 16, (50, 800), 20);
}

#[test]
fn vtk_frames_and_collection_survive_kill_9() {
    crash(Kind::Vtk, 10, 1616, (30, 400), 20);
}

#[test]
fn meshes_survive_kill_9() {
    crash(Kind::Mesh, 8, 161616, (3, 40), 3);
}

/// The checks above tell a torn file from a whole one: every output of a finished run,
/// cut short by two bytes (a trailing newline alone is no loss) or to half its length,
/// fails them.
#[test]
fn the_checks_catch_torn_files() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("crash.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let mut cut = 0;
    for kind in [Kind::Vtk, Kind::Mesh] {
        let out = tmp.path().join(format!("{kind:?}"));
        let status = droplet()
            .arg("run")
            .arg(&scene)
            .args(["--steps", "1", "--every", "1", "--threads", "1"])
            .args(kind.args())
            .arg("--out")
            .arg(&out)
            .stderr(Stdio::null())
            .status()
            .unwrap();
        assert!(status.success());
        let mut whole = Tally::default();
        check_outputs(&out, &mut whole);
        assert!(whole.torn.is_empty(), "{:#?}", whole.torn);
        for entry in std::fs::read_dir(&out).unwrap() {
            let path = entry.unwrap().path();
            let bytes = std::fs::read(&path).unwrap();
            for keep in [bytes.len() - 2, bytes.len() / 2] {
                std::fs::write(&path, &bytes[..keep]).unwrap();
                let mut tally = Tally::default();
                check_outputs(&out, &mut tally);
                assert_eq!(
                    tally.torn.len(),
                    1,
                    "{} cut to {keep} bytes",
                    path.display()
                );
                cut += 1;
            }
            std::fs::write(&path, &bytes).unwrap();
        }
    }
    eprintln!("crash checks: {cut} cut files, each caught");
}
