//! Scene editing for the `spacing` control: the current scene at a new particle spacing,
//! with the support radius and particle mass (where the scene sets them) scaled along,
//! refused above the viewer's particle limit or when the library's scene checks fail.

use droplet::Scene;

/// Largest particle count the viewer builds (a spacing change beyond it is refused).
pub const MAX_VIEW_PARTICLES: usize = 2_000_000;

/// `scene` at particle spacing `spacing` (m), validated.
pub(crate) fn respaced(scene: &Scene, spacing: f32) -> Result<Scene, String> {
    let s = spacing;
    if !(s.is_finite() && s > 0.0) {
        return Err(format!(
            "particle_spacing = {s} is not valid: must be a positive number (m)"
        ));
    }
    let mut scene = scene.clone();
    let f = &mut scene.file.simulation;
    let old = f.particle_spacing;
    f.particle_spacing = s;
    if let Some(h) = f.support_radius.as_mut() {
        *h *= s / old;
    }
    if let Some(m) = f.particle_mass.as_mut() {
        *m *= (s / old).powi(3);
    }
    let estimate = estimate_particles(&scene);
    if estimate > MAX_VIEW_PARTICLES as f64 {
        return Err(format!(
            "particle_spacing = {s} m gives about {estimate:.0} particles, more than the \
             viewer's limit of {MAX_VIEW_PARTICLES}"
        ));
    }
    scene.validate().map_err(|e| e.to_string())?;
    Ok(scene)
}

/// Rough particle count of a scene: fluid volume over spacing cubed.
fn estimate_particles(scene: &Scene) -> f64 {
    let s = scene.file.simulation.particle_spacing as f64;
    scene
        .file
        .fluid
        .iter()
        .map(|b| b.volume() / s.powi(3))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Scene {
        Scene::from_toml_str(
            "version = 1\n[simulation]\nparticle_spacing = 0.02\nsupport_radius = 0.05\n\
             particle_mass = 0.008\n[[fluid]]\nshape = \"box\"\nmin = [-0.2, -0.2, -0.2]\n\
             max = [0.2, 0.2, 0.2]\n",
            "cube",
        )
        .unwrap()
    }

    #[test]
    fn the_support_radius_and_mass_scale_with_the_spacing() {
        let s = respaced(&scene(), 0.04).unwrap();
        let f = &s.file.simulation;
        assert_eq!(f.particle_spacing, 0.04);
        assert!((f.support_radius.unwrap() - 0.1).abs() < 1e-6);
        assert!((f.particle_mass.unwrap() - 0.064).abs() < 1e-6);
        // The estimate is the lattice's count, roughly.
        let n = s.sample_particles().0.len() as f64;
        assert!((estimate_particles(&s) / n - 1.0).abs() < 0.1, "{n}");
    }

    #[test]
    fn spacings_that_are_not_positive_or_too_fine_are_refused() {
        for bad in [0.0, -0.01, f32::NAN, f32::INFINITY] {
            let e = respaced(&scene(), bad).unwrap_err();
            assert!(e.contains("must be a positive number"), "{e}");
        }
        // 0.4^3 m^3 at 2 mm: 8 million particles.
        let e = respaced(&scene(), 0.002).unwrap_err();
        assert!(e.contains("viewer's limit of 2000000"), "{e}");
        // The library's checks: a spacing larger than the block holds no particle.
        assert!(respaced(&scene(), 1.0).is_err());
    }
}
