//! Divergence-free SPH: J. Bender and D. Koschier, "Divergence-Free Smoothed Particle
//! Hydrodynamics", SCA 2015, and "Divergence-Free SPH for Incompressible and Viscous
//! Fluids", IEEE TVCG 23(3), 2017 ("BK17" below).
//!
//! Per step, after the neighbourhood and densities: the factor $\alpha_i$ (BK17 eq. 11),
//! the divergence solve on the current velocities (BK17 sec. 4.2), the non-pressure
//! accelerations, and the constant-density solve on the predicted velocities (BK17
//! sec. 4.1), which yields the pressure acceleration. Kernel gradients are those of poly6,
//! the density kernel: the density solve predicts the change of the summed density, and
//! with the spiky gradient (as the other solvers' pressure force uses) the prediction was
//! inconsistent: the solve reported 0.08 % while the next step measured 1.7 %.
//!
//! Walls: each plane of the box acts as a half space of fluid at rest density: it adds
//! $\rho_0\Phi(d)$ to the density (in the shared density pass), and $\rho_0 A(d)\,n$ (the
//! continuum limit of $\sum_b \Psi_b \nabla W_{ib}$ of Akinci et al. 2012's boundary
//! particles) to $\alpha$, to the density rate (with the wall's velocity, so the rotating
//! box works) and to the pressure push, with $\kappa_b = \kappa_i$ mirrored. Without it,
//! particles next to a wall lack half their neighbours, the solve never sees them
//! compressed, and the resting column sat at 0.8 % average compression instead of the
//! tolerance.
//!
//! Deviations: only compression is corrected (negative density and divergence errors are
//! clamped to zero, as for free surfaces in BK17 and SPlisHSPlasH). No warm start: a
//! warm start with the previous step's kappa made the resting column blow up at 0.26 s
//! and was removed. Without it, the pressure output (`rho_i` times the applied kappa of
//! the step) is only the step's correction, about a tenth of the hydrostatic pressure in
//! a resting column, although the density error stays at the tolerance.
//!
//! All loops are gathers over the neighbour lists of the density pass, in parallel chunks
//! of fixed size; error averages are summed per chunk and then in chunk order, so the
//! result does not depend on the thread count.

use super::{IterativeParams, SolveReport};
use crate::Real;
use crate::container::BoxFrame;
use crate::kernel::Poly6;
use crate::neighbours::NeighbourLists;
use glam::Vec3A;
use rayon::prelude::*;

/// Fixed chunk size for parallel loops and deterministic sums.
const CHUNK: usize = 1024;

/// Per-particle arrays of the solver, in slot order (recomputed every step, so they need
/// no reordering).
#[derive(Clone, Debug, Default)]
pub struct DfsphScratch {
    /// $\alpha_i$.
    pub alpha: Vec<Real>,
    /// Stiffness parameter of the current iteration.
    pub kappa: Vec<Real>,
    /// Sum of the applied $\kappa_i$ of both solves in this step (for the pressure
    /// output, $p_i = \rho_i \sum \kappa_i$); reset by [`compute_alpha`].
    pub kappa_sum: Vec<Real>,
    /// Predicted velocities.
    pub v_star: Vec<Vec3A>,
    /// Relative error of each particle in the current iteration.
    pub residual: Vec<Real>,
}

impl DfsphScratch {
    fn resize(&mut self, n: usize) {
        self.alpha.resize(n, 0.0);
        self.kappa.resize(n, 0.0);
        self.kappa_sum.resize(n, 0.0);
        self.v_star.resize(n, Vec3A::ZERO);
        self.residual.resize(n, 0.0);
    }

    /// Heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        4 * (self.alpha.capacity()
            + self.kappa.capacity()
            + self.kappa_sum.capacity()
            + self.residual.capacity())
            + 16 * self.v_star.capacity()
    }
}

/// The state the solves read.
pub struct DfsphInput<'a> {
    /// Positions (m), slot order.
    pub x: &'a [Vec3A],
    /// Densities (kg/m^3).
    pub density: &'a [Real],
    /// Neighbour lists.
    pub neighbours: NeighbourLists<'a>,
    /// Particle mass (kg).
    pub mass: Real,
    /// Rest density (kg/m^3).
    pub rest_density: Real,
    /// The density kernel, whose gradient the solves use (so that the predicted density
    /// change is the derivative of the density summation).
    pub poly6: Poly6,
    /// The box walls, treated as half spaces of fluid at rest density (see below) when
    /// `wall_half_spaces` is set.
    pub walls: BoxFrame,
    /// Whether the walls act as half spaces (false when they are boundary particles).
    pub wall_half_spaces: bool,
    /// Boundary particles (Akinci et al. 2012), whose $\Psi_k \nabla W_{ik}$ enter like the
    /// walls' terms; their lists per fluid particle are in `neighbours`.
    pub boundary: Option<&'a crate::boundary::BoundaryParticles>,
}

impl DfsphInput<'_> {
    /// Calls `f(g, w)` for each solid contribution to fluid particle `i` at `x`: each wall
    /// within the support radius (as a half space) with its density gradient
    /// $g = \rho_0 A(d)\,n$ (what a half space of boundary particles would contribute as
    /// $\sum_b \Psi_b \nabla W_{ib}$) and the wall velocity `w`; then each boundary
    /// particle with $g = \Psi_k \nabla W_{ik}$ and its velocity.
    #[inline]
    fn for_each_wall(&self, i: usize, x: Vec3A, mut f: impl FnMut(Vec3A, Vec3A)) {
        let h = self.poly6.support_radius();
        if self.wall_half_spaces {
            self.walls.for_each_near_wall(x, h, |d, n, w| {
                f(n * (self.rest_density * self.poly6.plane_integral(d)), w)
            });
        }
        if let Some(b) = self.boundary {
            let (xb, vb, volume) = (b.positions(), b.velocities(), b.volumes());
            for &k in self.neighbours.boundary_of(i) {
                let k = k as usize;
                let x_ik = x - xb[k];
                let g = self.poly6.gradient(x_ik, x_ik.length_squared());
                f(g * (self.rest_density * volume[k]), vb[k]);
            }
        }
    }
}

/// BK17 eq. (11): $\alpha_i = \rho_i / (|\sum_j m_j \nabla W_{ij}|^2 + \sum_j |m_j \nabla W_{ij}|^2)$,
/// zero where the denominator is tiny (an isolated particle).
pub fn compute_alpha(input: &DfsphInput, scratch: &mut DfsphScratch) {
    scratch.resize(input.x.len());
    scratch.kappa_sum.fill(0.0);
    scratch
        .alpha
        .par_iter_mut()
        .enumerate()
        .with_min_len(CHUNK)
        .for_each(|(i, alpha)| {
            let x_i = input.x[i];
            let mut sum_grad = Vec3A::ZERO;
            let mut sum_sq = 0.0;
            for &j in input.neighbours.of(i) {
                let x_ij = x_i - input.x[j as usize];
                let g = input.poly6.gradient(x_ij, x_ij.length_squared()) * input.mass;
                sum_grad += g;
                sum_sq += g.length_squared();
            }
            input.for_each_wall(i, x_i, |g, _| sum_grad += g);
            let denominator = sum_grad.length_squared() + sum_sq;
            // A particle with (almost) no neighbours would get a huge factor; like
            // SPlisHSPlasH we leave it uncorrected below a small fraction of the value for a
            // full neighbourhood, m^2 |grad W|^2 at r = h/2 times 10.
            let r = 0.5 * input.poly6.support_radius();
            let reference = 10.0
                * (input.mass * input.poly6.gradient(Vec3A::new(r, 0.0, 0.0), r * r).x).powi(2);
            *alpha = if denominator > 1e-3 * reference {
                input.density[i] / denominator
            } else {
                0.0
            };
        });
}

/// Average of `f(i)` over `0..n`, summed in fixed chunks (deterministic).
pub fn deterministic_mean(n: usize, f: impl Fn(usize) -> f64 + Sync) -> f64 {
    let sums: Vec<f64> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| (c * CHUNK..((c + 1) * CHUNK).min(n)).map(&f).sum())
        .collect();
    sums.iter().sum::<f64>() / n.max(1) as f64
}

/// $v_i \mathrel{-}= \Delta t \sum_j m_j (\kappa_i / \rho_i + \kappa_j / \rho_j) \nabla W_{ij}$
/// (BK17 eqs. 9 and 15), in place: reads only positions, densities and `kappa`.
fn apply_kappa(input: &DfsphInput, kappa: &[Real], dt: Real, v: &mut [Vec3A]) {
    v.par_iter_mut()
        .enumerate()
        .with_min_len(CHUNK)
        .for_each(|(i, v_i)| {
            let x_i = input.x[i];
            let k_i = kappa[i] / input.density[i];
            let mut dv = Vec3A::ZERO;
            for &j in input.neighbours.of(i) {
                let j = j as usize;
                let x_ij = x_i - input.x[j];
                let k = k_i + kappa[j] / input.density[j];
                dv += input.poly6.gradient(x_ij, x_ij.length_squared()) * (input.mass * k);
            }
            input.for_each_wall(i, x_i, |g, _| dv += g * k_i);
            *v_i -= dt * dv;
        });
}

/// $\frac{D\rho_i}{Dt} = \sum_j m_j (v_i - v_j) \cdot \nabla W_{ij}$ (BK17 eq. 8).
#[inline]
fn density_rate(input: &DfsphInput, v: &[Vec3A], i: usize) -> Real {
    let x_i = input.x[i];
    let v_i = v[i];
    let mut rate = 0.0;
    for &j in input.neighbours.of(i) {
        let j = j as usize;
        let x_ij = x_i - input.x[j];
        rate += input.mass * (v_i - v[j]).dot(input.poly6.gradient(x_ij, x_ij.length_squared()));
    }
    input.for_each_wall(i, x_i, |g, w| rate += (v_i - w).dot(g));
    rate
}

/// Divergence solve (BK17 algorithm 2): makes $D\rho/Dt \le 0$ up to the tolerance by
/// correcting `v` in place.
pub fn divergence_solve(
    input: &DfsphInput,
    params: &IterativeParams,
    dt: Real,
    v: &mut [Vec3A],
    scratch: &mut DfsphScratch,
) -> SolveReport {
    let n = input.x.len();
    let rho_0 = input.rest_density;
    let mut report = SolveReport::default();
    loop {
        // kappa^v_i = (1/dt) max(Drho/Dt, 0) alpha_i (BK17 eq. 16).
        let v_now: &[Vec3A] = v;
        let alpha = &scratch.alpha;
        (&mut scratch.kappa[..], &mut scratch.residual[..])
            .into_par_iter()
            .enumerate()
            .with_min_len(CHUNK)
            .for_each(|(i, (k, res))| {
                let rate = density_rate(input, v_now, i).max(0.0);
                *k = rate / dt * alpha[i];
                *res = rate * dt / rho_0;
                // kappa^v has units of kappa: its push is dt sum m (k_i/rho_i + ...) grad W.
            });
        let residual = &scratch.residual;
        let error = deterministic_mean(n, |i| residual[i] as f64) as Real;
        report.error = error;
        if error <= params.divergence_tolerance || report.iterations >= params.max_iterations {
            report.converged = error <= params.divergence_tolerance;
            return report;
        }
        apply_kappa(input, &scratch.kappa, dt, v);
        scratch
            .kappa_sum
            .par_iter_mut()
            .zip(scratch.kappa.par_iter())
            .for_each(|(t, k)| *t += k);
        report.iterations += 1;
    }
}

/// Constant-density solve (BK17 algorithm 3) on the predicted velocities `v_star`:
/// $\rho^*_i = \rho_i + \Delta t\,D\rho_i/Dt$, $\kappa_i = \max(\rho^*_i - \rho_0, 0)\,\alpha_i / \Delta t^2$.
/// Accumulates $\sum \kappa_i$ in `scratch.kappa_sum`.
pub fn density_solve(
    input: &DfsphInput,
    params: &IterativeParams,
    dt: Real,
    scratch: &mut DfsphScratch,
) -> SolveReport {
    let n = input.x.len();
    let rho_0 = input.rest_density;
    let mut report = SolveReport::default();
    let DfsphScratch {
        alpha,
        kappa,
        kappa_sum,
        v_star,
        residual,
    } = scratch;
    loop {
        let v_now: &[Vec3A] = v_star;
        (&mut kappa[..], &mut residual[..])
            .into_par_iter()
            .enumerate()
            .with_min_len(CHUNK)
            .for_each(|(i, (k, res))| {
                let excess =
                    (input.density[i] + dt * density_rate(input, v_now, i) - rho_0).max(0.0);
                *k = excess * alpha[i] / (dt * dt);
                *res = excess / rho_0;
            });
        let res: &[Real] = residual;
        let error = deterministic_mean(n, |i| res[i] as f64) as Real;
        report.error = error;
        if (error <= params.density_tolerance && report.iterations >= params.min_iterations)
            || report.iterations >= params.max_iterations
        {
            report.converged = error <= params.density_tolerance;
            return report;
        }
        apply_kappa(input, kappa, dt, v_star);
        kappa_sum
            .par_iter_mut()
            .zip(kappa.par_iter())
            .for_each(|(t, k)| *t += k);
        report.iterations += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::lattice_mass;
    use crate::scene::Scene;

    /// An 8 x 8 x 8 lattice block, 5 % heavier than the lattice mass (so 5 % compressed),
    /// alone in the middle of a 2 m box (no wall within reach), no gravity, DFSPH.
    fn compressed_block() -> crate::Simulation {
        let m = 1.05 * lattice_mass(1000.0, 0.02, 0.04);
        let text = format!(
            "version = 1\n[simulation]\nparticle_spacing = 0.02\nparticle_mass = {m}\n\
             time_step = 0.002\n[solver]\npressure = \"dfsph\"\nadaptive_time_step = false\n\
             [gravity]\nmode = \"off\"\n[container]\nsize = 2.0\n[[fluid]]\nshape = \"box\"\n\
             min = [-0.08, -0.08, -0.08]\nmax = [0.08, 0.08, 0.08]\n"
        );
        let mut sim = Scene::from_toml_str(&text, "block")
            .unwrap()
            .build()
            .unwrap();
        sim.sort_particles();
        sim.compute_densities();
        sim
    }

    fn input(sim: &crate::Simulation) -> DfsphInput<'_> {
        DfsphInput {
            x: sim.positions(),
            density: sim.densities(),
            neighbours: sim.neighbour_lists(),
            mass: sim.params.particle_mass,
            rest_density: sim.params.rest_density,
            poly6: Poly6::new(sim.params.support_radius),
            walls: sim.container.frame(),
            wall_half_spaces: true,
            boundary: None,
        }
    }

    /// Brute force over all pairs: $\sum_j m \nabla W_{ij}$ and $\sum_j |m \nabla W_{ij}|^2$.
    fn brute_gradients(input: &DfsphInput, i: usize) -> (Vec3A, Real) {
        let (mut sum, mut sq) = (Vec3A::ZERO, 0.0);
        for j in 0..input.x.len() {
            let x_ij = input.x[i] - input.x[j];
            let g = input.poly6.gradient(x_ij, x_ij.length_squared()) * input.mass;
            sum += g;
            sq += g.length_squared();
        }
        (sum, sq)
    }

    /// Brute force over all pairs: the summed density of particle `i` once every particle
    /// has moved by `dt * v`.
    fn advected_density(input: &DfsphInput, v: &[Vec3A], dt: Real, i: usize) -> f64 {
        let xi = input.x[i] + dt * v[i];
        (0..input.x.len())
            .map(|j| {
                let r2 = (xi - (input.x[j] + dt * v[j])).length_squared();
                (input.mass * input.poly6.value_r2(r2)) as f64
            })
            .sum()
    }

    #[test]
    fn alpha_matches_a_brute_force_sum_over_all_pairs() {
        let sim = compressed_block();
        let input = input(&sim);
        let mut scratch = DfsphScratch::default();
        compute_alpha(&input, &mut scratch);
        for i in 0..input.x.len() {
            let (sum, sq) = brute_gradients(&input, i);
            let expected = input.density[i] / (sum.length_squared() + sq);
            let got = scratch.alpha[i];
            assert!(
                (got - expected).abs() <= 1e-4 * expected,
                "particle {i}: alpha {got} vs {expected}"
            );
        }
    }

    #[test]
    fn the_density_rate_is_the_derivative_of_the_summed_density() {
        // A velocity field v = A x (a linear flow): D rho_i / Dt by the solver's sum against
        // a finite difference of the brute-force density summation along the flow.
        let sim = compressed_block();
        let input = input(&sim);
        let a = glam::Mat3A::from_cols_array(&[0.3, -0.1, 0.2, 0.05, -0.4, 0.1, 0.0, 0.2, 0.25]);
        let v: Vec<Vec3A> = input.x.iter().map(|&x| a * x).collect();
        let density_at = |dt: Real, i: usize| advected_density(&input, &v, dt, i);
        // Central differences over 5 ms (displacements of ~0.1 mm, well above the f32
        // rounding of the positions); the tolerance is 0.1 % of rho_0 |A|, the rate's scale.
        let dt = 5e-3;
        let scale = (input.rest_density
            * a.to_cols_array().iter().map(|c| c * c).sum::<Real>().sqrt())
            as f64;
        for i in (0..input.x.len()).step_by(37) {
            let rate = density_rate(&input, &v, i) as f64;
            let fd = (density_at(dt, i) - density_at(-dt, i)) / (2.0 * dt as f64);
            assert!(
                (rate - fd).abs() <= 1e-3 * scale,
                "particle {i}: solver rate {rate} vs finite difference {fd}"
            );
        }
    }

    #[test]
    fn one_density_solve_reaches_the_tolerance_and_conserves_momentum() {
        let sim = compressed_block();
        let input = input(&sim);
        let n = input.x.len();
        let mut scratch = DfsphScratch::default();
        compute_alpha(&input, &mut scratch);
        scratch.v_star = vec![Vec3A::ZERO; n];
        let params = IterativeParams::default();
        let dt = sim.params.time_step;
        let before = deterministic_mean(n, |i| {
            ((input.density[i] - input.rest_density).max(0.0) / input.rest_density) as f64
        });
        let report = density_solve(&input, &params, dt, &mut scratch);
        assert!(report.converged, "{report:?}");
        // The predicted densities, by brute force, meet the tolerance on average.
        let predicted = |i: usize| -> f64 {
            let rho = advected_density(&input, &scratch.v_star, dt, i);
            (rho - input.rest_density as f64).max(0.0) / input.rest_density as f64
        };
        let after = (0..n).map(predicted).sum::<f64>() / n as f64;
        eprintln!(
            "compressed block: average compression {before:.4} -> predicted {after:.5} in {} \
             iterations (solver's estimate {:.5})",
            report.iterations, report.error
        );
        assert!(before > 0.01, "the block is not compressed: {before}");
        // The solve's linear prediction and the summed density agree to second order.
        assert!(after <= 2.0 * params.density_tolerance as f64, "{after}");
        // Pairwise, antisymmetric pushes: the total momentum stays zero.
        let total: Vec3A = scratch.v_star.iter().copied().sum();
        let scale: f32 = scratch.v_star.iter().map(|v| v.length()).sum();
        assert!(scale > 0.0);
        assert!(
            total.length() <= 1e-5 * scale,
            "momentum {total} of {scale}"
        );
    }
}
