//! Radial profile of a blob at given times (quantiles of the distance from the centre of
//! mass, the particles moving faster than 1 cm/s, the mean pressure of the inner half):
//! `cargo run --release -p droplet --example blob_radii -- SCENE T1 T2 ...`.
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = droplet::Scene::load(std::path::Path::new(&args[1])).unwrap();
    let times: Vec<f64> = args[2..].iter().map(|s| s.parse().unwrap()).collect();
    let mut sim = scene.build().unwrap();
    for t in times {
        while sim.time() < t {
            sim.step().unwrap();
        }
        let c = sim.center_of_mass();
        let c = glam::Vec3A::new(c[0] as f32, c[1] as f32, c[2] as f32);
        let mut r: Vec<f32> = sim.positions().iter().map(|x| (*x - c).length()).collect();
        r.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let n = r.len();
        let q = |f: f64| r[((n - 1) as f64 * f) as usize];
        let speeds: Vec<f32> = sim.velocities().iter().map(|v| v.length()).collect();
        let fast = speeds.iter().filter(|&&s| s > 0.01).count();
        println!(
            "t {t:.2} r50 {:.4} r90 {:.4} r99 {:.4} r99.9 {:.4} max {:.4} fast(>1cm/s) {fast} outliers(>1.1 r99) {}",
            q(0.5),
            q(0.9),
            q(0.99),
            q(0.999),
            r[n - 1],
            r.iter().filter(|&&x| x > 1.1 * q(0.99)).count()
        );
        let inner: Vec<usize> = (0..n)
            .filter(|&i| (sim.positions()[i] - c).length() < 0.5 * q(0.99))
            .collect();
        let p_in = inner
            .iter()
            .map(|&i| sim.pressures()[i] as f64)
            .sum::<f64>()
            / inner.len() as f64;
        let rho_in = inner
            .iter()
            .map(|&i| sim.densities()[i] as f64)
            .sum::<f64>()
            / inner.len() as f64;
        println!(
            "   inner {} particles: mean pressure {p_in:.2} Pa, mean density {rho_in:.3}; 2 sigma / R at R = r99: {:.2}",
            inner.len(),
            2.0 * sim.params.surface_tension / q(0.99)
        );
        // Where the fast ones are.
        let mut fast_r: Vec<f32> = sim
            .positions()
            .iter()
            .zip(&speeds)
            .filter(|(_, s)| **s > 0.01)
            .map(|(x, _)| (*x - c).length())
            .collect();
        fast_r.sort_by(|a, b| a.partial_cmp(b).unwrap());
        if !fast_r.is_empty() {
            println!(
                "   fast particles at r: min {:.4} median {:.4} max {:.4}",
                fast_r[0],
                fast_r[fast_r.len() / 2],
                fast_r[fast_r.len() - 1]
            );
        }
    }
}
