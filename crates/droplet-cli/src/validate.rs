//! `droplet validate`: runs the validation cases and writes a Markdown report with PNG
//! plots and a JSON file of every metric.

use anyhow::{Context, bail};
use clap::Args;
use droplet::boundary::WallModel;
use droplet::solver::PressureSolver;
use droplet::validation::{
    CASES, CaseReport, Resolution, Series, known_deviation, run_case, solver_name,
};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Options of `droplet validate`.
#[derive(Args, Debug)]
pub struct ValidateArgs {
    /// Cases to run (default: all): hydrostatic, dam_break, blob, oscillating_drop.
    pub cases: Vec<String>,
    /// Output directory for report.md, results.json and the plots.
    #[arg(long, default_value = "validation")]
    pub out: PathBuf,
    /// Solvers to compare (comma separated): muller2003, wcsph, dfsph.
    #[arg(long, value_delimiter = ',', default_values_t = ["muller2003".to_string(), "wcsph".to_string(), "dfsph".to_string()])]
    pub solvers: Vec<String>,
    /// Run the small, short versions (as the test suite does) instead of the full ones.
    #[arg(long)]
    pub quick: bool,
    /// Box walls: `particles` (Akinci et al. 2012 boundary particles; the default on the
    /// CPU) or `planes` (the seed's reflecting planes, DFSPH's half spaces; the default and
    /// the only walls on the GPU). Obstacles always use boundary particles.
    #[arg(long, value_parser = ["particles", "planes"])]
    pub walls: Option<String>,
    /// Worker threads (0 = one per core; the CPU backend's).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Backend: `cpu` (the default) or `gpu` (wgpu compute, plane walls; a case whose
    /// methods it lacks is reported as not run, with the refusal). docs/gpu.md.
    #[arg(long, value_enum, default_value_t = droplet::BackendKind::Cpu)]
    pub backend: droplet::BackendKind,
}

fn parse_solver(name: &str) -> anyhow::Result<PressureSolver> {
    Ok(match name {
        "muller2003" => PressureSolver::Muller2003,
        "wcsph" => PressureSolver::Wcsph,
        "dfsph" => PressureSolver::Dfsph,
        other => bail!("unknown solver `{other}`; valid: muller2003, wcsph, dfsph"),
    })
}

/// Registers a system sans-serif font for the plot labels, if one is installed.
fn register_font() -> bool {
    for path in [
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    ] {
        if let Ok(bytes) = std::fs::read(path) {
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return true;
            }
        }
    }
    false
}

fn plot(series: &[(String, &Series)], path: &Path, labels: bool) -> anyhow::Result<()> {
    let first = series[0].1;
    let all = series
        .iter()
        .flat_map(|(_, s)| s.simulated.iter().chain(s.reference.iter()));
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in all.filter(|(x, y)| x.is_finite() && y.is_finite()) {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 >= x1 {
        x1 = x0 + 1.0;
    }
    if y0 >= y1 {
        y1 = y0 + 1.0;
    }
    let root = BitMapBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut builder = ChartBuilder::on(&root);
    builder.margin(20);
    if labels {
        builder
            .caption(&first.name, ("sans-serif", 22))
            .x_label_area_size(40)
            .y_label_area_size(70);
    }
    let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1)?;
    if labels {
        chart
            .configure_mesh()
            .x_desc(first.x_label.as_str())
            .y_desc(first.y_label.as_str())
            .draw()?;
    } else {
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .x_labels(0)
            .y_labels(0)
            .draw()?;
    }
    let colours = [BLUE, RED, GREEN, MAGENTA];
    for (k, (name, s)) in series.iter().enumerate() {
        let colour = colours[k % colours.len()];
        let line = chart.draw_series(LineSeries::new(
            s.simulated.iter().copied(),
            colour.stroke_width(2),
        ))?;
        if labels {
            line.label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        }
    }
    if !first.reference.is_empty() {
        let points = chart.draw_series(
            first
                .reference
                .iter()
                .map(|&p| Circle::new(p, 4, BLACK.filled())),
        )?;
        if labels {
            points
                .label("reference")
                .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.filled()));
        }
    }
    if labels {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// Runs `droplet validate`.
pub fn validate(args: ValidateArgs) -> anyhow::Result<()> {
    let cases: Vec<String> = if args.cases.is_empty() {
        CASES.iter().map(|s| s.to_string()).collect()
    } else {
        args.cases.clone()
    };
    for c in &cases {
        if !CASES.contains(&c.as_str()) {
            bail!("unknown case `{c}`; valid: {}", CASES.join(", "));
        }
    }
    let solvers = args
        .solvers
        .iter()
        .map(|s| parse_solver(s))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let gpu = args.backend == droplet::BackendKind::Gpu;
    let walls_name = args
        .walls
        .clone()
        .unwrap_or_else(|| if gpu { "planes" } else { "particles" }.to_string());
    if gpu && walls_name == "particles" {
        bail!(
            "--walls particles: the gpu backend has plane walls only (no boundary particles); \
             use --walls planes (its default) or --backend cpu"
        );
    }
    let walls = if walls_name == "planes" {
        WallModel::Planes
    } else {
        WallModel::Particles
    };
    let resolution = if args.quick {
        Resolution::Quick
    } else {
        Resolution::Full
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let labels = register_font();
    let threads = droplet::Threads::from_count(args.threads);
    let kind = args.backend;
    let backend = move |setup: droplet::Setup| droplet_gpu::build(setup, kind, threads);
    let reports: Vec<CaseReport> = {
        let mut out = Vec::new();
        for case in &cases {
            for &solver in &solvers {
                eprintln!("validate: {case} with {} ...", solver_name(solver));
                let t0 = std::time::Instant::now();
                let r = run_case(case, solver, resolution, walls, &backend)
                    .expect("case names were checked");
                eprintln!(
                    "validate: {case} {}: {} in {:.1} s",
                    r.solver,
                    if r.passed() { "pass" } else { "FAIL" },
                    t0.elapsed().as_secs_f64()
                );
                out.push(r);
            }
        }
        out
    };
    let mut md = String::from("# Droplet validation report\n\n");
    let _ = writeln!(
        md,
        "Generated by `droplet validate{} --walls {} --backend {}` ({} resolution, box walls as {}). References: `shared/reference/validation-data.md`.\n",
        if args.quick { " --quick" } else { "" },
        walls_name,
        args.backend.name(),
        if args.quick { "quick" } else { "full" },
        if walls == WallModel::Planes {
            "reflecting planes"
        } else {
            "boundary particles (docs/boundaries.md)"
        }
    );
    let _ = writeln!(
        md,
        "| case | solver | particles | steps | metric | value | reference | error | tolerance | pass |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in &reports {
        if let Some(f) = &r.failure {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | run | {f} | | | | no |",
                r.case, r.solver, r.particles, r.steps
            );
        }
        for m in &r.metrics {
            let fmt = |v: Option<f64>| v.map(|v| format!("{v:.4}")).unwrap_or_default();
            let pass = match m.passed() {
                Some(true) => "yes",
                Some(false) => "**no**",
                None => "",
            };
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {:.4} | {} | {} | {} | {pass} |",
                r.case,
                r.solver,
                r.particles,
                r.steps,
                m.name,
                m.value,
                fmt(m.reference),
                fmt(m.relative_error()),
                fmt(m.tolerance)
            );
        }
    }
    let mut notes = String::new();
    for r in &reports {
        for m in r.metrics.iter().filter(|m| m.passed() == Some(false)) {
            let miss = match m.relative_error() {
                Some(e) => format!(
                    "{:.1} % off, tolerance {:.1} %",
                    100.0 * e,
                    100.0 * m.tolerance.unwrap_or(0.0)
                ),
                None => format!(
                    "{:.4}, tolerance {:.4}",
                    m.value,
                    m.tolerance.unwrap_or(0.0)
                ),
            };
            let why = known_deviation(&r.case, &r.solver, &r.walls, &m.name)
                .unwrap_or("no explanation recorded yet.");
            let _ = writeln!(
                notes,
                "- **{} / {} / {}** ({miss}): {why}\n",
                r.case, r.solver, m.name
            );
        }
    }
    if !notes.is_empty() {
        md.push_str("\n## Targets missed, and why\n\n");
        md.push_str(&notes);
    }
    // Figures without a target (reported for what they show) and their explanations.
    let mut remarks = String::new();
    for r in &reports {
        for m in r.metrics.iter().filter(|m| m.tolerance.is_none()) {
            if let Some(why) = known_deviation(&r.case, &r.solver, &r.walls, &m.name) {
                let _ = writeln!(
                    remarks,
                    "- **{} / {} / {}** ({:.4}): {why}\n",
                    r.case, r.solver, m.name, m.value
                );
            }
        }
    }
    if !remarks.is_empty() {
        md.push_str("\n## Figures without a target\n\n");
        md.push_str(&remarks);
    }
    md.push_str("\n## Plots\n\n");
    for case in &cases {
        let of_case: Vec<&CaseReport> = reports.iter().filter(|r| &r.case == case).collect();
        let names: Vec<String> = of_case
            .iter()
            .flat_map(|r| r.series.iter().map(|s| s.name.clone()))
            .collect();
        let mut done = std::collections::BTreeSet::new();
        for name in names {
            if !done.insert(name.clone()) {
                continue;
            }
            let series: Vec<(String, &Series)> = of_case
                .iter()
                .flat_map(|r| {
                    r.series
                        .iter()
                        .filter(|s| s.name == name)
                        .map(move |s| (r.solver.clone(), s))
                })
                .collect();
            let file = format!("{name}.png");
            plot(&series, &args.out.join(&file), labels)
                .with_context(|| format!("plotting {file}"))?;
            let _ = writeln!(
                md,
                "### {name}\n\n![{name}]({file})\n\nLines: {}; dots: reference.\n",
                series
                    .iter()
                    .map(|(s, _)| s.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    droplet::io::write_atomically(&args.out.join("report.md"), |w| w.write_all(md.as_bytes()))?;
    let json = serde_json::to_string_pretty(&reports)?;
    droplet::io::write_atomically(&args.out.join("results.json"), |w| {
        w.write_all(json.as_bytes())
    })?;
    let failed = reports.iter().filter(|r| !r.passed()).count();
    eprintln!(
        "validate: {} of {} case runs met their tolerances; report in {}",
        reports.len() - failed,
        reports.len(),
        args.out.join("report.md").display()
    );
    Ok(())
}
