//! Point sets and prepared simulations shared by the unit tests.

use crate::Real;
use glam::Vec3A;

/// A fixed 64-bit linear congruential generator (Knuth's MMIX constants): numbers in
/// `[0, 1)` from the top 24 bits.
pub fn lcg(seed: u64) -> impl FnMut() -> Real {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 40) as Real / (1u64 << 24) as Real
    }
}

/// `n` points in the cube `[0, scale)^3` from [`lcg`]`(seed)`.
pub fn random_points(n: usize, seed: u64, scale: Real) -> Vec<Vec3A> {
    let mut next = lcg(seed);
    (0..n)
        .map(|_| Vec3A::new(next(), next(), next()) * scale)
        .collect()
}

/// The lattice points `(i, j, k) * spacing`, `i < n[0]`, `j < n[1]`, `k < n[2]`.
pub fn lattice(n: [usize; 3], spacing: Real) -> Vec<Vec3A> {
    let mut points = Vec::with_capacity(n.iter().product());
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                points.push(Vec3A::new(i as Real, j as Real, k as Real) * spacing);
            }
        }
    }
    points
}

/// The simulation of scene `text`, sorted and with densities and neighbour lists, as
/// the solver and surface tests start from.
pub fn prepared(text: &str) -> crate::Simulation {
    let mut sim = crate::scene::Scene::from_toml_str(text, "(test)")
        .expect("test scene is valid")
        .build()
        .expect("test scene builds");
    sim.sort_particles();
    sim.compute_densities();
    sim
}
