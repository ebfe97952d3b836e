//! Boundary particles (Akinci et al. 2012): water poured onto obstacles stays out of them,
//! also in a turning box, with every pressure solver.

use droplet::{Scene, Simulation};

/// Water falls from above onto a sphere, a box and a cylinder standing in a box whose
/// walls are boundary particles.
fn pour_scene(solver: &str, angular_velocity: f32) -> String {
    format!(
        r#"
version = 1
name = "pour onto obstacles"
[simulation]
particle_spacing = 0.02
time_step = 5e-4
[material]
viscosity = 2.0
[solver]
pressure = "{solver}"
[boundary]
walls = "particles"
[container]
size = 0.6
angular_velocity = [0.0, 0.0, {angular_velocity}]
[[obstacle]]
shape = "sphere"
center = [-0.1, -0.2, 0.0]
radius = 0.08
[[obstacle]]
shape = "box"
min = [0.05, -0.3, -0.1]
max = [0.2, -0.1, 0.1]
[[obstacle]]
shape = "cylinder"
center = [0.0, -0.25, 0.0]
radius = 0.03
height = 0.1
axis = [0.0, 0.0, 1.0]
[[fluid]]
shape = "box"
min = [-0.2, 0.0, -0.12]
max = [0.2, 0.2, 0.12]
"#
    )
}

struct PourResult {
    /// Safety-net corrections summed over all steps (particles that got into a solid).
    corrections: usize,
    /// Box clamps summed over all steps (particles that went through the wall particles).
    wall_clamps: usize,
    /// Particles inside a solid after any step.
    inside: usize,
    /// Most fluid particles that were near (within a support radius of) an obstacle.
    near: usize,
    outside_box: usize,
    particles: usize,
}

fn pour(solver: &str, angular_velocity: f32, duration: f64) -> PourResult {
    let scene = Scene::from_toml_str(&pour_scene(solver, angular_velocity), "pour.toml").unwrap();
    let mut sim: Simulation = scene.build().unwrap();
    let h = sim.params.support_radius;
    let mut r = PourResult {
        corrections: 0,
        wall_clamps: 0,
        inside: 0,
        near: 0,
        outside_box: 0,
        particles: sim.len(),
    };
    while sim.time() < duration {
        let report = sim.step().unwrap();
        r.corrections += report.boundary_corrections;
        r.wall_clamps += report.wall_clamps;
        let b = sim.boundary().unwrap();
        let c = sim.container;
        let mut near = 0;
        for &x in sim.positions() {
            let y = c.orientation.inverse() * (x - c.center);
            let d = b
                .solids()
                .iter()
                .map(|s| s.signed_distance(y).0)
                .fold(f32::INFINITY, f32::min);
            r.inside += (d < 0.0) as usize;
            near += (d < h) as usize;
        }
        r.near = r.near.max(near);
        r.outside_box += sim.particles_outside();
    }
    r
}

fn check(solver: &str, angular_velocity: f32, duration: f64) {
    let r = pour(solver, angular_velocity, duration);
    eprintln!(
        "{solver}, omega {angular_velocity}: {} particles, {} near the obstacles at most, \
         {} safety-net corrections, {} wall clamps, {} inside, {} outside the box",
        r.particles, r.near, r.corrections, r.wall_clamps, r.inside, r.outside_box
    );
    // The water reached the obstacles: a good part of it was within a support radius.
    assert!(
        r.near > r.particles / 10,
        "the water never reached the obstacles: {}",
        r.near
    );
    // The boundary particles held: no particle ever got into a solid, so the safety net
    // was never needed. (`inside` and `outside_box` are counted after the safety net and
    // the box clamp have acted, so they are reported, not asserted.)
    assert_eq!(r.corrections, 0, "{solver}: particles got into solids");
}

#[test]
fn water_poured_onto_obstacles_never_enters_them_seed_solver() {
    check("muller2003", 0.0, 1.0);
}

#[test]
fn water_poured_onto_obstacles_never_enters_them_wcsph() {
    check("wcsph", 0.0, 1.0);
}

#[test]
fn water_poured_onto_obstacles_never_enters_them_dfsph() {
    check("dfsph", 0.0, 1.5);
}

#[test]
fn the_shipped_scene_with_a_mesh_ramp_holds() {
    // scenes/pour_onto_obstacles.toml: sphere, cylinder and an OBJ ramp; the mesh path
    // resolves against the scene file's directory. Over the scene's whole duration no
    // particle enters an obstacle or crosses the wall particles: neither safety net acts.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenes/pour_onto_obstacles.toml");
    let scene = Scene::load(&path).unwrap();
    let mut sim = scene.build().unwrap();
    let b = sim.boundary().unwrap();
    assert_eq!(b.solids().len(), 3);
    assert!(matches!(b.solids()[1], droplet::boundary::Solid::Mesh(_)));
    let (mut corrections, mut wall_clamps) = (0, 0);
    let mut on_ramp = 0;
    let duration = scene.file.simulation.duration;
    while sim.time() < duration {
        let report = sim.step().unwrap();
        corrections += report.boundary_corrections;
        wall_clamps += report.wall_clamps;
        let b = sim.boundary().unwrap();
        let ramp = &b.solids()[1];
        let near = sim
            .positions()
            .iter()
            .filter(|&&x| ramp.signed_distance(x).0 < sim.params.support_radius)
            .count();
        on_ramp = on_ramp.max(near);
        assert_eq!(
            sim.positions()
                .iter()
                .filter(|&&x| b.inside_solid(&sim.container, x))
                .count(),
            0
        );
    }
    eprintln!(
        "mesh ramp: {on_ramp} particles near it at most, {corrections} safety-net corrections, \
         {wall_clamps} wall clamps"
    );
    assert!(on_ramp > 50, "the water never reached the ramp");
    assert_eq!(corrections, 0);
    assert_eq!(wall_clamps, 0);
}

#[test]
fn obstacles_turn_with_the_box_and_still_hold() {
    check("muller2003", 2.0, 1.0);
}

#[test]
fn dfsph_with_particle_walls_keeps_a_resting_column_at_its_tolerance() {
    // A column at rest on particle walls: the incompressible solver reaches its
    // tolerance (0.1 % average compression), the column keeps its height (no compression,
    // nothing through the floor) and nothing leaves the box.
    let text = r#"
version = 1
[simulation]
particle_spacing = 0.02
[solver]
pressure = "dfsph"
[boundary]
walls = "particles"
[container]
size = 0.4
[[fluid]]
shape = "box"
min = [-0.2, -0.2, -0.2]
max = [0.2, 0.1, 0.2]
"#;
    let mut sim = Scene::from_toml_str(text, "column.toml")
        .unwrap()
        .build()
        .unwrap();
    let y0 = sim.center_of_mass()[1];
    let (mut worst, mut wall_clamps) = (0.0f32, 0);
    while sim.time() < 1.5 {
        let r = sim.step().unwrap();
        if sim.time() > 0.5 {
            worst = worst.max(r.average_density_error);
        }
        wall_clamps += r.wall_clamps;
    }
    // The wall particles hold the column: the box clamp behind them (at the first layer of
    // wall particles) almost never acts. With one layer of wall particles the bottom layer
    // sank into its hollows and the clamp, then at the box plane, caught ~400 of these
    // 3,072 particles every step (a fraction 0.13); now about one in the whole run (DFSPH
    // keeps this column agitated, ~0.1 m/s, issue #13).
    let fraction = wall_clamps as f64 / (sim.len() as f64 * sim.step_count() as f64);
    assert!(
        fraction < 1e-5,
        "{wall_clamps} wall clamps ({fraction:.2e} of particle-steps)"
    );
    let rms = (sim
        .velocities()
        .iter()
        .map(|v| v.length_squared())
        .sum::<f32>()
        / sim.len() as f32)
        .sqrt();
    let dy = sim.center_of_mass()[1] - y0;
    eprintln!(
        "column on particle walls: worst average compression after 0.5 s {worst:.5}, \
         centre of mass moved {:.2} mm, rms speed {rms:.3} m/s",
        1e3 * dy
    );
    // The solve stops once its predicted average compression is at the tolerance; the
    // next step measures up to 8 % more while the column settles (second-order terms of the
    // position update: 1.08e-3 at 0.5 s, 1.01e-3 at 0.9 s).
    assert!(worst <= 1.1e-3, "average compression {worst}");
    // Nothing through the floor: the bottom layer stays where the wall particles hold it
    // (it settles 0.07 spacings into the hollows of the first wall layer). The centre of
    // mass sinks a few millimetres, not by compression (0.1 %, 0.15 mm here) but because
    // the settled, disordered packing sums the cubic spline to rho_0 at a number density
    // about 1 % above the initial lattice's.
    let bottom = {
        let mut ys: Vec<f32> = sim.positions().iter().map(|p| p.y).collect();
        ys.sort_by(f32::total_cmp);
        let layer = ys.len() / 15;
        ys[..layer].iter().sum::<f32>() / layer as f32
    };
    assert!(
        bottom > -0.19 - 0.1 * 0.02,
        "the bottom layer sank to {bottom} m (started at -0.19 m)"
    );
    assert!(dy > -0.006, "the column's centre of mass sank by {dy} m");
    // Calm: the layer at rest (0.018 m/s r.m.s. at 1.5 s; 0.11 m/s before the solver
    // iterated on the pressure with the cubic spline, issue #13).
    assert!(rms < 0.05, "rms speed {rms} m/s");
}
