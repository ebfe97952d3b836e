//! The oscillating drop of `droplet validate oscillating_drop` (R = 0.1 m, sigma = 1 N/m,
//! WCSPH, zero gravity, v = 0.5 (-x, -y, 2z) 1/s) with a chosen surface-tension method,
//! and the same drop at rest.
//!
//! `cargo run --release -p droplet --example zorilla_drop -- MODE METHOD SPACING DURATION [TOML]`
//!
//! - `MODE`: `ring` (the mode-2 flow: deformation series, zero crossings, period against
//!   Rayleigh's), `rest` (no initial flow: r.m.s. speed and largest radius over time),
//!   `probe` (no stepping: the method's curvature on the lattice sphere stretched along z
//!   by 1.1 at constant volume, by latitude, against the spheroid's own mean curvature),
//!   or `time` (seconds per step of the stage, split by [`zorilla2020::compute_timed`]).
//! - `METHOD`: a `surface_tension_method` of scene files (`zorilla2020_conserving`, ...).
//! - `SPACING`: particle spacing (m): 0.0125 is the validation's quick case, 0.00625 its
//!   full one.
//! - `DUMP_POSITIONS` (environment, `ring`): a file to write the initial positions to, one
//!   `x y z` per line (for `peers/splishsplash/oscillating_drop.py`).
//! - `SETTLE` (environment, `ring`): seconds to relax the ball at rest before the flow
//!   starts (times are then counted from the start of the flow).
//! - `SOLVER` (environment): the pressure solver, `wcsph` unless given; `VISCOSITY_KERNEL`:
//!   the material's viscosity model, the solver's default unless given; `VISCOSITY`: the
//!   dynamic viscosity (Pa s, 0.2 unless given); `MAX_DT`: the adaptive step's bound (s,
//!   2e-3 unless given); `EPS`: the flow's strain rate eps (1/s, 0.5 unless given; the
//!   deformation's amplitude scales with it, 0.5 stretches the poles by about 35 %).
//! - `TOML`: extra scene text appended to the scene, e.g. `"[zorilla2020]\nsamples = 128"`
//!   (`\n` is read as a line break).

use droplet::Simulation;
use droplet::scene::Scene;
use droplet::surface::SurfaceInput;
use droplet::surface::zorilla2020;
use glam::Vec3A;

/// Drop radius (m): 0.1, or `DROP_RADIUS` (for the probe's calibration on other balls).
fn radius() -> f64 {
    std::env::var("DROP_RADIUS")
        .ok()
        .map_or(0.1, |v| v.parse().expect("DROP_RADIUS"))
}

fn scene(method: &str, spacing: f64, extra: &str) -> Scene {
    let text = format!(
        "version = 1\n[simulation]\nparticle_spacing = {spacing}\nsupport_radius = {}\ntime_step = 5e-4\n\
         [material]\nrest_density = 1000.0\nstiffness = 100.0\nviscosity = {}\nsurface_tension = 1.0\n\
         surface_threshold = {}\nsurface_tension_method = \"{method}\"\n\
         {}[solver]\npressure = \"{}\"\nsound_speed = 10.0\nmax_time_step = {}\n\
         [container]\nsize = 0.6\n[gravity]\nmode = \"off\"\n\
         [[fluid]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = {}\n{}\n",
        2.0 * spacing,
        std::env::var("VISCOSITY").unwrap_or_else(|_| "0.2".into()),
        0.3 / (2.0 * spacing),
        std::env::var("VISCOSITY_KERNEL")
            .map_or(String::new(), |k| format!("viscosity_kernel = \"{k}\"\n")),
        std::env::var("SOLVER").unwrap_or_else(|_| "wcsph".into()),
        std::env::var("MAX_DT").unwrap_or_else(|_| "2e-3".into()),
        radius(),
        extra.replace("\\n", "\n")
    );
    Scene::from_toml_str(&text, "(zorilla_drop)").expect("valid scene")
}

fn build(s: &Scene, x: Vec<Vec3A>, v: Vec<Vec3A>) -> Simulation {
    Simulation::new(s.params(), s.container(), s.gravity_mode(), x, v).expect("builds")
}

fn centre(x: &[Vec3A]) -> Vec3A {
    x.iter().fold(Vec3A::ZERO, |a, &p| a + p) / x.len() as f32
}

/// `<z^2> - (<x^2> + <y^2>) / 2` about the centre of mass (m^2).
fn deformation(x: &[Vec3A]) -> f64 {
    let c = centre(x);
    let (mut zz, mut xy) = (0.0f64, 0.0f64);
    for p in x {
        let d = *p - c;
        zz += (d.z as f64).powi(2);
        xy += 0.5 * ((d.x as f64).powi(2) + (d.y as f64).powi(2));
    }
    (zz - xy) / x.len() as f64
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 5 {
        eprintln!("usage: zorilla_drop MODE METHOD SPACING DURATION [TOML]");
        std::process::exit(2);
    }
    let (mode, method) = (args[1].as_str(), args[2].as_str());
    let spacing: f64 = args[3].parse().expect("spacing");
    let duration: f64 = args[4].parse().expect("duration");
    let extra = args.get(5).map(String::as_str).unwrap_or("");
    let s = scene(method, spacing, extra);
    let (x, _) = s.sample_particles();
    let period_ref = 2.0 * std::f64::consts::PI / (8.0 * 1.0 / (1000.0 * radius().powi(3))).sqrt();
    match mode {
        "ring" => ring(&s, x, duration, period_ref),
        "rest" => rest(&s, x, duration),
        "probe" => probe(&s, x),
        "time" => time(&s, x, duration),
        _ => panic!("unknown mode {mode}"),
    }
}

fn ring(s: &Scene, x: Vec<Vec3A>, duration: f64, period_ref: f64) {
    let eps: f32 = std::env::var("EPS").map_or(0.5, |e| e.parse().expect("EPS"));
    let v: Vec<Vec3A> = x
        .iter()
        .map(|p| Vec3A::new(-p.x, -p.y, 2.0 * p.z) * eps)
        .collect();
    if let Some(path) = std::env::var_os("DUMP_POSITIONS") {
        // The initial lattice, for peers/splishsplash/oscillating_drop.py.
        let text: String = x
            .iter()
            .map(|p| format!("{} {} {}\n", p.x, p.y, p.z))
            .collect();
        std::fs::write(&path, text).expect("DUMP_POSITIONS writable");
    }
    let settle: f64 = std::env::var("SETTLE").map_or(0.0, |t| t.parse().expect("SETTLE"));
    let mut sim = if settle > 0.0 {
        // Relax the lattice ball at rest first (its surface layer rearranges under the
        // surface tension), then start the same mode-2 flow about the centre of mass.
        let mut sim = build(s, x, vec![Vec3A::ZERO; v.len()]);
        while sim.time() < settle - 1e-9 {
            sim.step().expect("no blow-up");
        }
        let c = centre(sim.positions());
        let v: Vec<Vec3A> = sim
            .positions()
            .iter()
            .zip(sim.velocities())
            .map(|(p, v)| {
                let d = *p - c;
                *v + Vec3A::new(-d.x, -d.y, 2.0 * d.z) * eps
            })
            .collect();
        sim.set_velocities(&v).expect("same length");
        println!(
            "# settled {settle} s at rest: deformation {:.3e} m^2; times below from the start of the flow",
            deformation(sim.positions())
        );
        sim
    } else {
        build(s, x, v)
    };
    let p = &sim.params;
    println!(
        "# {} particles; akinci2013 gamma {:.6e} for sigma 1 N/m (h {} m); t deformation(m^2)",
        sim.len(),
        droplet::surface::akinci2013::akinci_gamma(
            1.0,
            p.particle_mass,
            p.rest_density,
            p.support_radius
        ),
        p.support_radius
    );
    let mut series = vec![(0.0, deformation(sim.positions()))];
    let mut next = 0.05;
    let wall = std::time::Instant::now();
    while sim.time() - settle < duration {
        sim.step().expect("no blow-up");
        let d = deformation(sim.positions());
        series.push((sim.time() - settle, d));
        if sim.time() - settle >= next - 1e-9 {
            next += 0.05;
            if std::env::var_os("BANDS").is_some()
                && ((sim.time() * 20.0).round() as u64).is_multiple_of(4)
            {
                // Curvature at the tips and the equator against the spheroid of the
                // same second moments (a uniform ellipsoid: <z^2> = a^2 / 5).
                let c = centre(sim.positions());
                let (mut zz, mut xx) = (0.0f64, 0.0f64);
                for p in sim.positions() {
                    let r = *p - c;
                    zz += (r.z as f64).powi(2);
                    xx += 0.5 * ((r.x as f64).powi(2) + (r.y as f64).powi(2));
                }
                let nn = sim.len() as f64;
                let (a, b) = ((5.0 * zz / nn).sqrt(), (5.0 * xx / nn).sqrt());
                let p = sim.params.zorilla2020;
                let dd = with_input(&sim, sim.step_count(), |input| {
                    zorilla2020::compute(input, &p)
                });
                let (mut tip, mut eq) = ((0.0, 0.0), (0.0, 0.0));
                for i in 0..sim.len() {
                    if dd.uncovered[i] <= 0.0 {
                        continue;
                    }
                    let r = sim.positions()[i] - c;
                    let cz = (r.z / r.length()).abs();
                    if cz > 0.9 {
                        tip = (tip.0 + dd.curvature[i] as f64, tip.1 + 1.0);
                    } else if cz < 0.2 {
                        eq = (eq.0 + dd.curvature[i] as f64, eq.1 + 1.0);
                    }
                }
                println!(
                    "# bands t {:.2}: tip {:.1} (spheroid {:.1}), equator {:.1} (spheroid {:.1}) 1/m",
                    sim.time(),
                    tip.0 / tip.1,
                    2.0 * a / (b * b),
                    eq.0 / eq.1,
                    1.0 / b + b / (a * a)
                );
            }
            println!("{:.3} {:.4e}", sim.time() - settle, d);
        }
    }
    // The crossings above the noise floor, as `droplet validate oscillating_drop` counts
    // them, and all of them.
    let crossings =
        droplet::validation::oscillation_crossings(&series, droplet::validation::CROSSING_FLOOR);
    let all = droplet::validation::oscillation_crossings(&series, 0.0);
    let (peak_t, peak) = series.iter().fold(
        (0.0, f64::MIN),
        |a, &(t, d)| if d > a.1 { (t, d) } else { a },
    );
    let period = if crossings.len() >= 2 {
        Some(2.0 * (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64)
    } else {
        crossings.first().map(|c| 2.0 * c)
    };
    let text = |c: &[f64]| {
        c.iter()
            .map(|c| format!("{c:.3}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let extrema =
        droplet::validation::oscillation_extrema(&series, droplet::validation::EXTREMA_HYSTERESIS);
    let extrema_period = droplet::validation::period_from_extrema(&extrema);
    println!(
        "extrema [{}] s; period from them {}",
        text(&extrema),
        extrema_period.map_or("none".into(), |p| format!(
            "{p:.3} s ({:+.1} %)",
            100.0 * (p / period_ref - 1.0)
        ))
    );
    println!(
        "peak {peak:.3e} m^2 at {peak_t:.2} s; zero crossings [{}] s (all: [{}]); period {} (Rayleigh {period_ref:.3} s, first crossing {:.3} s); {} steps, {:.1} s wall",
        text(&crossings),
        text(&all),
        period.map_or("none".into(), |p| format!(
            "{p:.3} s ({:+.1} %)",
            100.0 * (p / period_ref - 1.0)
        )),
        period_ref / 2.0,
        sim.step_count(),
        wall.elapsed().as_secs_f64()
    );
}

fn rest(s: &Scene, x: Vec<Vec3A>, duration: f64) {
    let v = vec![Vec3A::ZERO; x.len()];
    let mut sim = build(s, x, v);
    println!(
        "# {} particles; t rms_speed(m/s) max_radius/R surface_fraction",
        sim.len()
    );
    let mut next = 0.25;
    while sim.time() < duration {
        sim.step().expect("no blow-up");
        if sim.time() >= next - 1e-9 {
            next += 0.25;
            let n = sim.len() as f64;
            let rms = (sim
                .velocities()
                .iter()
                .map(|v| v.length_squared() as f64)
                .sum::<f64>()
                / n)
                .sqrt();
            let c = centre(sim.positions());
            let rmax = sim
                .positions()
                .iter()
                .map(|p| (*p - c).length())
                .fold(0.0f32, f32::max) as f64;
            let flagged = sim.surface_flags().iter().filter(|&&f| f != 0).count() as f64 / n;
            println!(
                "{:.2} {rms:.4} {:.3} {flagged:.3}",
                sim.time(),
                rmax / radius()
            );
        }
    }
}

/// The stage's input on a freshly built state (its neighbour lists match the positions).
fn with_input<T>(sim: &Simulation, step: u64, f: impl FnOnce(&SurfaceInput) -> T) -> T {
    let input = SurfaceInput {
        step,
        boundary: None,
        ..sim.surface_input()
    };
    f(&input)
}

fn probe(s: &Scene, x: Vec<Vec3A>) {
    // Volume-preserving stretch along z, as the mode-2 flow makes it at first.
    let a: f32 = std::env::var("STRETCH")
        .ok()
        .map_or(1.1, |v| v.parse().unwrap());
    let b = 1.0 / a.sqrt();
    let x: Vec<Vec3A> = x
        .iter()
        .map(|p| Vec3A::new(p.x * b, p.y * b, p.z * a))
        .collect();
    let v = vec![Vec3A::ZERO; x.len()];
    let sim = build(s, x, v);
    let p = sim.params.zorilla2020;
    // Spheroid semi-axes (of the particle centres' hull, about R).
    let (az, bx) = (radius() * a as f64, radius() * b as f64);
    // Bands of |cos| of the polar angle: tips, middle, equator.
    let bands = [(0.8, 1.01), (0.4, 0.8), (0.0, 0.4)];
    let mut sums = [[0.0f64; 5]; 3]; // n, kappa, kappa^2, true kappa, u
    for step in 0..8u64 {
        let d = with_input(&sim, step, |input| zorilla2020::compute(input, &p));
        let c = centre(sim.positions());
        for i in 0..sim.len() {
            if d.uncovered[i] <= 0.0 {
                continue;
            }
            let r = sim.positions()[i] - c;
            let cz = (r.z / r.length()).abs() as f64;
            // Mean curvature (sum of the principal ones) of the spheroid at the point of
            // the same direction: kappa_1 + kappa_2 for x^2/b^2 + ... + z^2/a^2 = 1.
            let (rx, rz) = ((r.x.hypot(r.y)) as f64, r.z as f64);
            let t = (rx * rx / bx.powi(4) + rz * rz / az.powi(4)).sqrt();
            let q = rx * rx / bx.powi(2) + rz * rz / az.powi(2);
            let (xs, zs) = (rx / q.sqrt(), rz / q.sqrt());
            let g = (xs * xs / bx.powi(4) + zs * zs / az.powi(4)).sqrt();
            let _ = t;
            // Principal curvatures of a spheroid (a along z): meridional
            // 1 / (a^2 b^2 g^3), azimuthal 1 / (b^2 g).
            let k_true = 1.0 / (az * az * bx * bx * g.powi(3)) + 1.0 / (bx * bx * g);
            for (k, &(lo, hi)) in bands.iter().enumerate() {
                if cz >= lo && cz < hi {
                    let kappa = d.curvature[i] as f64;
                    sums[k][0] += 1.0;
                    sums[k][1] += kappa;
                    sums[k][2] += kappa * kappa;
                    sums[k][3] += k_true;
                    sums[k][4] += d.uncovered[i] as f64;
                }
            }
        }
    }
    let d = with_input(&sim, 0, |input| zorilla2020::compute(input, &p));
    let area: f64 = (0..sim.len())
        .filter(|&i| d.curvature[i] != 0.0)
        .map(|i| {
            (sim.params.particle_mass / sim.densities()[i]) as f64
                * d.color_gradient.get(i).map_or(0.0, |g| g.length() as f64)
        })
        .sum();
    let flagged = (0..sim.len()).filter(|&i| d.curvature[i] != 0.0).count();
    println!(
        "sum V |grad c| over the {flagged} particles with a force: {area:.4} m^2 (sphere of radius R: {:.4})",
        4.0 * std::f64::consts::PI * radius() * radius()
    );
    println!("band(|cos|) particles(x8 steps) mean_u kappa(1/m) sd true(1/m)");
    for (k, &(lo, hi)) in bands.iter().enumerate() {
        let n = sums[k][0];
        let m = sums[k][1] / n;
        let sd = (sums[k][2] / n - m * m).max(0.0).sqrt();
        println!(
            "{lo:.1}-{hi:.1} {n} {:.4} {m:.2} {sd:.2} {:.2}",
            sums[k][4] / n,
            sums[k][3] / n
        );
    }
}

fn time(s: &Scene, x: Vec<Vec3A>, rounds: f64) {
    let v = vec![Vec3A::ZERO; x.len()];
    let sim = build(s, x, v);
    let p = sim.params.zorilla2020;
    let mut best = [f64::MAX; 4];
    for step in 0..rounds as u64 {
        let t = with_input(&sim, step, |input| zorilla2020::compute_timed(input, &p).1);
        for k in 0..4 {
            best[k] = best[k].min(t[k]);
        }
    }
    println!(
        "best of {rounds}: classification {:.3} ms, coverage {:.3} ms, normals and curvature {:.3} ms, total {:.3} ms",
        1e3 * best[0],
        1e3 * best[1],
        1e3 * best[2],
        1e3 * best[3]
    );
}
