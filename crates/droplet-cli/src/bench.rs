//! `droplet bench`: speed of a pressure solver's step on built-in dam-break cases.

use anyhow::bail;
use clap::Args;
use droplet::scene::Scene;
use serde::Serialize;
use std::time::Instant;

/// Options of `droplet bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Particle counts of the dam-break cases (comma separated).
    #[arg(long, value_delimiter = ',', default_values_t = [10_000usize, 100_000, 1_000_000])]
    pub particles: Vec<usize>,
    /// Timed steps per case (after the warm-up).
    #[arg(long, default_value_t = 50)]
    pub steps: u64,
    /// Untimed warm-up steps per case.
    #[arg(long, default_value_t = 10)]
    pub warmup: u64,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print the results as JSON on stdout instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Run with surface tension off (the default bench includes it, as the seed does).
    #[arg(long)]
    pub no_surface_tension: bool,
    /// Pressure solver: `muller2003` (the seed's, at a fixed step of 0.3 of its CFL bound),
    /// `wcsph` or `dfsph` (both with the scene's adaptive step: CFL number 0.4, at most
    /// 5 ms; DFSPH to 0.1 % average density error).
    #[arg(long, default_value = "muller2003", value_parser = ["muller2003", "wcsph", "dfsph"])]
    pub solver: String,
    /// Backend: `cpu` (the default) or `gpu` (wgpu compute: the seed's solver, WCSPH and
    /// DFSPH with plane walls). With `gpu` the stage times are GPU timestamps where the
    /// adapter has them (forces includes the integration, which runs in the same kernel;
    /// integ is the reduction of the step's figures; with DFSPH only sort and density are
    /// timestamps, the solves, forces and integration host wall time of their submissions),
    /// and the memory column is GPU memory.
    #[arg(long, value_enum, default_value_t = droplet::BackendKind::Cpu)]
    pub backend: droplet::BackendKind,
    /// Box walls: `planes` (the seed's reflecting planes) or `particles` (Akinci et al.
    /// 2012 boundary particles, ceil(h / s) layers).
    #[arg(long, default_value = "planes", value_parser = ["planes", "particles"])]
    pub walls: String,
}

/// One measured case.
#[derive(Serialize, Debug)]
pub struct CaseResult {
    /// Case name.
    pub case: String,
    /// Pressure solver.
    pub solver: String,
    /// Wall model.
    pub walls: String,
    /// Backend (`cpu`, `gpu`).
    pub backend: String,
    /// The GPU adapter (name, API, type), for `gpu`.
    pub device: Option<String>,
    /// Where the stage times come from: `cpu wall clock`, `gpu timestamps`, or
    /// `unavailable` (a GPU adapter without timestamp queries: the whole step is billed to
    /// forces).
    pub stage_times: String,
    /// GPU memory the backend allocated per particle (bytes), for `gpu`.
    pub gpu_memory_bytes_per_particle: Option<f64>,
    /// Simulated seconds of the timed steps per wall second.
    pub simulated_seconds_per_wall_second: f64,
    /// Average time step of the timed steps (s).
    pub average_time_step: f64,
    /// Iterations per step of the density solve (DFSPH), averaged over the timed steps.
    pub density_iterations_per_step: Option<f64>,
    /// Iterations per step of the divergence solve (DFSPH).
    pub divergence_iterations_per_step: Option<f64>,
    /// Particles.
    pub particles: usize,
    /// Timed steps.
    pub steps: u64,
    /// Threads.
    pub threads: usize,
    /// particles * steps / seconds.
    pub particle_steps_per_second: f64,
    /// The same divided by the number of threads.
    pub particle_steps_per_second_per_thread: f64,
    /// Nanoseconds per particle per step, by stage.
    pub ns_per_particle: StageNs,
    /// Average neighbours per particle (itself included).
    pub average_neighbours: f64,
    /// Heap bytes of the simulation's arrays per particle.
    pub heap_bytes_per_particle: f64,
    /// Peak resident memory of the process per particle (bytes), if the OS reports it.
    pub peak_rss_bytes_per_particle: Option<f64>,
}

/// ns per particle-step for each stage.
#[derive(Serialize, Debug)]
pub struct StageNs {
    /// Grid build, counting sort, reorder.
    pub grid_and_sort: f64,
    /// Density and equation of state.
    pub density: f64,
    /// Pressure, viscosity, fused surface tension, gravity.
    pub forces: f64,
    /// A surface-tension stage of its own (akinci2013, zorilla2020, ...).
    pub surface_tension: f64,
    /// DFSPH's divergence and density solves.
    pub pressure_solve: f64,
    /// Time step, symplectic Euler, box, health checks.
    pub integration: f64,
    /// Sum.
    pub total: f64,
}

/// The built-in dam break with about `n` particles: a column 0.4 m wide, 0.8 m high
/// and 1 m deep in a 1 m box, spacing chosen for `n`, support radius 2.1 x spacing
/// (33 neighbours on the initial lattice), time step at 0.3 of the CFL bound.
/// With `solver` and `walls` as `droplet bench --solver --walls` name them; WCSPH and
/// DFSPH take the scene's adaptive step (the first step is the fixed one).
pub fn dam_break_scene(
    n: usize,
    surface_tension: bool,
    solver: &str,
    walls: &str,
) -> anyhow::Result<Scene> {
    if n == 0 {
        bail!("--particles must be positive");
    }
    let volume = 0.4 * 0.8 * 1.0f64;
    let spacing = (volume / n as f64).cbrt();
    let h = 2.1 * spacing;
    let dt = 0.3 * 0.4 * h / (1000f64.sqrt() + 4.0);
    let sigma = if surface_tension { 0.5 } else { 0.0 };
    let text = format!(
        "version = 1\nname = \"bench dam break {n}\"\n[simulation]\nparticle_spacing = {spacing}\nsupport_radius = {h}\n\
         time_step = {dt}\n\
         max_particles = 100000000\n[material]\nstiffness = 1000.0\nviscosity = 0.3\nsurface_tension = {sigma}\n\
         surface_tension_method = \"color_field\"\n\
         [solver]\npressure = \"{solver}\"\n[boundary]\nwalls = \"{walls}\"\n\
         [[fluid]]\nshape = \"box\"\nmin = [-0.5, -0.5, -0.5]\nmax = [-0.1, 0.3, 0.5]\n"
    );
    Ok(Scene::from_toml_str(&text, "(bench)")?)
}

fn peak_rss_bytes() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

fn run_case(n: usize, args: &BenchArgs) -> anyhow::Result<CaseResult> {
    let scene = dam_break_scene(n, !args.no_surface_tension, &args.solver, &args.walls)?;
    let setup = scene.resolve()?;
    let (mut sim, device, stage_times): (Box<dyn droplet::Backend>, _, _) = match args.backend {
        droplet::BackendKind::Gpu => {
            let gpu = droplet_gpu::GpuBackend::new(setup)?;
            let device = Some(gpu.adapter().to_string());
            let times = if gpu.has_timestamps() {
                "gpu timestamps"
            } else {
                "unavailable (no TIMESTAMP_QUERY: the whole step is billed to forces)"
            };
            (Box::new(gpu), device, times)
        }
        kind => (
            droplet_gpu::build(setup, kind, droplet::Threads::from_count(args.threads))?,
            None,
            "cpu wall clock",
        ),
    };
    for _ in 0..args.warmup {
        sim.step()?;
    }
    sim.reset_timings();
    let (mut density_iterations, mut divergence_iterations) = (None::<u64>, None::<u64>);
    let time0 = sim.time();
    let t0 = Instant::now();
    for _ in 0..args.steps {
        let r = sim.step()?;
        if let Some(s) = r.density_solve {
            *density_iterations.get_or_insert(0) += u64::from(s.iterations);
        }
        if let Some(s) = r.divergence_solve {
            *divergence_iterations.get_or_insert(0) += u64::from(s.iterations);
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    let simulated = sim.time() - time0;
    let per_step = |k: Option<u64>| k.map(|k| k as f64 / args.steps as f64);
    let t = sim.timings();
    let diagnostics = sim.diagnostics();
    let particles = sim.len();
    let per = |s: f64| s * 1e9 / (particles as f64 * args.steps as f64);
    let threads = sim.threads();
    let rate = particles as f64 * args.steps as f64 / wall;
    Ok(CaseResult {
        case: format!("dam_break_{n}"),
        solver: args.solver.clone(),
        walls: args.walls.clone(),
        backend: args.backend.name().into(),
        gpu_memory_bytes_per_particle: device
            .as_ref()
            .map(|_| diagnostics.memory_bytes as f64 / particles as f64),
        device,
        stage_times: stage_times.into(),
        simulated_seconds_per_wall_second: simulated / wall,
        average_time_step: simulated / args.steps as f64,
        density_iterations_per_step: per_step(density_iterations),
        divergence_iterations_per_step: per_step(divergence_iterations),
        particles,
        steps: args.steps,
        threads,
        particle_steps_per_second: rate,
        particle_steps_per_second_per_thread: rate / threads as f64,
        ns_per_particle: StageNs {
            grid_and_sort: per(t.grid_and_sort),
            density: per(t.density),
            forces: per(t.forces),
            surface_tension: per(t.surface_tension),
            pressure_solve: per(t.pressure_solve),
            integration: per(t.integration),
            total: per(t.total()),
        },
        average_neighbours: diagnostics.average_neighbours,
        heap_bytes_per_particle: diagnostics.memory_bytes as f64 / particles as f64,
        peak_rss_bytes_per_particle: peak_rss_bytes().map(|b| b / particles as f64),
    })
}

/// Runs `droplet bench`.
pub fn bench(args: BenchArgs) -> anyhow::Result<()> {
    if args.steps == 0 {
        bail!("--steps must be at least 1");
    }
    let results = {
        let mut out = Vec::new();
        for &n in &args.particles {
            if !args.json {
                eprintln!(
                    "bench: dam break, ~{n} particles, {} solver, {} walls, {} backend, {} + {} steps ...",
                    args.solver,
                    args.walls,
                    args.backend.name(),
                    args.warmup,
                    args.steps
                );
            }
            out.push(run_case(n, &args)?);
        }
        out
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
        return Ok(());
    }
    if let Some(r) = results.first().filter(|r| r.device.is_some()) {
        println!(
            "backend gpu on {}; stage times: {}; heap B/p is GPU memory per particle",
            r.device.as_deref().unwrap_or("?"),
            r.stage_times
        );
    }
    println!(
        "{:>10} {:>7} {:>14} {:>14} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7} {:>9} {:>9}",
        "particles",
        "threads",
        "p-steps/s",
        "per thread",
        "sim s/s",
        "iters",
        "grid ns",
        "dens ns",
        "force ns",
        "surf ns",
        "solve ns",
        "integ ns",
        "neigh",
        "heap B/p",
        "rss B/p"
    );
    for r in &results {
        let s = &r.ns_per_particle;
        let iterations = match (
            r.divergence_iterations_per_step,
            r.density_iterations_per_step,
        ) {
            (Some(v), Some(d)) => format!("{v:.1}+{d:.1}"),
            _ => "-".into(),
        };
        println!(
            "{:>10} {:>7} {:>14.4e} {:>14.4e} {:>9.3} {:>9} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>7.1} {:>9.1} {:>9}",
            r.particles,
            r.threads,
            r.particle_steps_per_second,
            r.particle_steps_per_second_per_thread,
            r.simulated_seconds_per_wall_second,
            iterations,
            s.grid_and_sort,
            s.density,
            s.forces,
            s.surface_tension,
            s.pressure_solve,
            s.integration,
            r.average_neighbours,
            r.heap_bytes_per_particle,
            r.peak_rss_bytes_per_particle
                .map(|b| format!("{b:.0}"))
                .unwrap_or_else(|| "-".into())
        );
    }
    Ok(())
}
