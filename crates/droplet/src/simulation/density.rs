//! The density pass: neighbour search into per-chunk lists, the density sum (fluid,
//! boundary particles, DFSPH's wall half spaces) and the equation of state.

use super::{Params, Simulation, equation_of_state};
use crate::block::{BlockCache, CellBlock};
use crate::kernel::{CubicSpline, DensityKernel, Poly6};
use crate::neighbours::{CHUNK, ChunkNeighbours};
use crate::solver::{StateEquation, tait_pressure};
use rayon::prelude::*;

impl Simulation {
    /// Stage 2 of [`Simulation::step`] (public for benchmarks; needs stage 1 first):
    /// $\rho_i = \sum_j m_j W_{poly6}(x_{ij})$ (eq. 3 with poly6), then
    /// $p_i = k(\rho_i - \rho_0)$ (eq. 12), and the volume $m / \rho_i$ for the sums below.
    pub fn compute_densities(&mut self) {
        let n = self.len();
        let wall_half_spaces = self.wall_half_spaces();
        let p = &mut self.particles;
        p.density.resize(n, 0.0);
        p.pressure.resize(n, 0.0);
        p.volume.resize(n, 0.0);
        let poly6 = Poly6::new(self.params.support_radius);
        let grid = &self.grid;
        let x = &p.x;
        let Params {
            particle_mass: m,
            rest_density: rho_0,
            stiffness: k,
            clamp_negative_pressure: clamp,
            ..
        } = self.params;
        let h = self.params.support_radius;
        let h2 = h * h;
        let norm = poly6.normalisation();
        let kernel = self.params.density_kernel;
        let cubic = CubicSpline::new(h);
        let (model, c) = (self.params.pressure_solver.model(), self.params.sound_speed);
        // DFSPH treats the walls as half spaces of fluid (see solver::dfsph).
        let walls = self.container.frame();
        let wall_range = if model.divergence_free && wall_half_spaces {
            self.params.support_radius
        } else {
            0.0
        };
        p.neighbours
            .resize_with(n.div_ceil(CHUNK), ChunkNeighbours::default);
        let boundary = self.boundary.as_deref();
        p.density
            .par_chunks_mut(CHUNK)
            .zip(p.neighbours.par_iter_mut())
            .enumerate()
            .for_each_init(
                || (CellBlock::default(), BlockCache::default()),
                |(block, bblocks), (c, (rho, lists))| {
                    lists.starts.clear();
                    // Keep the list storage close to what the last step needed: a Vec grown by
                    // doubling would hold up to twice the neighbours (measured 352 B/particle of
                    // heap at 100k particles instead of ~250). The first step reserves 40 per
                    // particle (was 48: heap 280 -> 259 B/particle at 98k). A tighter shrink
                    // (above 1.125 x the need instead of 1.5 x) cut the heap to 235 B but raised
                    // the *peak* RSS from ~290 to ~302 B/particle: each shrink allocates the new
                    // storage while the old is still held, and the allocator keeps both mapped.
                    let previous = lists.slots.len();
                    lists.slots.clear();
                    let target = if previous > 0 {
                        previous + previous / 16 + 64
                    } else {
                        rho.len() * 40
                    };
                    if lists.slots.capacity() > target + target / 2 {
                        lists.slots.shrink_to(target);
                    }
                    lists.slots.reserve_exact(target);
                    lists.boundary_starts.clear();
                    lists.boundary_slots.clear();
                    for (k, rho_i) in rho.iter_mut().enumerate() {
                        let i = c * CHUNK + k;
                        lists.starts.push(lists.slots.len() as u32);
                        block.load(grid, x, grid.slot_bin(i));
                        // (m * norm) * sum as before the cubic spline came: the poly6 scenes stay
                        // bit-identical (m * (norm * sum) rounds differently, and the turning
                        // pour of tests/boundary.rs then needed one safety-net correction).
                        *rho_i = match kernel {
                            DensityKernel::Poly6 => {
                                m * norm
                                    * block.poly6_sum_and_neighbours(x[i], h2, &mut lists.slots)
                            }
                            DensityKernel::CubicSpline => {
                                m * cubic.normalisation()
                                    * block.cubic_sum_and_neighbours(x[i], h, &mut lists.slots)
                            }
                        };
                        if let Some(b) = boundary.filter(|b| !b.positions().is_empty()) {
                            // Akinci et al. 2012 eq. 6: rho_i += sum_k Psi_k W_ik, over a block
                            // of the boundary grid's candidates (SIMD, as the fluid's).
                            lists
                                .boundary_starts
                                .push(lists.boundary_slots.len() as u32);
                            let bblock =
                                bblocks.get(b.grid(), b.positions(), b.grid().bin_at(x[i]));
                            let solids = (b.positions(), b.volumes());
                            let out = &mut lists.boundary_slots;
                            let sum = match kernel {
                                DensityKernel::Poly6 => {
                                    let h2v = wide::f32x4::splat(h2);
                                    norm * bblock.weighted_sum_and_neighbours(
                                        x[i],
                                        h2,
                                        solids,
                                        out,
                                        |r2| {
                                            let d = (h2v - r2).fast_max(wide::f32x4::ZERO);
                                            d * d * d
                                        },
                                    )
                                }
                                DensityKernel::CubicSpline => {
                                    cubic.normalisation()
                                        * bblock.weighted_sum_and_neighbours(
                                            x[i],
                                            h2,
                                            solids,
                                            out,
                                            |r2| cubic.shape_lanes(r2.sqrt()),
                                        )
                                }
                            };
                            *rho_i += rho_0 * sum;
                        } else if boundary.is_some() {
                            lists
                                .boundary_starts
                                .push(lists.boundary_slots.len() as u32);
                        }
                        if wall_range > 0.0 {
                            // Overlapping half spaces at edges and corners by inclusion-exclusion
                            // with the product rule: fraction = 1 - prod(1 - Phi(d_k)).
                            let mut outside = 1.0;
                            walls.for_each_near_wall(x[i], wall_range, |d, _, _| {
                                outside *= 1.0 - kernel.half_space_integral(h, d)
                            });
                            *rho_i += rho_0 * (1.0 - outside);
                        }
                    }
                    lists.starts.push(lists.slots.len() as u32);
                    if boundary.is_some() {
                        lists
                            .boundary_starts
                            .push(lists.boundary_slots.len() as u32);
                    }
                },
            );
        (&p.density, &mut p.pressure, &mut p.volume)
            .into_par_iter()
            .with_min_len(4 * CHUNK)
            .for_each(|(&rho_i, pressure, volume)| {
                let p_i = match model.state_equation {
                    StateEquation::Linear => equation_of_state(rho_i, rho_0, k),
                    StateEquation::Tait => tait_pressure(rho_i, rho_0, c),
                    // Pressure comes from the density solve, after the other forces.
                    StateEquation::Solved => 0.0,
                };
                *pressure = if clamp { p_i.max(0.0) } else { p_i };
                *volume = m / rho_i;
            });
    }
}
