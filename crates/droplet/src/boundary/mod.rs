//! Boundary particles: N. Akinci, M. Ihmsen, G. Akinci, B. Solenthaler and M. Teschner,
//! "Versatile Rigid-Fluid Coupling for Incompressible SPH", ACM TOG 31(4), 2012.
//!
//! Solid surfaces (the box walls, optionally, and static obstacles) are sampled with
//! particles: obstacles with one layer, the box walls with [`wall_layers`] layers (as deep
//! as the support radius). Each boundary particle `k` gets a volume $V_k$ and contributes to a
//! fluid particle `i` as fluid at rest density would: $\Psi_k = \rho_0 V_k$ (eq. 5 of the
//! paper). Volumes ([`Sampling`]):
//!
//! - obstacles: the paper's $V_k = 1 / \sum_l W(x_k - x_l)$ (sum over boundary particles,
//!   itself included), which corrects for uneven sampling. A fluid lattice node one
//!   spacing from a flat face gets about 12 % over rest density (a 2D sum makes the
//!   volumes larger than a lattice particle's share), so fluid rests a little farther
//!   out. Scaling the volumes down to remove that (by $V_f \sum_{flat} W \approx 0.89$, with
//!   $V_f = m / \rho_0$) made water poured onto a sphere and a box leak: 860 particles got
//!   inside within 1 s, against none with the paper's volumes, because sparse, splashing
//!   particles (below rest density, so no pressure) only feel the boundary once its
//!   contribution alone lifts them above rest density;
//! - box walls sampled at the fluid's spacing: $V_k = V_f$ exactly. The wall layers sit
//!   where the next lattice nodes would be (half a spacing outside the walls), so a
//!   fluid lattice next to them, corners included, sums to exactly rest density. With the
//!   paper's volumes the first layer got 12 % over rest density and a corner (three
//!   layers) 25 %, which with the seed's equation of state (k = 2000) gave 0.5 MPa and
//!   blew the dam break's corner apart at 5 m/s. The box clamp stays as the safety net, at
//!   the first wall layer ([`BoundaryParticles::wall_offset`]);
//!
//! and then
//!
//! - density: $\rho_i \mathrel{+}= \sum_k \Psi_k W_{ik}$ (eq. 6);
//! - pressure: $a_i \mathrel{-}= \sum_k \Psi_k \frac{p_i}{\rho_i^2} \nabla W_{ik}$ (eq. 10,
//!   the boundary "mirrors" the fluid particle's pressure), with the gradient of the
//!   solver's pressure kernel;
//! - friction: the viscosity term with the boundary particle's velocity,
//!   $a_i \mathrel{+}= \frac{\mu_b}{\rho_i} \sum_k \frac{\Psi_k}{\rho_0} (v_k - v_i) \nabla^2 W_{ik}$
//!   (the paper's eq. 11 uses artificial viscosity; this is the same term as the fluid's
//!   viscosity so that `mu_b = mu` is a no-slip wall of the same fluid);
//! - DFSPH: $\Psi_k \nabla W_{ik}$ enters $\alpha_i$, the density rate (with $v_k$) and the
//!   pressure push, as in Bender & Koschier 2017.
//!
//! Everything is sampled in the box's frame: obstacles are placed in box coordinates and
//! turn with the box. Each step [`BoundaryParticles::update`] moves the particles to the
//! box's current pose (velocity $\omega \times (x - c)$) and rebuilds their grid, which is
//! only redone when the pose changed.
//!
//! A safety net remains: a fluid particle found inside a solid after the position update
//! is put back onto the surface and its inward relative velocity removed
//! ([`BoundaryParticles::push_out`]); the step reports how many that were
//! (`StepReport::boundary_corrections`), so tests can check that the boundary particles,
//! not the safety net, keep the fluid out.

pub mod shapes;

pub use shapes::{Solid, sample_cube_walls};

use crate::Real;
use crate::container::CubeBox;
use crate::grid::{Grid, gather};
use crate::kernel::DensityKernel;
use glam::{Quat, Vec3A};

/// How the box walls act on the fluid.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize, ts_rs::TS,
)]
#[serde(rename_all = "snake_case")]
pub enum WallModel {
    /// The seed's reflecting planes (and, for DFSPH, half spaces of fluid at rest density;
    /// see `solver::dfsph`). Default.
    #[default]
    Planes,
    /// Layers of boundary particles from half a spacing outside each wall, as deep as the
    /// support radius (a clamp at the first layer stays as a safety net).
    Particles,
}

/// How boundary particles are sampled and weighted (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sampling {
    /// Spacing of the boundary particles (m).
    pub spacing: Real,
    /// Kernel support radius (m).
    pub support_radius: Real,
    /// Lattice spacing of the fluid (m).
    pub fluid_spacing: Real,
    /// Rest volume of a fluid particle, `m / rho_0` (m^3).
    pub fluid_volume: Real,
    /// The density kernel (the volumes are $1 / \sum W$ with it).
    pub kernel: DensityKernel,
}

impl Sampling {
    /// Boundary and fluid at spacing `spacing`, the fluid at the lattice mass.
    pub fn lattice(spacing: Real, support_radius: Real) -> Self {
        Self {
            spacing,
            support_radius,
            fluid_spacing: spacing,
            fluid_volume: crate::kernel::lattice_mass(1.0, spacing, support_radius),
            kernel: DensityKernel::Poly6,
        }
    }
}

/// Boundary particles of the walls and obstacles, with their grid; see the module docs.
#[derive(Clone, Debug, Default)]
pub struct BoundaryParticles {
    /// Box-frame positions (m), in the current slot order.
    local: Vec<Vec3A>,
    /// Volumes $V_k$ (m^3).
    volume: Vec<Real>,
    /// World positions (m) and velocities (m/s) at the last [`update`](Self::update).
    x: Vec<Vec3A>,
    v: Vec<Vec3A>,
    grid: Grid,
    support_radius: Real,
    /// Box pose the world positions were computed for.
    placed: Option<(Vec3A, Quat)>,
    /// Obstacles (box frame).
    solids: Vec<Solid>,
    wall_particles: usize,
    /// Spacing of the wall particles (m; 0 without particle walls).
    wall_spacing: Real,
    scratch_vec: Vec<Vec3A>,
    scratch_real: Vec<Real>,
}

/// Layers of wall particles for a support radius and a boundary spacing: enough that a
/// fluid particle on a wall plane sees a full support of them, `ceil(h / s)`.
pub fn wall_layers(support_radius: Real, spacing: Real) -> usize {
    ((support_radius / spacing) * (1.0 - 1e-4)).ceil().max(1.0) as usize
}

impl BoundaryParticles {
    /// Samples the walls of `container` (if `walls` is [`WallModel::Particles`]) and the
    /// `solids` as `sampling` says, and computes their volumes.
    pub fn new(
        container: &CubeBox,
        walls: WallModel,
        solids: Vec<Solid>,
        sampling: Sampling,
    ) -> Self {
        let Sampling {
            spacing,
            support_radius,
            ..
        } = sampling;
        let mut local = Vec::new();
        if walls == WallModel::Particles {
            // Layers at half a spacing, one and a half, ... outside the wall planes, as deep
            // as the support radius: they continue the fluid lattice, whose nodes sit half a
            // spacing inside (scene sampling). One layer let the fluid sink into it: a
            // particle in a hollow between four wall particles has the density of the bulk
            // there, so nothing pushed it back, and in a resting tank the whole bottom layer
            // sat on the wall plane (0.50 spacings from the layer; 0.12 with the box clamp
            // moved to the layer), clamped by the box every step.
            for layer in 0..wall_layers(support_radius, spacing) {
                let half = container.half_size + (layer as Real + 0.5) * spacing;
                local.extend(sample_cube_walls(half, spacing));
            }
        }
        let wall_particles = local.len();
        for s in &solids {
            local.extend(s.sample_surface(spacing));
        }
        let mut b = Self {
            local,
            solids,
            wall_particles,
            wall_spacing: if wall_particles > 0 { spacing } else { 0.0 },
            support_radius,
            ..Default::default()
        };
        let lattice_walls = (spacing - sampling.fluid_spacing).abs() <= 1e-6 * spacing;
        b.compute_volumes(
            1.0,
            lattice_walls.then_some(sampling.fluid_volume),
            sampling.kernel,
        );
        b.placed = None;
        b.update(container);
        b
    }

    /// $V_k = \gamma / \sum_l W_{kl}$ over the boundary particles (pose-independent); the
    /// wall particles get `wall_volume` instead if given.
    fn compute_volumes(&mut self, gamma: Real, wall_volume: Option<Real>, kernel: DensityKernel) {
        let h = self.support_radius;
        let walls = self.wall_particles;
        self.grid.build(&self.local, h);
        gather(
            &mut self.local,
            &mut self.scratch_vec,
            self.grid.permutation(),
        );
        let perm = self.grid.permutation();
        let (grid, local) = (&self.grid, &self.local);
        self.volume = local
            .iter()
            .zip(perm)
            .map(|(&x_k, &old)| match wall_volume {
                Some(v) if (old as usize) < walls => v,
                _ => {
                    let mut sum = 0.0;
                    grid.for_each_neighbour(local, x_k, |_, _, r2| sum += kernel.value_r2(h, r2));
                    gamma / sum
                }
            })
            .collect();
        self.x = self.local.clone();
        self.v = vec![Vec3A::ZERO; self.local.len()];
    }

    /// Moves the particles to the box's current pose and velocity; rebuilds the grid if
    /// the pose changed since the last call.
    pub fn update(&mut self, container: &CubeBox) {
        let pose = (container.center, container.orientation);
        if self.placed != Some(pose) {
            let (c, q) = pose;
            for (x, &l) in self.x.iter_mut().zip(&self.local) {
                *x = c + q * l;
            }
            self.grid.build(&self.x, self.support_radius);
            let perm = self.grid.permutation();
            gather(&mut self.x, &mut self.scratch_vec, perm);
            gather(&mut self.local, &mut self.scratch_vec, perm);
            gather(&mut self.volume, &mut self.scratch_real, perm);
            self.placed = Some(pose);
        }
        let (c, w) = (container.center, container.angular_velocity);
        for (v, &x) in self.v.iter_mut().zip(&self.x) {
            *v = w.cross(x - c);
        }
    }

    /// Number of boundary particles.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// How many of them sample the box walls.
    pub fn wall_particles(&self) -> usize {
        self.wall_particles
    }

    /// How far outside the box planes the first layer of wall particles lies (m): half
    /// their spacing, 0 without particle walls. The wall is there; a fluid particle
    /// beyond it has gone through the wall.
    pub fn wall_offset(&self) -> Real {
        0.5 * self.wall_spacing
    }

    /// World positions (m), slot order of the boundary grid.
    pub fn positions(&self) -> &[Vec3A] {
        &self.x
    }

    /// Velocities (m/s).
    pub fn velocities(&self) -> &[Vec3A] {
        &self.v
    }

    /// Volumes $V_k$ (m^3).
    pub fn volumes(&self) -> &[Real] {
        &self.volume
    }

    /// The obstacles (box frame).
    pub fn solids(&self) -> &[Solid] {
        &self.solids
    }

    /// Calls `f(k, x - x_k, r^2)` for every boundary particle within the support radius
    /// of `x`, in slot order.
    #[inline]
    pub fn for_each_near(&self, x: Vec3A, f: impl FnMut(usize, Vec3A, Real)) {
        if !self.x.is_empty() {
            self.grid.for_each_neighbour(&self.x, x, f);
        }
    }

    /// The neighbour-search grid of the boundary particles (slot order of
    /// [`BoundaryParticles::positions`]).
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// Heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        16 * (self.local.capacity() + self.x.capacity() + self.v.capacity())
            + 4 * self.volume.capacity()
            + self.grid.heap_bytes()
    }

    /// The safety net: if `x` (world) lies inside an obstacle, moves it `margin` outside
    /// the nearest surface point and removes the inward part of its velocity relative to
    /// the (turning) solid. Returns whether it did.
    #[inline]
    pub fn push_out(
        &self,
        container: &CubeBox,
        margin: Real,
        x: &mut Vec3A,
        v: &mut Vec3A,
    ) -> bool {
        if self.solids.is_empty() {
            return false;
        }
        let q = container.orientation;
        let c = container.center;
        let mut y = q.inverse() * (*x - c);
        let mut moved = false;
        for s in &self.solids {
            let (d, n) = s.signed_distance(y);
            if d < 0.0 {
                y += (margin - d) * n;
                let n_world = q * n;
                let wall_v = container.angular_velocity.cross(*x - c);
                let u = *v - wall_v;
                let un = u.dot(n_world);
                if un < 0.0 {
                    *v -= un * n_world;
                }
                moved = true;
            }
        }
        if moved {
            *x = c + q * y;
        }
        moved
    }

    /// Whether `x` (world) lies inside an obstacle.
    pub fn inside_solid(&self, container: &CubeBox, x: Vec3A) -> bool {
        let y = container.orientation.inverse() * (x - container.center);
        self.solids.iter().any(|s| s.contains(y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::Poly6;

    /// Density at fluid lattice node `node` (integer coordinates; 0 is the node half a
    /// spacing inside the walls at -0.5) of a lattice of spacing `s` filling the corner
    /// region of a 1 m box with particle walls.
    fn lattice_density_near_corner(s: Real, node: [i32; 3]) -> Real {
        let h = 2.0 * s;
        let rho_0 = 1000.0;
        let mass = crate::kernel::lattice_mass(rho_0, s, h);
        let container = CubeBox::new(Vec3A::ZERO, 1.0);
        let b = BoundaryParticles::new(
            &container,
            WallModel::Particles,
            Vec::new(),
            Sampling::lattice(s, h),
        );
        let poly6 = Poly6::new(h);
        let at =
            |[i, j, k]: [i32; 3]| -0.5 + 0.5 * s + Vec3A::new(i as Real, j as Real, k as Real) * s;
        let x_i = at(node);
        let mut rho = 0.0;
        for k in 0..=node[2] + 3 {
            for j in 0..=node[1] + 3 {
                for i in 0..=node[0] + 3 {
                    rho += mass * poly6.value_r2((x_i - at([i, j, k])).length_squared());
                }
            }
        }
        b.for_each_near(x_i, |k, _, r2| {
            rho += rho_0 * b.volumes()[k] * poly6.value_r2(r2)
        });
        rho
    }

    #[test]
    fn a_wall_layer_continues_the_fluid_lattice() {
        // The wall layers sit where the lattice's next nodes would be and weigh like fluid
        // particles, so a fluid lattice next to a wall, an edge or a corner sums to rest
        // density (0.1 %), like the inside of the fluid.
        let s = 0.02;
        for node in [[5, 0, 5], [5, 1, 5], [0, 0, 5], [0, 0, 0], [1, 0, 2]] {
            let rho = lattice_density_near_corner(s, node);
            assert!((rho - 1000.0).abs() < 1.0, "node {node:?}: {rho}");
        }
    }

    #[test]
    fn a_flat_obstacle_face_gives_the_papers_contact_density() {
        // Obstacles keep the paper's normalised volumes: a lattice node one spacing above
        // the middle of a box obstacle's top face (sampled at the fluid spacing) gets
        // 5-20 % over rest density (the module docs say why this is kept).
        let s = 0.02;
        let h = 2.0 * s;
        let container = CubeBox::new(Vec3A::ZERO, 1.0);
        let top = -0.1;
        let slab = Solid::Box {
            center: Vec3A::new(0.0, top - 0.1, 0.0),
            half_extents: Vec3A::new(0.2, 0.1, 0.2),
        };
        let b = BoundaryParticles::new(
            &container,
            WallModel::Planes,
            vec![slab],
            Sampling::lattice(s, h),
        );
        let poly6 = Poly6::new(h);
        let mass = crate::kernel::lattice_mass(1000.0, s, h);
        let x_i = Vec3A::new(0.0, top + s, 0.0);
        let mut rho = 0.0;
        for k in -3..=3 {
            for j in 0..=3 {
                for i in -3..=3 {
                    let x_j = Vec3A::new(i as Real * s, top + s + j as Real * s, k as Real * s);
                    rho += mass * poly6.value_r2((x_i - x_j).length_squared());
                }
            }
        }
        b.for_each_near(x_i, |k, _, r2| {
            rho += 1000.0 * b.volumes()[k] * poly6.value_r2(r2)
        });
        assert!((1050.0..1200.0).contains(&rho), "{rho}");
    }

    #[test]
    fn the_boundary_contribution_does_not_depend_on_the_sampling_density() {
        // Akinci's volumes normalise the sampling: a surface sampled twice as finely
        // contributes the same sum_k V_k W_ik at each distance (within 8 %: at 0.75 h the
        // coarse layer, 2 samples per support radius, is off by 5 %).
        let h = 0.04;
        let container = CubeBox::new(Vec3A::ZERO, 1.0);
        let slab = Solid::Box {
            center: Vec3A::new(0.0, -0.3, 0.0),
            half_extents: Vec3A::new(0.2, 0.1, 0.2),
        };
        let poly6 = Poly6::new(h);
        let sum_at = |b: &BoundaryParticles, d: Real| {
            let x = Vec3A::new(0.0031, -0.2 + d, -0.0017);
            let mut sum = 0.0;
            b.for_each_near(x, |k, _, r2| sum += b.volumes()[k] * poly6.value_r2(r2));
            sum
        };
        let coarse = BoundaryParticles::new(
            &container,
            WallModel::Planes,
            vec![slab.clone()],
            Sampling::lattice(0.02, h),
        );
        let fine = BoundaryParticles::new(
            &container,
            WallModel::Planes,
            vec![slab],
            Sampling {
                spacing: 0.01,
                ..Sampling::lattice(0.02, h)
            },
        );
        assert!(fine.len() > 3 * coarse.len());
        for d in [0.005, 0.01, 0.02, 0.03] {
            let (a, b) = (sum_at(&coarse, d), sum_at(&fine, d));
            assert!(a > 0.0 && (a - b).abs() < 0.08 * a, "d = {d}: {a} vs {b}");
        }
    }

    #[test]
    fn the_wall_layers_follow_the_turning_box() {
        let s = 0.05;
        let mut container = CubeBox::new(Vec3A::new(0.1, 0.0, 0.0), 1.0);
        let mut b = BoundaryParticles::new(
            &container,
            WallModel::Particles,
            Vec::new(),
            Sampling::lattice(s, 2.0 * s),
        );
        container.orientation = Quat::from_rotation_z(0.3);
        container.angular_velocity = Vec3A::new(0.0, 0.0, 2.0);
        b.update(&container);
        // h = 2 s: two layers, at 0.5 s and 1.5 s outside the planes.
        assert_eq!(wall_layers(2.0 * s, s), 2);
        let mut per_layer = [0usize; 2];
        for (x, v) in b.positions().iter().zip(b.velocities()) {
            let y = container.orientation.inverse() * (*x - container.center);
            let layer = (0..2)
                .find(|&k| (y.abs().max_element() - (0.5 + (k as f32 + 0.5) * s)).abs() < 1e-5)
                .unwrap_or_else(|| panic!("{y} is on no wall layer"));
            per_layer[layer] += 1;
            let expected = container.angular_velocity.cross(*x - container.center);
            assert!((*v - expected).length() < 1e-5);
        }
        // Each layer is a whole cube shell: (n + 1)^3 - (n - 1)^3 points for n intervals.
        let shell = |n: usize| (n + 1).pow(3) - (n - 1).pow(3);
        assert_eq!(per_layer, [shell(21), shell(23)]);
    }

    #[test]
    fn push_out_moves_a_particle_out_of_a_sphere_and_stops_its_inward_motion() {
        let container = CubeBox::new(Vec3A::ZERO, 1.0);
        let solid = Solid::Sphere {
            center: Vec3A::ZERO,
            radius: 0.1,
        };
        let b = BoundaryParticles::new(
            &container,
            WallModel::Planes,
            vec![solid],
            Sampling::lattice(0.02, 0.04),
        );
        let mut x = Vec3A::new(0.0, 0.09, 0.0);
        let mut v = Vec3A::new(0.5, -1.0, 0.0);
        assert!(b.inside_solid(&container, x));
        assert!(b.push_out(&container, 0.001, &mut x, &mut v));
        assert!(!b.inside_solid(&container, x));
        assert!((x.y - 0.101).abs() < 1e-5, "{x}");
        assert_eq!(v, Vec3A::new(0.5, 0.0, 0.0));
    }
}
