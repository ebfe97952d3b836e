//! The second viscosity model: the SPH Laplacian of the velocity with a kernel gradient,
//! in the form of Ihmsen et al. 2014 ("SPH Fluids in Computer Graphics", Eurographics
//! STAR, their approximation of $\nu\nabla^2 v$) that SPlisHSPlasH calls "standard":
//!
//! $a_i = 2(d+2)\,\frac{\mu}{\rho_i} \sum_j \frac{m_j}{\rho_j}
//!        \frac{v_{ij} \cdot x_{ij}}{|x_{ij}|^2 + 0.01 h^2} \nabla W_{ij}$
//!
//! with $d = 3$, $v_{ij} = v_i - v_j$, $x_{ij} = x_i - x_j$ and the cubic spline's gradient.
//! Droplet takes the dynamic viscosity $\mu$ (Pa s); at rest density this is
//! SPlisHSPlasH's formula with $\nu = \mu / \rho_0$. The weight
//! $m_j / (\rho_i \rho_j)$ is symmetric, so $m_i a_i$ is equal and opposite for each pair:
//! the model conserves linear momentum exactly (SPlisHSPlasH's $\nu\,m_j/\rho_j$ does not
//! where densities differ). Unlike the force pass's Müller 2003 kernel Laplacian, which
//! damps every velocity difference alike, this one acts on the velocity difference along
//! the pair's axis (the finite-difference second derivative), the form most graphics codes
//! and SPlisHSPlasH's scenes use; the same $\mu$ damps differently in the two models
//! (docs/method.md, "Viscosity").
//!
//! Boundary particles (Akinci et al. 2012) add the same term with $\Psi_k = \rho_0 V_k$ in
//! place of $m_j$, the boundary viscosity $\mu_b$ and the wall's velocity (no slip towards
//! the wall for $\mu_b > 0$).
//!
//! The engine sums it in the force pass's SIMD lanes (`simulation/forces.rs`, where each
//! pair's distance is already at hand). [`add_ihmsen2014`] here is the same formula,
//! scalar and pair by pair: the tests' reference for the lanes.

use crate::Real;
#[cfg(test)]
use crate::{boundary::BoundaryParticles, kernel::CubicSpline, neighbours::NeighbourLists};
#[cfg(test)]
use glam::Vec3A;

/// $2(d + 2)$ for three dimensions.
pub const FACTOR: Real = 10.0;

/// The denominator's regularisation $0.01 h^2$, as a fraction of $h^2$.
pub const EPSILON: Real = 0.01;

/// What the scalar reference reads (slot order).
#[cfg(test)]
pub struct ViscosityInput<'a> {
    /// Positions (m).
    pub x: &'a [Vec3A],
    /// Velocities (m/s).
    pub v: &'a [Vec3A],
    /// Densities (kg/m^3).
    pub density: &'a [Real],
    /// The density pass's neighbour lists.
    pub neighbours: NeighbourLists<'a>,
    /// Particle mass (kg).
    pub mass: Real,
    /// Kernel support radius (m).
    pub support_radius: Real,
    /// Dynamic viscosity of the fluid (Pa s).
    pub viscosity: Real,
    /// Dynamic viscosity between fluid and boundary particles (Pa s).
    pub boundary_viscosity: Real,
    /// Rest density (kg/m^3), for the boundary particles' $\Psi_k = \rho_0 V_k$.
    pub rest_density: Real,
    /// Boundary particles, if any.
    pub boundary: Option<&'a BoundaryParticles>,
}

/// Adds the viscous acceleration of every particle to `accel` (m/s^2), pair by pair.
#[cfg(test)]
pub fn add_ihmsen2014(input: &ViscosityInput, accel: &mut [Vec3A]) {
    let kernel = CubicSpline::new(input.support_radius);
    let eps = EPSILON * input.support_radius * input.support_radius;
    for (i, a) in accel.iter_mut().enumerate() {
        *a += acceleration(input, &kernel, eps, i);
    }
}

/// The viscous acceleration of particle `i` (see the module docs).
#[cfg(test)]
fn acceleration(input: &ViscosityInput, kernel: &CubicSpline, eps: Real, i: usize) -> Vec3A {
    let (x_i, v_i, rho_i) = (input.x[i], input.v[i], input.density[i]);
    let pair = |x_j: Vec3A, v_j: Vec3A| {
        let x_ij = x_i - x_j;
        let r2 = x_ij.length_squared();
        kernel.gradient(x_ij, r2.sqrt()) * ((v_i - v_j).dot(x_ij) / (r2 + eps))
    };
    let mut fluid = Vec3A::ZERO;
    for &j in input.neighbours.of(i) {
        let j = j as usize;
        fluid += pair(input.x[j], input.v[j]) / input.density[j];
    }
    let mut a = fluid * (FACTOR * input.viscosity * input.mass / rho_i);
    if let (Some(b), true) = (input.boundary, input.boundary_viscosity > 0.0) {
        let (xb, vb, volume) = (b.positions(), b.velocities(), b.volumes());
        let mut wall = Vec3A::ZERO;
        for &k in input.neighbours.boundary_of(i) {
            let k = k as usize;
            wall += pair(xb[k], vb[k]) * volume[k];
        }
        // Psi_k / (rho_i rho_0) = V_k / rho_i.
        a += wall * (FACTOR * input.boundary_viscosity / rho_i);
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::container::CubeBox;
    use crate::params::{GravityMode, Params};
    use crate::simulation::Simulation;
    use crate::test_support::{lattice, lcg};

    /// A simulation of `x` with velocities `v(x)`, sorted and with densities and lists.
    fn prepared(x: Vec<Vec3A>, mut v: impl FnMut(Vec3A) -> Vec3A, params: Params) -> Simulation {
        let velocities = x.iter().map(|&p| v(p)).collect();
        let mut sim = Simulation::new(
            params,
            CubeBox::new(Vec3A::ZERO, 4.0),
            GravityMode::Off,
            x,
            velocities,
        )
        .unwrap();
        sim.sort_particles();
        sim.compute_densities();
        sim
    }

    /// The engine's viscous accelerations (the force pass's lanes) with this model and
    /// viscosity `mu`: no pressure sums (DFSPH's force pass), no gravity, no surface tension.
    fn accelerations(sim: &mut Simulation, mu: Real) -> Vec<Vec3A> {
        sim.params.viscosity = mu;
        sim.params.boundary_viscosity = 0.0;
        sim.params.viscosity_kernel = crate::params::ViscosityKernel::Ihmsen2014;
        sim.params.pressure_solver = crate::solver::PressureSolver::Dfsph;
        sim.params.surface_tension = 0.0;
        sim.compute_surface_forces();
        sim.compute_accelerations();
        sim.accelerations().to_vec()
    }

    #[test]
    fn the_pair_forces_cancel_in_an_irregular_cloud() {
        // Random positions (densities far from rest and unequal) and random velocities:
        // the total viscous force is zero to round-off, not just small.
        let mut rand = lcg(7);
        let x: Vec<Vec3A> = (0..1500)
            .map(|_| Vec3A::new(rand(), rand(), rand()) * 0.3)
            .collect();
        let mut rand_v = lcg(11);
        let params = Params::default();
        let mut sim = prepared(
            x,
            |_| Vec3A::new(rand_v(), rand_v(), rand_v()) - 0.5,
            params,
        );
        let a = accelerations(&mut sim, 10.0);
        let m = params.particle_mass as f64;
        let total = a.iter().fold([0.0f64; 3], |s, a| {
            [
                s[0] + m * a.x as f64,
                s[1] + m * a.y as f64,
                s[2] + m * a.z as f64,
            ]
        });
        let scale: f64 = a.iter().map(|a| m * a.length() as f64).sum();
        let net = (total[0].powi(2) + total[1].powi(2) + total[2].powi(2)).sqrt();
        assert!(scale > 0.0);
        assert!(net < 1e-5 * scale, "net {net:e} of {scale:e}");
    }

    #[test]
    fn it_approximates_the_laplacian_of_linear_and_quadratic_flows() {
        // Inside a lattice: a shear flow v = (y, 0, 0) has no Laplacian, and v = (y^2, 0, 0)
        // has nabla^2 v = (2, 0, 0), so a = mu / rho (2, 0, 0). The discrete operator
        // converges as the support grows: at h = 4 s it is within 6 % (continuum-level
        // accuracy); at the default h = 2 s it gives about 70 % of it (docs/method.md).
        let s = 0.02;
        for (ratio, side) in [(4.0, 20), (2.0, 14)] {
            let h = ratio * s;
            let params = Params {
                support_radius: h,
                particle_spacing: s,
                ..Params::default()
            };
            let x: Vec<Vec3A> = lattice([side, side, side], s)
                .into_iter()
                .map(|p| p - Vec3A::splat(0.5 * (side - 1) as Real * s))
                .collect();
            let mu = 1.0;
            for quadratic in [false, true] {
                let mut sim = prepared(
                    x.clone(),
                    |p| Vec3A::new(if quadratic { p.y * p.y } else { p.y }, 0.0, 0.0),
                    params,
                );
                let a = accelerations(&mut sim, mu);
                let (mut sum, mut count) = (Vec3A::ZERO, 0);
                for (slot, p) in sim.positions().iter().enumerate() {
                    if p.abs().max_element() < 1.6 * s {
                        // mu / rho_i with the particle's own density: this isolates the
                        // discrete Laplacian.
                        sum += a[slot] * (sim.densities()[slot] / mu);
                        count += 1;
                    }
                }
                let mean = sum / count as Real;
                println!("h = {ratio} s, quadratic {quadratic}: {mean}");
                let expected = if quadratic { 2.0 } else { 0.0 };
                assert!(mean.y.abs() < 1e-3 && mean.z.abs() < 1e-3, "{mean}");
                if !quadratic {
                    assert!(mean.x.abs() < 1e-3, "shear flow: {mean}");
                } else if ratio == 4.0 {
                    assert!(
                        (mean.x - expected).abs() < 0.06 * expected,
                        "h = 4 s: {mean}"
                    );
                } else {
                    // Converging from below: coarser supports give less.
                    assert!(
                        mean.x > 0.5 * expected && mean.x < expected,
                        "h = 2 s: {mean}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_force_pass_lanes_match_the_pair_by_pair_formula() {
        // A jittered lattice with a shear flow: the engine's SIMD sums against the scalar
        // formula of the module docs, per particle, to f32 round-off of the terms' scale.
        let mut rand = lcg(3);
        let x: Vec<Vec3A> = lattice([8, 8, 8], 0.02)
            .into_iter()
            .map(|p| p + 0.004 * Vec3A::new(rand(), rand(), rand()))
            .collect();
        let shear = |p: Vec3A| Vec3A::new(p.y * p.y, 0.0, p.x);
        let mut sim = prepared(x, shear, Params::default());
        let mu = 5.0;
        let lanes = accelerations(&mut sim, mu);
        let input = ViscosityInput {
            x: sim.positions(),
            v: sim.velocities(),
            density: sim.densities(),
            neighbours: sim.neighbour_lists(),
            mass: sim.params.particle_mass,
            support_radius: sim.params.support_radius,
            viscosity: mu,
            boundary_viscosity: 0.0,
            rest_density: sim.params.rest_density,
            boundary: None,
        };
        let mut reference = vec![Vec3A::ZERO; sim.len()];
        add_ihmsen2014(&input, &mut reference);
        let scale = reference.iter().map(|a| a.length()).fold(0.0, Real::max);
        assert!(scale > 1e-3, "a flow with a Laplacian: {scale}");
        for (slot, (a, b)) in lanes.iter().zip(&reference).enumerate() {
            assert!((*a - *b).length() < 1e-5 * scale, "slot {slot}: {a} vs {b}");
        }
    }
}
