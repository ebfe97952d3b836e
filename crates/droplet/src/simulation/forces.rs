//! The force pass: pressure, viscosity, the fused colour field and gravity in one SIMD
//! pass over the neighbour lists, and the boundary particles' pressure and friction.
//! Which pressure and viscosity sums its lanes compute is chosen once per pass
//! ([`PressureForce`], [`ViscousPass`]); a solver that applies the pressure itself
//! (DFSPH) gets no pressure sums.

use super::{Params, Simulation, ViscosityKernel};
use crate::Real;
use crate::block::{LANES, LanePair, NoTerm, PairTerm, gather_lanes, gather_scalars};
use crate::boundary::BoundaryParticles;
use crate::kernel::{CubicSpline, Poly6, Spiky, Viscosity};
use crate::neighbours::CHUNK;
use crate::solver::PressureForce;
use crate::surface::SurfaceModel;
use crate::surface::color_field::ColorFieldTerm;
use crate::viscosity;
use glam::Vec3A;
use rayon::prelude::*;

impl Simulation {
    /// Stage 3 of [`Simulation::step`] (public for benchmarks; needs stages 1-2 first):
    /// accelerations from pressure, viscosity, surface tension and gravity, in
    /// one pass over the neighbours.
    pub fn compute_accelerations(&mut self) {
        let h = self.params.support_radius;
        let (sigma, threshold) = (self.params.surface_tension, self.params.surface_threshold);
        // Out of `self` while the force pass borrows it, then back.
        let model = std::mem::replace(&mut self.surface.model, SurfaceModel::Fused);
        match &model {
            SurfaceModel::Fused if sigma > 0.0 => self.force_pass(
                &ColorFieldTerm::new(h, sigma, threshold),
                SurfaceSource::Fused,
            ),
            SurfaceModel::FusedPairwise(pass) if sigma > 0.0 => self.force_pass(
                &pass.term(
                    h,
                    self.params.particle_mass,
                    self.params.rest_density,
                    threshold,
                ),
                SurfaceSource::Fused,
            ),
            SurfaceModel::Fused | SurfaceModel::FusedPairwise(_) => {
                self.force_pass(&NoTerm, SurfaceSource::Fused)
            }
            SurfaceModel::Stage(_) => self.force_pass(&NoTerm, SurfaceSource::Stage),
        }
        self.surface.model = model;
    }

    /// The force pass with the fused term `term`; `surface` says where the surface force
    /// comes from.
    fn force_pass<T: PairTerm>(&mut self, term: &T, surface: SurfaceSource) {
        let n = self.len();
        let gravity = self.gravity();
        let p = &mut self.particles;
        p.acceleration.resize(n, Vec3A::ZERO);
        let ctx = ForceContext::new(
            self.params,
            gravity,
            self.params.pressure_solver.model().force,
        );
        p.surface_flag.resize(n, 0);
        let (x, v, pressure, volume, density) = (&p.x, &p.v, &p.pressure, &p.volume, &p.density);
        let surface_force = &p.surface_force;
        let boundary = self.boundary.as_deref();
        p.acceleration
            .par_chunks_mut(CHUNK)
            .zip(p.surface_flag.par_chunks_mut(CHUNK))
            .zip(p.neighbours.par_iter())
            .enumerate()
            .for_each(|(c, ((acc, flags), lists))| {
                for (k, (a, flag)) in acc.iter_mut().zip(flags.iter_mut()).enumerate() {
                    let i = c * CHUNK + k;
                    let list = &lists.slots[lists.starts[k] as usize..lists.starts[k + 1] as usize];
                    // The fused term sets the flag; a stage set it before.
                    let fused_flag = match surface {
                        SurfaceSource::Stage => None,
                        SurfaceSource::Fused => Some(flag),
                    };
                    *a = ctx
                        .acceleration(i, list, x, v, pressure, volume, density, term, fused_flag);
                    // A stage's force density (or akinci2013's adhesion), where there is one.
                    if let Some(f) = surface_force.get(i) {
                        *a += *f / density[i];
                    }
                    if let Some(b) = boundary {
                        let near = &lists.boundary_slots[lists.boundary_starts[k] as usize
                            ..lists.boundary_starts[k + 1] as usize];
                        if !near.is_empty() {
                            *a += ctx.boundary_acceleration(
                                b,
                                near,
                                x[i],
                                v[i],
                                pressure[i],
                                density[i],
                            );
                        }
                    }
                }
            });
    }
}

/// The viscosity sums of the force pass's lanes, chosen from [`ViscosityKernel`] in one
/// match.
#[derive(Clone, Copy, Debug, PartialEq)]
enum ViscousPass {
    /// Müller 2003's viscosity kernel Laplacian times $v_j - v_i$.
    Muller,
    /// The poly6 Laplacian times $v_j - v_i$.
    Poly6,
    /// Ihmsen et al. 2014's pair-axis form with the cubic spline's gradient
    /// ([`crate::viscosity`]).
    Ihmsen,
}

impl ViscousPass {
    fn of(kernel: ViscosityKernel) -> Self {
        match kernel {
            ViscosityKernel::Muller2003 => Self::Muller,
            ViscosityKernel::Poly6 => Self::Poly6,
            ViscosityKernel::Ihmsen2014 => Self::Ihmsen,
        }
    }
}

/// The lanes' pressure sums ([`PressureForce`] as a const generic).
const P_SPIKY: u8 = 0;
const P_TAIT: u8 = 1;
const P_NONE: u8 = 2;
/// The lanes' viscosity sums ([`ViscousPass`] as a const generic).
const V_MULLER: u8 = 0;
const V_POLY6: u8 = 1;
const V_IHMSEN: u8 = 2;

/// Where the force pass takes the surface force from.
#[derive(Clone, Copy, Debug)]
enum SurfaceSource {
    /// The fused term (it sets the surface flags), plus the surface force density where
    /// the method left one (akinci2013's adhesion; empty otherwise).
    Fused,
    /// The surface stage's force density (the stage set the flags).
    Stage,
}

/// The equation of state of Müller 2003, eq. (12): $p = k(\rho - \rho_0)$.
#[inline(always)]
pub fn equation_of_state(rho: Real, rest_density: Real, stiffness: Real) -> Real {
    stiffness * (rho - rest_density)
}

/// The neighbourhood of one particle for the force sums.
struct Neighbourhood<'a> {
    i: usize,
    x_i: Vec3A,
    v_i: Vec3A,
    p_i: Real,
    neighbours: &'a [u32],
    x: &'a [Vec3A],
    v: &'a [Vec3A],
    pressure: &'a [Real],
    volume: &'a [Real],
    rho_i: Real,
    density: &'a [Real],
}

/// Everything the per-particle force formula needs, built once per step.
struct ForceContext {
    poly6: Poly6,
    spiky: Spiky,
    viscosity_kernel: Viscosity,
    cubic: CubicSpline,
    params: Params,
    gravity: Vec3A,
    /// The viscosity sums (chosen once per pass, not per particle).
    viscous: ViscousPass,
    /// The pressure sums.
    pressure: PressureForce,
}

impl ForceContext {
    fn new(params: Params, gravity: Vec3A, pressure: PressureForce) -> Self {
        let h = params.support_radius;
        Self {
            poly6: Poly6::new(h),
            spiky: Spiky::new(h),
            viscosity_kernel: Viscosity::new(h),
            cubic: CubicSpline::new(h),
            params,
            gravity,
            viscous: ViscousPass::of(params.viscosity_kernel),
            pressure,
        }
    }

    /// Acceleration of particle `i`:
    ///
    /// - pressure, eq. (10): $f^p_i = -\sum_j m_j \frac{p_i + p_j}{2\rho_j}\nabla W_{spiky}$;
    /// - viscosity, eq. (14): $f^v_i = \mu \sum_j m_j \frac{v_j - v_i}{\rho_j}\nabla^2 W_{visc}$;
    /// - colour field, eqs. (15)-(19): $n_i = \sum_j \frac{m_j}{\rho_j}\nabla W_{poly6}$,
    ///   $\kappa_i = -\nabla^2 C_i / |n_i|$, $f^s_i = \sigma \kappa_i n_i$ where
    ///   $|n_i| >$ threshold;
    /// - $a_i = (f^p_i + f^v_i + f^s_i)/\rho_i + g$.
    ///
    /// All terms use $m_j / \rho_j$ (the `volume` array), so one pass over the neighbours
    /// serves all three sums. The neighbour list recorded by the density pass is read
    /// `LANES` at a time, gathered into SIMD lanes and summed lane-wise.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn acceleration<T: PairTerm>(
        &self,
        i: usize,
        neighbours: &[u32],
        x: &[Vec3A],
        v: &[Vec3A],
        pressure: &[Real],
        volume: &[Real],
        density: &[Real],
        term: &T,
        surface_flag: Option<&mut u8>,
    ) -> Vec3A {
        let x_i = x[i];
        let v_i = v[i];
        let p_i = pressure[i];
        let n = Neighbourhood {
            i,
            x_i,
            v_i,
            p_i,
            neighbours,
            x,
            v,
            pressure,
            volume,
            rho_i: density[i],
            density,
        };
        use {PressureForce as P, ViscousPass as V};
        let (sums, term_sums) = match (self.pressure, self.viscous) {
            (P::SymmetricSpiky, V::Muller) => self.lane_sums::<T, P_SPIKY, V_MULLER>(&n, term),
            (P::SymmetricSpiky, V::Poly6) => self.lane_sums::<T, P_SPIKY, V_POLY6>(&n, term),
            (P::SymmetricSpiky, V::Ihmsen) => self.lane_sums::<T, P_SPIKY, V_IHMSEN>(&n, term),
            (P::TaitPoly6, V::Muller) => self.lane_sums::<T, P_TAIT, V_MULLER>(&n, term),
            (P::TaitPoly6, V::Poly6) => self.lane_sums::<T, P_TAIT, V_POLY6>(&n, term),
            (P::TaitPoly6, V::Ihmsen) => self.lane_sums::<T, P_TAIT, V_IHMSEN>(&n, term),
            (P::InSolver, V::Muller) => self.lane_sums::<T, P_NONE, V_MULLER>(&n, term),
            (P::InSolver, V::Poly6) => self.lane_sums::<T, P_NONE, V_POLY6>(&n, term),
            (P::InSolver, V::Ihmsen) => self.lane_sums::<T, P_NONE, V_IHMSEN>(&n, term),
        };
        let f_pressure = Vec3A::new(sums[0], sums[1], sums[2]);
        let f_viscosity = Vec3A::new(sums[3], sums[4], sums[5]);
        let mut force = f_pressure + self.params.viscosity * f_viscosity;
        if let Some(flag) = surface_flag {
            *flag = 0;
            if T::ACTIVE {
                force += term.force(i, term_sums, flag);
            }
        }
        force / density[i] + self.gravity
    }

    /// Acceleration from the boundary particles `near` of a fluid particle (Akinci et al.
    /// 2012): pressure $-\sum_k \Psi_k \frac{p_i}{\rho_i^2}\nabla W_{ik}$ (the gradient of
    /// the fluid's pressure force: spiky for the seed, poly6 for WCSPH; none when the
    /// solver applies the pressure) and friction: with Müller's or the poly6 viscosity
    /// $\frac{\mu_b}{\rho_i}\sum_k \frac{\Psi_k}{\rho_0}(v_k - v_i)\nabla^2 W_{ik}$, with
    /// Ihmsen's the pair-axis form of [`crate::viscosity`]. Sums in slot order of the
    /// boundary grid (deterministic).
    #[inline]
    fn boundary_acceleration(
        &self,
        b: &BoundaryParticles,
        near: &[u32],
        x_i: Vec3A,
        v_i: Vec3A,
        p_i: Real,
        rho_i: Real,
    ) -> Vec3A {
        let (xb, vb, volume) = (b.positions(), b.velocities(), b.volumes());
        let rho_0 = self.params.rest_density;
        let pressure_factor = -rho_0 * p_i / (rho_i * rho_i);
        let friction = self.params.boundary_viscosity / rho_i;
        let h = self.params.support_radius;
        let eps = viscosity::EPSILON * h * h;
        let mut a = Vec3A::ZERO;
        for &k in near {
            let k = k as usize;
            let x_ik = x_i - xb[k];
            let r = x_ik.length();
            let vol = volume[k];
            a += (pressure_factor * vol)
                * match self.pressure {
                    PressureForce::TaitPoly6 => self.poly6.gradient(x_ik, r * r),
                    PressureForce::SymmetricSpiky => self.spiky.gradient(x_ik, r),
                    PressureForce::InSolver => Vec3A::ZERO,
                };
            a += match self.viscous {
                ViscousPass::Muller | ViscousPass::Poly6 => {
                    (friction * vol * self.viscosity_kernel.laplacian(r)) * (vb[k] - v_i)
                }
                // Psi_k / (rho_i rho_0) = V_k / rho_i.
                ViscousPass::Ihmsen => {
                    self.cubic.gradient(x_ik, r)
                        * (viscosity::FACTOR * friction * vol * (v_i - vb[k]).dot(x_ik)
                            / (r * r + eps))
                }
            };
        }
        a
    }

    /// The neighbour sums of [`ForceContext::acceleration`], lane-wise:
    /// `[f_p (3), sum V (v_j - v_i) lap W (3)]` and the fused term's sums. Lanes are reduced
    /// in a fixed order, so the result does not depend on the thread count.
    #[inline(always)]
    fn lane_sums<T: PairTerm, const PRESSURE: u8, const VISCOSITY: u8>(
        &self,
        nb: &Neighbourhood,
        term: &T,
    ) -> ([Real; 6], T::Sums) {
        use wide::f32x4;
        let h = self.params.support_radius;
        let (hv, h2v) = (f32x4::splat(h), f32x4::splat(h * h));
        let zero = f32x4::ZERO;
        // The kernels' constant factors (spiky gradient, viscosity Laplacian, poly6
        // gradient, the seed's 1/2) multiply the finished sums, not every term: fewer
        // registers and multiplications in the loop (its 10 accumulators, the particle's
        // position and velocity and the constants did not fit in 16 SSE registers).
        let (three_h2, seven) = (f32x4::splat(3.0 * h * h), f32x4::splat(7.0));
        let r_min = f32x4::splat(1e-6 * h);
        let eps = f32x4::splat(viscosity::EPSILON * h * h);
        let mut acc = [zero; 6];
        let mut term_acc = term.zero(nb.i, nb.rho_i);
        let (xi, yi, zi) = (
            f32x4::splat(nb.x_i.x),
            f32x4::splat(nb.x_i.y),
            f32x4::splat(nb.x_i.z),
        );
        let (vxi, vyi, vzi) = (
            f32x4::splat(nb.v_i.x),
            f32x4::splat(nb.v_i.y),
            f32x4::splat(nb.v_i.z),
        );
        let (p_i, rho_i) = (f32x4::splat(nb.p_i), f32x4::splat(nb.rho_i));
        let mass = f32x4::splat(self.params.particle_mass);
        let p_over_rho_i = f32x4::splat(nb.p_i / nb.rho_i);
        let lane = f32x4::from(std::array::from_fn::<Real, LANES, _>(|l| l as Real));
        // All per-particle arrays have the same length; cut to one length so that one bounds
        // check per neighbour index serves all the gathers.
        let len = nb.x.len();
        let (x, v, volume, pressure, density) = (
            &nb.x[..len],
            &nb.v[..len],
            &nb.volume[..len],
            &nb.pressure[..len],
            &nb.density[..len],
        );
        // One chunk of `LANES` neighbours `j`; `mask` zeroes the lanes past the end of a
        // last, partial chunk; it is the identity for whole chunks, whose loop so has no
        // per-lane `get` and no mask (callgrind at 98k particles: 629e6 -> 572e6 force-pass
        // instructions). A macro, not a closure: the closure, used twice, was not inlined
        // and its accumulators went through memory (827e6 instructions).
        macro_rules! chunk_sums {
            ($j:expr, $mask:expr) => {{
                let (j, mask): ([usize; LANES], _) = ($j, $mask);
                let [xj, yj, zj] = gather_lanes(x, &j);
                let [vxj, vyj, vzj] = gather_lanes(v, &j);
                let (dx, dy, dz) = (xi - xj, yi - yj, zi - zj);
                let (dvx, dvy, dvz) = (vxj - vxi, vyj - vyi, vzj - vzi);
                let vol = mask(gather_scalars(volume, &j));
                let r2 = dx * dx + dy * dy + dz * dz;
                let r = r2.sqrt();
                let d = (hv - r).fast_max(zero);
                // Seed: -(p_i + p_j)/2 V_j grad W_spiky = -pv * (-45/(pi h^6)) (h - r)^2 / r * x_ij;
                // the self term has x_ij = 0, so r is floored only to keep the product finite.
                // WCSPH: the gradient of poly6, the density kernel, so that the pressure force is
                // the gradient of the energy of the summed density: with the spiky gradient a
                // resting column at mu = 0.5 Pa s boiled at 3.2 m/s r.m.s. (energy pumped in by
                // the mismatch, growing with the sound speed); with poly6, 0.08 m/s.
                let q = (h2v - r2).fast_max(zero);
                if PRESSURE != P_NONE {
                    let p_j = gather_scalars(pressure, &j);
                    let g_p = if PRESSURE == P_TAIT {
                        // m rho_i (p_i / rho_i^2 + p_j / rho_j^2): Becker & Teschner 2007 eq.
                        // (6), times rho_i because the sum is divided by rho_i afterwards.
                        let rho_j = gather_scalars(density, &j);
                        mask(mass * (p_over_rho_i + rho_i * p_j / (rho_j * rho_j))) * q * q
                    } else {
                        (p_i + p_j) * vol * d * d / r.fast_max(r_min)
                    };
                    acc[0] += g_p * dx;
                    acc[1] += g_p * dy;
                    acc[2] += g_p * dz;
                }
                if VISCOSITY == V_IHMSEN {
                    // V_j (v_ij . x_ij) / (r^2 + eps) W'(r) / r, along x_ij.
                    let along = -(dvx * dx + dvy * dy + dvz * dz);
                    let w_v = vol * along / (r2 + eps) * self.cubic.gradient_factor_lanes(r);
                    acc[3] += w_v * dx;
                    acc[4] += w_v * dy;
                    acc[5] += w_v * dz;
                } else {
                    let lap_v = if VISCOSITY == V_POLY6 {
                        q * (three_h2 - seven * r2)
                    } else {
                        d
                    };
                    let w_v = vol * lap_v;
                    acc[3] += w_v * dvx;
                    acc[4] += w_v * dvy;
                    acc[5] += w_v * dvz;
                }
                if T::ACTIVE {
                    let pairs = LanePair {
                        j,
                        volume: vol,
                        q,
                        r2,
                        r,
                        dx,
                        dy,
                        dz,
                    };
                    term.add(&mut term_acc, &pairs);
                }
            }};
        }
        let whole = nb.neighbours.chunks_exact(LANES);
        let rest = whole.remainder();
        for chunk in whole {
            chunk_sums!(std::array::from_fn(|l| chunk[l] as usize), |w: f32x4| w);
        }
        if let Some(&first) = rest.first() {
            // Missing lanes repeat the first neighbour with zero weight (their pressure and
            // volume factors are masked to zero).
            let j = std::array::from_fn(|l| rest.get(l).copied().unwrap_or(first) as usize);
            let live = lane.simd_lt(f32x4::splat(rest.len() as Real));
            chunk_sums!(j, |w: f32x4| w & live);
        }
        let poly6_grad = self.poly6.gradient_norm();
        let pressure_factor = match PRESSURE {
            P_TAIT => -poly6_grad,
            P_SPIKY => -0.5 * self.spiky.gradient_factor_norm(),
            _ => 0.0,
        };
        let viscosity_factor = if VISCOSITY == V_IHMSEN {
            viscosity::FACTOR
        } else if VISCOSITY == V_POLY6 {
            poly6_grad
        } else {
            self.viscosity_kernel.laplacian_norm()
        };
        let factors = [
            pressure_factor,
            pressure_factor,
            pressure_factor,
            viscosity_factor,
            viscosity_factor,
            viscosity_factor,
        ];
        let mut sums = [0.0; 6];
        for ((sum, lanes), factor) in sums.iter_mut().zip(acc).zip(factors) {
            *sum = factor * lanes.reduce_add();
        }
        (sums, term.sums(term_acc))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equation_of_state_is_linear_in_the_density_excess() {
        assert_eq!(equation_of_state(1010.0, 1000.0, 50.0), 500.0);
        assert_eq!(equation_of_state(990.0, 1000.0, 50.0), -500.0);
    }

    /// The neighbour sums of one particle computed term by term from `kernel.rs`, in f64:
    /// `[f_p (3), sum V (v_j - v_i) lap W (3), n (3), lap C]` as `lane_sums` defines them,
    /// and the sums of the terms' magnitudes (the scale of each sum's rounding).
    fn scalar_sums(ctx: &ForceContext, nb: &Neighbourhood) -> ([f64; 10], [f64; 10]) {
        let (mut out, mut magnitude) = ([0.0f64; 10], [0.0f64; 10]);
        let m = ctx.params.particle_mass;
        let h = ctx.params.support_radius;
        for &j in nb.neighbours {
            let j = j as usize;
            let x_ij = nb.x_i - nb.x[j];
            let r2 = x_ij.length_squared();
            let r = r2.sqrt();
            let vol = nb.volume[j];
            if r == 0.0 {
                // The particle itself: no pressure, viscosity or colour gradient, but its
                // own colour Laplacian (Müller 2003 sums over all j, itself included).
                let lap_c = vol * ctx.poly6.laplacian_r2(0.0);
                out[9] += lap_c as f64;
                magnitude[9] += lap_c.abs() as f64;
                continue;
            }
            let f_p = match ctx.pressure {
                PressureForce::TaitPoly6 => {
                    let (rho_i, rho_j) = (nb.rho_i, nb.density[j]);
                    -ctx.poly6.gradient(x_ij, r2)
                        * (m * rho_i
                            * (nb.p_i / (rho_i * rho_i) + nb.pressure[j] / (rho_j * rho_j)))
                }
                PressureForce::SymmetricSpiky => {
                    -0.5 * (nb.p_i + nb.pressure[j]) * vol * ctx.spiky.gradient(x_ij, r)
                }
                PressureForce::InSolver => Vec3A::ZERO,
            };
            let f_v = match ctx.viscous {
                ViscousPass::Poly6 => vol * ctx.poly6.laplacian_r2(r2) * (nb.v[j] - nb.v_i),
                ViscousPass::Muller => vol * ctx.viscosity_kernel.laplacian(r) * (nb.v[j] - nb.v_i),
                ViscousPass::Ihmsen => {
                    let eps = viscosity::EPSILON * h * h;
                    ctx.cubic.gradient(x_ij, r)
                        * (viscosity::FACTOR * vol * (nb.v_i - nb.v[j]).dot(x_ij) / (r2 + eps))
                }
            };
            let n = vol * ctx.poly6.gradient(x_ij, r2);
            let lap_c = vol * ctx.poly6.laplacian_r2(r2);
            let terms = [
                f_p.x, f_p.y, f_p.z, f_v.x, f_v.y, f_v.z, n.x, n.y, n.z, lap_c,
            ];
            for k in 0..10 {
                out[k] += terms[k] as f64;
                magnitude[k] += terms[k].abs() as f64;
            }
        }
        (out, magnitude)
    }

    /// akinci2013 as the engine runs it (the normals' SIMD pass, then the term in the force
    /// pass's lanes) against the paper's formula summed pair by pair in f64 from the same
    /// state: a jittered 7 x 7 x 7 blob (surface, corners and bulk; partial lane chunks),
    /// the acceleration with sigma = 1 minus the one with sigma = 0. Tolerance: 1e-4 of the
    /// sum of the terms' magnitudes (f32 sums in another order).
    #[test]
    fn the_fused_akinci_force_matches_the_pair_by_pair_sum() {
        use crate::container::CubeBox;
        use crate::neighbours::NeighbourLists;
        use crate::simulation::GravityMode;
        use crate::surface::SurfaceTensionMethod;
        use crate::surface::akinci2013::{akinci_gamma, cohesion_spline};
        let s = 0.02;
        let mut next = crate::test_support::lcg(5);
        let x: Vec<Vec3A> = crate::test_support::lattice([7, 7, 7], s)
            .into_iter()
            .map(|p| {
                p - Vec3A::splat(3.0 * s) + (Vec3A::new(next(), next(), next()) - 0.5) * 0.4 * s
            })
            .collect();
        let params = Params {
            surface_tension: 1.0,
            surface_tension_method: SurfaceTensionMethod::Akinci2013,
            ..Params::default()
        };
        let n = x.len();
        let mut sim = Simulation::new(
            params,
            CubeBox::new(Vec3A::ZERO, 1.0),
            GravityMode::Off,
            x,
            vec![Vec3A::ZERO; n],
        )
        .expect("valid");
        sim.sort_particles();
        sim.compute_densities();
        sim.compute_surface_forces();
        sim.compute_accelerations();
        let with = sim.particles.acceleration.clone();
        let flags = sim.particles.surface_flag.clone();
        sim.params.surface_tension = 0.0;
        sim.compute_surface_forces();
        sim.compute_accelerations();
        let without = sim.particles.acceleration.clone();

        let p = &sim.particles;
        let lists = NeighbourLists::new(&p.neighbours);
        let (h, m, rho_0) = (
            params.support_radius,
            params.particle_mass,
            params.rest_density,
        );
        let poly6 = Poly6::new(h);
        let normal = |i: usize| {
            let mut n = [0.0f64; 3];
            for j in lists.others(i) {
                let g = poly6.gradient(p.x[i] - p.x[j], (p.x[i] - p.x[j]).length_squared())
                    * p.volume[j]
                    * h;
                for c in 0..3 {
                    n[c] += g[c] as f64;
                }
            }
            n
        };
        let normals: Vec<[f64; 3]> = (0..n).map(normal).collect();
        let gamma = akinci_gamma(1.0, m, rho_0, h) as f64;
        let mut surface = 0;
        for i in 0..n {
            let (mut sum, mut magnitude) = ([0.0f64; 3], [0.0f64; 3]);
            for j in lists.others(i) {
                let x_ij = p.x[i] - p.x[j];
                let r = x_ij.length();
                let k = 2.0 * rho_0 as f64 / (p.density[i] as f64 + p.density[j] as f64);
                let c = m as f64 * cohesion_spline(h, r) as f64 / r as f64;
                for d in 0..3 {
                    let term = -gamma * k * (c * x_ij[d] as f64 + normals[i][d] - normals[j][d]);
                    sum[d] += term;
                    magnitude[d] += term.abs();
                }
            }
            for d in 0..3 {
                let fused = (with[i][d] - without[i][d]) as f64;
                assert!(
                    (fused - sum[d]).abs() <= 1e-4 * magnitude[d] + 1e-6,
                    "particle {i}, component {d}: fused {fused} vs pair by pair {}",
                    sum[d]
                );
            }
            let len = normals[i].iter().map(|c| c * c).sum::<f64>().sqrt() / h as f64;
            let expected = len > params.surface_threshold as f64;
            surface += expected as usize;
            // Exactly at the threshold the rounding may decide.
            if (len - params.surface_threshold as f64).abs() > 1e-3 * len {
                assert_eq!(
                    flags[i] == 1,
                    expected,
                    "flag of particle {i} (|n| = {len} 1/m)"
                );
            }
        }
        assert!(
            surface > 0 && surface < n,
            "{surface} of {n} particles flagged"
        );
    }

    /// akinci2013's adhesion (computed with the normals, added in the force pass): the
    /// acceleration with `adhesion = 1` minus the one with 0 is the paper's
    /// $-\beta \sum_k \rho_0 V_k A(r_{ik}) \hat x_{ik}$ (f64, pair by pair) for a block resting on
    /// the particle floor, zero for particles without boundary neighbours, and pulls the
    /// bottom layer down.
    #[test]
    fn akinci_adhesion_pulls_towards_the_boundary_particles() {
        use crate::neighbours::NeighbourLists;
        use crate::surface::akinci2013::{adhesion_spline, akinci_gamma};
        let mut sim = crate::test_support::prepared(
            "version = 1\n[simulation]\nparticle_spacing = 0.02\n\
             [material]\nsurface_tension = 1.0\nadhesion = 1.0\n\
             [boundary]\nwalls = \"particles\"\n[container]\nsize = 0.3\n\
             [gravity]\nmode = \"off\"\n\
             [[fluid]]\nshape = \"box\"\nmin = [-0.05, -0.15, -0.05]\nmax = [0.05, -0.07, 0.05]\n",
        );
        sim.compute_surface_forces();
        sim.compute_accelerations();
        let with = sim.particles.acceleration.clone();
        sim.params.adhesion = 0.0;
        sim.compute_surface_forces();
        sim.compute_accelerations();
        let without = sim.particles.acceleration.clone();
        let params = sim.params;
        let (h, rho_0) = (params.support_radius, params.rest_density);
        let beta = akinci_gamma(1.0, params.particle_mass, rho_0, h) as f64;
        let b = sim.boundary.as_deref().expect("particle walls");
        let lists = NeighbourLists::new(&sim.particles.neighbours);
        let x = &sim.particles.x;
        let (mut touching, mut down) = (0, 0);
        for i in 0..x.len() {
            let mut expected = [0.0f64; 3];
            for &k in lists.boundary_of(i) {
                let k = k as usize;
                let x_ik = x[i] - b.positions()[k];
                let r = x_ik.length();
                let w = beta * rho_0 as f64 * b.volumes()[k] as f64 * adhesion_spline(h, r) as f64
                    / r as f64;
                for d in 0..3 {
                    expected[d] -= w * x_ik[d] as f64;
                }
            }
            let scale = expected.iter().map(|e| e.abs()).sum::<f64>();
            if scale > 0.0 {
                touching += 1;
                down += (expected[1] < 0.0) as usize;
            }
            for d in 0..3 {
                let got = (with[i][d] - without[i][d]) as f64;
                assert!(
                    (got - expected[d]).abs() <= 1e-4 * scale + 1e-6,
                    "particle {i}, component {d}: {got} vs {}",
                    expected[d]
                );
            }
        }
        assert!(
            touching > 0 && touching < x.len(),
            "{touching} of {} near the floor",
            x.len()
        );
        assert!(down > touching / 2, "{down} of {touching} pulled down");
    }

    fn split((sums, colour): ([Real; 6], [Real; 4])) -> ([Real; 6], Option<[Real; 4]>) {
        (sums, Some(colour))
    }

    /// Every SIMD variant of the force pass (surface tension on/off; Müller, poly6 or
    /// Ihmsen viscosity; seed, Tait or no pressure) against [`scalar_sums`] on random
    /// neighbourhoods of 1 to 70 neighbours (whole and partial lane chunks, some beyond
    /// the support radius, the particle itself included). Tolerance: 1e-4 of the sum of
    /// the terms' magnitudes per component (f32 sums in another order).
    #[test]
    fn every_simd_force_variant_matches_the_scalar_kernels() {
        let h = 0.04;
        let mut next = crate::test_support::lcg(17);
        for case in 0..300 {
            let n = 1 + case % 70;
            let x: Vec<Vec3A> = (0..n)
                .map(|_| (Vec3A::new(next(), next(), next()) * 2.0 - 1.0) * (1.1 * h))
                .collect();
            let v: Vec<Vec3A> = (0..n)
                .map(|_| Vec3A::new(next(), next(), next()) * 2.0 - 1.0)
                .collect();
            let pressure: Vec<Real> = (0..n).map(|_| 2000.0 * next() - 500.0).collect();
            let density: Vec<Real> = (0..n).map(|_| 900.0 + 200.0 * next()).collect();
            let volume: Vec<Real> = density.iter().map(|rho| 0.008 / rho).collect();
            let neighbours: Vec<u32> = (0..n as u32).collect();
            let i = 0;
            let nb = Neighbourhood {
                i,
                x_i: x[i],
                v_i: v[i],
                p_i: pressure[i],
                neighbours: &neighbours,
                x: &x,
                v: &v,
                pressure: &pressure,
                volume: &volume,
                rho_i: density[i],
                density: &density,
            };
            let params = Params {
                support_radius: h,
                particle_mass: 0.008,
                ..Params::default()
            };
            use {PressureForce as P, ViscosityKernel as K};
            for variant in 0..18 {
                let tension = variant % 2 == 1;
                let pressure = [P::SymmetricSpiky, P::TaitPoly6, P::InSolver][variant / 6];
                let kernel = [K::Muller2003, K::Poly6, K::Ihmsen2014][(variant / 2) % 3];
                let ctx = ForceContext::new(
                    Params {
                        viscosity_kernel: kernel,
                        ..params
                    },
                    Vec3A::ZERO,
                    pressure,
                );
                let term = ColorFieldTerm::new(h, 1.0, 0.0);
                macro_rules! sums {
                    ($p:expr, $v:expr) => {
                        if tension {
                            split(ctx.lane_sums::<_, $p, $v>(&nb, &term))
                        } else {
                            (ctx.lane_sums::<NoTerm, $p, $v>(&nb, &NoTerm).0, None)
                        }
                    };
                }
                let (simd, colour) = match (pressure, ctx.viscous) {
                    (P::SymmetricSpiky, ViscousPass::Muller) => sums!(P_SPIKY, V_MULLER),
                    (P::SymmetricSpiky, ViscousPass::Poly6) => sums!(P_SPIKY, V_POLY6),
                    (P::SymmetricSpiky, ViscousPass::Ihmsen) => sums!(P_SPIKY, V_IHMSEN),
                    (P::TaitPoly6, ViscousPass::Muller) => sums!(P_TAIT, V_MULLER),
                    (P::TaitPoly6, ViscousPass::Poly6) => sums!(P_TAIT, V_POLY6),
                    (P::TaitPoly6, ViscousPass::Ihmsen) => sums!(P_TAIT, V_IHMSEN),
                    (P::InSolver, ViscousPass::Muller) => sums!(P_NONE, V_MULLER),
                    (P::InSolver, ViscousPass::Poly6) => sums!(P_NONE, V_POLY6),
                    (P::InSolver, ViscousPass::Ihmsen) => sums!(P_NONE, V_IHMSEN),
                };
                assert_eq!(colour.is_some(), tension);
                let mut all = [0.0; 10];
                all[..6].copy_from_slice(&simd);
                if let Some(c) = colour {
                    all[6..].copy_from_slice(&c);
                }
                let simd = all;
                let (reference, magnitude) = scalar_sums(&ctx, &nb);
                let components = if tension { 10 } else { 6 };
                for k in 0..components {
                    let err = (simd[k] as f64 - reference[k]).abs();
                    assert!(
                        err <= 1e-4 * magnitude[k] + 1e-30,
                        "case {case} ({n} neighbours), variant tension={tension} \
                         {pressure:?} {kernel:?}, sum {k}: SIMD {} vs scalar {}",
                        simd[k],
                        reference[k]
                    );
                }
            }
        }
    }
}
