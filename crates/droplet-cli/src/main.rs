//! `droplet`: run, benchmark and view SPH scenes. See `droplet --help`.

mod bench;
mod decomposed;
mod launch;
mod mesh;
mod progress;
mod run;
mod validate;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Droplet: a fast, validated SPH fluid simulator (Müller, Charypar & Gross 2003 in a
/// rotating cube box, with colour-field surface tension).
///
/// Scene files are TOML (see docs/scene-format.md); ready-made ones are in scenes/.
/// Without a scene, `run` and `view` use the built-in default scene (water in a cube box).
#[derive(Parser, Debug)]
#[command(name = "droplet", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a scene and write particle frames (PLY, VTK, USD or Houdini BGEO) and a
    /// summary.json.
    Run(run::RunArgs),
    /// Reconstruct a triangle surface (marching cubes on the SPH level set) from particle
    /// frames; writes PLY, OBJ, VTK or USD meshes.
    Mesh(mesh::MeshArgs),
    /// Validation cases against reference data (hydrostatic column, dam break vs Martin &
    /// Moyce, zero-gravity blob, oscillating drop vs Rayleigh), for each pressure solver; writes
    /// a Markdown report with PNG plots.
    Validate(validate::ValidateArgs),
    /// Live 3D viewer: run a scene natively and watch and steer it in the browser
    /// (rotate the box, switch gravity, change parameters). Prints the URL to open (or opens
    /// it: --open). The page is built into the binary, which serves it from any directory.
    View(ViewArgs),
    /// Measure simulation speed on built-in dam-break cases (particle-steps per second,
    /// nanoseconds per particle per stage, neighbours, memory).
    Bench(bench::BenchArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let (name, decomposes) = match &cli.command {
        Command::Run(_) => ("run", true),
        Command::Bench(_) => ("bench", false),
        Command::Validate(_) => ("validate", false),
        Command::Mesh(_) => ("mesh", false),
        Command::View(_) => ("view", false),
    };
    if let Err(e) = launch::refuse_undecomposed(name, decomposes) {
        eprintln!("error: {e:#}");
        return ExitCode::FAILURE;
    }
    let result = match cli.command {
        Command::Run(args) => run::run(args),
        Command::Bench(args) => bench::bench(args),
        Command::Validate(args) => validate::validate(args),
        Command::Mesh(args) => mesh::mesh(args),
        Command::View(args) => droplet_view::serve(droplet_view::ViewOptions {
            scene: args.scene,
            port: args.port,
            threads: args.threads,
            backend: args.backend,
            assets: args.assets,
            speed: args.speed.0,
            open: args.open,
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Options of `droplet view`.
#[derive(clap::Args, Debug)]
struct ViewArgs {
    /// Scene file (TOML). Omit it for the built-in default scene (water in a cube box).
    scene: Option<std::path::PathBuf>,
    /// Port on 127.0.0.1 (0 = any free port).
    #[arg(long, default_value_t = 0)]
    port: u16,
    /// Simulation threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Backend: `cpu` (the default) or `gpu` (wgpu compute: the seed's solver, WCSPH and
    /// DFSPH with plane walls; a scene it does not support is refused with the method's name,
    /// also when picked in the page). docs/gpu.md.
    #[arg(long, value_enum, default_value_t = droplet::BackendKind::Cpu)]
    backend: droplet::BackendKind,
    /// Serve the page from this directory instead of the one built into droplet (for work
    /// on the page: `npm --prefix viewer run build`, then reload). The built-in page is
    /// viewer/dist as it was when droplet was compiled.
    #[arg(long)]
    assets: Option<std::path::PathBuf>,
    /// Open the page in the default browser. Without one (a server, no desktop) droplet
    /// says so and goes on: open the printed URL yourself.
    #[arg(long)]
    open: bool,
    /// Pace of the simulation: simulated seconds per wall-clock second (1 = real time,
    /// 0.25 = slow motion; 0.001 to 100), or `max` to step as fast as the machine allows.
    /// The page's speed menu changes it live.
    #[arg(long, default_value = "1", value_parser = parse_speed, value_name = "X|max", allow_negative_numbers = true)]
    speed: Speed,
}

/// The `--speed` of `droplet view`: `None` is unpaced.
#[derive(Clone, Copy, Debug)]
struct Speed(Option<f64>);

fn parse_speed(text: &str) -> Result<Speed, String> {
    if text.eq_ignore_ascii_case("max") {
        return Ok(Speed(None));
    }
    use droplet_view::protocol::{MAX_SPEED, MIN_SPEED};
    match text.parse::<f64>() {
        Ok(x) if (MIN_SPEED..=MAX_SPEED).contains(&x) => Ok(Speed(Some(x))),
        _ => Err(format!(
            "'{text}' is not a speed: give simulated seconds per wall-clock second in \
             [{MIN_SPEED}, {MAX_SPEED}] (1 = real time) or 'max'"
        )),
    }
}
