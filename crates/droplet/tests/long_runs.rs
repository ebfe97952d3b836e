//! Long runs that lose nothing: water in a box with boundary-particle walls and a sphere
//! obstacle, spinning at 2.5 rad/s about a tilted axis, with each pressure solver. Over
//! the run: the particle count and ids stay the same, every position and velocity stays
//! finite, the obstacle's safety net never acts (`boundary_corrections`, particles pushed
//! back out of the sphere, stays 0), and the box's safety net, the clamp at the first
//! layer of wall particles (`wall_clamps`), acts on fewer than `MAX_CLAMPED` of the
//! particle-steps.
//!
//! Not 0: free-surface and film particles below rest density have no pressure, so a
//! pressure boundary does not push them, and a few slide into the wall layer's hollows
//! (2,000 steps: 63 clamps with muller2003, 2,581 with WCSPH, 1,338 with DFSPH, of about
//! 3e6 particle-steps). With one layer of wall particles and the clamp at the box plane
//! it was 46,877, 439,037 and 514,506 (a fraction of 0.02-0.17): the bottom layer rested
//! in the hollows on the plane. docs/reliability.md has the figures and what was tried.
//!
//! The test command runs `SHORT_STEPS` steps per solver; `DROPLET_LONG_STEPS=100000` (or
//! `scripts/test.sh --long`) runs the long form. A last test checks the blow-up
//! detector: a time step 10x above the CFL bound stops with a report naming the
//! particle, the step and the cause, before any state with NaN exists.

use droplet::Scene;
use std::time::Instant;

/// The largest fraction of particle-steps the box clamp may act on.
const MAX_CLAMPED: f64 = 2e-3;

/// Steps per solver in the test command.
const SHORT_STEPS: u64 = 2_000;

fn steps() -> u64 {
    std::env::var("DROPLET_LONG_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(SHORT_STEPS)
}

/// A 0.4 m box, a quarter full (~700 particles at 0.02 m), a sphere of 0.05 m radius
/// below the water, the box spinning at 2.5 rad/s about (1, 2, 0.5)/|.|.
fn spinning_scene(solver: &str) -> String {
    let omega = glam::Vec3::new(1.0, 2.0, 0.5).normalize() * 2.5;
    let time_step = if solver == "muller2003" {
        "time_step = 2e-4"
    } else {
        "time_step = 5e-4"
    };
    format!(
        r#"
version = 1
[simulation]
particle_spacing = 0.02
{time_step}
[material]
viscosity = 2.0
[solver]
pressure = "{solver}"
[boundary]
walls = "particles"
[container]
size = 0.4
restitution = 0.2
angular_velocity = [{}, {}, {}]
[[obstacle]]
shape = "sphere"
center = [0.08, -0.12, 0.0]
radius = 0.05
[[fluid]]
shape = "box"
min = [-0.18, -0.18, -0.18]
max = [0.18, -0.08, 0.18]
"#,
        omega.x, omega.y, omega.z
    )
}

struct LongRun {
    particles: usize,
    steps: u64,
    simulated: f64,
    wall_clamps: usize,
    boundary_corrections: usize,
    max_density_error: f32,
    max_speed: f32,
}

fn long_run(solver: &str, steps: u64) -> LongRun {
    let scene = Scene::from_toml_str(&spinning_scene(solver), solver).unwrap();
    let mut sim = scene.build().unwrap();
    let n = sim.len();
    let mut ids: Vec<u32> = sim.ids().to_vec();
    ids.sort_unstable();
    let mut r = LongRun {
        particles: n,
        steps,
        simulated: 0.0,
        wall_clamps: 0,
        boundary_corrections: 0,
        max_density_error: 0.0,
        max_speed: 0.0,
    };
    for step in 0..steps {
        let report = sim
            .step()
            .unwrap_or_else(|e| panic!("{solver}: step {step}: {e}"));
        r.wall_clamps += report.wall_clamps;
        r.boundary_corrections += report.boundary_corrections;
        r.max_density_error = r.max_density_error.max(report.max_density_error);
        r.max_speed = r.max_speed.max(report.max_speed);
    }
    r.simulated = sim.time();
    assert_eq!(sim.len(), n, "{solver}: particles lost");
    let mut after: Vec<u32> = sim.ids().to_vec();
    after.sort_unstable();
    assert_eq!(after, ids, "{solver}: the set of particle ids changed");
    assert!(
        sim.positions().iter().all(|x| x.is_finite())
            && sim.velocities().iter().all(|v| v.is_finite()),
        "{solver}: non-finite state"
    );
    r
}

fn check(solver: &str) {
    let started = Instant::now();
    let r = long_run(solver, steps());
    eprintln!(
        "{solver}: {} particles, {} steps ({:.2} s simulated) in a box spinning at 2.5 rad/s: \
         0 lost, {} wall clamps, {} obstacle corrections, max compression {:.1} %, max speed \
         {:.2} m/s ({:.1} s wall)",
        r.particles,
        r.steps,
        r.simulated,
        r.wall_clamps,
        r.boundary_corrections,
        100.0 * r.max_density_error,
        r.max_speed,
        started.elapsed().as_secs_f64()
    );
    assert_eq!(
        r.boundary_corrections, 0,
        "{solver}: particles got into the sphere"
    );
    let clamped = r.wall_clamps as f64 / (r.particles as f64 * r.steps as f64);
    assert!(
        clamped < MAX_CLAMPED,
        "{solver}: the box clamp acted on {clamped:.2e} of the particle-steps"
    );
    assert!(
        r.max_speed < 10.0,
        "{solver}: max speed {} m/s in a 2.5 rad/s box",
        r.max_speed
    );
}

#[test]
fn a_spinning_box_loses_nothing_seed_solver() {
    check("muller2003");
}

#[test]
fn a_spinning_box_loses_nothing_wcsph() {
    check("wcsph");
}

#[test]
fn a_spinning_box_loses_nothing_dfsph() {
    check("dfsph");
}

/// A time step 10x above the CFL bound: the detector stops the run with a report, and
/// every state before it is finite (no NaN frame could have been written).
#[test]
fn a_time_step_ten_times_the_cfl_bound_is_reported_not_written_as_nan() {
    for solver in ["muller2003", "wcsph"] {
        let base = Scene::from_toml_str(&spinning_scene(solver), solver).unwrap();
        let params = base.params();
        // The bound at rest, 0.4 h / c: ten times it, with the adaptive step off.
        let dt = 10.0 * params.cfl_time_step(0.0);
        let text = spinning_scene(solver)
            .replace("time_step = 2e-4", &format!("time_step = {dt}"))
            .replace("time_step = 5e-4", &format!("time_step = {dt}"))
            .replace(
                &format!("pressure = \"{solver}\""),
                &format!("pressure = \"{solver}\"\nadaptive_time_step = false"),
            );
        let mut sim = Scene::from_toml_str(&text, solver)
            .unwrap()
            .build()
            .unwrap();
        let blow_up = (0..2000)
            .find_map(|_| {
                let result = sim.step();
                if result.is_ok() {
                    assert!(
                        sim.positions().iter().all(|x| x.is_finite()),
                        "{solver}: NaN in a state the detector let through"
                    );
                }
                result.err()
            })
            .unwrap_or_else(|| panic!("{solver}: dt = {dt} s ran 2000 steps without a report"));
        eprintln!("{solver} at dt = {dt:.2e} s: {blow_up}");
        assert!(blow_up.step >= 1 && (blow_up.particle as usize) < sim.len());
        assert!(blow_up.cause.contains("CFL"), "{solver}: {blow_up}");
    }
}
