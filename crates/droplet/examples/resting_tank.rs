//! The resting layer of issue #13: a 0.5 m box, water filling 0.46 x 0.26 x 0.46 m
//! (spacing 0.02 m, h = 0.04 m), particle walls, a fixed time step, then the r.m.s. and
//! max speed and the density error every 0.25 s (`EVERY=K`: every K steps).
//! `cargo run --release -p droplet --example resting_tank -- SOLVER MU [DT] [DURATION]`
//! (MU in Pa s; `VISCOSITY_KERNEL=muller2003` or another model instead of the solver's default;
//! `SOLVER_KEYS='density_tolerance = 1e-4'` adds keys to `[solver]`, `BOUNDARY_KEYS='viscosity = 2.0'`
//! to `[boundary]`);
//! `peers/resting_tank.sh` runs it next to SPlisHSPlasH. `WHERE=1` adds where
//! the particles compressed by more than 5 % are (distance to the nearest wall, 1 cm
//! bins) and how many particle pairs are closer than 0.2, 0.4, 0.6, 0.8 spacings (pairing).
//! `SCALES=1` splits the r.m.s. speed into the flow's (the mean velocity of 8 cm cells) and
//! the particles' own (about that mean), and gives the top 4 cm's and the rest's, the
//! particles' own motion by region (`own_top`: the top 4 cm; `own_wall`: the rest within a
//! support radius of a side wall or the floor; `own_bulk`: the others; r.m.s. over each
//! region's particles, counts after them), and the mean density error below the top 4 cm.
use droplet::Real;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let solver = args.get(1).map_or("dfsph", |s| s.as_str());
    let viscosity: f64 = args.get(2).map_or(0.0, |s| s.parse().unwrap());
    let dt: f64 = args.get(3).map_or(1e-3, |s| s.parse().unwrap());
    let duration: f64 = args.get(4).map_or(2.0, |s| s.parse().unwrap());
    // The scene's default model unless VISCOSITY_KERNEL names one.
    let viscosity_kernel = std::env::var("VISCOSITY_KERNEL")
        .map(|k| format!("viscosity_kernel = \"{k}\"\n"))
        .unwrap_or_default();
    // `FILLED=1`: the same water filling the box from wall to wall (25 x 11 x 25 particles,
    // 0.5 x 0.22 x 0.5 m) instead of the issue's 0.46 x 0.26 x 0.46 m block, whose 3 cm gap
    // to each side wall makes it slump at the start.
    let (lo, hi) = if std::env::var("FILLED").is_ok_and(|v| v == "1") {
        ("[-0.25, -0.25, -0.25]", "[0.25, -0.03, 0.25]")
    } else {
        ("[-0.23, -0.25, -0.23]", "[0.23, 0.01, 0.23]")
    };
    // More `[solver]` keys, e.g. `SOLVER_KEYS='density_tolerance = 1e-4'`.
    let solver_keys = std::env::var("SOLVER_KEYS").unwrap_or_default();
    // More `[boundary]` keys, e.g. `BOUNDARY_KEYS='viscosity = 2.0'` (the wall friction).
    let boundary_keys = std::env::var("BOUNDARY_KEYS").unwrap_or_default();
    let text = format!(
        r#"version = 1
name = "resting tank"
[simulation]
particle_spacing = 0.02
support_radius = 0.04
time_step = {dt}
duration = {duration}
[material]
rest_density = 1000.0
stiffness = 1000.0
viscosity = {viscosity}
{viscosity_kernel}[solver]
pressure = "{solver}"
adaptive_time_step = false
sound_speed = 18.7
{solver_keys}
[boundary]
walls = "particles"
{boundary_keys}
[container]
size = 0.5
[gravity]
mode = "fixed"
vector = [0.0, -9.81, 0.0]
[[fluid]]
shape = "box"
min = {lo}
max = {hi}
"#
    );
    let scene = droplet::Scene::parse_in(&text, "resting tank", std::path::Path::new(".")).unwrap();
    let mut sim = scene.build().unwrap();
    println!("particles {}", sim.len());
    let every = std::env::var("EVERY")
        .map(|s| s.parse().unwrap())
        .unwrap_or((0.25 / dt).round() as u64);
    let rho_0 = sim.params.rest_density;
    while sim.time() < duration - 0.5 * dt {
        let r = sim.step().unwrap();
        if sim.step_count().is_multiple_of(every) {
            let v = sim.velocities();
            let rms =
                (v.iter().map(|v| v.length_squared() as f64).sum::<f64>() / v.len() as f64).sqrt();
            let vmax = v.iter().map(|v| v.length()).fold(0.0, Real::max);
            let rho = sim.densities();
            let mean = rho.iter().map(|&r| r as f64).sum::<f64>() / rho.len() as f64;
            let com = sim.center_of_mass();
            let over = rho.iter().filter(|&&r| r > 1.05 * rho_0).count();
            print!("over5% {over} ");
            if std::env::var("WHERE").is_ok() {
                let x = sim.positions();
                let mut hist = [0usize; 8];
                for (k, &r) in rho.iter().enumerate() {
                    if r > 1.05 * rho_0 {
                        let d = 0.25 - x[k].abs().max_element().min(0.25);
                        let dy = x[k].y + 0.25;
                        hist[((d.min(dy) / 0.01) as usize).min(7)] += 1;
                    }
                }
                print!("wall-distance histogram (1 cm bins) {hist:?} ");
                let mut close = [0usize; 4];
                for a in 0..x.len() {
                    for b in a + 1..x.len() {
                        let r = (x[a] - x[b]).length() / 0.02;
                        if r < 0.8 {
                            close[((r / 0.2) as usize).min(3)] += 1;
                        }
                    }
                }
                print!("pairs closer than 0.2/0.4/0.6/0.8 spacings {close:?} ");
            }
            if std::env::var("SCALES").is_ok() {
                let x = sim.positions();
                let cell = |p: &glam::Vec3A| {
                    let c = ((*p + glam::Vec3A::splat(0.25)) / 0.08).floor();
                    (c.x.clamp(0.0, 6.0) as usize) * 49
                        + (c.y.clamp(0.0, 6.0) as usize) * 7
                        + c.z.clamp(0.0, 6.0) as usize
                };
                let mut sum = vec![(glam::Vec3A::ZERO, 0usize); 343];
                for (p, u) in x.iter().zip(v) {
                    let s = &mut sum[cell(p)];
                    s.0 += *u;
                    s.1 += 1;
                }
                let top = x.iter().map(|p| p.y).fold(Real::MIN, Real::max) - 0.04;
                let (mut flow, mut own, mut upper, mut n_upper, mut lower) =
                    (0.0, 0.0, 0.0, 0, 0.0);
                // Own motion by region: top 4 cm, within h = 0.04 m of a side wall or the
                // floor of the 0.5 m box, the rest.
                let mut regions = [(0.0f64, 0usize); 3];
                for (p, u) in x.iter().zip(v) {
                    let s = &sum[cell(p)];
                    let mean = s.0 / s.1 as Real;
                    flow += mean.length_squared() as f64;
                    let own_i = (*u - mean).length_squared() as f64;
                    own += own_i;
                    let wall = (0.25 - p.x.abs()).min(0.25 - p.z.abs()).min(p.y + 0.25);
                    let region = if p.y > top {
                        0
                    } else if wall < 0.04 {
                        1
                    } else {
                        2
                    };
                    regions[region].0 += own_i;
                    regions[region].1 += 1;
                    if p.y > top {
                        upper += u.length_squared() as f64;
                        n_upper += 1;
                    } else {
                        lower += u.length_squared() as f64;
                    }
                }
                let n = x.len() as f64;
                // Mean density error of the particles below the top 4 cm (no free surface
                // within a support radius).
                let (mut bulk, mut n_bulk) = (0.0f64, 0usize);
                for (p, &r) in x.iter().zip(rho) {
                    if p.y <= top {
                        bulk += (r / rho_0 - 1.0) as f64;
                        n_bulk += 1;
                    }
                }
                print!("bulk_rho_err {:+.3}% ", 100.0 * bulk / n_bulk.max(1) as f64);
                for (name, (sum, count)) in ["own_top", "own_wall", "own_bulk"].iter().zip(regions)
                {
                    print!(
                        "{name} {:.4} ({count}) ",
                        (sum / count.max(1) as f64).sqrt()
                    );
                }
                print!(
                    "flow {:.4} own {:.4} top4cm {:.4} ({n_upper}) below {:.4} ",
                    (flow / n).sqrt(),
                    (own / n).sqrt(),
                    (upper / n_upper.max(1) as f64).sqrt(),
                    (lower / (n - n_upper as f64).max(1.0)).sqrt()
                );
            }
            println!(
                "t {:.2} rms {:.5} max {:.3} mean_rho_err {:+.3}% max_err {:.2}% iters {:?} com_y {:.4}",
                sim.time(),
                rms,
                vmax,
                100.0 * (mean / rho_0 as f64 - 1.0),
                100.0 * r.max_density_error,
                (
                    r.divergence_solve
                        .map(|s| (s.iterations, s.error, s.converged)),
                    r.density_solve
                        .map(|s| (s.iterations, s.error, s.converged))
                ),
                com[1]
            );
        }
    }
}
