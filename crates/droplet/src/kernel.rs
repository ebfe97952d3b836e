//! Smoothing kernels of Müller, Charypar & Gross, "Particle-Based Fluid Simulation for
//! Interactive Applications", SCA 2003, section 3 (eqs. 20-22).
//!
//! Every kernel is parametrised by its support radius `support_radius` (the paper's `h`):
//! the kernel is zero for `r >= support_radius`. All kernels are normalised in 3D so that
//! the integral of `W` over its support is 1.
//!
//! The structs pre-compute their normalisation constants once, so that the per-neighbour
//! functions are a handful of multiplications; they take `r2 = |x_ij|^2` where the paper's
//! formula allows it, to avoid square roots in the hot loops.

use crate::Real;
use glam::Vec3A;
use std::f32::consts::PI;

/// The poly6 kernel, eq. (20): $W(r) = \frac{315}{64 \pi h^9} (h^2 - r^2)^3$ for $r < h$.
///
/// Used for density, the colour field and its derivatives (the seed's choice).
#[derive(Clone, Copy, Debug)]
pub struct Poly6 {
    h2: Real,
    norm: Real,
    grad_norm: Real,
}

impl Poly6 {
    /// Poly6 with the given support radius (m).
    pub fn new(support_radius: Real) -> Self {
        let h = support_radius;
        let h9 = h.powi(9);
        Self {
            h2: h * h,
            norm: 315.0 / (64.0 * PI * h9),
            grad_norm: -945.0 / (32.0 * PI * h9),
        }
    }

    /// Support radius (m).
    pub fn support_radius(&self) -> Real {
        self.h2.sqrt()
    }

    /// The constant $\frac{315}{64 \pi h^9}$, so that $W = c\,(h^2 - r^2)^3$.
    pub fn normalisation(&self) -> Real {
        self.norm
    }

    /// The constant $-\frac{945}{32 \pi h^9}$ of the gradient and Laplacian.
    pub fn gradient_norm(&self) -> Real {
        self.grad_norm
    }

    /// $W(r)$ from $r^2$; zero for $r \ge h$.
    #[inline(always)]
    pub fn value_r2(&self, r2: Real) -> Real {
        let d = (self.h2 - r2).max(0.0);
        self.norm * d * d * d
    }

    /// $\nabla W(x) = -\frac{945}{32 \pi h^9} x (h^2 - r^2)^2$.
    #[inline(always)]
    pub fn gradient(&self, x: Vec3A, r2: Real) -> Vec3A {
        let d = (self.h2 - r2).max(0.0);
        x * (self.grad_norm * d * d)
    }

    /// $\nabla^2 W(r) = -\frac{945}{32 \pi h^9} (h^2 - r^2)(3 h^2 - 7 r^2)$.
    #[inline(always)]
    pub fn laplacian_r2(&self, r2: Real) -> Real {
        let d = (self.h2 - r2).max(0.0);
        self.grad_norm * d * (3.0 * self.h2 - 7.0 * r2)
    }

    /// Integral of $W$ over the half space beyond a plane at distance `d` (m):
    /// $\Phi(d) = \int_{z > d} W\,dV = \int_d^h A(z)\,dz$ with the plane integral
    /// [`Poly6::plane_integral`]. $\Phi(0) = 1/2$, $\Phi(h) = 0$. The density a plane wall
    /// adds, as a half space of fluid at rest density: $\rho_0 \Phi(d)$.
    pub fn half_space_integral(&self, d: Real) -> Real {
        let h2 = self.h2;
        let h = h2.sqrt();
        let d = d.clamp(0.0, h);
        // Antiderivative of (h^2 - z^2)^4 = h^8 - 4 h^6 z^2 + 6 h^4 z^4 - 4 h^2 z^6 + z^8.
        let f = |z: Real| {
            let z2 = z * z;
            let h4 = h2 * h2;
            z * (h4 * h4 - 4.0 / 3.0 * h4 * h2 * z2 + 1.2 * h4 * z2 * z2
                - 4.0 / 7.0 * h2 * z2 * z2 * z2
                + z2 * z2 * z2 * z2 / 9.0)
        };
        315.0 / (256.0 * h2.powi(4) * h) * (f(h) - f(d))
    }

    /// Integral of $W$ over a plane at distance `d` (1/m):
    /// $A(d) = 2\pi\int_d^h W(r)\,r\,dr = \frac{315}{256 h^9}(h^2 - d^2)^4$. By the divergence
    /// theorem it is also $|\int_{z>d} \nabla W\,dV|$, the gradient of the wall density.
    pub fn plane_integral(&self, d: Real) -> Real {
        let q = (self.h2 - d * d).max(0.0);
        let h = self.h2.sqrt();
        315.0 / (256.0 * self.h2.powi(4) * h) * q * q * q * q
    }
}

/// Which kernel the density summation uses (and, for DFSPH, the gradient of its solves).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DensityKernel {
    /// Poly6 (Müller et al. 2003), the seed's; the default for the seed's solver and WCSPH.
    #[default]
    Poly6,
    /// The cubic B-spline (Monaghan 1992), DFSPH's: its gradient is the pressure kernel of
    /// the solves, so that the predicted density change is the summed density's.
    CubicSpline,
}

impl DensityKernel {
    /// $W(r)$ from $r^2$ (not for hot loops).
    pub fn value_r2(self, support_radius: Real, r2: Real) -> Real {
        match self {
            Self::Poly6 => Poly6::new(support_radius).value_r2(r2),
            Self::CubicSpline => CubicSpline::new(support_radius).value(r2.sqrt()),
        }
    }

    /// $\Phi(d)$, the integral of $W$ over the half space beyond a plane at distance `d`.
    pub fn half_space_integral(self, support_radius: Real, d: Real) -> Real {
        match self {
            Self::Poly6 => Poly6::new(support_radius).half_space_integral(d),
            Self::CubicSpline => CubicSpline::new(support_radius).half_space_integral(d),
        }
    }
}

/// The cubic B-spline kernel with support radius $h$ (Monaghan 1992; the form of
/// Bender & Koschier 2017 and SPlisHSPlasH): with $q = r/h$ and $k = 8/(\pi h^3)$,
/// $W = k\,(6q^3 - 6q^2 + 1)$ for $q \le 1/2$, $W = 2k\,(1 - q)^3$ for $1/2 < q < 1$.
/// Its gradient peaks at $r = h/3$, well inside the nearest-neighbour distance $h/2$.
#[derive(Clone, Copy, Debug)]
pub struct CubicSpline {
    h: Real,
    inv_h: Real,
    norm: Real,
}

impl CubicSpline {
    /// The cubic spline with the given support radius (m).
    pub fn new(support_radius: Real) -> Self {
        let h = support_radius;
        Self {
            h,
            inv_h: 1.0 / h,
            norm: 8.0 / (PI * h * h * h),
        }
    }

    /// Support radius (m).
    pub fn support_radius(&self) -> Real {
        self.h
    }

    /// $1/h$.
    pub fn inverse_support_radius(&self) -> Real {
        self.inv_h
    }

    /// The constant $k = 8/(\pi h^3)$, so that $W = k f(q)$.
    pub fn normalisation(&self) -> Real {
        self.norm
    }

    /// $W(r)$; zero for $r \ge h$.
    #[inline(always)]
    pub fn value(&self, r: Real) -> Real {
        let q = r * self.inv_h;
        if q <= 0.5 {
            self.norm * (6.0 * q * q * (q - 1.0) + 1.0)
        } else {
            let a = (1.0 - q).max(0.0);
            self.norm * 2.0 * a * a * a
        }
    }

    /// $\nabla W(x) = W'(r)\,x / r$ with $W' = \frac{k}{h}(18 q^2 - 12 q)$ for $q \le 1/2$
    /// and $-\frac{6k}{h}(1 - q)^2$ beyond; zero at $r = 0$ and $r \ge h$.
    #[inline(always)]
    pub fn gradient(&self, x: Vec3A, r: Real) -> Vec3A {
        let q = r * self.inv_h;
        if r <= 0.0 || q >= 1.0 {
            return Vec3A::ZERO;
        }
        let d = if q <= 0.5 {
            18.0 * q * q - 12.0 * q
        } else {
            -6.0 * (1.0 - q) * (1.0 - q)
        };
        x * (self.norm * self.inv_h * d / r)
    }

    /// $f(q)$ of [`CubicSpline::value`] for four distances $r$ at once, without the constant
    /// $k$: zero for $r \ge h$ (and for padding lanes far away).
    #[inline(always)]
    pub fn shape_lanes(&self, r: wide::f32x4) -> wide::f32x4 {
        use wide::f32x4;
        let q = r * f32x4::splat(self.inv_h);
        let one = f32x4::splat(1.0);
        let a = (one - q).fast_max(f32x4::ZERO);
        let outer = f32x4::splat(2.0) * a * a * a;
        let inner = f32x4::splat(6.0) * q * q * (q - one) + one;
        q.simd_le(f32x4::splat(0.5)).select(inner, outer)
    }

    /// $W'(r)/r$ for four distances $r$ at once, so that $\nabla W(x) = x\,W'(r)/r$ as in
    /// [`CubicSpline::gradient`]: zero at $r = 0$ and for $r \ge h$.
    #[inline(always)]
    pub fn gradient_factor_lanes(&self, r: wide::f32x4) -> wide::f32x4 {
        use wide::f32x4;
        let q = r * f32x4::splat(self.inv_h);
        let one = f32x4::splat(1.0);
        let inner = (f32x4::splat(18.0) * q - f32x4::splat(12.0)) * q;
        let outer = one - q;
        let d = q
            .simd_le(f32x4::splat(0.5))
            .select(inner, f32x4::splat(-6.0) * outer * outer);
        let live = q.simd_lt(one) & r.simd_gt(f32x4::ZERO);
        let f = f32x4::splat(self.norm * self.inv_h) * d / r.fast_max(f32x4::splat(1e-30));
        f & live
    }

    /// Integral of $W$ over a plane at distance `d` (1/m), as [`Poly6::plane_integral`]:
    /// $A(d) = 2\pi k h^2 \int_{d/h}^1 f(q)\,q\,dq$; also $|\int_{z > d} \nabla W\,dV|$.
    pub fn plane_integral(&self, d: Real) -> Real {
        let a = (d * self.inv_h).clamp(0.0, 1.0) as f64;
        // Antiderivatives of f(q) q on the two pieces.
        let outer = |a: f64| {
            let u = 1.0 - a;
            0.5 * u.powi(4) - 0.4 * u.powi(5)
        };
        let f1 = |q: f64| 1.2 * q.powi(5) - 1.5 * q.powi(4) + 0.5 * q * q;
        let integral = if a >= 0.5 {
            outer(a)
        } else {
            f1(0.5) - f1(a) + outer(0.5)
        };
        (2.0 * std::f64::consts::PI * self.norm as f64 * (self.h as f64).powi(2) * integral) as Real
    }

    /// Integral of $W$ over the half space beyond a plane at distance `d`:
    /// $\Phi(d) = \int_d^h A(z)\,dz$; $\Phi(0) = 1/2$, $\Phi(h) = 0$.
    pub fn half_space_integral(&self, d: Real) -> Real {
        let a = (d * self.inv_h).clamp(0.0, 1.0) as f64;
        // J(a) = int_a^1 I(a') da' with I the inner integral of plane_integral.
        let outer = |a: f64| {
            let u = 1.0 - a;
            u.powi(5) / 10.0 - u.powi(6) / 15.0
        };
        let f1 = |q: f64| 1.2 * q.powi(5) - 1.5 * q.powi(4) + 0.5 * q * q;
        let g1 = |q: f64| 0.2 * q.powi(6) - 0.3 * q.powi(5) + q.powi(3) / 6.0;
        let i_half = 0.5 * 0.5f64.powi(4) - 0.4 * 0.5f64.powi(5);
        let j = if a >= 0.5 {
            outer(a)
        } else {
            (0.5 - a) * (f1(0.5) + i_half) - (g1(0.5) - g1(a)) + outer(0.5)
        };
        (2.0 * std::f64::consts::PI * self.norm as f64 * (self.h as f64).powi(3) * j) as Real
    }
}

/// The spiky kernel, eq. (21): $W(r) = \frac{15}{\pi h^6} (h - r)^3$, used for pressure
/// because its gradient does not vanish as $r \to 0$.
#[derive(Clone, Copy, Debug)]
pub struct Spiky {
    h: Real,
    norm: Real,
    grad_norm: Real,
}

impl Spiky {
    /// Spiky with the given support radius (m).
    pub fn new(support_radius: Real) -> Self {
        let h = support_radius;
        let h6 = h.powi(6);
        Self {
            h,
            norm: 15.0 / (PI * h6),
            grad_norm: -45.0 / (PI * h6),
        }
    }

    /// The constant $-\frac{45}{\pi h^6}$ of the gradient.
    pub fn gradient_factor_norm(&self) -> Real {
        self.grad_norm
    }

    /// $W(r)$; zero for $r \ge h$.
    #[inline(always)]
    pub fn value(&self, r: Real) -> Real {
        let d = (self.h - r).max(0.0);
        self.norm * d * d * d
    }

    /// Scalar factor `g` such that $\nabla W(x) = g\,x$, i.e.
    /// $g = -\frac{45}{\pi h^6} (h - r)^2 / r$; zero at $r = 0$ (the gradient's direction
    /// is undefined there, and the symmetric pair force vanishes).
    #[inline(always)]
    pub fn gradient_factor(&self, r: Real) -> Real {
        let d = (self.h - r).max(0.0);
        if r > 0.0 {
            self.grad_norm * d * d / r
        } else {
            0.0
        }
    }

    /// $\nabla W(x) = -\frac{45}{\pi h^6} (h - r)^2 \frac{x}{r}$.
    #[inline(always)]
    pub fn gradient(&self, x: Vec3A, r: Real) -> Vec3A {
        x * self.gradient_factor(r)
    }
}

/// The viscosity kernel, eq. (22):
/// $W(r) = \frac{15}{2 \pi h^3}\left(-\frac{r^3}{2h^3} + \frac{r^2}{h^2} + \frac{h}{2r} - 1\right)$,
/// whose Laplacian $\nabla^2 W = \frac{45}{\pi h^6}(h - r)$ is positive everywhere in the
/// support, so viscosity only ever damps relative motion.
#[derive(Clone, Copy, Debug)]
pub struct Viscosity {
    h: Real,
    norm: Real,
    lap_norm: Real,
}

impl Viscosity {
    /// Viscosity kernel with the given support radius (m).
    pub fn new(support_radius: Real) -> Self {
        let h = support_radius;
        Self {
            h,
            norm: 15.0 / (2.0 * PI * h.powi(3)),
            lap_norm: 45.0 / (PI * h.powi(6)),
        }
    }

    /// $W(r)$ for $0 < r$; zero for $r \ge h$ (singular at $r = 0$, as in the paper).
    pub fn value(&self, r: Real) -> Real {
        if r >= self.h {
            return 0.0;
        }
        let q = r / self.h;
        self.norm * (-0.5 * q * q * q + q * q + 0.5 / q - 1.0)
    }

    /// The constant $\frac{45}{\pi h^6}$ of the Laplacian.
    pub fn laplacian_norm(&self) -> Real {
        self.lap_norm
    }

    /// $\nabla^2 W(r) = \frac{45}{\pi h^6}(h - r)$; zero for $r \ge h$.
    #[inline(always)]
    pub fn laplacian(&self, r: Real) -> Real {
        self.lap_norm * (self.h - r).max(0.0)
    }
}

/// Particle mass such that an infinite cubic lattice of `spacing` has exactly the rest
/// density under poly6 summation: $m = \rho_0 / \sum_{lattice} W(x_k)$. With ~33
/// neighbours the plain $\rho_0 s^3$ would leave the initial state a few percent off
/// rest density and start every scene with a pressure shock.
pub fn lattice_mass(rest_density: Real, spacing: Real, support_radius: Real) -> Real {
    lattice_mass_for(DensityKernel::Poly6, rest_density, spacing, support_radius)
}

/// [`lattice_mass`] for the given density kernel.
pub fn lattice_mass_for(
    kernel: DensityKernel,
    rest_density: Real,
    spacing: Real,
    support_radius: Real,
) -> Real {
    let n = (support_radius / spacing).ceil() as i32 + 1;
    let mut sum = 0.0f64;
    for i in -n..=n {
        for j in -n..=n {
            for k in -n..=n {
                let r2 = ((i * i + j * j + k * k) as Real) * spacing * spacing;
                sum += kernel.value_r2(support_radius, r2) as f64;
            }
        }
    }
    (rest_density as f64 / sum) as Real
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cubic_spline_lanes_match_the_scalar_kernel() {
        // Distances across both pieces of the spline, its joint, the support's edge, beyond
        // it and zero (the particle itself).
        let k = CubicSpline::new(0.04);
        let r: Vec<Real> = (0..=48).map(|i| i as Real * 0.001).collect();
        for chunk in r.chunks(4).filter(|c| c.len() == 4) {
            let r4: [Real; 4] = chunk.try_into().unwrap();
            let lanes = k.gradient_factor_lanes(wide::f32x4::from(r4)).to_array();
            let shape = k.shape_lanes(wide::f32x4::from(r4)).to_array();
            for (l, &r) in chunk.iter().enumerate() {
                let x = Vec3A::new(r, 0.0, 0.0);
                let scalar = k.gradient(x, r).x;
                let lane = lanes[l] * r;
                assert!(
                    (lane - scalar).abs() <= 1e-5 * scalar.abs().max(1.0),
                    "r = {r}: lanes {lane}, scalar {scalar}"
                );
                let value = shape[l] * k.normalisation();
                assert!(
                    (value - k.value(r)).abs() <= 1e-5 * k.normalisation(),
                    "r = {r}: lanes {value}, scalar {}",
                    k.value(r)
                );
            }
        }
    }

    #[test]
    fn lattice_mass_gives_rest_density_inside_a_lattice() {
        let m = lattice_mass(1000.0, 0.02, 0.04);
        let plain = 1000.0 * 0.02f32.powi(3);
        assert!((m / plain - 1.0).abs() < 0.2, "mass {m} vs rho s^3 {plain}");
    }

    const H: Real = 0.1;

    /// Integral of a radial function over the ball of radius H, by the midpoint rule in r:
    /// $\int_0^H f(r) 4 \pi r^2 dr$, evaluated in f64 for the quadrature itself.
    fn radial_integral(f: impl Fn(Real) -> Real) -> f64 {
        let n = 20_000;
        let dr = H as f64 / n as f64;
        (0..n)
            .map(|k| {
                let r = (k as f64 + 0.5) * dr;
                f(r as Real) as f64 * 4.0 * std::f64::consts::PI * r * r * dr
            })
            .sum()
    }

    #[test]
    fn every_kernel_integrates_to_one() {
        // Tolerance 1e-4: midpoint quadrature error is far below f32 round-off here.
        let poly6 = Poly6::new(H);
        let spiky = Spiky::new(H);
        let visc = Viscosity::new(H);
        for (name, integral) in [
            ("poly6", radial_integral(|r| poly6.value_r2(r * r))),
            ("spiky", radial_integral(|r| spiky.value(r))),
            ("viscosity", radial_integral(|r| visc.value(r))),
            (
                "cubic spline",
                radial_integral(|r| CubicSpline::new(H).value(r)),
            ),
        ] {
            assert!(
                (integral - 1.0).abs() < 1e-4,
                "{name} integrates to {integral}"
            );
        }
    }

    /// A kernel's plane integral $A(d)$ and half-space integral $\Phi(d)$ against midpoint
    /// quadrature in cylindrical shells, at distances `ds`.
    fn check_wall_integrals(
        value: impl Fn(Real) -> Real,
        plane_integral: impl Fn(Real) -> Real,
        half_space_integral: impl Fn(Real) -> Real,
        ds: &[Real],
    ) {
        let n = 400;
        let plane = |d: f64| -> f64 {
            let rho_max = (H as f64 * H as f64 - d * d).max(0.0).sqrt();
            let dr = rho_max / n as f64;
            (0..n)
                .map(|b| {
                    let rho = (b as f64 + 0.5) * dr;
                    let r = (rho * rho + d * d).sqrt() as Real;
                    value(r) as f64 * 2.0 * std::f64::consts::PI * rho * dr
                })
                .sum()
        };
        assert!((half_space_integral(0.0) - 0.5).abs() < 1e-5);
        assert!(half_space_integral(H).abs() < 1e-7);
        for &d in ds {
            let a = plane(d as f64);
            let a_exact = plane_integral(d) as f64;
            assert!(
                (a - a_exact).abs() < 1e-3 * plane_integral(0.0) as f64,
                "plane {d}: {a} vs {a_exact}"
            );
            let dz = (H - d) as f64 / n as f64;
            let phi: f64 = (0..n)
                .map(|k| plane(d as f64 + (k as f64 + 0.5) * dz) * dz)
                .sum();
            let phi_exact = half_space_integral(d) as f64;
            assert!(
                (phi - phi_exact).abs() < 1e-3,
                "half space {d}: {phi} vs {phi_exact}"
            );
        }
    }

    #[test]
    fn wall_integrals_match_quadrature() {
        let ds = [0.0, 0.013, 0.05, 0.07];
        let poly6 = Poly6::new(H);
        check_wall_integrals(
            |r| poly6.value_r2(r * r),
            |d| poly6.plane_integral(d),
            |d| poly6.half_space_integral(d),
            &ds,
        );
        let cubic = CubicSpline::new(H);
        check_wall_integrals(
            |r| cubic.value(r),
            |d| cubic.plane_integral(d),
            |d| cubic.half_space_integral(d),
            &ds,
        );
    }

    #[test]
    fn the_cubic_spline_gradient_matches_finite_differences() {
        let w = CubicSpline::new(H);
        for r in [0.1 * H, 0.3 * H, 0.5 * H, 0.7 * H, 0.95 * H] {
            let x = Vec3A::new(0.6, -0.48, 0.64) * r;
            let e = 1e-3 * H;
            let fd = (w.value(r + e) - w.value(r - e)) / (2.0 * e);
            let g = w.gradient(x, r);
            assert!(
                (g - x / r * fd).length() <= 2e-3 * fd.abs().max(1.0),
                "r {r}: {g} vs {fd}"
            );
        }
    }

    #[test]
    fn kernels_vanish_at_and_beyond_the_support() {
        let poly6 = Poly6::new(H);
        let spiky = Spiky::new(H);
        let visc = Viscosity::new(H);
        for r in [H, 1.0001 * H, 2.0 * H, 100.0 * H] {
            let x = Vec3A::new(r, 0.0, 0.0);
            assert_eq!(poly6.value_r2(r * r), 0.0);
            assert_eq!(poly6.gradient(x, r * r), Vec3A::ZERO);
            assert_eq!(poly6.laplacian_r2(r * r), 0.0);
            assert_eq!(spiky.value(r), 0.0);
            assert_eq!(spiky.gradient(x, r), Vec3A::ZERO);
            assert_eq!(visc.value(r), 0.0);
            assert_eq!(visc.laplacian(r), 0.0);
        }
    }

    #[test]
    fn values_are_symmetric_and_gradients_antisymmetric() {
        let poly6 = Poly6::new(H);
        let spiky = Spiky::new(H);
        let x = Vec3A::new(0.031, -0.017, 0.044);
        let r2 = x.length_squared();
        let r = r2.sqrt();
        assert_eq!(poly6.gradient(x, r2), -poly6.gradient(-x, r2));
        assert_eq!(spiky.gradient(x, r), -spiky.gradient(-x, r));
        // A symmetric neighbourhood (x and -x) has a vanishing gradient sum.
        assert_eq!(poly6.gradient(x, r2) + poly6.gradient(-x, r2), Vec3A::ZERO);
    }

    /// Central finite differences of the f32 kernels. Gradients: difference of values,
    /// relative tolerance 2e-3. Laplacians: poly6 as the divergence of its analytic
    /// gradient; viscosity from the radial form $f'' + 2f'/r$ of its value. Both within
    /// 1 % of the largest Laplacian magnitude of the kernel.
    #[test]
    fn gradients_and_laplacians_match_finite_differences() {
        let poly6 = Poly6::new(H);
        let spiky = Spiky::new(H);
        let visc = Viscosity::new(H);
        let eps = 1e-4 as Real;
        let points = [
            Vec3A::new(0.02, 0.01, -0.03),
            Vec3A::new(-0.05, 0.04, 0.02),
            Vec3A::new(0.07, 0.0, 0.0),
            Vec3A::new(0.01, -0.06, 0.05),
        ];
        let axes = [Vec3A::X, Vec3A::Y, Vec3A::Z];
        for x in points {
            let r2 = x.length_squared();
            let r = r2.sqrt();
            let fd_grad = |w: &dyn Fn(Vec3A) -> Real| {
                let c = |d: Vec3A| (w(x + d * eps) - w(x - d * eps)) / (2.0 * eps);
                Vec3A::new(c(Vec3A::X), c(Vec3A::Y), c(Vec3A::Z))
            };
            let g = poly6.gradient(x, r2);
            let g_fd = fd_grad(&|p: Vec3A| poly6.value_r2(p.length_squared()));
            assert!(
                (g - g_fd).length() <= 2e-3 * g.length(),
                "poly6 grad {g} vs {g_fd}"
            );
            let g = spiky.gradient(x, r);
            let g_fd = fd_grad(&|p: Vec3A| spiky.value(p.length()));
            assert!(
                (g - g_fd).length() <= 2e-3 * g.length(),
                "spiky grad {g} vs {g_fd}"
            );

            let div_fd: Real = axes
                .iter()
                .map(|&d| {
                    let gp = poly6.gradient(x + d * eps, (x + d * eps).length_squared());
                    let gm = poly6.gradient(x - d * eps, (x - d * eps).length_squared());
                    (gp - gm).dot(d) / (2.0 * eps)
                })
                .sum();
            let lap = poly6.laplacian_r2(r2);
            let poly6_scale = poly6.laplacian_r2(0.0).abs();
            assert!(
                (lap - div_fd).abs() <= 0.01 * poly6_scale,
                "poly6 lap {lap} vs {div_fd}"
            );

            let e = 1e-3 as Real;
            let (wp, w0, wm) = (visc.value(r + e), visc.value(r), visc.value(r - e));
            let lap_fd = (wp - 2.0 * w0 + wm) / (e * e) + 2.0 / r * (wp - wm) / (2.0 * e);
            let lap = visc.laplacian(r);
            let visc_scale = visc.laplacian(0.0);
            assert!(
                (lap - lap_fd).abs() <= 0.01 * visc_scale,
                "visc lap {lap} vs {lap_fd}"
            );
        }
    }
}
