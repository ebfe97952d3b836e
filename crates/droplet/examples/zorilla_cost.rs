//! Step time of a scene with surface-tension methods, interleaved rounds (the host is
//! noisy): per method the best and the median of the whole steps, and for zorilla2020
//! the split of its stage ([`zorilla2020::compute_kept`]: classification, Monte Carlo,
//! normals and curvature), averaged over a cycle of its kept estimates' refresh.
//!
//! `cargo run --release -p droplet --example zorilla_cost -- SCENE [ROUNDS] [STEPS] [METHOD...]`
//!
//! Defaults: 5 rounds of 40 steps (after 10 unmeasured ones), methods `color_field`
//! and `zorilla2020`. Each round builds every method's simulation afresh from the scene.

use droplet::scene::Scene;
use droplet::surface::zorilla2020;
use droplet::surface::{SurfaceInput, SurfaceTensionMethod};
use droplet::{Params, Simulation};

fn method(name: &str) -> SurfaceTensionMethod {
    serde_json::from_str(&format!("\"{name}\"")).expect("a surface_tension_method")
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = Scene::load(std::path::Path::new(&args[1])).expect("scene");
    let rounds: usize = args.get(2).map_or(5, |s| s.parse().unwrap());
    let steps: usize = args.get(3).map_or(40, |s| s.parse().unwrap());
    let names: Vec<String> = if args.len() > 4 {
        args[4..].to_vec()
    } else {
        vec!["color_field".into(), "zorilla2020".into()]
    };
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let mut stages: Vec<[f64; 4]> = Vec::new();
    let mut flagged = vec![0.0f64; names.len()];
    for _ in 0..rounds {
        for (k, name) in names.iter().enumerate() {
            let mut params: Params = scene.params();
            params.surface_tension_method = method(name);
            let (x, v) = scene.sample_particles();
            let mut sim = Simulation::new(params, scene.container(), scene.gravity_mode(), x, v)
                .expect("builds");
            for _ in 0..10 {
                sim.step().expect("no blow-up");
            }
            for _ in 0..steps {
                let t = std::time::Instant::now();
                sim.step().expect("no blow-up");
                times[k].push(t.elapsed().as_secs_f64());
            }
            flagged[k] += sim.surface_flags().iter().filter(|&&f| f != 0).count() as f64
                / (sim.len() * rounds) as f64;
            if name.starts_with("zorilla2020") {
                // The stage alone on the state of the last step (its lists and grid).
                let fresh = Simulation::new(
                    params,
                    sim.container,
                    sim.gravity_mode(),
                    sim.positions().to_vec(),
                    sim.velocities().to_vec(),
                )
                .expect("builds");
                // The stage as the simulation runs it, over two refresh cycles of the
                // kept estimates on this state: the mean of the second cycle.
                let refresh = params.zorilla2020.refresh_steps as u64;
                let mut history = zorilla2020::History::default();
                let mut t = [0.0f64; 4];
                let (mut candidates, mut surface) = (0, 0);
                for k in 0..2 * refresh {
                    let input = SurfaceInput {
                        step: sim.step_count() + k,
                        boundary: None,
                        ..fresh.surface_input()
                    };
                    let (d, tk) =
                        zorilla2020::compute_kept(&input, &params.zorilla2020, &mut history);
                    if k >= refresh {
                        for (a, b) in t.iter_mut().zip(tk) {
                            *a += b / refresh as f64;
                        }
                    }
                    surface = d.uncovered.iter().filter(|&&u| u > 0.0).count();
                    candidates = d.candidate.iter().filter(|&&c| c != 0).count();
                }
                eprintln!(
                    "  {name} stage (refresh_steps {refresh}): classification {:.3} ms, Monte Carlo {:.3} ms ({candidates} candidates, {surface} surface), normals/curvature/smoothing {:.3} ms, total {:.3} ms",
                    1e3 * t[0],
                    1e3 * t[1],
                    1e3 * t[2],
                    1e3 * t[3]
                );
                stages.push(t);
            }
        }
    }
    let base = {
        let mut v = times[0].clone();
        (v.iter().copied().fold(f64::MAX, f64::min), median(&mut v))
    };
    println!("method best_ms median_ms best/base median/base flagged");
    for (k, name) in names.iter().enumerate() {
        let best = times[k].iter().copied().fold(f64::MAX, f64::min);
        let med = median(&mut times[k]);
        println!(
            "{name} {:.3} {:.3} {:.2} {:.2} {:.3}",
            1e3 * best,
            1e3 * med,
            best / base.0,
            med / base.1,
            flagged[k]
        );
    }
    if !stages.is_empty() {
        let best = |k: usize| stages.iter().map(|t| t[k]).fold(f64::MAX, f64::min) * 1e3;
        println!(
            "zorilla2020 stage, best of {}: classification {:.3} ms, Monte Carlo {:.3} ms, normals/curvature/smoothing {:.3} ms, total {:.3} ms",
            stages.len(),
            best(0),
            best(1),
            best(2),
            best(3)
        );
    }
}
