//! The default scene's surface tension (issue #14 item 5): with gravity off its water pulls
//! itself into a sphere. Run in release mode (`cargo test --release`).

use droplet::analysis::asphericity;
use droplet::scene::Scene;

/// `scenes/default.toml` at twice its spacing (1,920 particles, a step of 1 ms, within the
/// seed's CFL bound at h = 0.1 m) with gravity off from the start: the column standing in
/// its corner rounds at the scene's sigma. At the shipped spacing, with gravity switched off
/// after 4 s of settling, it measured 0.024 after 2.5 s (docs/surface-tension.md); here
/// 0.035 at 1.5 s, 0.019 at 3 s and 0.012-0.017 from 3.5 to 5 s.
#[test]
fn the_default_scene_pulls_into_a_sphere_without_gravity() {
    let text = droplet::scene::DEFAULT_SCENE_TOML
        .replace("particle_spacing = 0.025", "particle_spacing = 0.05")
        .replace("time_step = 4e-4", "time_step = 1e-3")
        .replace("mode = \"fixed\"", "mode = \"off\"");
    let scene = Scene::from_toml_str(&text, "(default, coarse, no gravity)").expect("valid");
    assert!(
        scene.params().surface_tension > 0.0,
        "the default scene has surface tension"
    );
    let mut sim = scene.build().expect("builds");
    let start = asphericity(sim.positions(), 512);
    let mut after_3s = Vec::new();
    while sim.time() < 5.0 {
        for _ in 0..50 {
            sim.step().expect("stable");
        }
        if sim.time() >= 3.0 {
            after_3s.push(asphericity(sim.positions(), 512));
        }
    }
    let worst = after_3s.iter().copied().fold(0.0, f64::max);
    eprintln!("asphericity {start:.4} at 0 s, at most {worst:.4} from 3 to 5 s");
    assert!(start > 0.15, "the column starts far from round: {start}");
    // A lattice-sampled ball of 2,000 particles measures about 0.012.
    assert!(
        worst < 0.025,
        "from 3 s on the water is a sphere: at most {worst}"
    );
}
