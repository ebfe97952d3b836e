//! Value checks that serde cannot express (positive where they must be, fluid inside the
//! box, particle and boundary budgets); each error names the key and its line.

use super::{
    FluidBlock, FluidBox, FluidSphere, MAX_SUPPORT_RATIO, SCENE_VERSION, Scene, SceneError,
};
use glam::Vec3A;

impl Scene {
    /// Value checks that serde cannot express.
    pub fn validate(&self) -> Result<(), SceneError> {
        let f = &self.file;
        if f.version != SCENE_VERSION {
            return Err(self.error(
                "version",
                format!(
                    "version {} is not supported; this build reads version {SCENE_VERSION}",
                    f.version
                ),
            ));
        }
        let positive: [(&str, f64); 9] = [
            (
                "simulation.particle_spacing",
                f.simulation.particle_spacing as f64,
            ),
            ("simulation.time_step", f.simulation.time_step as f64),
            ("simulation.duration", f.simulation.duration),
            ("material.rest_density", f.material.rest_density as f64),
            ("material.stiffness", f.material.stiffness as f64),
            ("container.size", f.container.size as f64),
            (
                "output.frames_per_second",
                f.output.frames_per_second as f64,
            ),
            (
                "simulation.support_radius",
                f.simulation.support_radius.unwrap_or(1.0) as f64,
            ),
            (
                "simulation.particle_mass",
                f.simulation.particle_mass.unwrap_or(1.0) as f64,
            ),
        ];
        for (key, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(self.error(
                    key,
                    format!("{value} is not valid: must be a positive, finite number"),
                ));
            }
        }
        let solver_positive: [(&str, f64); 6] = [
            ("solver.cfl_number", f.solver.cfl_number as f64),
            ("solver.min_time_step", f.solver.min_time_step as f64),
            ("solver.max_time_step", f.solver.max_time_step as f64),
            (
                "solver.density_tolerance",
                f.solver.density_tolerance as f64,
            ),
            (
                "solver.divergence_tolerance",
                f.solver.divergence_tolerance as f64,
            ),
            (
                "solver.sound_speed",
                f.solver.sound_speed.unwrap_or(1.0) as f64,
            ),
        ];
        for (key, value) in solver_positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(self.error(
                    key,
                    format!("{value} is not valid: must be a positive, finite number"),
                ));
            }
        }
        if f.solver.min_time_step > f.solver.max_time_step {
            return Err(self.error(
                "solver.min_time_step",
                "must not exceed solver.max_time_step",
            ));
        }
        if f.solver.cfl_number > 1.0 {
            return Err(self.error(
                "solver.cfl_number",
                format!(
                    "{} is not valid: use a Courant number in (0, 1]",
                    f.solver.cfl_number
                ),
            ));
        }
        if f.solver.max_iterations == 0 {
            return Err(self.error("solver.max_iterations", "must be at least 1"));
        }
        let non_negative = [
            ("material.viscosity", f.material.viscosity),
            ("material.surface_tension", f.material.surface_tension),
            ("material.adhesion", f.material.adhesion),
            (
                "material.surface_threshold",
                f.material.surface_threshold.unwrap_or(0.0),
            ),
        ];
        for (key, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(self.error(
                    key,
                    format!("{value} is not valid: must be zero or positive"),
                ));
            }
        }
        if let Err((key, message)) = f.zorilla2020.params() {
            return Err(self.error(key, message));
        }
        let r = f.container.restitution;
        if !(0.0..=1.0).contains(&r) {
            return Err(self.error(
                "container.restitution",
                format!("{r} is not valid: must lie in [0, 1]"),
            ));
        }
        let finite3 = [
            ("container.center", f.container.center),
            ("container.angular_velocity", f.container.angular_velocity),
            ("gravity.vector", f.gravity.vector),
        ];
        for (key, v) in finite3 {
            if v.iter().any(|c| !c.is_finite()) {
                return Err(self.error(key, "all three components must be finite numbers"));
            }
        }
        if f.container.rotation_degrees != 0.0
            && Vec3A::from(f.container.rotation_axis).length() == 0.0
        {
            return Err(self.error(
                "container.rotation_axis",
                "must be a non-zero vector when rotation_degrees is set",
            ));
        }
        let spacing = f.simulation.particle_spacing;
        if self.support_radius() < spacing {
            return Err(self.error(
                "simulation.support_radius",
                format!(
                    "{} m is smaller than particle_spacing {spacing} m: particles would have no \
                     neighbours; use 2 to 2.5 x the spacing",
                    self.support_radius()
                ),
            ));
        }
        if self.support_radius() > MAX_SUPPORT_RATIO * spacing {
            return Err(self.error(
                "simulation.support_radius",
                format!(
                    "{} m is more than {MAX_SUPPORT_RATIO} x particle_spacing {spacing} m: every \
                     particle would have thousands of neighbours; use 2 to 2.5 x the spacing",
                    self.support_radius()
                ),
            ));
        }
        if f.fluid.is_empty() {
            return Err(self.error("fluid", "at least one [[fluid]] block is needed"));
        }
        let container = self.container();
        let solids = self.solids()?;
        let b = &f.boundary;
        for (key, value) in [
            ("boundary.spacing", b.spacing),
            ("boundary.viscosity", b.viscosity),
        ] {
            if let Some(v) = value {
                let ok = v.is_finite()
                    && if key == "boundary.spacing" {
                        v > 0.0
                    } else {
                        v >= 0.0
                    };
                if !ok {
                    return Err(self.error(
                        key,
                        format!(
                            "{v} is not valid: must be a finite number, {}",
                            if key == "boundary.spacing" {
                                "> 0 (m)"
                            } else {
                                ">= 0 (Pa s)"
                            }
                        ),
                    ));
                }
            }
        }
        self.check_boundary_budget(&solids)?;
        let mut total: f64 = 0.0;
        for (b, block) in f.fluid.iter().enumerate() {
            let key = |k: &str| format!("fluid[{b}].{k}");
            let (lo, hi, volume) = match block {
                FluidBlock::Box(FluidBox {
                    min: lo, max: hi, ..
                }) => {
                    let (lo, hi) = (*lo, *hi);
                    if (0..3).any(|k| hi[k] <= lo[k] || hi[k].is_nan() || lo[k].is_nan()) {
                        return Err(self.error(
                            &key("max"),
                            format!("{hi:?} must be greater than min {lo:?} in every component"),
                        ));
                    }
                    (Vec3A::from(lo), Vec3A::from(hi), block.volume())
                }
                FluidBlock::Sphere(FluidSphere {
                    center: c, radius, ..
                }) => {
                    let (c, radius) = (*c, *radius);
                    if !(radius.is_finite() && radius > 0.0) {
                        return Err(self.error(
                            &key("radius"),
                            format!("{radius} is not valid: must be positive"),
                        ));
                    }
                    let c = Vec3A::from(c);
                    (c - radius, c + radius, block.volume())
                }
            };
            if !lo.is_finite() || !hi.is_finite() {
                return Err(self.error(&key("shape"), "coordinates must be finite"));
            }
            // Corners of the block's bounding box (for spheres, a conservative test).
            for corner in 0..8 {
                let p = Vec3A::new(
                    if corner & 1 == 0 { lo.x } else { hi.x },
                    if corner & 2 == 0 { lo.y } else { hi.y },
                    if corner & 4 == 0 { lo.z } else { hi.z },
                );
                if matches!(block, FluidBlock::Box(_)) && !container.contains(p) {
                    return Err(self.error(
                        &key("max"),
                        format!(
                            "the block reaches {p}, outside the container (centre {:?}, edge {} m); \
                             keep fluid inside the box",
                            f.container.center, f.container.size
                        ),
                    ));
                }
            }
            if matches!(block, FluidBlock::Sphere(_)) {
                let c = 0.5 * (lo + hi);
                let radius = 0.5 * (hi.x - lo.x);
                let y = container.orientation.inverse() * (c - container.center);
                if y.abs().max_element() + radius > container.half_size * (1.0 + 1e-5) {
                    return Err(self.error(
                        &key("radius"),
                        "the sphere reaches outside the container; keep fluid inside the box",
                    ));
                }
            }
            let count = volume / (spacing as f64).powi(3);
            if count < 1.0 {
                return Err(self.error(
                    &key("shape"),
                    format!("the block holds no particle at particle_spacing {spacing} m"),
                ));
            }
            total += count;
        }
        if total > f.simulation.max_particles as f64 {
            return Err(self.error(
                "simulation.particle_spacing",
                format!(
                    "{spacing} m gives about {total:.3e} particles, more than max_particles = {}; \
                     use a larger spacing or raise simulation.max_particles",
                    f.simulation.max_particles
                ),
            ));
        }
        Ok(())
    }

    /// Refuses boundary samplings (particle walls, obstacles) that would need more
    /// boundary particles than `simulation.max_particles`, before any is allocated.
    fn check_boundary_budget(&self, solids: &[crate::boundary::Solid]) -> Result<(), SceneError> {
        let f = &self.file;
        let spacing = f.boundary.spacing.unwrap_or(f.simulation.particle_spacing);
        let limit = f.simulation.max_particles as f64;
        let mut parts: Vec<(String, f64)> = Vec::new();
        if f.boundary.walls == crate::boundary::WallModel::Particles || !solids.is_empty() {
            if f.boundary.walls == crate::boundary::WallModel::Particles {
                let layers = crate::boundary::wall_layers(self.support_radius(), spacing) as f64;
                let n = (f.container.size / spacing) as f64 + 2.0 * layers + 2.0;
                parts.push(("boundary.walls".into(), 6.0 * n * n * layers));
            }
            for (k, s) in solids.iter().enumerate() {
                parts.push((format!("obstacle[{k}]"), s.sample_count_bound(spacing)));
            }
        }
        let total: f64 = parts.iter().map(|p| p.1).sum();
        if total > limit {
            let (key, largest) = parts
                .iter()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .expect("a total above the limit has parts");
            return Err(self.error(
                key,
                format!(
                    "the boundary would need about {total:.3e} boundary particles at spacing \
                     {spacing} m ({largest:.3e} for this one), more than max_particles = {}; \
                     use a larger boundary.spacing, a smaller solid, or raise \
                     simulation.max_particles",
                    f.simulation.max_particles
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::err;

    #[test]
    fn non_positive_values_are_rejected() {
        let e = err(
            "version = 1\n[simulation]\ntime_step = -0.001\n[[fluid]]\nshape = \"box\"\nmin = [0,0,0]\nmax = [0.1,0.1,0.1]\n",
        );
        assert_eq!(e.key, "simulation.time_step");
        assert_eq!(e.line, 3);
        assert!(e.message.contains("positive"));
    }

    #[test]
    fn fluid_outside_the_box_is_rejected() {
        let e = err(
            "version = 1\n[container]\nsize = 0.5\n[[fluid]]\nshape = \"box\"\nmin = [0,0,0]\nmax = [0.4,0.1,0.1]\n",
        );
        assert_eq!(e.key, "fluid[0].max");
        assert_eq!(e.line, 7);
        assert!(e.message.contains("outside"));
    }

    #[test]
    fn absurd_particle_counts_are_rejected() {
        let e = err(
            "version = 1\n[simulation]\nparticle_spacing = 0.0001\n[[fluid]]\nshape = \"box\"\nmin = [-0.4,-0.4,-0.4]\nmax = [0.4,0.4,0.4]\n",
        );
        assert_eq!(e.key, "simulation.particle_spacing");
        assert_eq!(e.line, 3);
        assert!(e.message.contains("max_particles"));
    }

    #[test]
    fn unsupported_versions_and_missing_fluid_are_rejected() {
        assert_eq!(
            err("version = 7\n[[fluid]]\nshape = \"box\"\nmin = [0,0,0]\nmax = [0.1,0.1,0.1]\n")
                .key,
            "version"
        );
        let e = err("version = 1\n");
        assert!(e.message.contains("fluid"), "{e}");
    }
}
