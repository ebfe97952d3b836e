//! Parameters of a simulation: material, numerics, method choices, and the time-step bounds
//! they imply.

use crate::Real;
use crate::kernel::{CubicSpline, DensityKernel, Poly6, Viscosity};
use crate::solver::{AdaptiveTimeStep, IterativeParams, PressureSolver};
use crate::surface::SurfaceTensionMethod;
use crate::surface::zorilla2020::Zorilla2020Params;
use glam::Vec3A;

/// Laplacian used for the viscosity term.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViscosityKernel {
    /// Müller 2003's viscosity kernel, $\nabla^2 W = \frac{45}{\pi h^6}(h - r)$ (default).
    Muller2003,
    /// The seed's choice: the poly6 Laplacian (can be negative near the centre).
    Poly6,
    /// The SPH Laplacian of the velocity with the cubic spline's gradient (Ihmsen et al.
    /// 2014; SPlisHSPlasH's "standard" viscosity), in the force pass's lanes
    /// ([`crate::viscosity`]); at rest density it is SPlisHSPlasH's with $\nu = \mu/\rho_0$.
    Ihmsen2014,
}

/// How gravity is set each step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GravityMode {
    /// A fixed vector (m/s^2).
    Fixed(Vec3A),
    /// No gravity (the blob-to-sphere test).
    Off,
    /// `gravity = -magnitude * camera_up`, where the caller sets the camera's up vector
    /// with [`crate::Simulation::set_camera_up`] before each frame (the seed's `scene_up_vector`).
    FollowCamera {
        /// |g| (m/s^2).
        magnitude: Real,
    },
}

/// Physical and numerical parameters of the seed's method. Units are SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    /// Kernel support radius `h` (m). Default 0.04.
    pub support_radius: Real,
    /// Particle spacing `s` (m), the particle diameter of DFSPH's time step rule.
    /// Default 0.02.
    pub particle_spacing: Real,
    /// Time step (s). Default 5e-4.
    pub time_step: Real,
    /// Mass of every particle (kg). Default: the rest density times the spacing cubed.
    pub particle_mass: Real,
    /// Rest density `rho_0` (kg/m^3). Default 1000.
    pub rest_density: Real,
    /// Stiffness `k` of `P = k (rho - rho_0)` (Pa per kg/m^3 = m^2/s^2); the speed of
    /// sound is `sqrt(k)`. Default 1000.
    pub stiffness: Real,
    /// Dynamic viscosity `mu` (Pa s). Default 0.5.
    pub viscosity: Real,
    /// Laplacian used for viscosity. Default Müller 2003.
    pub viscosity_kernel: ViscosityKernel,
    /// Surface tension coefficient `sigma` (N/m). Default 0 (off).
    pub surface_tension: Real,
    /// Colour-field normal length `|n|` (1/m) above which the surface force is applied.
    /// Default [`default_surface_threshold`].
    pub surface_threshold: Real,
    /// Clamp negative pressures to zero (default true). Müller 2003 keeps the sign; with
    /// a free surface, the density deficit of surface particles then turns into a strong
    /// artificial cohesion (tensile instability) that clumps particles, so we clamp, as
    /// most weakly compressible codes do.
    pub clamp_negative_pressure: bool,
    /// Pressure solver. Default the seed's (Müller 2003).
    pub pressure_solver: PressureSolver,
    /// Speed of sound `c` of the Tait equation (m/s), for [`PressureSolver::Wcsph`].
    pub sound_speed: Real,
    /// Adaptive time step (None: `time_step` is fixed).
    pub adaptive_time_step: Option<AdaptiveTimeStep>,
    /// Tolerances and iteration limits of iterative solvers.
    pub iterative: IterativeParams,
    /// Surface tension method. Default Akinci et al. 2013 (momentum-conserving).
    pub surface_tension_method: SurfaceTensionMethod,
    /// Parameters of [`SurfaceTensionMethod::Zorilla2020`].
    pub zorilla2020: Zorilla2020Params,
    /// Adhesion of [`SurfaceTensionMethod::Akinci2013`] to boundary particles, as a
    /// multiple of its cohesion coefficient. Default 0 (off).
    pub adhesion: Real,
    /// Viscosity `mu_b` (Pa s) of the friction between fluid and boundary particles
    /// (`crate::boundary`); 0 is a free-slip boundary. Default 0.5 (the fluid default).
    pub boundary_viscosity: Real,
    /// Kernel of the density summation (poly6 for the seed's solver and WCSPH, the cubic
    /// spline for DFSPH, whose solves use its gradient).
    pub density_kernel: DensityKernel,
}

impl Default for Params {
    fn default() -> Self {
        let support_radius = 0.04;
        Self {
            support_radius,
            particle_spacing: 0.5 * support_radius,
            time_step: 5e-4,
            particle_mass: 1000.0 * 0.02f32.powi(3),
            rest_density: 1000.0,
            stiffness: 1000.0,
            viscosity: 0.5,
            viscosity_kernel: ViscosityKernel::Muller2003,
            surface_tension: 0.0,
            surface_threshold: default_surface_threshold(support_radius),
            clamp_negative_pressure: true,
            pressure_solver: PressureSolver::Muller2003,
            sound_speed: 20.0,
            adaptive_time_step: None,
            iterative: IterativeParams::default(),
            surface_tension_method: SurfaceTensionMethod::Akinci2013,
            zorilla2020: Zorilla2020Params::default(),
            adhesion: 0.0,
            boundary_viscosity: 0.5,
            density_kernel: DensityKernel::Poly6,
        }
    }
}

impl Params {
    /// Speed of sound of the pressure model (m/s): $\sqrt{k}$ for the seed's equation of
    /// state, `sound_speed` for WCSPH, 0 for the incompressible DFSPH.
    pub fn effective_sound_speed(&self) -> Real {
        match self.pressure_solver {
            PressureSolver::Muller2003 => self.stiffness.sqrt(),
            PressureSolver::Wcsph => self.sound_speed,
            PressureSolver::Dfsph => 0.0,
        }
    }

    /// Largest stable time step for the current maximum speed, with $\lambda$ = 0.4 or the
    /// adaptive step's Courant number: the CFL bound $\Delta t \le \lambda\,h / (c + v_{max})$
    /// (Monaghan's) for the compressible solvers; for DFSPH, which has no speed of sound,
    /// BK17's $\Delta t \le \lambda\,d / v_{max}$ with the particle diameter $d$ = the
    /// spacing, so that no particle moves more than $\lambda$ spacings in a step (infinite
    /// at rest). The second is half the first at $h = 2s$: with $h$ in its place DFSPH's
    /// linear density prediction let particles hitting a wall 25 % into compression
    /// (docs/method.md, "Time step").
    pub fn cfl_time_step(&self, max_speed: Real) -> Real {
        let lambda = self.adaptive_time_step.map_or(0.4, |a| a.cfl_number);
        match self.pressure_solver {
            PressureSolver::Dfsph => lambda * self.particle_spacing / max_speed,
            _ => lambda * self.support_radius / (self.effective_sound_speed() + max_speed),
        }
    }

    /// The adaptive time step, if enabled: the CFL bound ([`Params::cfl_time_step`]) with
    /// the largest speed `v_max`, the force bound $0.25\sqrt{h / a_{max}}$ (Monaghan 1992)
    /// with the largest acceleration `a_max`, and the viscous bound
    /// ([`Params::viscous_time_step`]), clamped to the configured range. The one formula of
    /// every backend.
    pub fn adapted_time_step(&self, v_max: Real, a_max: Real) -> Option<Real> {
        let a = self.adaptive_time_step?;
        let h = self.support_radius;
        let force_bound = if a_max > 0.0 {
            0.25 * (h / a_max).sqrt()
        } else {
            Real::INFINITY
        };
        let bound = self
            .cfl_time_step(v_max)
            .min(force_bound)
            .min(self.viscous_time_step());
        Some(bound.clamp(a.min_time_step, a.max_time_step))
    }

    /// What to tell a user whose step blew up: the CFL bound if the step exceeded it (or
    /// a speed is not finite), else too strong forces if a particle ran more than a support
    /// radius (`runaway`), else bad input. Every backend's blow-up report uses it.
    pub fn blow_up_cause(&self, cfl_exceeded: bool, max_speed: Real, runaway: bool) -> String {
        let dt = self.time_step;
        if cfl_exceeded || !max_speed.is_finite() {
            format!(
                "the time step {dt:.3e} s is above the CFL bound {} = {:.3e} s (speed of sound \
                 c = {:.3} m/s); lower time_step, stiffness or sound_speed",
                self.cfl_rule(),
                self.cfl_time_step(if max_speed.is_finite() {
                    max_speed
                } else {
                    0.0
                }),
                self.effective_sound_speed()
            )
        } else if runaway {
            "forces too strong for the time step (stiffness, surface_tension or a very small \
             particle spacing); lower time_step"
                .to_string()
        } else {
            "non-finite input or parameters".to_string()
        }
    }

    /// Stability bound of the explicit viscosity (infinite without viscosity). Forward
    /// Euler on $\dot v_i = \nu \sum_j V_j (v_j - v_i) \nabla^2 W_{ij}$ is stable while
    /// $\Delta t\,\nu\,\lambda_{max} \le 2$, and Gershgorin bounds $\lambda_{max}$ by
    /// $2 D$ with $D = \sum_j V_j |\nabla^2 W_{ij}|$, in the continuum $\int |\nabla^2 W|\,dV$
    /// ($15/h^2$ for Müller's kernel): $\Delta t \le 1 / (\nu D)$, with
    /// $\nu = \mu / \rho_0$. Measured on the zero-gravity blob (10 Pa s, h = 0.02 m, DFSPH):
    /// quiet at 4 ms ($1.5/(\nu D)$), every particle jittering at 5 ms.
    pub fn viscous_time_step(&self) -> Real {
        let nu = self.viscosity / self.rest_density;
        if nu <= 0.0 || nu.is_nan() {
            return Real::INFINITY;
        }
        let h = self.support_radius;
        let (poly6, visc, spline) = (Poly6::new(h), Viscosity::new(h), CubicSpline::new(h));
        let eps = 0.01 * h * h;
        let n = 256;
        let dr = h / n as Real;
        let d: Real = (0..n)
            .map(|k| {
                let r = (k as Real + 0.5) * dr;
                let lap = match self.viscosity_kernel {
                    ViscosityKernel::Muller2003 => visc.laplacian(r),
                    ViscosityKernel::Poly6 => poly6.laplacian_r2(r * r),
                    // 2 (d + 2) |W'(r)| r / (r^2 + 0.01 h^2): the pair weight of the
                    // velocity difference along the pair's axis.
                    ViscosityKernel::Ihmsen2014 => {
                        let grad = spline.gradient(Vec3A::new(r, 0.0, 0.0), r).x;
                        10.0 * grad.abs() * r / (r * r + eps)
                    }
                };
                lap.abs() * 4.0 * std::f32::consts::PI * r * r * dr
            })
            .sum();
        1.0 / (nu * d)
    }

    /// The CFL bound as a formula, for messages.
    pub fn cfl_rule(&self) -> &'static str {
        match self.pressure_solver {
            PressureSolver::Dfsph => "cfl_number d / v_max (d = particle spacing)",
            _ => "cfl_number h / (c + v_max)",
        }
    }
}

/// Default colour-field threshold: 5 / support_radius... expressed as a fraction of the
/// normal length at a flat free surface, which is about 1.6 / h for poly6 at 2 x spacing.
pub fn default_surface_threshold(support_radius: Real) -> Real {
    0.3 * 1.0 / support_radius
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The offsets of a cubic lattice of spacing `s` within `(0, h)` of a node.
    fn lattice_offsets(s: Real, h: Real) -> impl Iterator<Item = Vec3A> {
        let n = (h / s).ceil() as i32;
        (-n..=n)
            .flat_map(move |a| (-n..=n).flat_map(move |b| (-n..=n).map(move |c| (a, b, c))))
            .map(move |(a, b, c)| Vec3A::new(a as Real, b as Real, c as Real) * s)
            .filter(move |x| x.length() > 0.0 && x.length() < h)
    }

    #[test]
    fn the_cfl_bound_uses_sound_speed_plus_flow_speed() {
        let p = Params {
            support_radius: 0.1,
            stiffness: 100.0,
            ..Params::default()
        };
        assert!((p.cfl_time_step(10.0) - 0.4 * 0.1 / 20.0).abs() < 1e-9);
    }

    #[test]
    fn the_viscous_bound_is_the_gershgorin_bound_of_the_discrete_laplacian() {
        // On a lattice, 1 / (nu sum_j V_j |lap W_ij|) is what the continuum integral gives,
        // to the lattice's accuracy.
        let (s, h) = (0.01f32, 0.02f32);
        let p = Params {
            support_radius: h,
            viscosity: 10.0,
            ..Params::default()
        };
        let visc = Viscosity::new(h);
        let sum: Real = lattice_offsets(s, h)
            .map(|x| s * s * s * visc.laplacian(x.length()))
            .sum();
        let lattice = 1.0 / (0.01 * sum);
        let bound = p.viscous_time_step();
        assert!((bound / lattice - 1.0).abs() < 0.2, "{bound} vs {lattice}");
        // 15 / h^2 for Müller's kernel.
        assert!((bound - h * h / (15.0 * 0.01)).abs() < 1e-3 * bound);
        let inviscid = Params {
            viscosity: 0.0,
            ..p
        };
        assert!(inviscid.viscous_time_step().is_infinite());
    }

    #[test]
    fn the_viscous_bound_of_the_pair_axis_model_is_its_lattice_gershgorin_bound() {
        let (s, h) = (0.01f32, 0.02f32);
        let p = Params {
            support_radius: h,
            viscosity: 10.0,
            viscosity_kernel: ViscosityKernel::Ihmsen2014,
            ..Params::default()
        };
        let spline = CubicSpline::new(h);
        let sum: Real = lattice_offsets(s, h)
            .map(|x| {
                let r = x.length();
                s * s * s * 10.0 * spline.gradient(x, r).length() * r / (r * r + 0.01 * h * h)
            })
            .sum();
        // The continuum integral includes the near field that the lattice has no points in
        // (the weight |W'| / r is largest at r -> 0): it is the more cautious bound, by
        // about a quarter at h = 2 s.
        let lattice = 1.0 / (0.01 * sum);
        let bound = p.viscous_time_step();
        assert!(
            bound <= lattice && bound > 0.7 * lattice,
            "{bound} vs {lattice}"
        );
    }

    #[test]
    fn dfsph_bounds_the_step_by_a_share_of_the_particle_spacing() {
        let p = Params {
            support_radius: 0.1,
            particle_spacing: 0.05,
            pressure_solver: PressureSolver::Dfsph,
            ..Params::default()
        };
        // At the bound a particle at the largest speed moves 0.4 spacings.
        assert!((p.cfl_time_step(2.0) * 2.0 - 0.4 * 0.05).abs() < 1e-9);
        assert!(p.cfl_time_step(0.0).is_infinite());
    }
}
