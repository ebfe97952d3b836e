//! Surface tension that conserves momentum (issue #14): a free blob in zero gravity,
//! touching no wall, must keep its total momentum and its centre of mass. Run in release
//! mode (`cargo test --release`).

use droplet::analysis::asphericity;
use droplet::scene::Scene;

/// A cube of 8^3 particles (spacing 0.02 m, h = 0.04 m) in the middle of a 0.6 m box, zero
/// gravity, the blob scene's material (stiffness 100, 10 Pa s), sigma = 1 N/m.
fn blob(solver: &str, method: &str) -> droplet::Simulation {
    let text = format!(
        "version = 1\n[simulation]\nparticle_spacing = 0.02\ntime_step = 5e-4\n\
         [material]\nstiffness = 100.0\nviscosity = 10.0\nsurface_tension = 1.0\n\
         surface_tension_method = \"{method}\"\n[solver]\npressure = \"{solver}\"\n\
         [container]\nsize = 0.6\n[gravity]\nmode = \"off\"\n\
         [[fluid]]\nshape = \"box\"\nmin = [-0.08, -0.08, -0.08]\nmax = [0.08, 0.08, 0.08]\n"
    );
    Scene::from_toml_str(&text, "(blob)")
        .expect("test scene is valid")
        .build()
        .expect("blob builds")
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

/// Runs 10 s and returns (largest centre-of-mass drift (m), largest |momentum| / mass
/// (m/s), final asphericity).
fn drift_over_ten_seconds(solver: &str, method: &str) -> (f64, f64, f64) {
    let mut sim = blob(solver, method);
    let total_mass = sim.params.particle_mass as f64 * sim.len() as f64;
    let c0 = sim.center_of_mass();
    let (mut drift, mut momentum) = (0.0f64, 0.0f64);
    while sim.time() < 10.0 {
        sim.step()
            .unwrap_or_else(|e| panic!("{solver}/{method}: {e}"));
        drift = drift.max(distance(sim.center_of_mass(), c0));
        momentum = momentum.max(distance(sim.momentum(), [0.0; 3]) / total_mass);
    }
    let a = asphericity(sim.positions(), 512);
    eprintln!(
        "{solver}/{method}: {} steps, centre of mass drift {drift:.3e} m, |P|/M {momentum:.3e} m/s, \
         asphericity {a:.4}",
        sim.step_count()
    );
    (drift, momentum, a)
}

/// Issue #14: below 0.1 mm over 10 s for every momentum-conserving method with every
/// pressure solver. With `round_by`, the forces must also have done their job: the cube
/// (0.10) became round. (The colour field, conserving or not, does not stay round with
/// WCSPH: docs/surface-tension.md.)
fn keeps_a_free_blob_in_place(method: &str, round_by: Option<f64>) {
    for solver in ["muller2003", "wcsph", "dfsph"] {
        let (drift, momentum, a) = drift_over_ten_seconds(solver, method);
        // A speed of 1e-5 m/s would carry it 0.1 mm in 10 s.
        assert!(
            drift < 1e-4,
            "{solver}/{method}: centre of mass moved {drift:.3e} m"
        );
        assert!(
            momentum < 1e-6,
            "{solver}/{method}: momentum per mass {momentum:.3e} m/s"
        );
        if let Some(bound) = round_by {
            assert!(
                a < bound,
                "{solver}/{method}: asphericity {a:.4} after 10 s"
            );
        }
    }
}

#[test]
fn akinci2013_keeps_a_free_blob_in_place_with_every_pressure_solver() {
    keeps_a_free_blob_in_place("akinci2013", Some(0.03));
}

#[test]
fn the_conserving_colour_field_keeps_a_free_blob_in_place_with_every_pressure_solver() {
    keeps_a_free_blob_in_place("color_field_conserving", None);
}

#[test]
fn the_conserving_classified_method_keeps_a_free_blob_in_place_with_every_pressure_solver() {
    keeps_a_free_blob_in_place("zorilla2020_conserving", None);
}
