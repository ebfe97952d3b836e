//! Prints one line per step of a scene: time, step, solver iterations and errors, the
//! largest compression and where it is, and the largest speed. `cargo run --release
//! --example trace -- SCENE [DURATION]`.
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = droplet::Scene::load(std::path::Path::new(&args[1])).unwrap();
    let duration: f64 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(1.0);
    let mut sim = scene.build().unwrap();
    let rho_0 = sim.params.rest_density;
    println!("step t dt div_it dens_it dens_err avg_err max_err max_speed worst_at n_over1%");
    while sim.time() < duration {
        let r = sim.step().unwrap();
        let rho = sim.densities();
        let (worst, _) = rho
            .iter()
            .enumerate()
            .fold((0, 0.0f32), |a, (i, &d)| if d > a.1 { (i, d) } else { a });
        let over = rho.iter().filter(|&&d| d > 1.01 * rho_0).count();
        let it = |s: Option<droplet::solver::SolveReport>| s.map_or(0, |s| s.iterations);
        println!(
            "{} {:.4} {:.2e} {} {} {:.5} {:.5} {:.4} {:.2} {:?} {}",
            sim.step_count(),
            sim.time(),
            r.time_step,
            it(r.divergence_solve),
            it(r.density_solve),
            r.density_solve.map_or(0.0, |s| s.error),
            r.average_density_error,
            r.max_density_error,
            r.max_speed,
            sim.positions()[worst],
            over
        );
    }
}
