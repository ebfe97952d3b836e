//! Measured comparison of the colour-field surface tension (Müller 2003, the seed's) and
//! the classified Monte Carlo method (Zorilla et al. 2020) on three cases: the
//! zero-gravity blob, a drop falling into a pool, and an oscillating drop (Rayleigh
//! mode 2). Prints the table of docs/surface-tension.md.
//!
//! `cargo run --release -p droplet --example surface_tension_compare [-- --quick] [blob|pool|drop]...`
//!
//! Per case and method: time in surface tension per step (the Monte Carlo method's own
//! stage, `timings().surface_tension`; for the colour field, fused into the force pass,
//! the difference in `timings().forces` between a run with sigma > 0 and one with
//! sigma = 0), mean fraction of particles with a surface force (`surface_flags()`),
//! r.m.s. speed of the interior particles (no surface particle within `h`, by the
//! geometric ground truth) over the last part of the run, asphericity at the end, and
//! for the oscillating drop the period against Rayleigh's.

use droplet::Simulation;
use droplet::analysis::asphericity;
use droplet::scene::Scene;
use droplet::surface::SurfaceTensionMethod;
use droplet::surface::ground_truth::{GroundTruthParams, uncovered_fractions};
use glam::Vec3A;

struct Case {
    name: &'static str,
    scene: Scene,
    /// Initial positions and velocities (the scene's, or a deformed drop).
    state: (Vec<Vec3A>, Vec<Vec3A>),
    duration: f64,
    /// Start of the window over which the interior speed is averaged (s).
    settle: f64,
    /// Rayleigh period of mode 2 (s), for the oscillating drop.
    rayleigh: Option<f64>,
}

#[derive(Default)]
struct Run {
    seconds_per_step_forces: f64,
    seconds_per_step_surface: f64,
    flagged: f64,
    interior_rms: f64,
    asphericity: f64,
    period: Option<f64>,
    com_drift: f64,
}

fn simulate(case: &Case, method: SurfaceTensionMethod, sigma_on: bool) -> Run {
    let mut params = case.scene.params();
    params.surface_tension_method = method;
    if let Some(n) = std::env::var("SAMPLES").ok().and_then(|v| v.parse().ok()) {
        params.zorilla2020.samples = n;
    }
    if !sigma_on {
        params.surface_tension = 0.0;
    }
    let (x, v) = case.state.clone();
    let mut sim = Simulation::new(
        params,
        case.scene.container(),
        case.scene.gravity_mode(),
        x,
        v,
    )
    .expect("one velocity per position");
    let com0 = sim.center_of_mass();
    let steps = (case.duration / params.time_step as f64).round() as u64;
    let settle_step = (case.settle / params.time_step as f64).round() as u64;
    let (mut flagged, mut interior_sq, mut interior_n) = (0.0f64, 0.0f64, 0u64);
    let mut signal: Vec<(f64, f64)> = Vec::new();
    let gt = GroundTruthParams::default();
    let verbose = std::env::var_os("VERBOSE").is_some();
    let sample_every = (0.05 / params.time_step as f64).round().max(1.0) as u64;
    for s in 1..=steps {
        sim.step().expect("no blow-up");
        flagged +=
            sim.surface_flags().iter().filter(|&&f| f != 0).count() as f64 / sim.len() as f64;
        if verbose && s % (0.1 / params.time_step as f64).round() as u64 == 0 {
            eprintln!(
                "  {:?} sigma {}: t {:.2} asphericity {:.4} flagged {:.3} max speed {:.3} density error {:.4}",
                method,
                params.surface_tension,
                sim.time(),
                asphericity(sim.positions(), 512),
                sim.surface_flags().iter().filter(|&&f| f != 0).count() as f64 / sim.len() as f64,
                sim.last_report().max_speed,
                sim.last_report().max_density_error
            );
        }
        if case.rayleigh.is_some() {
            // Mode-2 signal: <x^2> - <y^2> about the centre of mass.
            let c = sim.positions().iter().fold(Vec3A::ZERO, |a, &p| a + p) / sim.len() as f32;
            let (mut xx, mut yy) = (0.0f64, 0.0f64);
            for p in sim.positions() {
                let d = *p - c;
                xx += (d.x * d.x) as f64;
                yy += (d.y * d.y) as f64;
            }
            signal.push((sim.time(), (xx - yy) / sim.len() as f64));
        }
        if s > settle_step && s % sample_every == 0 {
            // Interior: neither the particle nor a neighbour is uncovered (ground truth).
            // The lists of the last density pass belong to the positions before this
            // step's move, which is less than a hundredth of h.
            let h = sim.params.support_radius;
            let lists = sim.neighbour_lists();
            let u = uncovered_fractions(sim.positions(), lists, h, &gt);
            for i in 0..sim.len() {
                if lists.of(i).iter().all(|&j| u[j as usize] == 0.0) {
                    interior_sq += sim.velocities()[i].length_squared() as f64;
                    interior_n += 1;
                }
            }
        }
    }
    let t = sim.timings();
    let com1 = sim.center_of_mass();
    Run {
        seconds_per_step_forces: t.forces / steps as f64,
        seconds_per_step_surface: t.surface_tension / steps as f64,
        flagged: flagged / steps as f64,
        interior_rms: (interior_sq / interior_n.max(1) as f64).sqrt(),
        asphericity: asphericity(sim.positions(), 512),
        period: case.rayleigh.and_then(|_| period(&signal)),
        com_drift: ((com1[0] - com0[0]).powi(2)
            + (com1[1] - com0[1]).powi(2)
            + (com1[2] - com0[2]).powi(2))
        .sqrt(),
    }
}

/// Oscillation period from the zero crossings of a signal about its mean over the
/// second half (the drop settles to a slightly different shape).
fn period(signal: &[(f64, f64)]) -> Option<f64> {
    let tail = &signal[signal.len() / 4..];
    let mean = tail.iter().map(|s| s.1).sum::<f64>() / tail.len() as f64;
    let mut crossings = Vec::new();
    for w in signal.windows(2) {
        let (a, b) = (w[0].1 - mean, w[1].1 - mean);
        if a != 0.0 && (a < 0.0) != (b < 0.0) {
            // Linear interpolation of the crossing time.
            crossings.push(w[0].0 + (w[1].0 - w[0].0) * a / (a - b));
        }
    }
    if crossings.len() < 3 {
        return None;
    }
    // Two crossings per period; average over all of them.
    Some(2.0 * (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64)
}

fn scene(text: &str) -> Scene {
    Scene::from_toml_str(text, "(comparison)").expect("valid scene")
}

fn cases(quick: bool, which: &[String]) -> Vec<Case> {
    let q = |full: f64, short: f64| if quick { short } else { full };
    let mut out = Vec::new();
    let want = |n: &str| which.is_empty() || which.iter().any(|w| w == n);
    if want("blob") {
        let s = scene(
            &std::fs::read_to_string("scenes/zero_gravity_blob.toml")
                .expect("run from the repository root"),
        );
        out.push(Case {
            name: "zero-gravity blob (8000 particles, 3 s)",
            state: s.sample_particles(),
            scene: s,
            duration: q(3.0, 1.0),
            settle: q(2.0, 0.6),
            rayleigh: None,
        });
    }
    if want("pool") {
        let s = scene(
            &std::fs::read_to_string("scenes/drop_into_pool.toml")
                .expect("run from the repository root"),
        );
        out.push(Case {
            name: "drop into a pool (18k particles, 2 s)",
            state: s.sample_particles(),
            scene: s,
            duration: q(2.0, 0.5),
            settle: q(1.5, 0.3),
            rayleigh: None,
        });
    }
    if want("drop") {
        // Rayleigh mode 2 (validation-data.md's example): R = 0.1 m, sigma = 1 N/m,
        // rho = 1000: omega^2 = 8 sigma / (rho R^3) = 8, T = 2.22 s; damping time
        // R^2 / (5 nu) = 2 s at nu = 1e-3 (mu = 1 Pa s).
        let (r, sigma, rho) = (0.1f64, 1.0f64, 1000.0f64);
        let s = scene(&format!(
            "version = 1\n[simulation]\nparticle_spacing = 0.01\nsupport_radius = 0.02\ntime_step = 5e-4\n\
             [material]\nstiffness = 100.0\nviscosity = 1.0\nsurface_tension = {sigma}\n\
             [container]\nsize = 0.6\n[gravity]\nmode = \"off\"\n\
             [[fluid]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = {r}\n"
        ));
        // Volume-preserving stretch: x by 1.2, y and z by 1 / sqrt(1.2).
        let (x, v) = s.sample_particles();
        let (a, b) = (1.2f32, 1.0 / 1.2f32.sqrt());
        let x = x
            .into_iter()
            .map(|p| Vec3A::new(a * p.x, b * p.y, b * p.z))
            .collect();
        let omega = (8.0 * sigma / (rho * r.powi(3))).sqrt();
        out.push(Case {
            name: "oscillating drop (R = 0.1 m, 4.2k particles, 4.5 s)",
            state: (x, v),
            scene: s,
            duration: q(4.5, 1.5),
            settle: q(3.5, 1.0),
            rayleigh: Some(std::f64::consts::TAU / omega),
        });
    }
    out
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quick = args.iter().any(|a| a == "--quick");
    let which: Vec<String> = args
        .iter()
        .filter(|a| !a.starts_with("--"))
        .cloned()
        .collect();
    println!("threads: {}", rayon::current_num_threads());
    println!(
        "| case | method | surface tension per step (ms) | particles with a surface force | interior rms speed (mm/s) | asphericity | centre-of-mass drift (mm) | period (s) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for case in cases(quick, &which) {
        if std::env::var_os("ONLY_MC").is_some() {
            simulate(&case, SurfaceTensionMethod::Zorilla2020, true);
            continue;
        }
        let base = simulate(&case, SurfaceTensionMethod::ColorField, false);
        let cf = simulate(&case, SurfaceTensionMethod::ColorField, true);
        let z = simulate(&case, SurfaceTensionMethod::Zorilla2020, true);
        let period = |r: &Run| match (r.period, case.rayleigh) {
            (Some(p), Some(t)) => {
                format!("{p:.3} (Rayleigh {t:.3}, {:+.0} %)", 100.0 * (p / t - 1.0))
            }
            (None, Some(t)) => format!("none (Rayleigh {t:.3})"),
            _ => "-".into(),
        };
        for (label, r, st) in [
            ("no tension (sigma = 0)", &base, 0.0),
            (
                "colour field",
                &cf,
                (cf.seconds_per_step_forces - base.seconds_per_step_forces).max(0.0),
            ),
            ("classified MC", &z, z.seconds_per_step_surface),
        ] {
            println!(
                "| {} | {label} | {:.3} | {:.1} % | {:.2} | {:.4} | {:.2} | {} |",
                case.name,
                1e3 * st,
                100.0 * r.flagged,
                1e3 * r.interior_rms,
                r.asphericity,
                1e3 * r.com_drift,
                period(r)
            );
        }
        println!(
            "| {} | (force pass per step, ms) | sigma 0: {:.3}, colour field: {:.3}, MC: {:.3} | | | | | |",
            case.name,
            1e3 * base.seconds_per_step_forces,
            1e3 * cf.seconds_per_step_forces,
            1e3 * z.seconds_per_step_forces
        );
    }
}
