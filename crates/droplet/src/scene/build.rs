//! A checked scene turned into the engine's objects: the container, the obstacles as
//! solids, gravity, the fluid lattice, the parameters, and the [`Simulation`].

use super::{FluidBlock, GravityModeName, ObstacleBlock, Scene, SceneError};
use crate::Real;
use crate::boundary::Solid;
use crate::boundary::shapes::MeshSolid;
use crate::container::CubeBox;
use crate::setup::{BoundarySetup, Setup};
use crate::simulation::{GravityMode, Params, Simulation, ViscosityKernel};
use glam::{Quat, Vec3A};
use std::path::Path;

impl Scene {
    /// The container as described by the scene.
    pub fn container(&self) -> CubeBox {
        let c = &self.file.container;
        let mut b = CubeBox::new(Vec3A::from(c.center), c.size);
        b.restitution = c.restitution;
        b.angular_velocity = Vec3A::from(c.angular_velocity);
        if c.rotation_degrees != 0.0 {
            b.orientation = Quat::from_axis_angle(
                Vec3A::from(c.rotation_axis).normalize().into(),
                c.rotation_degrees.to_radians(),
            );
        }
        b
    }

    /// The obstacles as solids (box frame); loads meshes. Errors name the obstacle's key.
    pub fn solids(&self) -> Result<Vec<Solid>, SceneError> {
        self.file
            .obstacle
            .iter()
            .enumerate()
            .map(|(n, block)| {
                solid_of(block, &self.base_dir)
                    .map_err(|(key, message)| self.error(&format!("obstacle[{n}].{key}"), message))
            })
            .collect()
    }

    /// The gravity mode as described by the scene (the inverse of [`GravityMode::name`]).
    pub fn gravity_mode(&self) -> GravityMode {
        let g = &self.file.gravity;
        match g.mode {
            GravityModeName::Fixed => GravityMode::Fixed(Vec3A::from(g.vector)),
            GravityModeName::Off => GravityMode::Off,
            GravityModeName::Camera => GravityMode::FollowCamera {
                magnitude: Vec3A::from(g.vector).length(),
            },
        }
    }

    /// Particle positions and velocities of all fluid blocks, on a cubic lattice of
    /// `particle_spacing` whose nodes sit half a spacing inside the block's faces.
    pub fn sample_particles(&self) -> (Vec<Vec3A>, Vec<Vec3A>) {
        let s = self.file.simulation.particle_spacing;
        let mut x = Vec::new();
        let mut v = Vec::new();
        for block in &self.file.fluid {
            let (lo, hi) = match block {
                FluidBlock::Box(b) => (Vec3A::from(b.min), Vec3A::from(b.max)),
                FluidBlock::Sphere(b) => {
                    let c = Vec3A::from(b.center);
                    let r = b.radius;
                    (c - r, c + r)
                }
            };
            let counts = ((hi - lo) / s).floor().max(Vec3A::ONE);
            let start = lo + 0.5 * ((hi - lo) - (counts - 1.0) * s);
            let (nx, ny, nz) = (counts.x as usize, counts.y as usize, counts.z as usize);
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        let p = start + Vec3A::new(i as Real, j as Real, k as Real) * s;
                        let inside = match block {
                            FluidBlock::Box(_) => true,
                            FluidBlock::Sphere(b) => {
                                (p - Vec3A::from(b.center)).length() <= b.radius
                            }
                        };
                        if inside {
                            x.push(p);
                            v.push(Vec3A::from(block.velocity()));
                        }
                    }
                }
            }
        }
        (x, v)
    }

    /// Simulation parameters, with the defaults that depend on other keys filled in.
    pub fn params(&self) -> Params {
        let f = &self.file;
        let h = self.support_radius();
        let spacing = f.simulation.particle_spacing;
        let rho_0 = f.material.rest_density;
        let (density_kernel, viscosity_kernel) = match f.solver.pressure {
            crate::solver::PressureSolver::Dfsph => (
                crate::kernel::DensityKernel::CubicSpline,
                ViscosityKernel::Ihmsen2014,
            ),
            crate::solver::PressureSolver::Muller2003 | crate::solver::PressureSolver::Wcsph => (
                crate::kernel::DensityKernel::Poly6,
                ViscosityKernel::Muller2003,
            ),
        };
        let mass = f
            .simulation
            .particle_mass
            .unwrap_or_else(|| crate::kernel::lattice_mass_for(density_kernel, rho_0, spacing, h));
        Params {
            support_radius: h,
            particle_spacing: spacing,
            time_step: f.simulation.time_step,
            particle_mass: mass,
            rest_density: rho_0,
            stiffness: f.material.stiffness,
            viscosity: f.material.viscosity,
            viscosity_kernel: f.material.viscosity_kernel.unwrap_or(viscosity_kernel),
            surface_tension: f.material.surface_tension,
            surface_threshold: f
                .material
                .surface_threshold
                .unwrap_or(crate::simulation::default_surface_threshold(h)),
            clamp_negative_pressure: f.material.clamp_negative_pressure,
            pressure_solver: f.solver.pressure,
            sound_speed: f.solver.sound_speed.unwrap_or(f.material.stiffness.sqrt()),
            adaptive_time_step: self.adaptive().then_some(crate::solver::AdaptiveTimeStep {
                cfl_number: f.solver.cfl_number,
                min_time_step: f.solver.min_time_step,
                max_time_step: f.solver.max_time_step,
            }),
            iterative: crate::solver::IterativeParams {
                density_tolerance: f.solver.density_tolerance,
                divergence_tolerance: f.solver.divergence_tolerance,
                max_iterations: f.solver.max_iterations,
                ..Default::default()
            },
            surface_tension_method: f.material.surface_tension_method,
            // Validated in `validate`.
            zorilla2020: f.zorilla2020.params().unwrap_or_default(),
            adhesion: f.material.adhesion,
            boundary_viscosity: f.boundary.viscosity.unwrap_or(f.material.viscosity),
            density_kernel,
        }
    }

    /// Whether the time step adapts (explicit key, else on for WCSPH and DFSPH).
    pub fn adaptive(&self) -> bool {
        let s = &self.file.solver;
        s.adaptive_time_step
            .unwrap_or(s.pressure != crate::solver::PressureSolver::Muller2003)
    }

    /// Resolves the scene into the backend-neutral [`Setup`]: samples the fluid blocks
    /// (dropping particles inside obstacles) and describes the boundary particles.
    pub fn resolve(&self) -> Result<Setup, SceneError> {
        let (mut x, mut v) = self.sample_particles();
        let container = self.container();
        let solids = self.solids()?;
        let spacing = self.file.simulation.particle_spacing;
        if !solids.is_empty() {
            // No fluid inside obstacles or closer than half a spacing to their surface.
            let keep: Vec<bool> = x
                .iter()
                .map(|&p| {
                    let y = container.orientation.inverse() * (p - container.center);
                    solids
                        .iter()
                        .all(|s| s.signed_distance(y).0 >= 0.5 * spacing)
                })
                .collect();
            let mut k = keep.iter();
            x.retain(|_| *k.next().unwrap());
            let mut k = keep.iter();
            v.retain(|_| *k.next().unwrap());
            if x.is_empty() {
                return Err(self.error("obstacle", "the obstacles cover all the fluid"));
            }
        }
        if let Some(i) = x.iter().position(|&p| !container.contains(p)) {
            return Err(self.error(
                "fluid",
                format!("particle {i} at {} lies outside the container", x[i]),
            ));
        }
        let params = self.params();
        let mut setup = Setup::new(params, container, self.gravity_mode(), x, v);
        let b = &self.file.boundary;
        if b.walls == crate::boundary::WallModel::Particles || !solids.is_empty() {
            setup = setup.with_boundary(BoundarySetup::new(
                b.walls,
                solids,
                crate::boundary::Sampling {
                    spacing: b.spacing.unwrap_or(spacing),
                    support_radius: params.support_radius,
                    fluid_spacing: spacing,
                    fluid_volume: params.particle_mass / params.rest_density,
                    kernel: params.density_kernel,
                },
            ));
        }
        Ok(setup)
    }

    /// Builds the CPU engine directly (front ends use [`Scene::resolve`] and
    /// [`crate::backend::build`]).
    pub fn build(&self) -> Result<Simulation, SceneError> {
        Simulation::from_setup(self.resolve()?).map_err(|e| self.error("simulation", e.to_string()))
    }

    /// Number of steps between frames for `output.frames_per_second` (at least 1).
    pub fn steps_per_frame(&self) -> u64 {
        let f = &self.file;
        ((1.0 / (f.output.frames_per_second * f.simulation.time_step)).round() as u64).max(1)
    }
}

/// The solid an `[[obstacle]]` block describes (box frame); a mesh is loaded from its path
/// relative to `base_dir`. An error is the key in the block and what is wrong with it.
fn solid_of(block: &ObstacleBlock, base_dir: &Path) -> Result<Solid, (&'static str, String)> {
    let finite3 = |v: [Real; 3]| v.iter().all(|c| c.is_finite());
    let positive = |key: &'static str, v: Real| {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err((key, format!("{v} is not valid: must be positive (m)")))
        }
    };
    let center = |c: [Real; 3]| {
        if finite3(c) {
            Ok(Vec3A::from(c))
        } else {
            Err(("center", format!("{c:?} must be finite (m)")))
        }
    };
    Ok(match block {
        ObstacleBlock::Box(b) => {
            let (lo, hi) = (b.min, b.max);
            if !finite3(lo) || !finite3(hi) || (0..3).any(|k| hi[k] <= lo[k]) {
                return Err((
                    "max",
                    format!("{hi:?} must be finite and greater than min {lo:?} in every component"),
                ));
            }
            let (lo, hi) = (Vec3A::from(lo), Vec3A::from(hi));
            Solid::Box {
                center: 0.5 * (lo + hi),
                half_extents: 0.5 * (hi - lo),
            }
        }
        ObstacleBlock::Sphere(b) => Solid::Sphere {
            center: center(b.center)?,
            radius: positive("radius", b.radius)?,
        },
        ObstacleBlock::Cylinder(b) => {
            let axis = Vec3A::from(b.axis);
            if !axis.is_finite() || axis.length() < 1e-6 {
                return Err((
                    "axis",
                    format!("{axis} must be a finite, non-zero direction"),
                ));
            }
            Solid::Cylinder {
                center: center(b.center)?,
                axis: axis.normalize(),
                radius: positive("radius", b.radius)?,
                half_height: 0.5 * positive("height", b.height)?,
            }
        }
        ObstacleBlock::Mesh(b) => {
            if !(b.scale.is_finite() && b.scale > 0.0) {
                return Err((
                    "scale",
                    format!("{} is not valid: must be positive", b.scale),
                ));
            }
            if !finite3(b.translate) {
                return Err(("translate", format!("{:?} must be finite (m)", b.translate)));
            }
            let mesh = MeshSolid::load(&base_dir.join(&b.path), b.scale, Vec3A::from(b.translate))
                .map_err(|e| ("path", e))?;
            Solid::Mesh(mesh)
        }
    })
}
