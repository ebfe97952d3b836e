//! Akinci et al. 2013, "Versatile surface tension and adhesion for SPH fluids" (SIGGRAPH
//! Asia): surface tension from forces between pairs of particles, equal and opposite, so
//! that a free blob's total momentum and centre of mass stay where they are (issue #14).
//!
//! On particle $i$, per unit mass, from each fluid neighbour $j$:
//! $-\gamma K_{ij}\,(m_j C(r_{ij})\,\hat x_{ij} + n_i - n_j)$ with
//! - cohesion: their spline $C$ (support $h$; attractive beyond $0.28 h$, repulsive inside,
//!   so that particles do not clump),
//! - curvature: the scaled colour-field normal $n_i = h \sum_j V_j \nabla W_{ij}$ (poly6),
//!   whose differences pull bulges in and push hollows out,
//! - $K_{ij} = 2\rho_0 / (\rho_i + \rho_j)$, which strengthens the force between particles
//!   short of neighbours (at the surface);
//!
//! and from each boundary particle $k$, if adhesion is on: $-\beta \Psi_k A(r_{ik})\hat x_{ik}$
//! with their spline $A$ and $\Psi_k = \rho_0 V_k$. $\gamma$ is derived from the scene's
//! `sigma` (N/m) by [`akinci_gamma`]; $\beta$ = `adhesion` $\times \gamma$.
//!
//! Each pair's two terms are computed from the same operands in each particle's pass
//! (gathers over the density pass's lists), so they cancel exactly and the total momentum
//! moves only by the rounding of the sums. The normals take a SIMD pass of their own
//! ([`super::color_field::color_gradients`] times $h$); the pair terms are summed in the force pass's SIMD lanes
//! ([`AkinciTerm`], a [`PairTerm`]), which flags the particles whose colour-field normal is
//! longer than the threshold (for display; the forces act on every particle).

use super::SurfaceInput;
use crate::Real;
use crate::block::{LanePair, PairTerm, gather_lanes};
use glam::Vec3A;
use rayon::prelude::*;
use wide::f32x4;

/// Minimum particles per rayon task.
const MIN_LEN: usize = 512;

/// Parameters of [`akinci2013`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Akinci2013Params {
    /// Adhesion coefficient $\beta$ towards boundary particles (0: off). Dimensionless
    /// multiple of the cohesion's $\gamma$ (Akinci et al. use values of the order of 1).
    pub adhesion: Real,
}

impl Default for Akinci2013Params {
    fn default() -> Self {
        Self { adhesion: 0.0 }
    }
}

/// Akinci et al. 2013's cohesion spline $C(r)$ (1/m^3), support $h$.
#[inline(always)]
pub fn cohesion_spline(h: Real, r: Real) -> Real {
    let norm = 32.0 / (std::f32::consts::PI * h.powi(9));
    if r <= 0.0 || r > h {
        0.0
    } else {
        let c = (h - r).powi(3) * r.powi(3);
        if 2.0 * r > h {
            norm * c
        } else {
            norm * (2.0 * c - h.powi(6) / 64.0)
        }
    }
}

/// $m\,C(r)/r$ with the constants of [`cohesion_spline`] computed once (the force pass's
/// form: the cohesion on $i$ is $-\gamma K_{ij}\,x_{ij}\,m C(r)/r$). The GPU backend
/// takes its constants ([`CohesionSpline::constants`]).
pub struct CohesionSpline {
    h: Real,
    norm: Real,
    offset: Real,
}

impl CohesionSpline {
    /// The spline for support radius `h` (m) and particle mass `mass` (kg).
    pub fn new(h: Real, mass: Real) -> Self {
        Self {
            h,
            norm: mass * 32.0 / (std::f32::consts::PI * h.powi(9)),
            offset: h.powi(6) / 64.0,
        }
    }

    /// `(m 32 / (pi h^9), h^6 / 64)`: $m C(r)/r$ is `norm` $(h - r)^3 r^2$ for
    /// $r > h/2$ and `norm` $(2 (h - r)^3 r^2 - $ `offset` $/ r)$ below.
    pub fn constants(&self) -> (Real, Real) {
        (self.norm, self.offset)
    }

    /// $m\,C(r)/r$.
    #[inline(always)]
    pub fn over_r(&self, r: Real) -> Real {
        if r <= 0.0 || r > self.h {
            return 0.0;
        }
        let u = self.h - r;
        let c = u * u * u * r * r; // (h - r)^3 r^3 / r
        if 2.0 * r > self.h {
            self.norm * c
        } else {
            self.norm * (2.0 * c - self.offset / r)
        }
    }
}

/// Akinci et al. 2013's adhesion spline $A(r)$ (1/m^3.25 in their units), support $h$,
/// non-zero for $h/2 < r \le h$.
#[inline(always)]
pub fn adhesion_spline(h: Real, r: Real) -> Real {
    if 2.0 * r <= h || r > h {
        0.0
    } else {
        let u = (-4.0 * r * r / h + 6.0 * r - 2.0 * h).max(0.0);
        0.007 / h.powf(3.25) * u.powf(0.25)
    }
}

/// Akinci et al. 2013's $\gamma$ for a surface tension `sigma` (N/m): $\gamma$ scales a
/// pair force, and what it means as a surface tension depends on the particle mass and
/// the support radius, so a scene states `sigma` and we divide by the model's measured
/// surface tension per unit $\gamma$: [`SURFACE_STRESS_PER_ENERGY`] times
/// [`cohesion_surface_energy`].
pub fn akinci_gamma(sigma: Real, mass: Real, rest_density: Real, h: Real) -> Real {
    let per_gamma = SURFACE_STRESS_PER_ENERGY * cohesion_surface_energy(mass, rest_density, h);
    if per_gamma > 0.0 {
        sigma / per_gamma
    } else {
        0.0
    }
}

/// The model's mechanical surface tension (the Laplace pressure of a resting drop times
/// `R / 2`) per unit of the cohesion's continuum surface energy [`cohesion_surface_energy`],
/// measured with WCSPH at `h = 2` spacings: 2.93 at `R / h` = 4 and 6 (3.12 at 3), from the
/// virial of all pair forces inside resting drops (`tools/surface_tension/akinci_pressure.py`)
/// and alike from the SPH pressure over three radii (docs/surface-tension.md). The
/// continuum estimate misses `K_ij`'s strengthening between the particles short of
/// neighbours at the surface and the discrete arrangement there.
pub const SURFACE_STRESS_PER_ENERGY: Real = 2.93;

/// Surface energy (N/m) of the cohesion term per unit $\gamma$, in a continuum of
/// particles of mass `mass` at number density $\nu = \rho_0 / m$: with the pair
/// potential $\phi(r) = -m^2 \int_r^h C(s)\,ds$ (per unit $\gamma$; the cohesion's radial
/// force is $-\phi'$), two half spaces in contact interact with energy
/// $\pi \nu^2 \int_0^h r^3 \phi(r)\,dr$ per unit area, and separating them costs
/// $2\sigma$, so $\sigma = -\frac{\pi \nu^2}{2} \int_0^h r^3 \phi(r)\,dr$ (midpoint rule).
pub fn cohesion_surface_energy(mass: Real, rest_density: Real, h: Real) -> Real {
    let nu = (rest_density / mass) as f64;
    let m = mass as f64;
    let n = 4000;
    let dr = h as f64 / n as f64;
    // phi from r = h downwards.
    let (mut phi, mut integral) = (0.0f64, 0.0f64);
    for k in (0..n).rev() {
        let r = (k as f64 + 0.5) * dr;
        phi -= m * m * cohesion_spline(h, r as Real) as f64 * dr;
        integral += phi * r.powi(3) * dr;
    }
    (-std::f64::consts::PI * nu * nu / 2.0 * integral) as Real
}

/// akinci2013 as the engine runs it ([`super::SurfaceModel::FusedPairwise`]): a pass of its
/// own for the scaled normals ([`Akinci2013Pass::prepare`]; the adhesion too, which reads
/// only boundary particles), then the cohesion and curvature summed in the force pass's
/// SIMD lanes ([`AkinciTerm`]). Keeps the normals between steps.
#[derive(Debug, Default)]
pub struct Akinci2013Pass {
    /// Akinci's normals $h n_i$ per slot (dimensionless), from the last [`Self::prepare`].
    pub normals: Vec<Vec3A>,
    /// $\gamma$ of the last [`Self::prepare`] ([`akinci_gamma`]).
    pub gamma: Real,
}

impl Akinci2013Pass {
    /// Fills [`Self::normals`] and, where adhesion is on and there are boundary particles,
    /// `adhesion` with the adhesion force density (N/m^3) of every slot; otherwise empties
    /// `adhesion`.
    pub fn prepare(
        &mut self,
        input: &SurfaceInput,
        params: &Akinci2013Params,
        rest_density: Real,
        adhesion: &mut Vec<Vec3A>,
    ) {
        super::color_field::color_gradients(input, input.support_radius, &mut self.normals);
        self.gamma = akinci_gamma(
            input.surface_tension,
            input.particle_mass,
            rest_density,
            input.support_radius,
        );
        let beta = params.adhesion * self.gamma;
        match input.boundary {
            Some(b) if beta > 0.0 => adhesion_forces(input, b, beta, rest_density, adhesion),
            _ => adhesion.clear(),
        }
    }

    /// The force pass's term on the state of the last [`Self::prepare`], for support radius
    /// `h`, particle mass, rest density and the surface threshold (1/m).
    pub fn term(&self, h: Real, mass: Real, rest_density: Real, threshold: Real) -> AkinciTerm<'_> {
        AkinciTerm::new(&self.normals, self.gamma, h, mass, rest_density, threshold)
    }

    /// Heap memory held between steps (bytes).
    pub fn heap_bytes(&self) -> usize {
        16 * self.normals.capacity()
    }
}

/// The adhesion force density towards the boundary particles,
/// $\rho_i \cdot -\beta \sum_k \rho_0 V_k A(r_{ik}) \hat x_{ik}$, of every slot.
fn adhesion_forces(
    input: &SurfaceInput,
    boundary: &crate::boundary::BoundaryParticles,
    beta: Real,
    rest_density: Real,
    force: &mut Vec<Vec3A>,
) {
    let (x, rho) = (input.positions, input.densities);
    let h = input.support_radius;
    let (xb, volume) = (boundary.positions(), boundary.volumes());
    force.resize(x.len(), Vec3A::ZERO);
    force
        .par_iter_mut()
        .enumerate()
        .with_min_len(MIN_LEN)
        .for_each(|(i, f)| {
            let mut a = Vec3A::ZERO;
            for &k in input.neighbours.boundary_of(i) {
                let k = k as usize;
                let x_ik = x[i] - xb[k];
                let r = x_ik.length();
                if r > 0.0 {
                    a -= x_ik * (beta * rest_density * volume[k] * adhesion_spline(h, r) / r);
                }
            }
            *f = a * rho[i];
        });
}

/// Akinci et al. 2013's cohesion and curvature between fluid pairs as a [`PairTerm`] of the
/// force pass: on particle $i$ the force density
/// $-\gamma \rho_i \sum_j K_{ij}\,(m_j C(r)\,x_{ij} / r + n_i - n_j)$ with
/// $K_{ij} = 2\rho_0 / (\rho_i + \rho_j)$, $\rho_j = m / V_j$. Both particles of a pair
/// compute its terms from the same operands, so they cancel exactly.
#[derive(Clone, Copy, Debug)]
pub struct AkinciTerm<'a> {
    /// $h n$ per slot ([`super::color_field::color_gradients`] times $h$).
    normals: &'a [Vec3A],
    h: f32x4,
    half_h: f32x4,
    r_min: f32x4,
    /// `m 32 / (pi h^9)` and `h^6 / 64` ([`CohesionSpline::constants`]).
    norm: f32x4,
    offset: f32x4,
    two_rho0: f32x4,
    mass: f32x4,
    /// $-\gamma$.
    scale: Real,
    /// `(threshold h)^2`: a particle whose unscaled normal is longer than the threshold is
    /// flagged as surface.
    threshold2: Real,
}

impl<'a> AkinciTerm<'a> {
    /// The term for the normals $h n$ ([`super::color_field::color_gradients`] times $h$), the cohesion coefficient `gamma`
    /// ([`akinci_gamma`]), support radius `h`, particle mass, rest density and the surface
    /// threshold (1/m).
    pub fn new(
        normals: &'a [Vec3A],
        gamma: Real,
        h: Real,
        mass: Real,
        rest_density: Real,
        threshold: Real,
    ) -> Self {
        let (norm, offset) = CohesionSpline::new(h, mass).constants();
        Self {
            normals,
            h: f32x4::splat(h),
            half_h: f32x4::splat(0.5 * h),
            r_min: f32x4::splat(1e-6 * h),
            norm: f32x4::splat(norm),
            offset: f32x4::splat(offset),
            two_rho0: f32x4::splat(2.0 * rest_density),
            mass: f32x4::splat(mass),
            scale: -gamma,
            threshold2: (threshold * h) * (threshold * h),
        }
    }
}

impl PairTerm for AkinciTerm<'_> {
    /// `[sum (3), h n_i (3), rho_i]` lane-wise.
    type Acc = [f32x4; 7];
    /// `rho_i sum_j K_ij (m C x_ij / r + n_i - n_j)`.
    type Sums = [Real; 3];

    #[inline(always)]
    fn zero(&self, i: usize, rho_i: Real) -> Self::Acc {
        let n = self.normals[i];
        let z = f32x4::ZERO;
        [
            z,
            z,
            z,
            f32x4::splat(n.x),
            f32x4::splat(n.y),
            f32x4::splat(n.z),
            f32x4::splat(rho_i),
        ]
    }

    #[inline(always)]
    fn add(&self, acc: &mut Self::Acc, p: &LanePair) {
        let [nxj, nyj, nzj] = gather_lanes(self.normals, &p.j);
        // K_ij = 2 rho_0 / (rho_i + m / V_j) = 2 rho_0 V_j / (rho_i V_j + m): zero in the
        // unused lanes, whose volume is zero.
        let k = self.two_rho0 * p.volume / (acc[6] * p.volume + self.mass);
        // m C(r) / r: norm (h - r)^3 r^2 beyond h/2, norm (2 (h - r)^3 r^2 - offset / r)
        // inside (r floored only to keep the self pair's product with x_ij = 0 finite).
        let u = (self.h - p.r).fast_max(f32x4::ZERO);
        let c = u * u * u * p.r2;
        let inner = c + c - self.offset / p.r.fast_max(self.r_min);
        let cohesion = p.r.simd_gt(self.half_h).select(c, inner) * self.norm;
        acc[0] += k * (cohesion * p.dx + (acc[3] - nxj));
        acc[1] += k * (cohesion * p.dy + (acc[4] - nyj));
        acc[2] += k * (cohesion * p.dz + (acc[5] - nzj));
    }

    #[inline(always)]
    fn sums(&self, acc: Self::Acc) -> Self::Sums {
        let rho_i = acc[6].as_array()[0];
        [0, 1, 2].map(|c| acc[c].reduce_add() * rho_i)
    }

    #[inline(always)]
    fn force(&self, i: usize, sums: Self::Sums, flag: &mut u8) -> Vec3A {
        *flag = (self.scale < 0.0 && self.normals[i].length_squared() > self.threshold2) as u8;
        Vec3A::from(sums) * self.scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pair potential per unit gamma, $\phi(r) = -m^2 \int_r^h C$, by the midpoint rule.
    fn potential(mass: Real, h: Real, r: Real) -> f64 {
        let n = 2000;
        let dr = (h - r) as f64 / n as f64;
        -(0..n)
            .map(|k| cohesion_spline(h, (r as f64 + (k as f64 + 0.5) * dr) as Real) as f64)
            .sum::<f64>()
            * dr
            * (mass as f64).powi(2)
    }

    #[test]
    fn the_cohesion_surface_energy_is_half_the_work_to_split_a_fine_lattice() {
        // A cubic lattice fine against the support (h = 6 s): the energy per area of the
        // pairs across a plane between two lattice layers, summed directly, is -2 sigma.
        let (rho_0, s): (Real, Real) = (1000.0, 0.01);
        let h = 6.0 * s;
        let m = rho_0 * s * s * s;
        let reach = (h / s).ceil() as i32;
        let mut across = 0.0f64;
        // One column of particles above the plane (z = (k - 0.5) s, k >= 1) against all
        // particles below it (per column: the energy per area times s^2).
        for k in 1..=reach {
            for (a, b, l) in (-reach..=reach).flat_map(|a| {
                (-reach..=reach).flat_map(move |b| (0..reach).map(move |l| (a, b, l)))
            }) {
                let d = Vec3A::new(a as f32 * s, b as f32 * s, (k + l) as f32 * s);
                let r = d.length();
                if r < h {
                    across += potential(m, h, r);
                }
            }
        }
        let sigma_lattice = -across / (s as f64 * s as f64) / 2.0;
        let sigma = cohesion_surface_energy(m, rho_0, h) as f64;
        assert!(sigma > 0.0, "cohesion attracts: {sigma}");
        let error = (sigma_lattice / sigma - 1.0).abs();
        assert!(
            error < 0.03,
            "lattice {sigma_lattice:.4e}, continuum {sigma:.4e}"
        );
    }

    #[test]
    fn the_force_pass_spline_is_m_c_over_r() {
        let (h, m) = (0.04, 0.008);
        let s = CohesionSpline::new(h, m);
        for k in 1..50 {
            let r = h * k as Real / 48.0;
            let want = m * cohesion_spline(h, r) / r;
            assert!(
                (s.over_r(r) - want).abs() <= 1e-5 * want.abs().max(1e-3),
                "r = {r}"
            );
        }
        assert_eq!(s.over_r(0.0), 0.0);
    }

    #[test]
    fn the_splines_match_the_paper_at_their_break_points() {
        let h = 0.04;
        // C is continuous at h/2, vanishes at h, and is repulsive near 0.
        let below = cohesion_spline(h, 0.5 * h * (1.0 - 1e-4));
        let above = cohesion_spline(h, 0.5 * h * (1.0 + 1e-4));
        assert!(
            (below - above).abs() < 1e-3 * above.abs(),
            "{below} {above}"
        );
        assert_eq!(cohesion_spline(h, h * 1.0001), 0.0);
        assert!(cohesion_spline(h, 0.1 * h) < 0.0);
        assert!(cohesion_spline(h, 0.4 * h) > 0.0);
        // A is zero up to h/2 and positive inside (h/2, h).
        assert_eq!(adhesion_spline(h, 0.4 * h), 0.0);
        assert!(adhesion_spline(h, 0.75 * h) > 0.0);
    }
}
