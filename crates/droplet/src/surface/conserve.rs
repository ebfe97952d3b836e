//! Momentum conservation for surface methods whose force acts per particle (the seed's
//! colour field, Zorilla et al. 2020): each computes a force $f_i = \sigma\kappa_i n_i$ on a
//! surface particle from its own estimate of the curvature, and the estimates' errors do
//! not cancel, so a free blob drifts (issue #14: 0.2 m in 10 s with the colour field). In
//! the continuum the surface force of a closed surface sums to zero
//! ($\oint \kappa\,n\,dA = 0$); [`remove_net_force_per_body`] restores that per connected
//! body of fluid: it finds the bodies (particles joined by neighbour pairs) and subtracts
//! each body's net surface force from the particles it acts on, in proportion to their
//! volumes. Separate drops keep separate momenta; the shape of the force over a body's
//! surface is otherwise unchanged. This is Droplet's correction, not the papers'
//! (docs/surface-tension.md).

use super::{SurfaceInput, surface_tension_force};
use crate::Real;
use crate::kernel::Poly6;
use crate::neighbours::NeighbourLists;
use glam::Vec3A;
use rayon::prelude::*;

/// The seed's colour field as a stage, each body's net force removed.
#[derive(Clone, Debug)]
pub struct ConservingColorField;

impl super::SurfaceStage for ConservingColorField {
    fn boxed_clone(&self) -> Box<dyn super::SurfaceStage> {
        Box::new(self.clone())
    }

    fn compute(
        &mut self,
        input: &SurfaceInput,
        settings: &super::SurfaceSettings,
        force: &mut [Vec3A],
        flag: &mut [u8],
    ) {
        color_field_forces(input, settings.threshold, force, flag);
        remove_net_force_per_body(input.neighbours, input.volumes, flag, force);
    }
}

/// The seed's colour-field force density (Müller 2003 eqs. 15-19, as the fused force pass
/// computes it) as a separate stage, so that it can be corrected: fills `force` (N/m^3)
/// and `is_surface` (1 where it acts).
pub fn color_field_forces(
    input: &SurfaceInput,
    threshold: Real,
    force: &mut [Vec3A],
    is_surface: &mut [u8],
) {
    let (x, volume) = (input.positions, input.volumes);
    let poly6 = Poly6::new(input.support_radius);
    (force, is_surface)
        .into_par_iter()
        .enumerate()
        .with_min_len(512)
        .for_each(|(i, (f, flag))| {
            let x_i = x[i];
            let (mut normal, mut lap) = (Vec3A::ZERO, 0.0);
            // Itself included, as the paper's sums (its gradient is zero).
            for &j in input.neighbours.of(i) {
                let j = j as usize;
                let x_ij = x_i - x[j];
                let r2 = x_ij.length_squared();
                normal += poly6.gradient(x_ij, r2) * volume[j];
                lap += poly6.laplacian_r2(r2) * volume[j];
            }
            *f = surface_tension_force(normal, lap, input.surface_tension, threshold);
            *flag = (*f != Vec3A::ZERO) as u8;
        });
}

/// Labels of the connected bodies: particles joined by any neighbour pair are in the
/// same body. Returns (label per slot, number of bodies); labels are `0..bodies`, in the
/// order of each body's lowest slot.
pub fn bodies(neighbours: NeighbourLists, n: usize) -> (Vec<u32>, usize) {
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(parent: &mut [u32], mut i: u32) -> u32 {
        while parent[i as usize] != i {
            let p = parent[parent[i as usize] as usize];
            parent[i as usize] = p;
            i = p;
        }
        i
    }
    for i in 0..n {
        for &j in neighbours.of(i) {
            let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j));
            if a != b {
                // The lower root wins, so that roots are each body's lowest slot.
                let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                parent[hi as usize] = lo;
            }
        }
    }
    let mut label = vec![u32::MAX; n];
    let mut bodies = 0usize;
    for i in 0..n {
        let root = find(&mut parent, i as u32) as usize;
        if label[root] == u32::MAX {
            label[root] = bodies as u32;
            bodies += 1;
        }
        label[i] = label[root];
    }
    (label, bodies)
}

/// Subtracts from the force densities `force` (N/m^3) of the particles with `acts[i] != 0`
/// their body's net surface force $\sum_i V_i f_i$, shared in proportion to $V_i$, so that
/// each body's surface forces sum to zero. Sums in f64 and in slot order (deterministic).
pub fn remove_net_force_per_body(
    neighbours: NeighbourLists,
    volumes: &[Real],
    acts: &[u8],
    force: &mut [Vec3A],
) {
    let n = force.len();
    let (label, count) = bodies(neighbours, n);
    let mut net = vec![[0.0f64; 3]; count];
    let mut weight = vec![0.0f64; count];
    for i in 0..n {
        if acts[i] == 0 {
            continue;
        }
        let (b, v) = (label[i] as usize, volumes[i] as f64);
        for k in 0..3 {
            net[b][k] += v * force[i][k] as f64;
        }
        weight[b] += v;
    }
    for i in 0..n {
        let b = label[i] as usize;
        if acts[i] != 0 && weight[b] > 0.0 {
            let c = net[b].map(|x| (x / weight[b]) as Real);
            force[i] -= Vec3A::from_array(c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two 4 x 4 x 4 blocks 0.2 m apart (no pair between them), lists built.
    fn two_blocks() -> crate::Simulation {
        let text = "version = 1\n[simulation]\nparticle_spacing = 0.02\n[gravity]\nmode = \"off\"\n\
             [[fluid]]\nshape = \"box\"\nmin = [-0.2, -0.04, -0.04]\nmax = [-0.12, 0.04, 0.04]\n\
             [[fluid]]\nshape = \"box\"\nmin = [0.1, -0.04, -0.04]\nmax = [0.18, 0.04, 0.04]\n";
        crate::test_support::prepared(text)
    }

    #[test]
    fn bodies_are_the_connected_groups_of_neighbours() {
        let sim = two_blocks();
        let n = sim.len();
        let (label, count) = bodies(sim.neighbour_lists(), n);
        assert_eq!(count, 2);
        for (i, x) in sim.positions().iter().enumerate() {
            assert_eq!(
                label[i],
                label[0] ^ (((x.x > 0.0) != (sim.positions()[0].x > 0.0)) as u32)
            );
        }
    }

    #[test]
    fn each_body_loses_its_net_surface_force_and_nothing_else() {
        let sim = two_blocks();
        let n = sim.len();
        let volumes: Vec<Real> = sim
            .densities()
            .iter()
            .map(|r| sim.params.particle_mass / r)
            .collect();
        // Forces on every other particle, deterministic and uneven.
        let acts: Vec<u8> = (0..n).map(|i| (i % 2) as u8).collect();
        let mut force: Vec<Vec3A> = (0..n)
            .map(|i| {
                let t = i as Real;
                Vec3A::new(t.sin(), (2.0 * t).cos(), 0.3 + 0.1 * (t * 0.7).sin()) * acts[i] as Real
            })
            .collect();
        let before = force.clone();
        remove_net_force_per_body(sim.neighbour_lists(), &volumes, &acts, &mut force);
        let (label, _) = bodies(sim.neighbour_lists(), n);
        for b in 0..2u32 {
            let (mut net, mut scale) = (Vec3A::ZERO, 0.0);
            for i in (0..n).filter(|&i| label[i] == b) {
                net += force[i] * volumes[i];
                scale += (before[i] * volumes[i]).length();
            }
            assert!(
                net.length() < 1e-5 * scale,
                "body {b}: net {net:?} of {scale}"
            );
        }
        for i in (0..n).filter(|&i| acts[i] == 0) {
            assert_eq!(
                force[i],
                Vec3A::ZERO,
                "a particle without surface force got one"
            );
        }
    }
}
