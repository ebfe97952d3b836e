//! `droplet run`: runs a scene, writes frames atomically and a summary.

use crate::progress::Progress;
use anyhow::{Context, bail};
use clap::Args;
use droplet::backend::{Backend, BackendKind, Threads};
use droplet::io;
use droplet::scene::{OutputFormat, Scene};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of `droplet run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// Scene file (TOML). Omit it to run the built-in default scene.
    pub scene: Option<PathBuf>,
    /// Number of steps to run (instead of the scene's `simulation.duration`).
    #[arg(long, conflicts_with = "duration")]
    pub steps: Option<u64>,
    /// Simulated time to run, in seconds (instead of the scene's `simulation.duration`).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Output directory (default: the scene's `output.directory`, `out`). A directory that
    /// already holds droplet outputs (frames, meshes, summary.json) is refused; see
    /// --overwrite.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace the outputs of an earlier run in the output directory: before starting,
    /// remove its droplet outputs (frame_*.ply|vtp|bgeo.gz, frame.*.usda, frames.pvd,
    /// frames.usda, mesh_*.ply|obj|vtp, mesh.*.usda, meshes.pvd, meshes.usda, the USD
    /// manifests, summary.json) and the `.NAME.tmp` files a killed run left behind.
    /// Nothing else in the directory is touched. Without it, a run into a directory that
    /// holds such outputs stops with an error.
    #[arg(long)]
    pub overwrite: bool,
    /// Frame format (default: the scene's `output.format`, `ply`). `usd` writes one layer
    /// per frame and the stage `frames.usda` that plays them all (open that one); with
    /// `--mesh --mesh-format usd` the stage holds the surface too.
    #[arg(long, value_enum)]
    pub format: Option<OutputFormat>,
    /// Write a frame every K steps (default: from the scene's `output.frames_per_second`).
    #[arg(long, value_name = "K")]
    pub every: Option<u64>,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Backend: `cpu` (the default: every method, multi-threaded) or `gpu` (wgpu compute
    /// on the first Vulkan, Metal or DX12 adapter: the seed's solver, WCSPH and DFSPH,
    /// colour-field and Akinci surface tension, plane walls; anything else is refused by
    /// name). docs/gpu.md.
    #[arg(long, value_enum, default_value_t = BackendKind::Cpu)]
    pub backend: BackendKind,
    /// Write no frames, only summary.json (for timing runs).
    #[arg(long)]
    pub no_frames: bool,
    /// Also reconstruct a surface mesh of every frame (`mesh_000000.ply`, ...).
    #[arg(long)]
    pub mesh: bool,
    /// Mesh file format for --mesh.
    #[arg(long, value_enum, default_value_t = crate::mesh::MeshFileFormat::Ply)]
    pub mesh_format: crate::mesh::MeshFileFormat,
    /// Surface reconstruction options for --mesh.
    #[command(flatten)]
    pub mesh_params: crate::mesh::MeshParamArgs,
    /// Under mpirun: move the slab cuts when the largest rank's particle count exceeds the
    /// mean by more than this fraction (docs/mpi.md).
    #[cfg(feature = "mpi")]
    #[arg(long, default_value_t = droplet_mpi::DEFAULT_BALANCE_TOLERANCE, value_name = "FRACTION")]
    pub balance_tolerance: f64,
    /// Under mpirun: how the scene is split between the ranks: `slabs` (cuts along the
    /// fluid's longest axis), `rcb` (recursive coordinate bisection: a box per rank), or
    /// `auto`: slabs when each would be at least 4 halo widths thick along that axis, RCB
    /// otherwise (docs/mpi.md).
    #[cfg(feature = "mpi")]
    #[arg(long, default_value_t = droplet_mpi::DecompositionKind::Auto, value_name = "slabs|rcb|auto")]
    pub decomposition: droplet_mpi::DecompositionKind,
    /// Under mpirun: the halo as a multiple of the width the methods need. Below 1 the
    /// results are wrong; for the tests that show their tolerances catch a missing ghost
    /// layer.
    #[cfg(feature = "mpi")]
    #[arg(long, default_value_t = 1.0, hide = true)]
    pub halo_scale: f32,
    /// Under mpirun: skip the exchanges within DFSPH's solves (the ghosts keep stale
    /// pressures and predicted velocities). The results are wrong; for the test that shows
    /// its tolerances catch that.
    #[cfg(feature = "mpi")]
    #[arg(long, hide = true)]
    pub skip_solver_exchanges: bool,
}

/// Contents of `summary.json`.
#[derive(Serialize, Debug)]
pub struct Summary {
    /// Scene file or "(built-in default scene)".
    pub scene: String,
    /// Number of particles.
    pub particles: usize,
    /// Steps run.
    pub steps: u64,
    /// Simulated time (s).
    pub simulated_time: f64,
    /// Wall-clock time of the stepping, frames excluded (s).
    pub wall_seconds: f64,
    /// particles * steps / wall_seconds.
    pub particle_steps_per_second: f64,
    /// Largest relative compression (rho - rho_0) / rho_0 seen in any step.
    pub max_density_error: f32,
    /// Largest particle speed seen in any step (m/s).
    pub max_speed: f32,
    /// Particles outside the container at the end (always 0 unless something broke).
    pub particles_lost: usize,
    /// Frames written.
    pub frames: u64,
    /// Steps whose time step was above the CFL bound.
    pub cfl_exceeded_steps: u64,
    /// DFSPH's density-solve iterations per step, averaged over the run (absent with the
    /// state-equation solvers).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub density_iterations_per_step: Option<f64>,
    /// DFSPH's divergence-solve iterations per step, averaged over the run (absent with
    /// the state-equation solvers).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub divergence_iterations_per_step: Option<f64>,
    /// Wall time of each stage of the step, summed over the run (s).
    pub stage_seconds: droplet::report::StageTimings,
    /// Fluid particles found inside obstacles and put back by the safety net, summed over
    /// the steps (0 when the boundary particles hold; docs/boundaries.md).
    pub boundary_corrections: u64,
    /// Fluid particles clamped back into the box, summed over the steps: wall contacts
    /// with `walls = "planes"`; with particle walls a safety net that stays 0 when the
    /// boundary particles hold.
    pub wall_clamps: u64,
    /// Threads used.
    pub threads: usize,
    /// "completed" or the blow-up message.
    pub status: String,
    /// Processes the scene was decomposed over (1 without mpirun).
    pub ranks: usize,
    /// Particles each rank owned at the end, rank by rank (one entry without mpirun).
    pub particles_per_rank: Vec<usize>,
    /// A decomposed run's communication and balance figures (absent without mpirun).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mpi: Option<crate::decomposed::MpiSummary>,
}

/// Runs `droplet run`.
pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let scene = match &args.scene {
        Some(path) => Scene::load(path)?,
        None => Scene::default_scene(),
    };
    #[cfg(feature = "mpi")]
    if crate::launch::launched_ranks().is_some() {
        return crate::decomposed::run(&scene, &args, run_scene);
    }
    run_scene(&scene, &args, None)
}

/// Frame `index`'s file name: `frame_000012.ply` (`.vtp`, `.bgeo.gz`), or
/// `frame.000012.usda` (USD's clip templates want the number after a dot).
fn frame_name(index: u64, format: OutputFormat) -> String {
    match format {
        OutputFormat::Usd => format!("frame.{index:06}.usda"),
        _ => format!("frame_{index:06}.{}", format.extension()),
    }
}

/// Writes `frame` as frame `index`; returns its file name.
fn write_frame(
    dir: &Path,
    index: u64,
    format: OutputFormat,
    sim: &dyn Backend,
    frame: &droplet::Frame,
) -> anyhow::Result<String> {
    let name = frame_name(index, format);
    let path = dir.join(&name);
    let meta = io::FrameMeta::of(sim.params());
    match format {
        // A value clip of frames.usda: its values are time samples at the frame's number.
        OutputFormat::Usd => io::usd::save_points(
            &path,
            frame,
            meta.particle_spacing,
            io::usd::Timing::Sample(index as f64),
        ),
        _ => io::save_frame_as(&path, frame, format, &meta),
    }
    .with_context(|| format!("writing {}", path.display()))?;
    Ok(name)
}

/// The files that tie a run's frames together, each rewritten after every frame.
const COLLECTIONS: [&str; 7] = [
    "frames.pvd",
    "meshes.pvd",
    "frames.usda",
    "meshes.usda",
    "frames.manifest.usda",
    "meshes.manifest.usda",
    "summary.json",
];

/// Which droplet output a file named `name` is: "frame", "mesh", or the name itself for
/// the [`COLLECTIONS`] and `summary.json`; `None` for anything else.
fn output_kind(name: &str) -> Option<&str> {
    let ext = |exts: &[&str]| exts.iter().any(|e| name.ends_with(e));
    if (name.starts_with("frame_") && ext(&[".ply", ".vtp", ".bgeo.gz"]))
        || (name.starts_with("frame.") && ext(&[".usda"]))
    {
        Some("frame")
    } else if (name.starts_with("mesh_") && ext(&[".ply", ".obj", ".vtp"]))
        || (name.starts_with("mesh.") && ext(&[".usda"]))
    {
        Some("mesh")
    } else if COLLECTIONS.contains(&name) {
        Some(name)
    } else {
        None
    }
}

/// The USD stage of a run whose last frame is `last`: the particles' clips
/// (`frame.######.usda`) if `particles`, the surface's (`mesh.######.usda`) if `surface`.
fn usd_stage(
    last: u64,
    time_codes_per_second: f64,
    particles: bool,
    surface: bool,
) -> io::usd::Stage {
    use io::usd::{ClipSet, Clips, PrimKind};
    let set = |kind, pattern: &str, manifest: &str| ClipSet {
        kind,
        clips: Clips::Template {
            pattern: pattern.into(),
            start: 0,
            end: last,
        },
        manifest: manifest.into(),
    };
    let mut prims = Vec::new();
    if particles {
        prims.push(set(
            PrimKind::Particles,
            "frame.######.usda",
            "frames.manifest.usda",
        ));
    }
    if surface {
        prims.push(set(
            PrimKind::Surface,
            "mesh.######.usda",
            "meshes.manifest.usda",
        ));
    }
    io::usd::Stage {
        doc: format!("droplet run: {} frames as value clips", last + 1),
        time_codes_per_second,
        time_codes: (0.0, last as f64),
        prims,
    }
}

/// The droplet outputs an earlier run left in an output directory (not looking into
/// sub-directories): what a run refuses to mix its own outputs with, and what
/// `--overwrite` removes, along with the `.NAME.tmp` files of a killed run (NAME one of
/// those outputs). A run ignores such temporary files: it never reads them, and writing
/// NAME again replaces them.
#[derive(Debug, Default)]
struct EarlierOutputs {
    /// Output files, each with its [`output_kind`].
    outputs: Vec<(String, PathBuf)>,
    /// Left-over temporary files.
    temporary: Vec<PathBuf>,
}

impl EarlierOutputs {
    /// Lists the droplet outputs in `dir` (none when it does not exist).
    fn find(dir: &Path) -> anyhow::Result<Self> {
        let mut found = EarlierOutputs::default();
        let context = || format!("reading output directory {}", dir.display());
        let entries = match std::fs::read_dir(dir) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(found),
            entries => entries.with_context(context)?,
        };
        for entry in entries {
            let entry = entry.with_context(context)?;
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            if entry.file_type().with_context(context)?.is_dir() {
                continue;
            }
            let temporary = name.strip_prefix('.').and_then(|n| n.strip_suffix(".tmp"));
            if temporary.and_then(output_kind).is_some() {
                found.temporary.push(entry.path());
            } else if let Some(kind) = output_kind(name) {
                found.outputs.push((kind.to_string(), entry.path()));
            }
        }
        Ok(found)
    }

    /// What was found, as in "12 frame files, 12 mesh files, frames.pvd and summary.json".
    fn describe(&self) -> String {
        let count = |kind: &str| self.outputs.iter().filter(|(k, _)| k == kind).count();
        let mut parts = Vec::new();
        for kind in ["frame", "mesh"] {
            match count(kind) {
                0 => {}
                1 => parts.push(format!("1 {kind} file")),
                n => parts.push(format!("{n} {kind} files")),
            }
        }
        for name in COLLECTIONS {
            if count(name) > 0 {
                parts.push(name.to_string());
            }
        }
        match parts.split_last() {
            Some((last, rest)) if !rest.is_empty() => format!("{} and {last}", rest.join(", ")),
            _ => parts.concat(),
        }
    }

    /// An error naming `dir`, what it holds and the way out, if it holds any outputs.
    fn refuse(&self, dir: &Path) -> anyhow::Result<()> {
        if self.outputs.is_empty() {
            return Ok(());
        }
        let unfinished = if self.outputs.iter().any(|(k, _)| k == "summary.json") {
            ""
        } else {
            " (no summary.json: that run did not finish)"
        };
        bail!(
            "output directory {} already holds {} from an earlier run{unfinished}; pass \
             --overwrite to replace them, or choose another --out",
            dir.display(),
            self.describe()
        );
    }

    /// Removes the outputs and left-over temporary files (`--overwrite`), and says so.
    fn remove(&self, dir: &Path) -> anyhow::Result<()> {
        let outputs = self.outputs.iter().map(|(_, path)| path);
        for path in outputs.chain(&self.temporary) {
            match std::fs::remove_file(path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(e).with_context(|| format!("removing {}", path.display()));
                }
                _ => {}
            }
        }
        let mut what: Vec<String> = Vec::new();
        if !self.outputs.is_empty() {
            what.push(self.describe());
        }
        match self.temporary.len() {
            0 => {}
            1 => what.push("1 left-over temporary file".into()),
            n => what.push(format!("{n} left-over temporary files")),
        }
        if !what.is_empty() {
            eprintln!(
                "droplet: --overwrite: removed {} from {}",
                what.join(" and "),
                dir.display()
            );
        }
        Ok(())
    }
}

/// Runs `scene` alone (`decomposed` None) or as one rank of a decomposed run: then every
/// rank steps its share and takes part in the collective calls (frames, diagnostics), and
/// rank 0 alone checks and writes the output directory and reports progress.
pub(crate) fn run_scene(
    scene: &Scene,
    args: &RunArgs,
    decomposed: Option<&crate::decomposed::Rank>,
) -> anyhow::Result<()> {
    let writer = decomposed.is_none_or(|d| d.rank == 0);
    let file = &scene.file;
    let dt = file.simulation.time_step as f64;
    // With a fixed time step the run is a number of steps; with an adaptive one it runs
    // to a simulated time, and frames are written at `output.frames_per_second`.
    let adaptive = scene.adaptive();
    let duration = match args.duration {
        Some(t) if t > 0.0 && t.is_finite() => t,
        Some(t) => bail!("--duration {t} is not valid: must be a positive number of seconds"),
        None => file.simulation.duration,
    };
    let steps = args.steps.unwrap_or_else(|| (duration / dt).round() as u64);
    let by_time = adaptive && args.steps.is_none();
    let every = args.every.unwrap_or_else(|| scene.steps_per_frame());
    if every == 0 {
        bail!("--every 0 is not valid: a frame every K >= 1 steps");
    }
    let frame_interval = if args.every.is_some() {
        None
    } else {
        Some(1.0 / file.output.frames_per_second as f64)
    };
    let mesh_params = if args.mesh {
        Some(args.mesh_params.params()?)
    } else {
        None
    };
    let format = args.format.unwrap_or(file.output.format);
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(&file.output.directory));
    // Refuse before the (possibly long) build; remove only once the scene is built.
    let earlier = if writer {
        let earlier = EarlierOutputs::find(&dir)?;
        if !args.overwrite {
            earlier.refuse(&dir)?;
        }
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("creating output directory {}", dir.display()))?;
        earlier
    } else {
        EarlierOutputs::default()
    };

    let mut sim = match decomposed {
        Some(rank) => rank.build(scene.resolve()?, args)?,
        None => droplet_gpu::build(
            scene.resolve()?,
            args.backend,
            Threads::from_count(args.threads),
        )?,
    };
    // Meshing (splashsurf) runs on rayon too: a pool of the same size, apart from the
    // backend's (a call into one pool from a worker of another busy-waits).
    let mesh_pool = match &mesh_params {
        Some(_) if writer => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(sim.threads())
                .build()?,
        ),
        _ => None,
    };
    if args.overwrite && writer {
        earlier.remove(&dir)?;
    }
    let label = file.name.clone().unwrap_or_else(|| scene.origin.clone());
    let ranks = decomposed.map_or(String::new(), |d| format!(" x {} ranks", d.ranks));
    if writer {
        eprintln!(
            "droplet: {label}: {} particles, {}, {} backend, {} threads{ranks}, output {}",
            sim.len(),
            if by_time {
                format!(
                    "{duration} s simulated with an adaptive time step (start {} s)",
                    file.simulation.time_step
                )
            } else {
                format!("{steps} steps of {} s", file.simulation.time_step)
            },
            sim.name(),
            sim.threads(),
            dir.display()
        );
    }
    // Progress in steps, or in milliseconds of simulated time for adaptive runs.
    let total = if by_time {
        (duration * 1000.0).ceil() as u64
    } else {
        steps
    };
    let mut progress = Progress::new(total, &label, !writer);
    let mut frames = 0u64;
    let mut pvd = Vec::new();
    // The USD stage: frames.usda for USD frames (with the surface if meshes are USD too),
    // meshes.usda for USD meshes of other frames; played at the frames' rate.
    let usd_particles = format == OutputFormat::Usd;
    let usd_surface = mesh_params.is_some() && args.mesh_format == crate::mesh::MeshFileFormat::Usd;
    let time_codes_per_second = match frame_interval {
        Some(interval) => 1.0 / interval,
        None => 1.0 / (every as f64 * dt),
    };
    let mut save = |sim: &dyn Backend, frames: &mut u64| -> anyhow::Result<()> {
        if !args.no_frames {
            // Collective in a decomposed run: every rank sends its share to rank 0.
            let frame = sim.frame();
            if !writer {
                *frames += 1;
                return Ok(());
            }
            let name = write_frame(&dir, *frames, format, sim, &frame)?;
            if let Some(params) = &mesh_params {
                let frame_path = dir.join(&name);
                let mesh_path = dir.join(crate::mesh::mesh_name(&frame_path, args.mesh_format));
                let positions = frame.positions;
                let pool = mesh_pool.as_ref().expect("built with the mesh parameters");
                pool.install(|| {
                    let time_code = *frames as f64;
                    crate::mesh::mesh_frame(
                        &positions,
                        params,
                        &mesh_path,
                        args.mesh_format,
                        time_code,
                    )
                })?;
            }
            pvd.push((sim.time(), name));
            if format == OutputFormat::Vtk {
                io::vtk::save_collection(&dir.join("frames.pvd"), &pvd)?;
            }
            if usd_particles || usd_surface {
                let save = |name: &str, write: &dyn Fn(&Path) -> std::io::Result<()>| {
                    let path = dir.join(name);
                    write(&path).with_context(|| format!("writing {}", path.display()))
                };
                if *frames == 0 {
                    use io::usd::{PrimKind, save_manifest};
                    if usd_particles {
                        save("frames.manifest.usda", &|p| {
                            save_manifest(p, PrimKind::Particles)
                        })?;
                    }
                    if usd_surface {
                        save("meshes.manifest.usda", &|p| {
                            save_manifest(p, PrimKind::Surface)
                        })?;
                    }
                }
                let stage = usd_stage(*frames, time_codes_per_second, usd_particles, usd_surface);
                let name = if usd_particles {
                    "frames.usda"
                } else {
                    "meshes.usda"
                };
                save(name, &|p| io::usd::save_stage(p, &stage))?;
            }
            *frames += 1;
        }
        Ok(())
    };
    save(sim.as_ref(), &mut frames)?;
    let (mut max_density_error, mut max_speed, mut cfl_steps) = (0.0f32, 0.0f32, 0u64);
    let mut stepping = 0.0f64;
    let (mut density_iterations, mut divergence_iterations) = (None::<u64>, None::<u64>);
    let mut status = "completed".to_string();
    let mut warned_cfl = false;
    let (mut corrections, mut warned_corrections, mut wall_clamps) = (0u64, false, 0u64);
    let mut next_frame_time = frame_interval.unwrap_or(f64::INFINITY);
    let mut k = 0u64;
    loop {
        if by_time {
            if sim.time() >= duration - 1e-12 {
                break;
            }
        } else if k >= steps {
            break;
        }
        k += 1;
        // A frame due after this step: the GPU backend copies it back with the step
        // (a guess for the adaptive step; a wrong one only costs a read-back later).
        let frame_next = match frame_interval {
            Some(_) => sim.time() + f64::from(sim.params().time_step) >= next_frame_time - 1e-9,
            None => k.is_multiple_of(every),
        };
        if frame_next {
            sim.prefetch_frame();
        }
        let t0 = Instant::now();
        let report = sim.step();
        stepping += t0.elapsed().as_secs_f64();
        match report {
            Ok(r) => {
                max_density_error = max_density_error.max(r.max_density_error);
                max_speed = max_speed.max(r.max_speed);
                if let Some(s) = r.density_solve {
                    *density_iterations.get_or_insert(0) += u64::from(s.iterations);
                }
                if let Some(s) = r.divergence_solve {
                    *divergence_iterations.get_or_insert(0) += u64::from(s.iterations);
                }
                corrections += r.boundary_corrections as u64;
                wall_clamps += r.wall_clamps as u64;
                if r.boundary_corrections > 0 && !warned_corrections {
                    warned_corrections = true;
                    progress.println(&format!(
                        "warning: step {k}: {} particle(s) got into an obstacle and were put back \
                         (lower the time step, or sample the boundary more finely with boundary.spacing); \
                         the total is in summary.json",
                        r.boundary_corrections
                    ));
                }
                if r.cfl_exceeded {
                    cfl_steps += 1;
                    if !warned_cfl {
                        warned_cfl = true;
                        let advice = if adaptive {
                            "the adaptive step is chosen from the speeds at the start of a step, and \
                             the flow sped up within it; lower solver.cfl_number or solver.max_time_step"
                        } else {
                            "lower simulation.time_step or material.stiffness"
                        };
                        progress.println(&format!(
                            "warning: step {k}: the time step {:.3e} s exceeds the CFL bound {:.3e} s at max speed {:.3} m/s \
                             ({advice}); the count is in summary.json",
                            r.time_step, r.cfl_time_step, r.max_speed
                        ));
                    }
                }
            }
            Err(blow_up) => {
                status = blow_up.to_string();
                break;
            }
        }
        let frame_due = match frame_interval {
            Some(interval) if sim.time() >= next_frame_time - 1e-9 => {
                next_frame_time += interval;
                true
            }
            Some(_) => false,
            None => k.is_multiple_of(every),
        };
        if frame_due {
            save(sim.as_ref(), &mut frames)?;
        }
        if k.is_multiple_of(20) || k == steps {
            let done = if by_time {
                (sim.time() * 1000.0) as u64
            } else {
                k
            };
            progress.set(
                done.min(total),
                &format!("t={:.3}s dt={:.2e}", sim.time(), sim.params().time_step),
            );
        }
    }
    progress.finish();
    // Collective in a decomposed run (like the diagnostics below).
    let (ranks, particles_per_rank, mpi) = match decomposed {
        Some(rank) => rank.finish(),
        None => (1, vec![sim.len()], None),
    };
    let summary = Summary {
        scene: scene.origin.clone(),
        particles: sim.len(),
        steps: sim.step_count(),
        simulated_time: sim.time(),
        wall_seconds: stepping,
        particle_steps_per_second: sim.len() as f64 * sim.step_count() as f64 / stepping.max(1e-12),
        max_density_error,
        max_speed,
        particles_lost: sim.diagnostics().particles_outside,
        frames,
        cfl_exceeded_steps: cfl_steps,
        density_iterations_per_step: density_iterations.map(|n| n as f64 / k.max(1) as f64),
        divergence_iterations_per_step: divergence_iterations.map(|n| n as f64 / k.max(1) as f64),
        stage_seconds: sim.timings(),
        boundary_corrections: corrections,
        wall_clamps,
        threads: sim.threads(),
        status: status.clone(),
        ranks,
        particles_per_rank,
        mpi,
    };
    if !writer {
        // Rank 0 writes summary.json and reports a blow-up (every rank has the same one):
        // an error here would abort the run before rank 0 has written.
        return Ok(());
    }
    let json = serde_json::to_string_pretty(&summary)?;
    io::write_atomically(&dir.join("summary.json"), |w| w.write_all(json.as_bytes()))
        .with_context(|| format!("writing {}/summary.json", dir.display()))?;
    eprintln!(
        "droplet: {} steps, {:.3} s simulated, {:.1} s wall, {:.3e} particle-steps/s, max density error {:.2} %, {} frames in {}",
        summary.steps,
        summary.simulated_time,
        summary.wall_seconds,
        summary.particle_steps_per_second,
        100.0 * summary.max_density_error,
        frames,
        dir.display()
    );
    if summary.status != "completed" {
        bail!(
            "{status} (the {frames} frames written so far are kept in {})",
            dir.display()
        );
    }
    Ok(())
}
