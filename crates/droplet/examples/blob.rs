//! Prints the asphericity of a scene's particles over time: `cargo run --release
//! --example blob -- scenes/zero_gravity_blob.toml 3.0`. A third argument switches gravity
//! off at that time (the viewer's experiment: water at rest, then gravity off):
//! `cargo run --release --example blob -- scenes/default.toml 10 3`.
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = droplet::Scene::load(std::path::Path::new(&args[1])).unwrap();
    let duration: f64 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(2.0);
    let mut sim = scene.build().unwrap();
    let gravity_off: Option<f64> = args.get(3).map(|s| s.parse().unwrap());
    let mut next = 0.1;
    println!("t asphericity max_speed density_err com");
    while sim.time() < duration {
        if gravity_off.is_some_and(|t| sim.time() >= t) {
            sim.set_gravity_mode(droplet::GravityMode::Off);
        }
        let r = sim.step().unwrap();
        if sim.time() >= next - 1e-9 {
            next += 0.1;
            println!(
                "{:.2} {:.4} {:.3} {:.4} {:?}",
                sim.time(),
                droplet::analysis::asphericity(sim.positions(), 512),
                r.max_speed,
                r.max_density_error,
                sim.center_of_mass()
            );
        }
    }
    let t = sim.timings();
    eprintln!(
        "stage seconds: grid {:.2}, density {:.2}, surface {:.2}, forces {:.2}, pressure solve {:.2}, \
         integration {:.2}",
        t.grid_and_sort, t.density, t.surface_tension, t.forces, t.pressure_solve, t.integration
    );
}
