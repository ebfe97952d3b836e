//! Physics tests on small scenes (run in release mode: `cargo test --release`).
//! Every test states its tolerance and where it comes from.

use droplet::analysis::asphericity;
use droplet::scene::Scene;
use droplet::{GravityMode, Simulation};
use glam::Vec3A;

fn scene(text: &str) -> Scene {
    Scene::from_toml_str(text, "(test)").expect("test scene is valid")
}

/// A 10x10x10 lattice blob with pseudo-random velocities in a big box, gravity off.
fn free_blob(viscosity: f32) -> Simulation {
    let s = scene(&format!(
        "version = 1\n[simulation]\nparticle_spacing = 0.02\ntime_step = 4e-4\n[material]\nstiffness = 1000.0\n\
         viscosity = {viscosity}\n[container]\nsize = 4.0\n[gravity]\nmode = \"off\"\n\
         [[fluid]]\nshape = \"box\"\nmin = [-0.1, -0.1, -0.1]\nmax = [0.1, 0.1, 0.1]\n"
    ));
    let (x, mut v) = s.sample_particles();
    let mut seed = 12345u64;
    for vi in &mut v {
        for k in 0..3 {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            vi[k] = ((seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.2;
        }
    }
    Simulation::new(s.params(), s.container(), s.gravity_mode(), x, v)
        .expect("one velocity per position")
}

#[test]
fn symmetric_pair_forces_conserve_momentum() {
    let mut sim = free_blob(0.5);
    let p0 = sim.momentum();
    let scale: f64 = sim
        .velocities()
        .iter()
        .map(|v| v.length() as f64)
        .sum::<f64>()
        * sim.params.particle_mass as f64;
    for _ in 0..100 {
        sim.step().unwrap();
    }
    let p1 = sim.momentum();
    let drift =
        ((p1[0] - p0[0]).powi(2) + (p1[1] - p0[1]).powi(2) + (p1[2] - p0[2]).powi(2)).sqrt();
    // f32 round-off: each pair force is summed in a different order on each side, so the
    // momentum changes by ~1e-7 relative per step at most; 100 steps -> 1e-5.
    assert!(
        drift / scale < 1e-5,
        "momentum drift {drift:e} vs scale {scale:e}"
    );
}

#[test]
fn a_water_column_at_rest_settles() {
    // Column 0.2 m high: hydrostatic compression g H / c^2 = 9.81 * 0.2 / 1000 = 0.2 %.
    // The seed's walls are bare planes, so the particles next to them lack half their
    // neighbours and the layers there compress until they reach rest density; over the
    // last 0.25 s the worst particle of a typical step measures ~0.5 %. Now and then a
    // particle slips along a wall and the worst one spikes for a few steps (2.8 % for
    // 8 steps in one run); when that happens depends on round-off (it moved when the
    // density sum's lane count changed), so the bounds are on the median step's worst
    // particle (1 %) and on the average compression (0.5 %), with 5 % for any step.
    let s = scene(
        "version = 1\n[simulation]\nparticle_spacing = 0.025\ntime_step = 5e-4\n[material]\nstiffness = 1000.0\n\
         viscosity = 15.0\n[container]\nsize = 0.3\nrestitution = 0.1\n\
         [[fluid]]\nshape = \"box\"\nmin = [-0.15, -0.15, -0.15]\nmax = [0.15, 0.05, 0.15]\n",
    );
    let mut sim = s.build().unwrap();
    let mut worst_per_step = Vec::new();
    let mut max_average: f32 = 0.0;
    let mut rms_sum = 0.0;
    for step in 0..2000 {
        let r = sim.step().unwrap();
        if step >= 1500 {
            worst_per_step.push(r.max_density_error);
            max_average = max_average.max(r.average_density_error);
            let sum_v2: f32 = sim.velocities().iter().map(|v| v.length_squared()).sum();
            rms_sum += (sum_v2 / sim.len() as f32).sqrt();
        }
    }
    worst_per_step.sort_by(f32::total_cmp);
    let median = worst_per_step[worst_per_step.len() / 2];
    let max_error = *worst_per_step.last().unwrap();
    assert!(median < 0.01, "median step's worst density error {median}");
    assert!(max_error < 0.05, "worst density error {max_error}");
    assert!(max_average < 0.005, "average density error {max_average}");
    // Settled: over the last 0.25 s the r.m.s. speed averages below 2 % of the free-fall
    // speed over the column height, sqrt(2 g H) = 2.0 m/s.
    let rms = rms_sum / 500.0;
    eprintln!(
        "settled column: worst density error median {median:.4}, max {max_error:.4}, \
         average {max_average:.5}, mean rms speed {rms:.4} m/s"
    );
    assert!(rms < 0.04, "rms speed {rms} m/s");
}

#[test]
fn the_zero_gravity_cube_becomes_a_sphere() {
    let s = scene(
        "version = 1\n[simulation]\nparticle_spacing = 0.01\nsupport_radius = 0.02\ntime_step = 5e-4\n\
         [material]\nstiffness = 100.0\nviscosity = 10.0\nsurface_tension = 3.0\n\
         surface_threshold = 15.0\n[container]\nsize = 0.4\n\
         [gravity]\nmode = \"off\"\n[[fluid]]\nshape = \"box\"\nmin = [-0.05, -0.05, -0.05]\nmax = [0.05, 0.05, 0.05]\n",
    );
    let mut sim = s.build().unwrap();
    let a0 = asphericity(sim.positions(), 512);
    while sim.time() < 1.5 {
        sim.step().unwrap();
    }
    let a1 = asphericity(sim.positions(), 512);
    let com = sim.center_of_mass();
    let drift = (com[0].powi(2) + com[1].powi(2) + com[2].powi(2)).sqrt();
    eprintln!("asphericity {a0:.4} -> {a1:.4}, centre drift {drift:.2e} m");
    // A cube's support-function asphericity is 0.10 here; a ball sampled with ~1000
    // particles keeps ~0.02 of lattice roughness, and the seed's colour-field force keeps
    // the surface jittering (its known "unwanted perturbations"). Bound: below half the
    // cube's value and below 0.05.
    assert!(a1 < 0.05 && a1 < a0 / 2.0, "asphericity {a0} -> {a1}");
    // Surface tension is not exactly momentum conserving; the drift must stay below a
    // tenth of the particle spacing.
    assert!(drift < 1e-3, "centre of mass drifted {drift} m");
}

#[test]
fn a_rotating_box_loses_no_particle() {
    let s = scene(
        "version = 1\n[simulation]\nparticle_spacing = 0.04\ntime_step = 5e-4\n[material]\nstiffness = 1000.0\n\
         viscosity = 0.5\n[container]\nsize = 1.0\nangular_velocity = [0.0, 0.0, 3.0]\n\
         [[fluid]]\nshape = \"box\"\nmin = [-0.45, -0.45, -0.45]\nmax = [0.45, -0.1, 0.45]\n",
    );
    let mut sim = s.build().unwrap();
    for _ in 0..1500 {
        sim.step().unwrap();
    }
    // The box has turned by 3 rad/s * 0.75 s = 2.25 rad.
    let angle = sim
        .container
        .orientation
        .angle_between(glam::Quat::IDENTITY);
    assert!((angle - 2.25).abs() < 1e-3, "box angle {angle}");
    // The turning walls drag the water along: its angular momentum about the axis is a
    // good share of rigid rotation's, sum m omega (x^2 + y^2). (The walls clamp every
    // particle inside, so "none outside" would prove nothing.)
    let m = sim.params.particle_mass as f64;
    let (mut l_z, mut rigid) = (0.0f64, 0.0f64);
    for (x, v) in sim.positions().iter().zip(sim.velocities()) {
        l_z += m * (x.x * v.y - x.y * v.x) as f64;
        rigid += m * 3.0 * (x.x * x.x + x.y * x.y) as f64;
    }
    eprintln!("angular momentum {l_z:.4} kg m^2/s, rigid rotation {rigid:.4}");
    assert!(l_z > 0.2 * rigid, "angular momentum {l_z} vs rigid {rigid}");
}

fn run_in_pool(threads: usize, steps: usize) -> droplet::Frame {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let s = Scene::from_toml_str(
            "version = 1\n[simulation]\nparticle_spacing = 0.03\n[material]\nsurface_tension = 0.5\n\
             [container]\nangular_velocity = [0.3, 0.0, 0.5]\n\
             [[fluid]]\nshape = \"box\"\nmin = [-0.5, -0.5, -0.5]\nmax = [0.0, 0.2, 0.5]\n",
            "(test)",
        )
        .unwrap();
        let mut sim = s.build().unwrap();
        for _ in 0..steps {
            sim.step().unwrap();
        }
        sim.frame()
    })
}

fn bits(frame: &droplet::Frame) -> Vec<u32> {
    frame
        .positions
        .iter()
        .chain(frame.velocities.iter())
        .flatten()
        .chain(frame.densities.iter())
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn one_and_two_threads_give_bit_identical_results() {
    let a = run_in_pool(1, 60);
    let b = run_in_pool(2, 60);
    let c = run_in_pool(2, 60);
    assert!(bits(&a) == bits(&b), "1 vs 2 threads differ");
    assert!(bits(&b) == bits(&c), "two runs differ");
}

#[test]
fn gravity_follows_the_camera() {
    let s = scene(
        "version = 1\n[gravity]\nmode = \"camera\"\n[[fluid]]\nshape = \"sphere\"\ncenter = [0,0,0]\nradius = 0.06\n",
    );
    let mut sim = s.build().unwrap();
    assert_eq!(
        sim.gravity_mode(),
        GravityMode::FollowCamera { magnitude: 9.81 }
    );
    sim.set_camera_up(Vec3A::new(1.0, 0.0, 0.0));
    assert!((sim.gravity() - Vec3A::new(-9.81, 0.0, 0.0)).length() < 1e-5);
    // A free-falling blob (no walls reached yet) accelerates along -camera_up.
    let c0 = sim.center_of_mass();
    for _ in 0..100 {
        sim.step().unwrap();
    }
    let c1 = sim.center_of_mass();
    let t = sim.time();
    let expected = -0.5 * 9.81 * t * t;
    assert!(
        ((c1[0] - c0[0]) - expected).abs() < 0.05 * expected.abs(),
        "{:?} {expected}",
        c1
    );
    assert!((c1[1] - c0[1]).abs() < 1e-4);
}
