//! The force pass: pressure, viscosity, the fused colour field and gravity in one SIMD
//! pass over the neighbour lists, and the boundary particles' pressure and friction.

use super::{Params, Simulation, ViscosityKernel};
use crate::Real;
use crate::block::{LANES, LanePair, NoTerm, PairTerm, gather_lanes, gather_scalars};
use crate::boundary::BoundaryParticles;
use crate::kernel::{Poly6, Spiky, Viscosity};
use crate::neighbours::{CHUNK, NeighbourLists};
use crate::solver::PressureForce;
use crate::surface::SurfaceModel;
use crate::surface::color_field::ColorFieldTerm;
use crate::viscosity::{self, ViscosityInput};
use glam::Vec3A;
use rayon::prelude::*;

impl Simulation {
    /// Stage 3 of [`Simulation::step`] (public for benchmarks; needs stages 1-2 first):
    /// accelerations from pressure, viscosity, surface tension and gravity, in
    /// one pass over the neighbours.
    pub fn compute_accelerations(&mut self) {
        let h = self.params.support_radius;
        let (sigma, threshold) = (self.params.surface_tension, self.params.surface_threshold);
        match self.surface.model {
            SurfaceModel::Fused if sigma > 0.0 => self.force_pass(
                &ColorFieldTerm::new(h, sigma, threshold),
                SurfaceSource::Fused,
            ),
            SurfaceModel::Fused => self.force_pass(&NoTerm, SurfaceSource::Fused),
            SurfaceModel::Stage(_) => self.force_pass(&NoTerm, SurfaceSource::Stage),
        }
        if let ViscousPass::Separate = ViscousPass::of(self.params.viscosity_kernel) {
            let p = &mut self.particles;
            let input = ViscosityInput {
                x: &p.x,
                v: &p.v,
                density: &p.density,
                neighbours: NeighbourLists::new(&p.neighbours),
                mass: self.params.particle_mass,
                support_radius: self.params.support_radius,
                viscosity: self.params.viscosity,
                boundary_viscosity: self.params.boundary_viscosity,
                rest_density: self.params.rest_density,
                boundary: self.boundary.as_deref(),
            };
            if input.viscosity > 0.0 || input.boundary_viscosity > 0.0 {
                viscosity::add_ihmsen2014(&input, &mut p.acceleration);
            }
        }
    }

    /// The force pass with the fused term `term`; `surface` says where the surface force
    /// comes from.
    fn force_pass<T: PairTerm>(&mut self, term: &T, surface: SurfaceSource) {
        let n = self.len();
        let gravity = self.gravity();
        let p = &mut self.particles;
        p.acceleration.resize(n, Vec3A::ZERO);
        let fused = ViscousPass::of(self.params.viscosity_kernel);
        let ctx = ForceContext {
            poly6: Poly6::new(self.params.support_radius),
            spiky: Spiky::new(self.params.support_radius),
            viscosity_kernel: Viscosity::new(self.params.support_radius),
            params: Params {
                // A separate viscosity pass adds its own; the fused sums are then unused.
                viscosity: fused.fused_share(self.params.viscosity),
                boundary_viscosity: fused.fused_share(self.params.boundary_viscosity),
                ..self.params
            },
            poly6_viscosity: matches!(fused, ViscousPass::FusedPoly6),
            gravity,
            tait: self.params.pressure_solver.model().force == PressureForce::TaitPoly6,
        };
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
                    *a = match surface {
                        SurfaceSource::Stage => {
                            ctx.acceleration(i, list, x, v, pressure, volume, density, term, None)
                                + surface_force[i] / density[i]
                        }
                        SurfaceSource::Fused => ctx.acceleration(
                            i,
                            list,
                            x,
                            v,
                            pressure,
                            volume,
                            density,
                            term,
                            Some(flag),
                        ),
                    };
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

/// Where the viscosity is computed, chosen from [`ViscosityKernel`] in one match.
#[derive(Clone, Copy, Debug)]
enum ViscousPass {
    /// In the force pass's lanes with Müller 2003's viscosity kernel Laplacian.
    FusedMuller,
    /// In the force pass's lanes with the poly6 Laplacian.
    FusedPoly6,
    /// A pass of its own after the force pass ([`crate::viscosity`]).
    Separate,
}

impl ViscousPass {
    fn of(kernel: ViscosityKernel) -> Self {
        match kernel {
            ViscosityKernel::Muller2003 => Self::FusedMuller,
            ViscosityKernel::Poly6 => Self::FusedPoly6,
            ViscosityKernel::Ihmsen2014 => Self::Separate,
        }
    }

    /// The part of a viscosity `mu` the force pass applies.
    fn fused_share(self, mu: Real) -> Real {
        match self {
            Self::FusedMuller | Self::FusedPoly6 => mu,
            Self::Separate => 0.0,
        }
    }
}

/// Where the force pass takes the surface force from.
#[derive(Clone, Copy, Debug)]
enum SurfaceSource {
    /// The fused term (it sets the surface flags).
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
    params: Params,
    gravity: Vec3A,
    /// The fused viscosity uses the poly6 Laplacian (else Müller 2003's kernel).
    poly6_viscosity: bool,
    /// The solver's pressure force is Tait's (chosen once per pass, not per particle).
    tait: bool,
}

impl ForceContext {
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
        let tait = self.tait;
        let poly6_viscosity = self.poly6_viscosity;
        let (sums, term_sums) = match (poly6_viscosity, tait) {
            (false, false) => self.lane_sums::<T, false, false>(&n, term),
            (true, false) => self.lane_sums::<T, true, false>(&n, term),
            (false, true) => self.lane_sums::<T, false, true>(&n, term),
            (true, true) => self.lane_sums::<T, true, true>(&n, term),
        };
        let f_pressure = Vec3A::new(sums[0], sums[1], sums[2]);
        let f_viscosity = Vec3A::new(sums[3], sums[4], sums[5]);
        let mut force = f_pressure + self.params.viscosity * f_viscosity;
        if let Some(flag) = surface_flag {
            *flag = 0;
            if T::ACTIVE {
                force += term.force(term_sums, flag);
            }
        }
        force / density[i] + self.gravity
    }

    /// Acceleration from the boundary particles `near` of a fluid particle (Akinci et al.
    /// 2012): pressure $-\sum_k \Psi_k \frac{p_i}{\rho_i^2}\nabla W_{ik}$ (the gradient of
    /// the fluid's pressure force: spiky for the seed, poly6 for WCSPH) and friction
    /// $\frac{\mu_b}{\rho_i}\sum_k \frac{\Psi_k}{\rho_0}(v_k - v_i)\nabla^2 W_{ik}$. Sums in
    /// slot order of the boundary grid (deterministic).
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
        let tait_form = self.tait;
        let mut a = Vec3A::ZERO;
        for &k in near {
            let k = k as usize;
            let x_ik = x_i - xb[k];
            let r = x_ik.length();
            let vol = volume[k];
            let grad = if tait_form {
                self.poly6.gradient(x_ik, r * r)
            } else {
                self.spiky.gradient(x_ik, r)
            };
            a += (pressure_factor * vol) * grad;
            a += (friction * vol * self.viscosity_kernel.laplacian(r)) * (vb[k] - v_i);
        }
        a
    }

    /// The neighbour sums of [`ForceContext::acceleration`], lane-wise:
    /// `[f_p (3), sum V (v_j - v_i) lap W (3)]` and the fused term's sums. Lanes are reduced
    /// in a fixed order, so the result does not depend on the thread count.
    #[inline(always)]
    fn lane_sums<T: PairTerm, const POLY6_VISCOSITY: bool, const TAIT: bool>(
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
        let mut acc = [zero; 6];
        let mut term_acc = term.zero();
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
                let p_j = gather_scalars(pressure, &j);
                let pv = if TAIT {
                    // m rho_i (p_i / rho_i^2 + p_j / rho_j^2): Becker & Teschner 2007 eq. (6),
                    // times rho_i because the sum is divided by rho_i afterwards.
                    let rho_j = gather_scalars(density, &j);
                    mask(mass * (p_over_rho_i + rho_i * p_j / (rho_j * rho_j)))
                } else {
                    (p_i + p_j) * vol
                };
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
                let g_p = if TAIT {
                    pv * q * q
                } else {
                    pv * d * d / r.fast_max(r_min)
                };
                acc[0] += g_p * dx;
                acc[1] += g_p * dy;
                acc[2] += g_p * dz;
                let lap_v = if POLY6_VISCOSITY {
                    q * (three_h2 - seven * r2)
                } else {
                    d
                };
                let w_v = vol * lap_v;
                acc[3] += w_v * dvx;
                acc[4] += w_v * dvy;
                acc[5] += w_v * dvz;
                if T::ACTIVE {
                    let pairs = LanePair {
                        volume: vol,
                        q,
                        r2,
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
        let pressure_factor = if TAIT {
            -poly6_grad
        } else {
            -0.5 * self.spiky.gradient_factor_norm()
        };
        let viscosity_factor = if POLY6_VISCOSITY {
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
    fn scalar_sums(
        ctx: &ForceContext,
        nb: &Neighbourhood,
        tait: bool,
        poly6_visc: bool,
    ) -> ([f64; 10], [f64; 10]) {
        let (mut out, mut magnitude) = ([0.0f64; 10], [0.0f64; 10]);
        let m = ctx.params.particle_mass;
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
            let f_p = if tait {
                let (rho_i, rho_j) = (nb.rho_i, nb.density[j]);
                -ctx.poly6.gradient(x_ij, r2)
                    * (m * rho_i * (nb.p_i / (rho_i * rho_i) + nb.pressure[j] / (rho_j * rho_j)))
            } else {
                -0.5 * (nb.p_i + nb.pressure[j]) * vol * ctx.spiky.gradient(x_ij, r)
            };
            let lap_v = if poly6_visc {
                ctx.poly6.laplacian_r2(r2)
            } else {
                ctx.viscosity_kernel.laplacian(r)
            };
            let f_v = vol * lap_v * (nb.v[j] - nb.v_i);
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

    fn split((sums, colour): ([Real; 6], [Real; 4])) -> ([Real; 6], Option<[Real; 4]>) {
        (sums, Some(colour))
    }

    /// Every SIMD variant of the force pass (surface tension on/off, poly6 or Müller
    /// viscosity Laplacian, seed or Tait pressure) against [`scalar_sums`] on random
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
            let ctx = ForceContext {
                poly6: Poly6::new(h),
                spiky: Spiky::new(h),
                viscosity_kernel: Viscosity::new(h),
                params: Params {
                    support_radius: h,
                    particle_mass: 0.008,
                    ..Params::default()
                },
                gravity: Vec3A::ZERO,
                poly6_viscosity: false,
                tait: false,
            };
            for variant in 0..8 {
                let (tension, poly6_visc, tait) =
                    (variant & 1 == 1, variant & 2 == 2, variant & 4 == 4);
                let term = ColorFieldTerm::new(h, 1.0, 0.0);
                let (simd, colour) = match variant {
                    0 => (ctx.lane_sums::<NoTerm, false, false>(&nb, &NoTerm).0, None),
                    2 => (ctx.lane_sums::<NoTerm, true, false>(&nb, &NoTerm).0, None),
                    4 => (ctx.lane_sums::<NoTerm, false, true>(&nb, &NoTerm).0, None),
                    6 => (ctx.lane_sums::<NoTerm, true, true>(&nb, &NoTerm).0, None),
                    1 => split(ctx.lane_sums::<_, false, false>(&nb, &term)),
                    3 => split(ctx.lane_sums::<_, true, false>(&nb, &term)),
                    5 => split(ctx.lane_sums::<_, false, true>(&nb, &term)),
                    _ => split(ctx.lane_sums::<_, true, true>(&nb, &term)),
                };
                assert_eq!(colour.is_some(), tension);
                let mut all = [0.0; 10];
                all[..6].copy_from_slice(&simd);
                if let Some(c) = colour {
                    all[6..].copy_from_slice(&c);
                }
                let simd = all;
                let (reference, magnitude) = scalar_sums(&ctx, &nb, tait, poly6_visc);
                let components = if tension { 10 } else { 6 };
                for k in 0..components {
                    let err = (simd[k] as f64 - reference[k]).abs();
                    assert!(
                        err <= 1e-4 * magnitude[k] + 1e-30,
                        "case {case} ({n} neighbours), variant tension={tension} \
                         poly6_viscosity={poly6_visc} tait={tait}, sum {k}: SIMD {} vs scalar {}",
                        simd[k],
                        reference[k]
                    );
                }
            }
        }
    }
}
