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
//! moves only by the rounding of the sums. The stage writes a force density (N/m^3, as the
//! other surface stages) and flags the particles whose colour-field normal is longer than
//! the threshold (for display; the forces act on every particle).

use super::SurfaceInput;
use crate::Real;
use crate::kernel::Poly6;
use glam::Vec3A;
use rayon::prelude::*;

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

/// Colour-field normals $n_i = \sum_{j \ne i} V_j \nabla W_{poly6}(x_i - x_j)$ (1/m).
pub fn color_normals(input: &SurfaceInput, normals: &mut Vec<Vec3A>) {
    let x = input.positions;
    let poly6 = Poly6::new(input.support_radius);
    normals.resize(x.len(), Vec3A::ZERO);
    normals
        .par_iter_mut()
        .enumerate()
        .with_min_len(MIN_LEN)
        .for_each(|(i, n)| {
            let x_i = x[i];
            let mut sum = Vec3A::ZERO;
            for j in input.neighbours.others(i) {
                let x_ij = x_i - x[j];
                sum += poly6.gradient(x_ij, x_ij.length_squared()) * input.volumes[j];
            }
            *n = sum;
        });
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
/// pair force, and what it means as a surface energy depends on the particle mass and
/// the support radius, so a scene states `sigma` and we divide by
/// [`cohesion_surface_energy`] (the curvature term adds to it; docs/surface-tension.md
/// gives the measured Laplace pressure).
pub fn akinci_gamma(sigma: Real, mass: Real, rest_density: Real, h: Real) -> Real {
    let per_gamma = cohesion_surface_energy(mass, rest_density, h);
    if per_gamma > 0.0 {
        sigma / per_gamma
    } else {
        0.0
    }
}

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

/// akinci2013 as a surface stage; keeps the colour-field normals between steps.
#[derive(Debug, Default)]
pub struct Akinci2013Stage {
    normals: Vec<Vec3A>,
}

impl super::SurfaceStage for Akinci2013Stage {
    fn compute(
        &mut self,
        input: &SurfaceInput,
        settings: &super::SurfaceSettings,
        force: &mut [Vec3A],
        flag: &mut [u8],
    ) {
        akinci2013(
            input,
            &Akinci2013Params {
                adhesion: settings.adhesion,
            },
            settings.rest_density,
            settings.threshold,
            &mut self.normals,
            force,
            flag,
        );
    }

    fn heap_bytes(&self) -> usize {
        16 * self.normals.capacity()
    }
}

/// Akinci et al. 2013 (see the module docs): fills `force` (N/m^3) and `is_surface`;
/// `normals` is scratch.
pub fn akinci2013(
    input: &SurfaceInput,
    params: &Akinci2013Params,
    rest_density: Real,
    threshold: Real,
    normals: &mut Vec<Vec3A>,
    force: &mut [Vec3A],
    is_surface: &mut [u8],
) {
    color_normals(input, normals);
    let (x, rho, m) = (input.positions, input.densities, input.particle_mass);
    let h = input.support_radius;
    let gamma = akinci_gamma(input.surface_tension, m, rest_density, h);
    let beta = params.adhesion * gamma;
    // The flags from the colour-field normal, then the normals scaled by h (Akinci's n).
    let threshold2 = threshold * threshold;
    (&mut normals[..], &mut is_surface[..])
        .into_par_iter()
        .with_min_len(MIN_LEN)
        .for_each(|(n, flag)| {
            *flag = (n.length_squared() > threshold2 && gamma > 0.0) as u8;
            *n *= h;
        });
    let normals: &[Vec3A] = normals;
    let spline = CohesionSpline::new(h, m);
    force
        .par_iter_mut()
        .enumerate()
        .with_min_len(MIN_LEN)
        .for_each(|(i, f)| {
            let (x_i, n_i, rho_i) = (x[i], normals[i], rho[i]);
            let mut a = Vec3A::ZERO;
            for j in input.neighbours.others(i) {
                let x_ij = x_i - x[j];
                let k_ij = 2.0 * rest_density / (rho_i + rho[j]);
                let cohesion = x_ij * spline.over_r(x_ij.length());
                a -= (cohesion + (n_i - normals[j])) * k_ij;
            }
            a *= gamma;
            if beta > 0.0
                && let Some(b) = input.boundary
            {
                let (xb, volume) = (b.positions(), b.volumes());
                for &k in input.neighbours.boundary_of(i) {
                    let k = k as usize;
                    let x_ik = x_i - xb[k];
                    let r = x_ik.length();
                    if r > 0.0 {
                        a -= x_ik * (beta * rest_density * volume[k] * adhesion_spline(h, r) / r);
                    }
                }
            }
            *f = a * rho_i;
        });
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
