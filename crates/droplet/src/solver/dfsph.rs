//! Divergence-free SPH: J. Bender and D. Koschier, "Divergence-Free Smoothed Particle
//! Hydrodynamics", SCA 2015, and "Divergence-Free SPH for Incompressible and Viscous
//! Fluids", IEEE TVCG 23(3), 2017 ("BK17" below).
//!
//! Per step, after the neighbourhood and densities: the diagonal $D_i$ of the pressure
//! system (BK17 eq. 11), the divergence solve on the current velocities (BK17 sec. 4.2),
//! the non-pressure accelerations, and the constant-density solve on the predicted
//! velocities $v^*$ (BK17 sec. 4.1), which yields the pressure acceleration.
//!
//! Both solves iterate on the pressure itself, $q_i = p_i/\rho_i^2$ (BK17's
//! $\kappa_i/\rho_i$), by relaxed Jacobi with $q_i \ge 0$ ([`jacobi_solve`]), start from
//! half the previous step's pressure (warm start, BK17 sec. 4.3) and apply the final
//! pressure once. The pressure written to frames is $\rho_i^2 (q_i + q^v_i \Delta t_v/\Delta t)$,
//! both solves' pressures as the one pressure of the step (the engine's DFSPH sub-step):
//! the full pressure, hydrostatic in a resting column. (The first version applied each
//! iteration's $\kappa$ at once, unrelaxed and without a warm start: its pressure output
//! was a per-step correction about a tenth of the hydrostatic one.)
//!
//! Kernel: DFSPH sums the density with the cubic spline ([`crate::kernel::CubicSpline`],
//! BK17's and SPlisHSPlasH's kernel; the scene picks it with the solver) and the solves use
//! its gradient, so that the predicted density change is the derivative of the summed
//! density. Measured on the resting layer of issue #13 (docs/method.md): with the poly6
//! gradient, whose magnitude peaks at $r = h/\sqrt 5 = 0.45 h$, just inside the
//! nearest-neighbour distance $h/2$, particles paired up (3,800 pairs closer than 0.2
//! spacings after 0.75 s at mu = 10 Pa s; r.m.s. speed 0.06-0.16 m/s, up to 8 % density
//! loss); with the spiky gradient on the poly6 density the pairs went but the mismatch left
//! the next step's compression at twice the solve's prediction at 5 ms steps, and the
//! inviscid layer kept 0.25 m/s; with the cubic spline (peak at $h/3$) 0.138, 0.0125 and
//! 0.0035 m/s at mu = 0, 1, 10 Pa s (SPlisHSPlasH 2.19: 0.135, 0.0077, 0.0026).
//!
//! Walls: each plane of the box acts as a half space of fluid at rest density: it adds
//! $\rho_0\Phi(d)$ to the density (in the shared density pass), and $g = \rho_0 A(d)\,n$
//! (the continuum limit of $\sum_b \Psi_b \nabla W_{ib}$ of Akinci et al. 2012's boundary
//! particles, with the kernel's plane integral $A$) to the diagonal, to the density rate (with
//! the wall's velocity, so the rotating box works) and to the pressure push, with the
//! fluid particle's own pressure mirrored. Boundary particles enter the same way with
//! $g = \Psi_b \nabla W_{ib}$.
//!
//! Only compression is corrected: pressures are clamped at zero, so particles below rest
//! density (a free surface) are not pulled together, as in BK17 and SPlisHSPlasH.
//!
//! All loops are gathers over the neighbour lists of the density pass, in parallel chunks
//! of fixed size; error averages are summed per chunk and then in chunk order, so the
//! result does not depend on the thread count.

use super::{IterativeParams, SolveReport};
use crate::Real;
use crate::container::BoxFrame;
use crate::coupling::Coupling;
pub use crate::coupling::deterministic_mean;
use crate::kernel::CubicSpline;
use crate::neighbours::{CHUNK as LIST_CHUNK, NeighbourLists};
use glam::Vec3A;
pub use pair_gradients::PairGradients;
use pair_gradients::{difference_dot_sum, dot_sum, push_gradients, scaled_sum};
use rayon::prelude::*;

mod pair_gradients;

/// Fixed chunk size for parallel loops and deterministic sums.
const CHUNK: usize = 1024;

/// Per-particle arrays of the solver, in slot order. The pressures of both solves are
/// kept from one step to the next as warm starts, so [`DfsphScratch::reorder`] follows
/// the particles' counting sort; the rest is recomputed every step.
#[derive(Clone, Debug, Default)]
pub struct DfsphScratch {
    /// $1 / D_i$ with $D_i = |\sum_j m_j \nabla W_{ij} + \sum_b g_b|^2 + \sum_j |m_j \nabla W_{ij}|^2$
    /// (BK17 eq. 11 without its $\rho_i$: the solves iterate on $p/\rho^2$), 0 for a
    /// particle without a neighbourhood.
    pub alpha: Vec<Real>,
    /// $p_i / \rho_i^2$ of the density solve (the pressure, kept as the next warm start).
    pub pressure_rho2: Vec<Real>,
    /// $p^v_i / \rho_i^2$ of the divergence solve (kept as the next warm start).
    pub pressure_rho2_v: Vec<Real>,
    /// Pressure acceleration of the current iterate.
    pub accel: Vec<Vec3A>,
    /// What the solve removes: the predicted compression $\rho^*_i - \rho_0$ (density
    /// solve) or $\Delta t\,D\rho_i/Dt$ (divergence solve; the rate alone from
    /// [`compute_alpha_and_rate`] until [`divergence_solve`] scales it), kg/m^3.
    pub excess: Vec<Real>,
    /// Predicted velocities.
    pub v_star: Vec<Vec3A>,
    /// Relative error of each particle in the current iteration.
    pub residual: Vec<Real>,
    /// Kernel gradients of the step's neighbour pairs.
    pub gradients: PairGradients,
    /// $G_i = \sum_j m_j \nabla W_{ij} + \sum_b g_b$ (the vector sum of [`compute_alpha`]):
    /// with it the iterations' passes need no loop over the solids
    /// ([`pressure_accelerations`]).
    pub grad_sum: Vec<Vec3A>,
    /// $S_i = \sum_b g_b$ over the solids (walls and boundary particles) of each particle.
    pub solid_sum: Vec<Vec3A>,
    /// $T_i = \sum_b v_b \cdot g_b$ with the solids' velocities: with $S_i$ the solids'
    /// share of the density rate is $v_i \cdot S_i - T_i$, no loop over the solids
    /// ([`density_rate`]).
    pub solid_rate: Vec<Real>,
}

impl DfsphScratch {
    /// $(S, T)$ of [`DfsphScratch::solid_sum`] and [`DfsphScratch::solid_rate`].
    #[cfg(test)]
    fn solids(&self) -> (&[Vec3A], &[Real]) {
        (&self.solid_sum, &self.solid_rate)
    }

    fn resize(&mut self, n: usize) {
        self.alpha.resize(n, 0.0);
        self.pressure_rho2.resize(n, 0.0);
        self.pressure_rho2_v.resize(n, 0.0);
        self.accel.resize(n, Vec3A::ZERO);
        self.excess.resize(n, 0.0);
        self.v_star.resize(n, Vec3A::ZERO);
        self.residual.resize(n, 0.0);
        self.grad_sum.resize(n, Vec3A::ZERO);
        self.solid_sum.resize(n, Vec3A::ZERO);
        self.solid_rate.resize(n, 0.0);
    }

    /// Moves the warm-start pressures along with a counting sort of the particles
    /// (`permutation[new] = old`); `scratch` is reused memory.
    pub fn reorder(&mut self, permutation: &[u32], scratch: &mut Vec<Real>) {
        for a in [&mut self.pressure_rho2, &mut self.pressure_rho2_v] {
            if a.len() == permutation.len() {
                crate::grid::gather(a, scratch, permutation);
            } else {
                a.clear();
            }
        }
    }

    /// Heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        4 * (self.alpha.capacity()
            + self.pressure_rho2.capacity()
            + self.pressure_rho2_v.capacity()
            + self.excess.capacity()
            + self.residual.capacity()
            + self.solid_rate.capacity())
            + 16 * (self.v_star.capacity()
                + self.accel.capacity()
                + self.grad_sum.capacity()
                + self.solid_sum.capacity())
            + self.gradients.heap_bytes()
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
    /// The density kernel, whose gradient the solves use (see the module docs).
    pub kernel: CubicSpline,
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
    /// $\nabla W_{ij}$ of the density kernel (see the module docs).
    #[cfg(test)]
    fn grad(&self, x_ij: Vec3A) -> Vec3A {
        self.kernel.gradient(x_ij, x_ij.length())
    }

    /// Calls `f(g, w)` for each solid contribution to fluid particle `i` at `x`: each wall
    /// within the support radius (as a half space) with its density gradient
    /// $g = \rho_0 A(d)\,n$ (what a half space of boundary particles would contribute as
    /// $\sum_b \Psi_b \nabla W_{ib}$) and the wall velocity `w`; then each boundary
    /// particle with $g = \Psi_k \nabla W_{ik}$ (from `gradients`) and its velocity.
    #[cfg(test)]
    fn for_each_wall(
        &self,
        gradients: &PairGradients,
        i: usize,
        x: Vec3A,
        f: impl FnMut(Vec3A, Vec3A),
    ) {
        self.for_each_solid(gradients.boundary(self.neighbours.chunks(), i), x, f);
    }

    /// [`Self::for_each_wall`] with the particle's boundary pairs given: their slots and
    /// $g_b$, in list order.
    #[inline]
    fn for_each_solid(
        &self,
        (slots, g): (&[u32], &[glam::Vec3]),
        x: Vec3A,
        mut f: impl FnMut(Vec3A, Vec3A),
    ) {
        let h = self.kernel.support_radius();
        if self.wall_half_spaces {
            self.walls.for_each_near_wall(x, h, |d, n, w| {
                f(n * (self.rest_density * self.kernel.plane_integral(d)), w)
            });
        }
        if let Some(b) = self.boundary {
            let vb = b.velocities();
            for (&k, &g) in slots.iter().zip(g) {
                f(g.into(), vb[k as usize]);
            }
        }
    }
}

/// The diagonal of the pressure system (BK17 eq. 11 without the $\rho_i$ of its
/// $\alpha_i$): `alpha[i]` $= 1 / (|\sum_j m_j \nabla W_{ij} + \sum_b g_b|^2 + \sum_j |m_j \nabla W_{ij}|^2)$,
/// zero where the denominator is tiny (an isolated particle).
pub fn compute_alpha(input: &DfsphInput, scratch: &mut DfsphScratch) {
    compute_alpha_and_rate(input, None, scratch);
}

/// [`compute_alpha`], and with velocities `v` also each particle's density rate
/// $D\rho_i/Dt$ of `v` into `excess` (as [`density_rate`] sums it: the divergence solve's
/// source before its $\Delta t$), from the pair gradients as they are written.
pub fn compute_alpha_and_rate(input: &DfsphInput, v: Option<&[Vec3A]>, scratch: &mut DfsphScratch) {
    let n = input.x.len();
    scratch.resize(n);
    let lists = input.neighbours.chunks();
    let floor = alpha_floor(input.mass, &input.kernel);
    let DfsphScratch {
        gradients: PairGradients { fluid, boundary },
        alpha,
        grad_sum,
        solid_sum,
        solid_rate,
        excess,
        ..
    } = scratch;
    fluid.resize_with(lists.len(), Default::default);
    boundary.resize_with(lists.len(), Vec::new);
    // The pair gradients chunk by chunk of the lists, and each particle's sums from its
    // gradients just written (still in cache; the same sums in the same order as a second
    // pass over the stored gradients).
    let sums = (
        alpha.par_chunks_mut(LIST_CHUNK),
        grad_sum.par_chunks_mut(LIST_CHUNK),
        solid_sum.par_chunks_mut(LIST_CHUNK),
        solid_rate.par_chunks_mut(LIST_CHUNK),
        excess.par_chunks_mut(LIST_CHUNK),
    );
    (&mut fluid[..], &mut boundary[..], lists, sums)
        .into_par_iter()
        .enumerate()
        .for_each(
            |(c, (gf, gb, l, (alpha, grad_sum, solid_sum, solid_rate, excess)))| {
                gf.clear();
                gb.clear();
                let first = c * LIST_CHUNK;
                let with_boundary = input.boundary.is_some() && !l.boundary_starts.is_empty();
                for k in 0..(n - first).min(LIST_CHUNK) {
                    let x_i = input.x[first + k];
                    let r = l.starts[k] as usize..l.starts[k + 1] as usize;
                    let from = gf.len();
                    let slots = &l.slots[r];
                    push_gradients(&input.kernel, x_i, input.x, slots, |_| 1.0, gf);
                    let boundary_pairs = match input.boundary {
                        Some(b) if with_boundary => {
                            let volume = b.volumes();
                            let r =
                                l.boundary_starts[k] as usize..l.boundary_starts[k + 1] as usize;
                            let weight = |kb: usize| input.rest_density * volume[kb];
                            let from = gb.len();
                            let slots = &l.boundary_slots[r];
                            push_gradients(&input.kernel, x_i, b.positions(), slots, weight, gb);
                            (slots, &gb[from..])
                        }
                        _ => (&[][..], &[][..]),
                    };
                    let mut sum_grad = Vec3A::ZERO;
                    let mut sum_sq = 0.0;
                    for g in gf.gradients_from(from) {
                        let g = g * input.mass;
                        sum_grad += g;
                        sum_sq += g.length_squared();
                    }
                    let (mut solids, mut rate) = (Vec3A::ZERO, 0.0);
                    input.for_each_solid(boundary_pairs, x_i, |g, w| {
                        sum_grad += g;
                        solids += g;
                        rate += w.dot(g);
                    });
                    (solid_sum[k], solid_rate[k]) = (solids, rate);
                    if let Some(v) = v {
                        // density_rate's sum, term for term.
                        let v_i = v[first + k];
                        let pairs = gf.pairs_from(slots, from);
                        excess[k] = input.mass * difference_dot_sum(&pairs, v, v_i)
                            + v_i.dot(solids)
                            - rate;
                    }
                    let denominator = sum_grad.length_squared() + sum_sq;
                    grad_sum[k] = sum_grad;
                    alpha[k] = if denominator > floor {
                        1.0 / denominator
                    } else {
                        0.0
                    };
                }
            },
        );
}

/// The smallest denominator of $\alpha_i$ that gets a factor: a particle with (almost) no
/// neighbours would get a huge one; like SPlisHSPlasH we leave it uncorrected below a small
/// fraction of the value for a full neighbourhood, $10^{-3}$ of 10 $m^2|\nabla W|^2$ at
/// $r = h/2$. (Every backend's.)
pub fn alpha_floor(mass: Real, kernel: &CubicSpline) -> Real {
    let r = 0.5 * kernel.support_radius();
    let reference = 10.0 * (mass * kernel.gradient(Vec3A::new(r, 0.0, 0.0), r).x).powi(2);
    1e-3 * reference
}

/// The pressure acceleration of `q` $= p/\rho^2$ (BK17 eqs. 9 and 15 with $\kappa/\rho = p/\rho^2$):
/// $a_i = -\sum_j m_j (q_i + q_j) \nabla W_{ij} - q_i \sum_b g_b$; the solids push with
/// the fluid particle's own pressure (mirrored, Akinci et al. 2012). Computed as
/// $-q_i G_i - \sum_j m_j q_j \nabla W_{ij}$ with $G_i$ from [`compute_alpha`]: no loop
/// over the solids, one product per pair fewer.
fn pressure_accelerations(
    input: &DfsphInput,
    gradients: &PairGradients,
    grad_sum: &[Vec3A],
    q: &[Real],
    accel: &mut [Vec3A],
) {
    let lists = input.neighbours.chunks();
    accel
        .par_iter_mut()
        .enumerate()
        .with_min_len(CHUNK)
        .for_each(|(i, a_i)| {
            let sum = scaled_sum(&gradients.fluid(lists, i), q);
            *a_i = -(q[i] * grad_sum[i] + input.mass * sum);
        });
}

/// The rate at which the pressure accelerations `a` change the density of particle `i`
/// (the solids at rest): $\sum_j m_j (a_i - a_j) \cdot \nabla W_{ij} + \sum_b a_i \cdot g_b
/// = a_i \cdot G_i - \sum_j m_j\,a_j \cdot \nabla W_{ij}$.
#[inline]
fn pressure_density_rate(
    input: &DfsphInput,
    gradients: &PairGradients,
    grad_sum: &[Vec3A],
    a: &[Vec3A],
    i: usize,
) -> Real {
    let sum = dot_sum(&gradients.fluid(input.neighbours.chunks(), i), a);
    a[i].dot(grad_sum[i]) - input.mass * sum
}

/// $\frac{D\rho_i}{Dt} = \sum_j m_j (v_i - v_j) \cdot \nabla W_{ij} + \sum_b (v_i - v_b) \cdot g_b$
/// (BK17 eq. 8), with the solids' velocities $v_b$; the solids' share as
/// $v_i \cdot S_i - T_i$ with the sums `(S, T)` of [`compute_alpha`] (the same sum regrouped:
/// no loop over the solids, which was most of this pass's cost with boundary particles).
#[inline]
fn density_rate(
    input: &DfsphInput,
    gradients: &PairGradients,
    (solid_sum, solid_rate): (&[Vec3A], &[Real]),
    v: &[Vec3A],
    i: usize,
) -> Real {
    let v_i = v[i];
    let pairs = gradients.fluid(input.neighbours.chunks(), i);
    input.mass * difference_dot_sum(&pairs, v, v_i) + v_i.dot(solid_sum[i]) - solid_rate[i]
}

/// Relaxation of the Jacobi iteration. The pressure system's matrix is not diagonally
/// dominant (a particle's neighbours together weigh about as much as its diagonal), and
/// undamped Jacobi overshoots: with it (the original per-iteration form of BK17's
/// algorithms) the resting layer of issue #13 kept 0.12-0.16 m/s of noise and lost up to
/// 8 % of its density at 10 Pa s. 0.5 is the value of IISPH (Ihmsen et al. 2014).
pub const JACOBI_RELAXATION: Real = 0.5;

/// Fraction of the previous step's pressure a solve starts from (BK17 sec. 4.3's warm
/// start; see docs/method.md for the measurement behind the value).
pub const WARM_START: Real = 0.5;

/// Neighbours (fluid and solid) below which a particle takes no part in the divergence
/// solve: its velocity divergence is not resolved (particle deficiency at a free surface).
pub const MIN_DIVERGENCE_NEIGHBOURS: usize = 20;

/// Solves $A q = -$`excess` for $q = p/\rho^2 \ge 0$ by relaxed Jacobi iterations, where
/// $(A q)_i = \Delta t^2 \left(\sum_j m_j (a_i - a_j) \cdot \nabla W_{ij} + \sum_b a_i \cdot g_b\right)$
/// is the density change that the pressure accelerations $a(q)$ cause over a step;
/// $A_{ii} = -\Delta t^2 D_i$. `q` holds the last step's pressure on entry (the warm start,
/// [`warm_start`]) and the pressure on exit;
/// `v` gets $\Delta t\,a(q)$. Each iteration's error is the average predicted
/// compression, $\max(\mathrm{excess}_i + (Aq)_i, 0) / \rho_0$.
///
/// In a decomposed run (`coupling`) the ghosts' pressures are their owners' before each
/// pass that reads the neighbours' pressures, and the error is averaged over every
/// process's particles, so that all processes iterate alike.
#[allow(clippy::too_many_arguments)]
fn jacobi_solve(
    input: &DfsphInput,
    dt: Real,
    (tolerance, min_iterations, max_iterations): (Real, u32, u32),
    (gradients, grad_sum): (&PairGradients, &[Vec3A]),
    excess: &[Real],
    q: &mut [Real],
    alpha: &[Real],
    accel: &mut [Vec3A],
    residual: &mut [Real],
    v: &mut [Vec3A],
    resolved: &(impl Fn(usize) -> bool + Sync),
    coupling: &mut dyn Coupling,
) -> SolveReport {
    let n = input.x.len();
    let rho_0 = input.rest_density;
    let mut report = SolveReport::default();
    let dt2 = dt * dt;
    warm_start(excess, q, resolved);
    loop {
        coupling.refresh_scalars(q);
        pressure_accelerations(input, gradients, grad_sum, q, accel);
        let a: &[Vec3A] = accel;
        (&mut q[..], &mut residual[..])
            .into_par_iter()
            .enumerate()
            .with_min_len(CHUNK)
            .for_each(|(i, (q_i, res))| {
                let predicted =
                    excess[i] + dt2 * pressure_density_rate(input, gradients, grad_sum, a, i);
                *res = if resolved(i) {
                    predicted.max(0.0) / rho_0
                } else {
                    0.0
                };
                *q_i = (*q_i + JACOBI_RELAXATION * predicted * alpha[i] / dt2).max(0.0);
            });
        let res: &[Real] = residual;
        let error = coupling.mean_of(&res[..n]) as Real;
        report.error = error;
        report.converged = error <= tolerance;
        report.iterations += 1;
        if (report.converged && report.iterations >= min_iterations)
            || report.iterations >= max_iterations
        {
            break;
        }
    }
    coupling.refresh_scalars(q);
    pressure_accelerations(input, gradients, grad_sum, q, accel);
    v.par_iter_mut()
        .zip(accel.par_iter())
        .with_min_len(CHUNK)
        .for_each(|(v, a)| *v += dt * *a);
    report
}

/// Starts `q` from [`WARM_START`] times the last step's pressure where the particle is to
/// be corrected (compressing, and resolved), and from 0 elsewhere.
fn warm_start(excess: &[Real], q: &mut [Real], resolved: &(impl Fn(usize) -> bool + Sync)) {
    q.par_iter_mut()
        .zip(excess.par_iter())
        .enumerate()
        .with_min_len(CHUNK)
        .for_each(|(i, (q, e))| {
            *q = if *e > 0.0 && resolved(i) {
                WARM_START * *q
            } else {
                0.0
            }
        });
}

/// Sets `excess[i] = f(i, rate_i)` with the density rate of `v` (fluid and moving solids).
fn set_excess(
    input: &DfsphInput,
    (gradients, solids): (&PairGradients, (&[Vec3A], &[Real])),
    v: &[Vec3A],
    excess: &mut [Real],
    f: impl Fn(usize, Real) -> Real + Sync,
) {
    excess
        .par_iter_mut()
        .enumerate()
        .with_min_len(CHUNK)
        .for_each(|(i, e)| *e = f(i, density_rate(input, gradients, solids, v, i)));
}

/// Divergence solve (BK17 algorithm 2): makes $D\rho/Dt \le 0$ up to the tolerance (the
/// average compression rate times `dt`, relative to $\rho_0$) by correcting `v` in place.
/// Its source is `scratch.excess` as [`compute_alpha_and_rate`] leaves it with the same
/// `v`: the density rates, which it scales by `dt`. The source is the signed rate
/// $\Delta t\,D\rho_i/Dt$: an expanding particle does not resist being pushed towards rest
/// (clamping its rate to zero made it push back, and the resting layer of issue #13 kept
/// more motion). A particle with fewer than [`MIN_DIVERGENCE_NEIGHBOURS`] neighbours (its
/// divergence is not resolved) takes part in the solve but neither its error counts nor
/// does it start warm.
pub fn divergence_solve(
    input: &DfsphInput,
    params: &IterativeParams,
    dt: Real,
    v: &mut [Vec3A],
    scratch: &mut DfsphScratch,
    coupling: &mut dyn Coupling,
) -> SolveReport {
    scratch
        .excess
        .par_iter_mut()
        .with_min_len(CHUNK)
        .for_each(|e| *e *= dt);
    let limits = (params.divergence_tolerance, 1, params.max_iterations);
    let resolved = |i: usize| {
        input.neighbours.of(i).len() + input.neighbours.boundary_of(i).len()
            >= MIN_DIVERGENCE_NEIGHBOURS
    };
    solve(input, dt, limits, scratch, (Some(v), coupling), &resolved)
}

/// Constant-density solve (BK17 algorithm 3) on the predicted velocities `v_star`:
/// removes the predicted compression $\rho_i + \Delta t\,D\rho_i/Dt(v^*) - \rho_0$ up to
/// the tolerance; `v_star` gets the pressure's velocity change and `pressure_rho2` the
/// pressure $p_i/\rho_i^2$.
pub fn density_solve(
    input: &DfsphInput,
    params: &IterativeParams,
    dt: Real,
    scratch: &mut DfsphScratch,
    coupling: &mut dyn Coupling,
) -> SolveReport {
    let DfsphScratch {
        gradients,
        solid_sum,
        solid_rate,
        excess,
        v_star,
        ..
    } = scratch;
    let terms = (&*gradients, (&solid_sum[..], &solid_rate[..]));
    set_excess(input, terms, v_star, excess, |i, rate| {
        input.density[i] + dt * rate - input.rest_density
    });
    let limits = (
        params.density_tolerance,
        params.min_iterations,
        params.max_iterations,
    );
    solve(input, dt, limits, scratch, (None, coupling), &|_| true)
}

/// Runs [`jacobi_solve`] on the scratch's excess: the divergence solve's pressure and
/// `v` if given, else the density solve's pressure and `v_star`.
fn solve(
    input: &DfsphInput,
    dt: Real,
    limits: (Real, u32, u32),
    scratch: &mut DfsphScratch,
    (v, coupling): (Option<&mut [Vec3A]>, &mut dyn Coupling),
    resolved: &(impl Fn(usize) -> bool + Sync),
) -> SolveReport {
    let DfsphScratch {
        alpha,
        pressure_rho2,
        pressure_rho2_v,
        accel,
        excess,
        v_star,
        residual,
        gradients,
        grad_sum,
        ..
    } = scratch;
    let (q, v) = match v {
        Some(v) => (pressure_rho2_v, v),
        None => (pressure_rho2, &mut v_star[..]),
    };
    jacobi_solve(
        input,
        dt,
        limits,
        (gradients, grad_sum),
        excess,
        q,
        alpha,
        accel,
        residual,
        v,
        resolved,
        coupling,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coupling::Alone;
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
        crate::test_support::prepared(&text)
    }

    fn input(sim: &crate::Simulation) -> DfsphInput<'_> {
        DfsphInput {
            x: sim.positions(),
            density: sim.densities(),
            neighbours: sim.neighbour_lists(),
            mass: sim.params.particle_mass,
            rest_density: sim.params.rest_density,
            kernel: CubicSpline::new(sim.params.support_radius),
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
            let g = input.grad(x_ij) * input.mass;
            sum += g;
            sq += g.length_squared();
        }
        (sum, sq)
    }

    /// Brute force over all pairs: the summed density of particle `i` once every particle
    /// has moved by `dt * v`.
    fn advected_density(input: &DfsphInput, v: &[Vec3A], dt: Real, i: usize) -> f64 {
        let kernel = input.kernel;
        let xi = input.x[i] + dt * v[i];
        (0..input.x.len())
            .map(|j| {
                let r2 = (xi - (input.x[j] + dt * v[j])).length_squared();
                (input.mass * kernel.value(r2.sqrt())) as f64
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
            let expected = 1.0 / (sum.length_squared() + sq);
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
        let mut scratch = DfsphScratch::default();
        compute_alpha(&input, &mut scratch); // caches the pair gradients
        // Central differences over 5 ms (displacements of ~0.1 mm, well above the f32
        // rounding of the positions); the tolerance is 0.1 % of rho_0 |A|, the rate's scale.
        let dt = 5e-3;
        let scale = (input.rest_density
            * a.to_cols_array().iter().map(|c| c * c).sum::<Real>().sqrt())
            as f64;
        for i in (0..input.x.len()).step_by(37) {
            let rate = density_rate(&input, &scratch.gradients, scratch.solids(), &v, i) as f64;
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
        let report = density_solve(&input, &params, dt, &mut scratch, &mut Alone);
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

    /// The density rate with the solids' share regrouped as $v_i \cdot S_i - T_i$ equals the
    /// pair-by-pair sum $\sum_j m (v_i - v_j) \cdot \nabla W_{ij} + \sum_b (v_i - v_b) \cdot g_b$,
    /// for water on particle walls and for plane walls of a turning box (moving solids).
    #[test]
    fn the_density_rate_counts_every_solid_with_its_velocity_and_the_factor_pass_sums_it_alike() {
        let text = "version = 1\n[simulation]\nparticle_spacing = 0.02\ntime_step = 0.002\n\
                    [solver]\npressure = \"dfsph\"\nadaptive_time_step = false\n\
                    [boundary]\nwalls = \"WALLS\"\n[container]\nsize = 0.2\n\
                    [[fluid]]\nshape = \"box\"\nmin = [-0.1, -0.1, -0.1]\nmax = [0.1, -0.02, 0.1]\n";
        for walls in ["particles", "planes"] {
            let text = text.replace("WALLS", walls);
            let mut sim = Scene::from_toml_str(&text, "tank")
                .unwrap()
                .build()
                .unwrap();
            sim.container.angular_velocity = Vec3A::new(0.0, 0.0, 2.0);
            sim.sort_particles();
            sim.compute_densities();
            let input = DfsphInput {
                wall_half_spaces: walls == "planes",
                boundary: sim.boundary(),
                ..input(&sim)
            };
            let mut scratch = DfsphScratch::default();
            compute_alpha(&input, &mut scratch);
            let mut seed = 7u32;
            let mut noise = || {
                seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (seed >> 8) as Real / (1 << 24) as Real - 0.5
            };
            let v: Vec<Vec3A> = (0..input.x.len())
                .map(|_| Vec3A::new(noise(), noise(), noise()))
                .collect();
            let (mut with_solids, mut moving) = (0, 0);
            for i in 0..input.x.len() {
                let pairs = scratch.gradients.fluid(input.neighbours.chunks(), i);
                // f32 sums in another order: the bound is relative to the sum of the terms'
                // magnitudes.
                let (mut direct, mut scale) = (0.0, 0.0);
                for (k, &j) in pairs.slots.iter().enumerate() {
                    let term = input.mass * (v[i] - v[j as usize]) * pairs.gradient(k);
                    direct += term.element_sum();
                    scale += term.abs().element_sum();
                }
                input.for_each_wall(&scratch.gradients, i, input.x[i], |g, w| {
                    direct += (v[i] - w).dot(g);
                    scale += ((v[i] - w) * g).abs().element_sum();
                    with_solids += 1;
                    moving += usize::from(w.length() > 0.0);
                });
                let rate = density_rate(&input, &scratch.gradients, scratch.solids(), &v, i);
                assert!(
                    (rate - direct).abs() <= 1e-5 * scale.max(1.0),
                    "{walls}, particle {i}: {rate} vs {direct}"
                );
            }
            assert!(
                with_solids > 0 && moving > 0,
                "{walls}: {with_solids} {moving}"
            );
            // The factor pass's rates (the divergence solve's source) are these, bit for
            // bit, and its factors the same with or without them.
            let mut fused = DfsphScratch::default();
            compute_alpha_and_rate(&input, Some(&v), &mut fused);
            for i in 0..input.x.len() {
                let rate = density_rate(&input, &scratch.gradients, scratch.solids(), &v, i);
                assert_eq!(fused.excess[i].to_bits(), rate.to_bits(), "{walls}, {i}");
                assert_eq!(fused.alpha[i].to_bits(), scratch.alpha[i].to_bits());
            }
        }
    }

    #[test]
    fn alpha_counts_the_boundary_particles() {
        // Water on particle walls in a 0.2 m box: the diagonal includes Psi_b grad W_ib of
        // every boundary particle in reach (Akinci et al. 2012), by brute force.
        let text = "version = 1\n[simulation]\nparticle_spacing = 0.02\ntime_step = 0.002\n\
                    [solver]\npressure = \"dfsph\"\nadaptive_time_step = false\n\
                    [boundary]\nwalls = \"particles\"\n[container]\nsize = 0.2\n\
                    [[fluid]]\nshape = \"box\"\nmin = [-0.1, -0.1, -0.1]\nmax = [0.1, -0.02, 0.1]\n";
        let mut sim = Scene::from_toml_str(text, "tank").unwrap().build().unwrap();
        sim.sort_particles();
        sim.compute_densities();
        let b = sim.boundary().unwrap();
        let input = DfsphInput {
            wall_half_spaces: false,
            boundary: Some(b),
            ..input(&sim)
        };
        let mut scratch = DfsphScratch::default();
        compute_alpha(&input, &mut scratch);
        let mut near_walls = 0;
        for i in 0..input.x.len() {
            let (mut sum, sq) = brute_gradients(&input, i);
            let mut solid = Vec3A::ZERO;
            for (k, &xb) in b.positions().iter().enumerate() {
                solid += input.grad(input.x[i] - xb) * (input.rest_density * b.volumes()[k]);
            }
            near_walls += usize::from(solid.length() > 0.0);
            sum += solid;
            let expected = 1.0 / (sum.length_squared() + sq);
            let got = scratch.alpha[i];
            assert!(
                (got - expected).abs() <= 1e-4 * expected,
                "particle {i}: alpha {got} vs {expected}"
            );
        }
        assert!(
            near_walls > input.x.len() / 2,
            "{near_walls} particles near walls"
        );
    }

    #[test]
    fn one_divergence_solve_removes_the_compression_rate_and_conserves_momentum() {
        // A converging flow v = -0.5 x (every particle compressed at D rho/Dt = 1.5 rho_0
        // 1/s): after the solve the average remaining rate times dt is within the
        // tolerance for the particles the solve includes (20 neighbours or more).
        let sim = compressed_block();
        let input = input(&sim);
        let n = input.x.len();
        let mut scratch = DfsphScratch::default();
        let mut v: Vec<Vec3A> = input.x.iter().map(|&x| -0.5 * x).collect();
        compute_alpha_and_rate(&input, Some(&v), &mut scratch);
        let before: Vec3A = v.iter().copied().sum();
        let params = IterativeParams::default();
        let dt = sim.params.time_step;
        let report = divergence_solve(&input, &params, dt, &mut v, &mut scratch, &mut Alone);
        assert!(report.converged, "{report:?}");
        let included: Vec<usize> = (0..n)
            .filter(|&i| input.neighbours.of(i).len() >= MIN_DIVERGENCE_NEIGHBOURS)
            .collect();
        let remaining = included
            .iter()
            .map(|&i| {
                (dt * density_rate(&input, &scratch.gradients, scratch.solids(), &v, i)).max(0.0)
                    as f64
                    / input.rest_density as f64
            })
            .sum::<f64>()
            / n as f64;
        let initial = 1.5 * dt as f64;
        eprintln!(
            "divergence solve: compression rate x dt {initial:.4} -> {remaining:.6} in {} iterations",
            report.iterations
        );
        assert!(
            remaining <= 1.1 * params.divergence_tolerance as f64,
            "{remaining}"
        );
        // At least the 6^3 particles inside the block's surface layer take part.
        assert!(included.len() >= 216, "{} included", included.len());
        let after: Vec3A = v.iter().copied().sum();
        let scale: f32 = v.iter().map(|v| v.length()).sum();
        assert!(
            (after - before).length() <= 1e-5 * scale,
            "momentum {before} -> {after}"
        );
    }

    #[test]
    fn the_warm_start_shortens_the_next_solve_of_the_same_state() {
        // The compressed block solved once from zero pressure, then the same state again
        // starting from WARM_START times that pressure (what the next step of a resting
        // fluid sees): fewer iterations to the same tolerance.
        let sim = compressed_block();
        let input = input(&sim);
        let n = input.x.len();
        let mut scratch = DfsphScratch::default();
        compute_alpha(&input, &mut scratch);
        let params = IterativeParams::default();
        let dt = sim.params.time_step;
        scratch.v_star = vec![Vec3A::ZERO; n];
        let cold = density_solve(&input, &params, dt, &mut scratch, &mut Alone);
        assert!(scratch.pressure_rho2.iter().any(|&q| q > 0.0));
        scratch.v_star = vec![Vec3A::ZERO; n];
        let warm = density_solve(&input, &params, dt, &mut scratch, &mut Alone);
        eprintln!(
            "density solve: {} iterations cold, {} warm",
            cold.iterations, warm.iterations
        );
        assert!(cold.converged && warm.converged, "{cold:?} {warm:?}");
        assert!(warm.iterations < cold.iterations, "{cold:?} {warm:?}");
    }
}
