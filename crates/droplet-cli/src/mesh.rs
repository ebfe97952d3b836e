//! `droplet mesh`: triangle surfaces from particle frames (marching cubes on the SPH
//! level set, via the `droplet-mesh` crate), one mesh file per frame, with a progress bar.
//! [`mesh_frame`] is the per-frame step, also used by `droplet run --mesh`.

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use droplet_mesh::{Mesh, MeshFormat, MeshParams};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Mesh file format.
#[derive(Clone, Copy, Debug, Default, ValueEnum, PartialEq, Eq)]
pub enum MeshFileFormat {
    /// Binary little-endian PLY with vertex normals (`mesh_000012.ply`): Blender, MeshLab.
    #[default]
    Ply,
    /// Wavefront OBJ with vertex normals (`mesh_000012.obj`): any 3D tool.
    Obj,
    /// VTK XML PolyData (`mesh_000012.vtp`) plus `meshes.pvd` for ParaView.
    Vtk,
    /// USD text layers (`mesh.000012.usda`, one per frame) played by a stage of value
    /// clips (`meshes.usda`, or with `run --format usd` the run's `frames.usda`): usdview,
    /// Blender, Houdini Solaris.
    Usd,
}

impl From<MeshFileFormat> for MeshFormat {
    fn from(f: MeshFileFormat) -> Self {
        match f {
            MeshFileFormat::Ply => MeshFormat::Ply,
            MeshFileFormat::Obj => MeshFormat::Obj,
            MeshFileFormat::Vtk => MeshFormat::Vtk,
            MeshFileFormat::Usd => MeshFormat::Usd,
        }
    }
}

/// Surface reconstruction options (shared by `droplet mesh` and `droplet run --mesh`).
#[derive(Args, Debug, Clone)]
pub struct MeshParamArgs {
    /// Particle radius in metres (half the particle spacing). Default: estimated from each
    /// frame (half the spacing of the particles' number density in the fluid's interior).
    #[arg(long, value_name = "M")]
    pub particle_radius: Option<f32>,
    /// SPH smoothing length, relative to the particle radius (kernel support = 2 x this).
    #[arg(long, default_value_t = 2.0, value_name = "X")]
    pub smoothing_length: f32,
    /// Marching-cubes cell size, relative to the particle radius.
    #[arg(long, default_value_t = 0.5, value_name = "X")]
    pub cube_size: f32,
    /// Iso level: fraction of the rest density at which the surface lies.
    #[arg(long, default_value_t = 0.6, value_name = "X")]
    pub iso_level: f32,
    /// Decimate: snap marching-cubes vertices to grid points and merge slivers
    /// (about half the triangles; the mesh stays closed).
    #[arg(long)]
    pub decimate: bool,
    /// Laplacian smoothing iterations of the vertex positions.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub smooth: usize,
    /// Laplacian smoothing strength per iteration, in (0, 1].
    #[arg(long, default_value_t = 0.5, value_name = "X")]
    pub smooth_beta: f32,
}

impl MeshParamArgs {
    /// The library parameters these flags stand for (validated).
    pub fn params(&self) -> anyhow::Result<MeshParams> {
        let params = MeshParams {
            particle_radius: self.particle_radius,
            smoothing_length: self.smoothing_length,
            cube_size: self.cube_size,
            iso_level: self.iso_level,
            decimate: self.decimate,
            smoothing_iterations: self.smooth,
            smoothing_beta: self.smooth_beta,
        };
        params.validate()?;
        Ok(params)
    }
}

/// Options of `droplet mesh`.
#[derive(Args, Debug)]
pub struct MeshArgs {
    /// Particle frames: binary PLY (written by `droplet run`, or any binary little-endian
    /// PLY with float x y z vertex properties) or VTK PolyData `.vtp` (`run --format vtk`).
    /// `frame_000012.ply` gives `mesh_000012.*`.
    #[arg(required = true, value_name = "FRAMES")]
    pub frames: Vec<PathBuf>,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Mesh file format.
    #[arg(long, value_enum, default_value_t = MeshFileFormat::Ply)]
    pub format: MeshFileFormat,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Surface reconstruction options.
    #[command(flatten)]
    pub params: MeshParamArgs,
}

/// Reconstructs the surface of one frame's `positions` and writes it atomically to
/// `path` (USD: a value clip at `time_code`). An empty frame (or one too sparse to reach
/// the iso level) writes an empty mesh and returns it; the caller decides whether to warn
/// ([`Mesh::is_empty`]).
pub fn mesh_frame(
    positions: &[[f32; 3]],
    params: &MeshParams,
    path: &Path,
    format: MeshFileFormat,
    time_code: f64,
) -> anyhow::Result<Mesh> {
    let mesh = droplet_mesh::reconstruct(positions, params).with_context(|| {
        format!(
            "meshing {} particles for {}",
            positions.len(),
            path.display()
        )
    })?;
    match format {
        MeshFileFormat::Usd => droplet_mesh::save_usd_sample(&mesh, path, time_code),
        _ => droplet_mesh::save(&mesh, path, format.into()),
    }
    .with_context(|| format!("writing {}", path.display()))?;
    Ok(mesh)
}

/// The mesh file name for a frame file name: `frame_000012.ply` (or `frame.000012.usda`,
/// `frame_000012.bgeo.gz`) -> `mesh_000012.ply`, anything else `NAME.ply` ->
/// `mesh_NAME.ply` (with the format's extension). USD meshes are `mesh.000012.usda`
/// (the number after a dot, as USD's clip templates want it).
pub fn mesh_name(frame: &Path, format: MeshFileFormat) -> String {
    let name = frame
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "frame".into());
    let stem = [".bgeo.gz", ".ply", ".vtp", ".usda", ".obj"]
        .iter()
        .find_map(|ext| name.strip_suffix(ext))
        .map(str::to_string)
        .or_else(|| frame.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .unwrap_or(name.clone());
    let base = stem
        .strip_prefix("frame_")
        .or_else(|| stem.strip_prefix("frame."))
        .unwrap_or(&stem);
    let separator = if format == MeshFileFormat::Usd {
        '.'
    } else {
        '_'
    };
    format!(
        "mesh{separator}{base}.{}",
        MeshFormat::from(format).extension()
    )
}

/// The frame number in a frame file name (`frame_000012.ply` -> 12), if it has one.
pub fn frame_number(frame: &Path) -> Option<u64> {
    let name = mesh_name(frame, MeshFileFormat::Ply);
    name.strip_prefix("mesh_")?
        .strip_suffix(".ply")?
        .parse()
        .ok()
}

/// The simulated time in a droplet PLY header (`comment droplet step S time T`), if any.
fn frame_time(path: &Path) -> Option<f64> {
    use std::io::Read;
    let mut head = vec![0u8; 512];
    let n = std::fs::File::open(path).ok()?.read(&mut head).ok()?;
    let text = String::from_utf8_lossy(&head[..n]);
    let line = text
        .lines()
        .find(|l| l.starts_with("comment droplet step"))?;
    let mut words = line.split_whitespace();
    words.find(|w| *w == "time")?;
    words.next()?.parse().ok()
}

/// The particle positions of a frame file: VTK PolyData for `.vtp`, PLY otherwise.
fn read_frame(path: &Path) -> std::io::Result<Vec<[f32; 3]>> {
    use droplet::scene::OutputFormat;
    if let Ok(format @ (OutputFormat::Usd | OutputFormat::Bgeo)) = OutputFormat::from_path(path) {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "droplet mesh reads PLY and VTK (.vtp) frames, not {format:?}; mesh while \
                 running instead (`droplet run --format {} --mesh`)",
                format!("{format:?}").to_lowercase()
            ),
        ));
    }
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("vtp"))
    {
        droplet::io::vtk::read_positions(path)
    } else {
        droplet::io::ply::read_positions(path)
    }
}

/// Writes `meshes.usda` (and its manifest) in `dir`: the meshes `collection` (simulated
/// time, file name) as value clips at `time_codes`, played at the rate of the frames'
/// simulated times (30 per second when they have none).
fn save_mesh_stage(
    dir: &Path,
    collection: &[(f64, String)],
    time_codes: &[f64],
) -> anyhow::Result<()> {
    use droplet::io::usd;
    let (first, last) = (time_codes[0], time_codes[time_codes.len() - 1]);
    let seconds = collection[collection.len() - 1].0 - collection[0].0;
    let rate = if last > first && seconds > 0.0 {
        (last - first) / seconds
    } else {
        30.0
    };
    let clips = time_codes
        .iter()
        .zip(collection)
        .map(|(&t, (_, name))| (t, name.clone()))
        .collect();
    let stage = usd::Stage {
        doc: "droplet mesh: surface meshes as value clips".into(),
        time_codes_per_second: rate,
        time_codes: (first, last),
        prims: vec![usd::ClipSet {
            kind: usd::PrimKind::Surface,
            clips: usd::Clips::List(clips),
            manifest: "meshes.manifest.usda".into(),
        }],
    };
    let manifest = dir.join("meshes.manifest.usda");
    usd::save_manifest(&manifest, usd::PrimKind::Surface)
        .with_context(|| format!("writing {}", manifest.display()))?;
    let path = dir.join("meshes.usda");
    usd::save_stage(&path, &stage).with_context(|| format!("writing {}", path.display()))
}

/// Runs `droplet mesh`.
pub fn mesh(args: MeshArgs) -> anyhow::Result<()> {
    let params = args.params.params()?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    // USD meshes are value clips at the frames' numbers (their index where a name has
    // none, or where numbers repeat).
    let mut time_codes: Vec<f64> = args
        .frames
        .iter()
        .map(|f| frame_number(f).map(|k| k as f64))
        .collect::<Option<Vec<f64>>>()
        .unwrap_or_default();
    if time_codes.is_empty() || time_codes.windows(2).any(|w| w[1] <= w[0]) {
        time_codes = (0..args.frames.len()).map(|i| i as f64).collect();
    }
    let mut names = std::collections::HashSet::new();
    for frame in &args.frames {
        if !names.insert(mesh_name(frame, args.format)) {
            bail!(
                "two frames map to the same mesh file {} (rename one of them)",
                mesh_name(frame, args.format)
            );
        }
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()?;
    let total = args.frames.len() as u64;
    let bar = std::io::stderr().is_terminal().then(|| {
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template(
                "mesh [{elapsed_precise}] {wide_bar:.cyan/blue} {pos}/{len} frames ({per_sec}, eta {eta}) {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar
    });
    let say = |message: &str| match &bar {
        Some(bar) => bar.println(message),
        None => eprintln!("{message}"),
    };
    let started = Instant::now();
    // Frames are meshed in parallel, one frame per task (each reconstruction runs on one
    // thread so that it is deterministic; see droplet_mesh::reconstruct).
    use rayon::prelude::*;
    let results: Vec<(f64, String, usize)> =
        pool.install(|| {
            args.frames
            .par_iter()
            .enumerate()
            .map(|(index, frame)| -> anyhow::Result<(f64, String, usize)> {
                let name = mesh_name(frame, args.format);
                let path = args.out.join(&name);
                let positions = read_frame(frame)
                    .with_context(|| format!("reading particle frame {}", frame.display()))?;
                let frame_started = Instant::now();
                let mesh = mesh_frame(&positions, &params, &path, args.format, time_codes[index])?;
                if mesh.is_empty() {
                    say(&format!(
                        "warning: {} ({} particles) gives an empty surface; wrote an empty mesh {}",
                        frame.display(),
                        positions.len(),
                        path.display()
                    ));
                }
                let status = format!(
                    "{name}: {} particles -> {} triangles in {:.2} s",
                    positions.len(),
                    mesh.triangles.len(),
                    frame_started.elapsed().as_secs_f64()
                );
                match &bar {
                    Some(bar) => {
                        bar.set_message(status);
                        bar.inc(1);
                    }
                    None => eprintln!("mesh: frame {}/{total} {status}", index + 1),
                }
                Ok((frame_time(frame).unwrap_or(index as f64), name, mesh.triangles.len()))
            })
            .collect::<anyhow::Result<Vec<_>>>()
        })?;
    let triangles: usize = results.iter().map(|r| r.2).sum();
    let collection: Vec<(f64, String)> = results.into_iter().map(|(t, n, _)| (t, n)).collect();
    if args.format == MeshFileFormat::Vtk {
        let pvd = args.out.join("meshes.pvd");
        droplet::io::vtk::save_collection(&pvd, &collection)
            .with_context(|| format!("writing {}", pvd.display()))?;
    }
    if args.format == MeshFileFormat::Usd {
        save_mesh_stage(&args.out, &collection, &time_codes)?;
    }
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let seconds = started.elapsed().as_secs_f64();
    eprintln!(
        "meshed {total} frame(s) in {seconds:.2} s ({:.2} s per frame, {} triangles per frame on average) -> {}",
        seconds / total.max(1) as f64,
        triangles / (total.max(1) as usize),
        args.out.display()
    );
    Ok(())
}
