//! Zorilla, Ritter, Sappl, Rauch & Harders, "Accelerating Surface Tension Calculation in
//! SPH via Particle Classification and Monte Carlo Integration", Computers 9(2):23, 2020.
//!
//! Per step, after the density pass (all stages are rayon gathers in slot order, so the
//! result is bit-identical for any thread count):
//!
//! 1. **Classification** ([`super::classifier`]): a linear classifier on the neighbour
//!    count and the normalised distance to the neighbours' centre of mass marks the
//!    candidate surface particles. The Monte Carlo stage runs on candidates only.
//! 2. **Monte Carlo coverage** ([`Coverage::ColorField`], the default): the candidate is
//!    moved along its outward colour-gradient normal onto the level set
//!    `c = color_level` of the colour field `c(p) = sum_j V_j W(p - x_j)` (poly6, Newton
//!    steps, at most `h / 2`; a candidate farther from it is interior after all), and
//!    `samples` Halton points on the sphere of radius `R = sample_radius h` around that
//!    surface point are tested: a point is covered where `c > color_level`. The
//!    uncovered fraction `u_i` and the mean uncovered direction `m_i` are recorded. The
//!    stage keeps them by particle id for up to `refresh_steps` steps ([`History`]): each
//!    step samples the candidates due by id, those without a usable estimate, and those
//!    that moved more than [`REFRESH_DISTANCE`]` h` since theirs.
//! 3. **Curvature**: a sphere of radius `R` centred on a spherical surface of mean
//!    curvature `kappa` (sum of the principal curvatures) lies outside it over exactly
//!    `u = 1/2 + R kappa / 8` of its area, so `kappa_i = (8 / R)(u_i - 1/2)`: no
//!    calibration. `curvature_smoothing` Shepard passes `sum_j W kappa_j / sum_j W` over
//!    the surface neighbours, then one more pass carries the curvature to every particle
//!    with a surface neighbour.
//! 4. **Normal**: `n_i = normalise(sum_j W(r_ij) m_j)` over the surface neighbours.
//! 5. **Force** (continuum surface force): `f_i = -force_scale sigma delta_gain kappa_i
//!    |grad c_i| n_i` on every particle that carries a curvature, `|grad c|` being the
//!    smoothed surface delta.
//!
//! The paper's own test ([`Coverage::Balls`]: the sphere centred on the particle, a
//! point covered within `r_c = cover_radius h` of a neighbour, `kappa = G (u - u_flat)`
//! with calibrated `flat_fraction` and `curvature_gain`, force on the candidates only,
//! `normal_smoothing` passes) is kept for comparison. It measures the particle's depth
//! under the surface and the spacing of its neighbours more than the curvature: on the
//! lattice drop stretched along z it gives the tips a lower curvature than the equator
//! (docs/surface-tension.md), and the oscillating drop does not ring with it.
//!
//! Sampling is deterministic: the Halton block of a particle starts at an index hashed
//! from `seed`, the step number and the bits of the particle's position (a quantity
//! that does not depend on the slot order or the thread count).

use super::SurfaceInput;
use super::classifier::{LinearClassifier, features};
use super::halton::{mix32, sphere_point};
use crate::Real;
use crate::kernel::Poly6;
use glam::Vec3A;
use rayon::prelude::*;
use std::sync::OnceLock;
use wide::f32x8;

/// Minimum particles per rayon task.
const MIN_LEN: usize = 256;

/// Length of the precomputed Halton table that blocks of samples are taken from.
const TABLE: usize = 1 << 14;

/// Parameters of the method. Radii are fractions of the support radius `h`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Zorilla2020Params {
    /// The surface classifier. Default: the shipped `data/zorilla2020_classifier.json`.
    pub classifier: LinearClassifier,
    /// Monte Carlo samples per surface particle (at most 1024). Default 64.
    pub samples: u32,
    /// Radius of the sample sphere / `h`. Default 1.25 (at most 2). The paper's test
    /// ([`Coverage::Balls`]) was calibrated with 0.5.
    pub sample_radius: Real,
    /// Radius of the ball a neighbour covers / `h` ([`Coverage::Balls`] only). Default
    /// 0.5. `sample_radius + cover_radius` must not exceed 2 (neighbours beyond `h` come
    /// from the grid).
    pub cover_radius: Real,
    /// Smoothing passes of the normal ([`Coverage::Balls`] only). Default 1.
    pub normal_smoothing: u32,
    /// Smoothing passes of the curvature over the surface particles. Default 2. With
    /// [`Coverage::ColorField`] one more pass carries it to the particles within `h`.
    pub curvature_smoothing: u32,
    /// Uncovered fraction of a flat surface, `u_flat` ([`Coverage::Balls`] only).
    /// Default 0.112 (calibrated for `sample_radius = cover_radius = 0.5`, see
    /// docs/surface-tension.md); also the reference of the exposure weight.
    pub flat_fraction: Real,
    /// Curvature gain `G h` (dimensionless; [`Coverage::Balls`] only). Default 25.0
    /// (calibrated with `flat_fraction`).
    pub curvature_gain: Real,
    /// Multiplier of the force. Default 1.
    pub force_scale: Real,
    /// What covers a sample point: the neighbours' balls (the paper's test) or the
    /// colour field. Default [`Coverage::ColorField`].
    pub coverage: Coverage,
    /// Level of the colour field above which a sample point is covered
    /// ([`Coverage::ColorField`]). Default 0.5.
    pub color_level: Real,
    /// Factor on the colour gradient's length as the surface delta
    /// ([`Coverage::ColorField`]). Default 1.35: summed over the particles, `V |grad c|`
    /// gives 0.74 of a free surface's area (lattice balls of radius 0.05-0.2 m at
    /// `h = 2 s`, s = 0.0125 and 0.00625 m; the particle layers end half a spacing inside
    /// the surface, so the sum misses the outer part of the jump of `c`).
    pub delta_gain: Real,
    /// Cap of the exposure weight `u_i / u_flat` of a particle's area
    /// ([`Coverage::Balls`] only). Default 1 (it was 3 before the colour-field coverage).
    pub exposure_cap: Real,
    /// Seed of the sampling. Default 0.
    pub seed: u32,
    /// Steps between fresh Monte Carlo estimates of a surface particle
    /// ([`Coverage::ColorField`]): each step a `1 / refresh_steps` share of the
    /// candidates (staggered by id) is sampled again, and the others keep their estimate
    /// (its uncovered fraction and direction) as long as it is younger than
    /// `refresh_steps` steps and the particle has moved less than
    /// [`REFRESH_DISTANCE`]` h` since; a particle that has none is sampled at once. 1
    /// samples every candidate every step. Default 8.
    pub refresh_steps: u32,
}

impl Default for Zorilla2020Params {
    fn default() -> Self {
        Self {
            classifier: LinearClassifier::embedded(),
            samples: 64,
            sample_radius: 1.25,
            cover_radius: 0.5,
            normal_smoothing: 1,
            curvature_smoothing: 2,
            flat_fraction: 0.112,
            curvature_gain: 25.0,
            force_scale: 1.0,
            exposure_cap: 1.0,
            coverage: Coverage::ColorField,
            color_level: 0.5,
            delta_gain: 1.35,
            seed: 0,
            refresh_steps: 8,
        }
    }
}

/// What covers a Monte Carlo sample point `x_i + R d` (scene key `coverage`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Coverage {
    /// The paper's test: the point lies within `r_c = cover_radius h` of a neighbour.
    Balls,
    /// The point lies where the colour field `c(p) = sum_j V_j W(p - x_j)` (poly6, the
    /// particle itself included) exceeds `color_level`.
    #[default]
    ColorField,
}

fn halton_table() -> &'static [Vec3A] {
    static CELL: OnceLock<Vec<Vec3A>> = OnceLock::new();
    CELL.get_or_init(|| (0..TABLE as u32).map(|k| sphere_point(k + 1)).collect())
}

/// Start of particle `x`'s block of `n` samples in the Halton table.
#[inline]
fn sample_start(seed: u32, step: u64, x: Vec3A, n: usize) -> usize {
    let mut h = mix32(seed ^ 0x9e37_79b9);
    h = mix32(h ^ step as u32);
    h = mix32(h ^ (step >> 32) as u32);
    for c in [x.x, x.y, x.z] {
        h = mix32(h ^ c.to_bits());
    }
    h as usize % (TABLE - n)
}

/// Per-step intermediate results of the method, slot order (for tests and diagnostics).
#[derive(Clone, Debug, Default)]
pub struct Diagnostics {
    /// 1 where the classifier marked the particle as a surface candidate.
    pub candidate: Vec<u8>,
    /// Monte Carlo uncovered fraction (0 for non-candidates; a kept one where the
    /// stage reused an estimate).
    pub uncovered: Vec<Real>,
    /// Smoothed unit normal (outward; zero off the surface).
    pub normal: Vec<Vec3A>,
    /// Smoothed curvature (1/m; zero off the surface).
    pub curvature: Vec<Real>,
    /// Colour-field gradient `sum_j V_j grad W_ij` (1/m, pointing into the fluid) where
    /// the force acts as `sigma kappa grad c` ([`Coverage::ColorField`]; empty with
    /// [`Coverage::Balls`]).
    pub color_gradient: Vec<Vec3A>,
}

/// zorilla2020 as a surface stage; `conserving` removes each body's net force
/// ([`super::conserve::remove_net_force_per_body`]). It keeps the Monte Carlo estimates
/// from step to step ([`History`]).
#[derive(Clone, Debug, Default)]
pub struct Zorilla2020Stage {
    /// Remove each connected body's net surface force.
    pub conserving: bool,
    /// The estimates kept between steps.
    pub history: History,
}

impl super::SurfaceStage for Zorilla2020Stage {
    fn boxed_clone(&self) -> Box<dyn super::SurfaceStage> {
        Box::new(self.clone())
    }

    fn heap_bytes(&self) -> usize {
        self.history.entries.capacity() * std::mem::size_of::<Estimate>()
    }

    fn compute(
        &mut self,
        input: &SurfaceInput,
        settings: &super::SurfaceSettings,
        force: &mut [Vec3A],
        flag: &mut [u8],
    ) {
        let d = compute_kept(input, settings.zorilla2020, &mut self.history).0;
        forces_from(&d, input, settings.zorilla2020, force, flag);
        if self.conserving {
            super::conserve::remove_net_force_per_body(
                input.neighbours,
                input.volumes,
                flag,
                force,
            );
        }
    }
}

/// Fills `force` (surface force density, N/m^3) and `is_surface` (1 where the particle
/// gets a surface force) for every slot.
pub fn compute_surface_forces(
    input: &SurfaceInput,
    params: &Zorilla2020Params,
    force: &mut [Vec3A],
    is_surface: &mut [u8],
) {
    forces_from(&compute(input, params), input, params, force, is_surface);
}

/// The force density and flags of [`compute_surface_forces`] from the stages' results.
fn forces_from(
    d: &Diagnostics,
    input: &SurfaceInput,
    params: &Zorilla2020Params,
    force: &mut [Vec3A],
    is_surface: &mut [u8],
) {
    let csf = !d.color_gradient.is_empty();
    force
        .par_iter_mut()
        .zip(is_surface.par_iter_mut())
        .enumerate()
        .with_min_len(MIN_LEN)
        .for_each(|(i, (f, s))| {
            let sigma = params.force_scale * input.surface_tension;
            if csf {
                // Continuum surface force along the smoothed normal: the colour
                // gradient's length is the smoothed surface delta (it integrates to the
                // unit jump across the layer); its direction is left out, because its
                // tangential part would pull surface particles together.
                let on = d.curvature[i] != 0.0 && input.surface_tension > 0.0;
                *s = on as u8;
                *f = if on {
                    -sigma
                        * params.delta_gain
                        * d.curvature[i]
                        * d.color_gradient[i].length()
                        * d.normal[i]
                } else {
                    Vec3A::ZERO
                };
                return;
            }
            let on = d.uncovered[i] > 0.0 && input.surface_tension > 0.0;
            *s = on as u8;
            *f = if on {
                // Share of the surface area: the particle's exposure relative to a
                // particle of a flat surface, so that a barely exposed particle of the
                // second layer carries little force.
                let share = (d.uncovered[i] / params.flat_fraction).min(params.exposure_cap);
                -sigma * share * d.curvature[i] * d.normal[i] / input.volumes[i].cbrt()
            } else {
                Vec3A::ZERO
            };
        });
}

/// The poly6-weighted (Shepard) mean of `values` over the neighbours `j` of `i` with
/// `include(j)`, 0 where there are none: the curvature smoothing of both coverage tests.
#[inline]
fn shepard_mean(
    lists: crate::neighbours::NeighbourLists,
    x: &[Vec3A],
    poly6: &Poly6,
    values: &[Real],
    i: usize,
    include: &impl Fn(usize) -> bool,
) -> Real {
    let (mut s, mut w) = (0.0, 0.0);
    for &j in lists.of(i) {
        let j = j as usize;
        if include(j) {
            let wij = poly6.value_r2((x[i] - x[j]).length_squared());
            s += wij * values[j];
            w += wij;
        }
    }
    if w > 0.0 { s / w } else { 0.0 }
}

/// Runs stages 1-4 on the state alone (every candidate sampled afresh) and returns their
/// results (slot order).
pub fn compute(input: &SurfaceInput, params: &Zorilla2020Params) -> Diagnostics {
    compute_timed(input, params).0
}

/// [`compute`], and the wall time of its stages (s): classification (with the colour
/// gradients, which share its loop, for [`Coverage::ColorField`]), Monte Carlo coverage,
/// normals and curvature (with their smoothing), total.
pub fn compute_timed(input: &SurfaceInput, params: &Zorilla2020Params) -> (Diagnostics, [f64; 4]) {
    compute_with(input, params, None)
}

/// How far a particle may move from where its kept estimate was made (/ `h`) before it is
/// sampled again ([`Zorilla2020Params::refresh_steps`]).
pub const REFRESH_DISTANCE: Real = 0.1;

/// One particle's Monte Carlo estimate: the step and position it was made at, whether the
/// sample sphere found the surface, the uncovered fraction and mean uncovered direction.
#[derive(Clone, Copy, Debug)]
struct Estimate {
    step: u64,
    x: Vec3A,
    surface: bool,
    u: Real,
    dir: Vec3A,
}

impl Estimate {
    const NONE: Self = Self {
        step: u64::MAX,
        x: Vec3A::ZERO,
        surface: false,
        u: 0.0,
        dir: Vec3A::ZERO,
    };
}

/// zorilla2020's Monte Carlo estimates kept from step to step, by particle id (the ghost
/// flag left out), with the parameters and support radius they were made with: a change
/// of either starts afresh.
#[derive(Clone, Debug, Default)]
pub struct History {
    made_with: Option<(Zorilla2020Params, Real)>,
    entries: Vec<Estimate>,
}

impl History {
    /// The kept estimate of particle `id` at `x` on `step`, if it may be used
    /// ([`Zorilla2020Params::refresh_steps`]).
    fn usable(&self, id: u32, x: Vec3A, step: u64, refresh: u32, h: Real) -> Option<Estimate> {
        let refresh = u64::from(refresh);
        let e = *self.entries.get(key(id))?;
        let young = e.step <= step && step - e.step < refresh;
        let due = (key(id) as u64 + step).is_multiple_of(refresh);
        let near = (x - e.x).length_squared() < (REFRESH_DISTANCE * h).powi(2);
        (young && near && !due).then_some(e)
    }
}

/// The id bit that marks a ghost (`simulation::GHOST_ID_FLAG`, which this module does not
/// import: the engine sits above the surface methods; a test checks they agree).
const GHOST_BIT: u32 = 1 << 31;

/// A particle's index in [`History::entries`]: its id without the ghost bit.
#[inline]
fn key(id: u32) -> usize {
    (id & !GHOST_BIT) as usize
}

/// [`compute_timed`] as the stage runs it: the kept estimates of `history` reused where
/// [`Zorilla2020Params::refresh_steps`] allows, and the fresh ones stored.
pub fn compute_kept(
    input: &SurfaceInput,
    params: &Zorilla2020Params,
    history: &mut History,
) -> (Diagnostics, [f64; 4]) {
    compute_with(input, params, Some(history))
}

/// [`compute_timed`], reusing and updating `history` where given.
fn compute_with(
    input: &SurfaceInput,
    params: &Zorilla2020Params,
    history: Option<&mut History>,
) -> (Diagnostics, [f64; 4]) {
    let t_all = std::time::Instant::now();
    let mut times = [0.0f64; 4];
    let n = input.positions.len();
    let x = input.positions;
    let lists = input.neighbours;
    let h = input.support_radius;
    let samples = (params.samples as usize).clamp(1, 1024);
    let radius = params.sample_radius * h;

    // 1. Classification; with the colour-field coverage, the colour gradient of every
    // particle from the same neighbours (it points into the fluid).
    let t_class = std::time::Instant::now();
    let classify = |i: usize| {
        let nb = lists.others(i).map(|j| x[j]);
        params.classifier.is_surface(&features(x[i], nb, h)) as u8
    };
    if params.coverage == Coverage::ColorField {
        let gradient = super::color_field::ColorGradient::new(input, 1.0);
        let (candidate, color_gradient): (Vec<u8>, Vec<Vec3A>) = (0..n)
            .into_par_iter()
            .with_min_len(MIN_LEN)
            .map(|i| (classify(i), gradient.of(input, i)))
            .unzip();
        times[0] = t_class.elapsed().as_secs_f64();
        let d = surface_centred(
            input,
            params,
            candidate,
            color_gradient,
            history,
            &mut times,
        );
        let total = t_all.elapsed().as_secs_f64();
        times[2] = total - times[0] - times[1];
        times[3] = total;
        return (d, times);
    }

    let candidate: Vec<u8> = (0..n)
        .into_par_iter()
        .with_min_len(MIN_LEN)
        .map(classify)
        .collect();
    times[0] = t_class.elapsed().as_secs_f64();

    // 2. Monte Carlo coverage of the candidates (the paper's ball test).
    let cover = params.cover_radius * h;
    let t_mc = std::time::Instant::now();
    let coverage = ball_coverage(input, params, &candidate, radius, cover, samples);
    times[1] = t_mc.elapsed().as_secs_f64();
    let uncovered: Vec<Real> = coverage.iter().map(|c| c.0).collect();
    let on = |j: usize| uncovered[j] > 0.0;
    let poly6 = Poly6::new(h);

    // 3. Normals: kernel-weighted sum of the neighbours' mean uncovered directions.
    let mut normal: Vec<Vec3A> = coverage.iter().map(|c| c.1).collect();
    for _ in 0..params.normal_smoothing.max(1) {
        let prev = normal;
        normal = (0..n)
            .into_par_iter()
            .with_min_len(MIN_LEN)
            .map(|i| {
                if !on(i) {
                    return Vec3A::ZERO;
                }
                let mut s = Vec3A::ZERO;
                for &j in lists.of(i) {
                    let j = j as usize;
                    if on(j) {
                        s += poly6.value_r2((x[i] - x[j]).length_squared()) * prev[j];
                    }
                }
                s.normalize_or_zero()
            })
            .collect();
    }

    // 4. Curvature from the uncovered fraction, then Shepard smoothing.
    let gain = params.curvature_gain / h;
    let mut curvature: Vec<Real> = uncovered
        .iter()
        .map(|&u| {
            if u > 0.0 {
                gain * (u - params.flat_fraction)
            } else {
                0.0
            }
        })
        .collect();
    for _ in 0..params.curvature_smoothing {
        let prev = curvature;
        curvature = (0..n)
            .into_par_iter()
            .with_min_len(MIN_LEN)
            .map(|i| {
                if !on(i) {
                    return 0.0;
                }
                shepard_mean(lists, x, &poly6, &prev, i, &on)
            })
            .collect();
    }
    let total = t_all.elapsed().as_secs_f64();
    times[2] = total - times[0] - times[1];
    times[3] = total;
    (
        Diagnostics {
            candidate,
            uncovered,
            normal,
            curvature,
            color_gradient: Vec::new(),
        },
        times,
    )
}

/// Largest shift of a sample sphere's centre from its particle onto the surface / `h`.
const MAX_SHIFT: Real = 0.5;

/// Stages 2-4 with [`Coverage::ColorField`]: the sample sphere of each candidate is
/// centred on the colour field's level set (the particle moved along its colour-gradient
/// normal by Newton steps on `c(x_i + t n) = color_level`), where a sphere of radius `R`
/// on a surface of mean curvature `kappa` is uncovered over `u = 1/2 + R kappa / 8`
/// (exactly, for a spherical surface), so `kappa = (8 / R)(u - 1/2)`. A candidate
/// whose centre would move farther than `MAX_SHIFT h` is interior. The curvature is
/// smoothed over the surface particles, then carried to every particle with a surface
/// neighbour (Shepard average), where the force is `sigma kappa grad c`.
fn surface_centred(
    input: &SurfaceInput,
    params: &Zorilla2020Params,
    candidate: Vec<u8>,
    color_gradient: Vec<Vec3A>,
    mut history: Option<&mut History>,
    times: &mut [f64; 4],
) -> Diagnostics {
    let (x, lists, h) = (input.positions, input.neighbours, input.support_radius);
    let samples = (params.samples as usize).clamp(1, 1024);
    let radius = params.sample_radius * h;
    if let Some(history) = history.as_deref_mut() {
        let made_with = Some((*params, h));
        if history.made_with != made_with {
            history.made_with = made_with;
            history.entries.clear();
        }
    }
    let kept = history.as_deref();
    let n = x.len();
    let poly6 = Poly6::new(h);
    let h2 = h * h;
    let norm = poly6.value_r2(0.0) / (h2 * h2 * h2);
    let level = params.color_level;
    let table = halton_table();
    let max_shift = MAX_SHIFT * h;
    let t_mc = std::time::Instant::now();
    // (surface, u, kappa, mean uncovered direction, sampled this step) per slot.
    let mc: Vec<(bool, Real, Real, Vec3A, bool)> = (0..n)
        .into_par_iter()
        .with_min_len(MIN_LEN)
        .map_init(
            || (ColorLanes::default(), Vec::<(Vec3A, Real)>::new()),
            |(lanes, raw), i| {
                let g = color_gradient[i];
                if candidate[i] == 0 || g.length_squared() == 0.0 {
                    return (false, 0.0, 0.0, Vec3A::ZERO, false);
                }
                let x_i = x[i];
                if let Some(e) = kept
                    .and_then(|k| k.usable(input.ids[i], x_i, input.step, params.refresh_steps, h))
                {
                    return (e.surface, e.u, 8.0 / radius * (e.u - 0.5), e.dir, false);
                }
                let outward = -g.normalize();
                // Newton's field reaches `h` beyond a point at most `MAX_SHIFT h` from
                // the particle; the samples `R + h` beyond the shifted centre. Both sets
                // come from ball queries in slot order (the neighbour list without a grid).
                let near_reach = h + max_shift;
                gather(input, i, x_i, near_reach, norm, raw);
                // c and dc/dt at x_i + t n.
                let field = |t: Real| {
                    let p = t * outward;
                    let (mut c, mut dc) = (0.0, 0.0);
                    for &(o, w) in raw.iter() {
                        let d = p - o;
                        let q = (h2 - d.length_squared()).max(0.0);
                        c += w * q * q * q;
                        dc += -6.0 * w * q * q * d.dot(outward);
                    }
                    (c, dc)
                };
                let mut t = 0.0;
                let mut ok = false;
                for _ in 0..4 {
                    let (c, dc) = field(t);
                    if dc >= 0.0 {
                        break;
                    }
                    let step = (c - level) / dc;
                    t = (t - step).clamp(-max_shift, max_shift);
                    ok = step.abs() < 1e-3 * h;
                    if ok || t.abs() >= max_shift {
                        break;
                    }
                }
                if !ok {
                    let (c, _) = field(t);
                    ok = (c - level).abs() < 0.05 * level;
                }
                if !ok || t.abs() >= max_shift {
                    return (false, 0.0, 0.0, Vec3A::ZERO, true);
                }
                lanes.begin(radius, h, level, outward);
                // Only the neighbours within R + h of the sphere's centre reach a sample.
                let shift = t * outward;
                let sample_reach = radius + h;
                gather(input, i, x_i + shift, sample_reach, norm, raw);
                let sample_reach2 = sample_reach * sample_reach;
                for &(o, w) in raw.iter() {
                    let o = o - shift;
                    if o.length_squared() < sample_reach2 {
                        lanes.push(o, w);
                    }
                }
                lanes.finish();
                let start = sample_start(params.seed, input.step, x_i, samples);
                let mut uncovered = 0u32;
                let mut dir = Vec3A::ZERO;
                for &d in &table[start..start + samples] {
                    if !lanes.covers(d) {
                        uncovered += 1;
                        dir += d;
                    }
                }
                let u = uncovered as Real / samples as Real;
                (
                    true,
                    u,
                    8.0 / radius * (u - 0.5),
                    dir / samples as Real,
                    true,
                )
            },
        )
        .collect();
    if let Some(history) = history {
        let ids = input.ids;
        let top = ids.iter().map(|&id| key(id) + 1).max().unwrap_or(0);
        if history.entries.len() < top {
            history.entries.resize(top, Estimate::NONE);
        }
        for (i, m) in mc.iter().enumerate().filter(|(_, m)| m.4) {
            history.entries[key(ids[i])] = Estimate {
                step: input.step,
                x: x[i],
                surface: m.0,
                u: m.1,
                dir: m.3,
            };
        }
    }
    times[1] = t_mc.elapsed().as_secs_f64();
    let surface = |j: usize| mc[j].0;
    let mut curvature: Vec<Real> = mc.iter().map(|m| m.2).collect();
    // Smoothing over the surface particles.
    for _ in 0..params.curvature_smoothing {
        let prev = curvature;
        curvature = (0..n)
            .into_par_iter()
            .with_min_len(MIN_LEN)
            .map(|i| {
                if surface(i) {
                    shepard_mean(lists, x, &poly6, &prev, i, &surface)
                } else {
                    0.0
                }
            })
            .collect();
    }
    // One more pass carries the curvature to every particle with a surface neighbour, and
    // its weights give the normal: the kernel-weighted sum of the surface neighbours' mean
    // uncovered directions (each the direction of its sphere's uncovered cap, the surface
    // normal at the scale of R), for every particle that carries a curvature.
    let prev = curvature;
    let (curvature, normal): (Vec<Real>, Vec<Vec3A>) = (0..n)
        .into_par_iter()
        .with_min_len(MIN_LEN)
        .map(|i| {
            let (mut s, mut w, mut m) = (0.0, 0.0, Vec3A::ZERO);
            for &j in lists.of(i) {
                let j = j as usize;
                if surface(j) {
                    let wij = poly6.value_r2((x[i] - x[j]).length_squared());
                    s += wij * prev[j];
                    w += wij;
                    m += wij * mc[j].3;
                }
            }
            let k = match (surface(i), w > 0.0) {
                (true, _) => prev[i],
                (false, true) => s / w,
                (false, false) => 0.0,
            };
            (
                k,
                if k == 0.0 {
                    Vec3A::ZERO
                } else {
                    m.normalize_or_zero()
                },
            )
        })
        .unzip();
    Diagnostics {
        candidate,
        uncovered: mc.iter().map(|m| if m.0 { m.1 } else { 0.0 }).collect(),
        normal,
        curvature,
        color_gradient,
    }
}

/// Fills `raw` with the offsets `x_j - x_i` and weights `norm V_j` of (a superset of) the
/// particles within `radius` of `centre`, in slot order, from the grid's ball query; the
/// whole neighbour list of `i` where there is no grid.
fn gather(
    input: &SurfaceInput,
    i: usize,
    centre: Vec3A,
    radius: Real,
    norm: Real,
    raw: &mut Vec<(Vec3A, Real)>,
) {
    let (x, volumes) = (input.positions, input.volumes);
    let x_i = x[i];
    raw.clear();
    match input.grid {
        Some(grid) => {
            // A hair more than `radius`: the callers test the exact distances.
            let reach2 = (radius * (1.0 + 1e-4)).powi(2);
            grid.for_each_range_in_ball(centre, radius, |range| {
                let start = range.start;
                for (k, &x_j) in x[range].iter().enumerate() {
                    if (x_j - centre).length_squared() < reach2 {
                        raw.push((x_j - x_i, norm * volumes[start + k]));
                    }
                }
            });
        }
        None => raw.extend(input.neighbours.of(i).iter().map(|&j| {
            let j = j as usize;
            (x[j] - x_i, norm * volumes[j])
        })),
    }
}

/// Uncovered fraction and mean uncovered direction of each candidate, by the paper's
/// test: the point `R d` lies in the ball of radius `r_c` around the offset
/// `o = x_j - x_i` iff `d . o > (R^2 + |o|^2 - r_c^2) / (2 R)`: one dot product per sample
/// and neighbour, eight neighbours per SIMD lane group. The neighbours of the list
/// (within `h`) are tested first; those between `h` and `R + r_c` only for the samples
/// the near ones leave uncovered, fetched from the grid once per particle that has such
/// a sample.
fn ball_coverage(
    input: &SurfaceInput,
    params: &Zorilla2020Params,
    candidate: &[u8],
    radius: Real,
    cover: Real,
    samples: usize,
) -> Vec<(Real, Vec3A)> {
    let (x, lists, h) = (input.positions, input.neighbours, input.support_radius);
    let reach = radius + cover;
    let table = halton_table();
    let far_cells = input
        .grid
        .filter(|_| reach > h)
        .map(|g| (g, (reach / g.cell_size()).ceil() as u32));
    (0..x.len())
        .into_par_iter()
        .with_min_len(MIN_LEN)
        .map_init(
            || (Lanes::default(), Lanes::default(), Vec::new()),
            |(near, far, offsets): &mut (Lanes, Lanes, Vec<Vec3A>), i| {
                if candidate[i] == 0 {
                    return (0.0, Vec3A::ZERO);
                }
                let x_i = x[i];
                near.load(super::neighbour_offsets(lists, x, i, reach), radius, cover);
                let mut far_loaded = far_cells.is_none();
                far.clear();
                let start = sample_start(params.seed, input.step, x_i, samples);
                let mut uncovered = 0u32;
                let mut dir = Vec3A::ZERO;
                for &d in &table[start..start + samples] {
                    if near.covers(d) {
                        continue;
                    }
                    if !far_loaded {
                        far_loaded = true;
                        let (grid, cells) = far_cells.expect("checked");
                        let (h2, reach2) = (h * h, reach * reach);
                        offsets.clear();
                        grid.for_each_range_within(x_i, cells, |range| {
                            for &x_j in &x[range] {
                                let o = x_j - x_i;
                                let r2 = o.length_squared();
                                if r2 >= h2 && r2 < reach2 {
                                    offsets.push(o);
                                }
                            }
                        });
                        far.load(offsets.iter().copied(), radius, cover);
                    }
                    if !far.covers(d) {
                        uncovered += 1;
                        dir += d;
                    }
                }
                (uncovered as Real / samples as Real, dir / samples as Real)
            },
        )
        .collect()
}

/// Neighbour offsets and weights of one particle in SIMD lanes for the colour-field
/// coverage: `a = R^2 + |o|^2`, `w = V norm` (padding lanes weigh nothing). The lanes are
/// ordered by the neighbours' height `o . n` along the outward normal `n` (bucketed by
/// half support radii), and each group of 8 keeps the range of heights in it: a sample
/// at `R d` reaches only the neighbours whose height lies within `h` of its own, `R d .
/// n`, so [`ColorLanes::covers`] sums only the groups whose range meets that window.
#[derive(Default)]
struct ColorLanes {
    ox: Vec<f32x8>,
    oy: Vec<f32x8>,
    oz: Vec<f32x8>,
    a: Vec<f32x8>,
    w: Vec<f32x8>,
    /// Lowest and highest height `o . n` of each group.
    low: Vec<f32>,
    high: Vec<f32>,
    /// The neighbours pushed, with their height and its bucket, before they are ordered.
    pushed: Vec<(Vec3A, f32, f32, u8)>,
    counts: [u32; BUCKETS],
    order: Vec<u32>,
    two_r: f32,
    h2: f32,
    /// `sqrt(h2)`, once per particle.
    h: f32,
    level: f32,
    normal: Vec3A,
}

/// Buckets of height `o . n` in [`ColorLanes`]: half support radii over `+-(R + h)`, at
/// most `+-3 h` (`sample_radius <= 2`).
const BUCKETS: usize = 12;

impl ColorLanes {
    fn begin(&mut self, radius: Real, h: Real, level: Real, normal: Vec3A) {
        self.pushed.clear();
        self.counts = [0; BUCKETS];
        self.two_r = 2.0 * radius;
        self.h2 = h * h;
        self.h = self.h2.sqrt();
        self.level = level;
        self.normal = normal;
    }

    #[inline]
    fn push(&mut self, o: Vec3A, w: Real) {
        let h = self.h;
        let height = o.dot(self.normal);
        let bucket = (((height + 3.0 * h) * (2.0 / h)) as usize).min(BUCKETS - 1);
        self.counts[bucket] += 1;
        self.pushed.push((o, w, height, bucket as u8));
    }

    /// Orders the pushed neighbours by bucket (a counting sort, stable) and fills the
    /// lanes and the groups' height ranges.
    fn finish(&mut self) {
        self.ox.clear();
        self.oy.clear();
        self.oz.clear();
        self.a.clear();
        self.w.clear();
        self.low.clear();
        self.high.clear();
        let mut start = [0usize; BUCKETS];
        let mut sum = 0;
        for (s, &c) in start.iter_mut().zip(&self.counts) {
            *s = sum;
            sum += c as usize;
        }
        self.order.resize(self.pushed.len(), 0);
        for (k, p) in self.pushed.iter().enumerate() {
            let b = p.3 as usize;
            self.order[start[b]] = k as u32;
            start[b] += 1;
        }
        let r2 = 0.25 * self.two_r * self.two_r;
        for group in self.order.chunks(8) {
            let mut buf = [[0.0f32; 8]; 5];
            let (mut low, mut high) = (Real::MAX, Real::MIN);
            for (l, &k) in group.iter().enumerate() {
                let (o, w, height, _) = self.pushed[k as usize];
                buf[0][l] = o.x;
                buf[1][l] = o.y;
                buf[2][l] = o.z;
                buf[3][l] = r2 + o.length_squared();
                buf[4][l] = w;
                low = low.min(height);
                high = high.max(height);
            }
            self.ox.push(f32x8::from(buf[0]));
            self.oy.push(f32x8::from(buf[1]));
            self.oz.push(f32x8::from(buf[2]));
            self.a.push(f32x8::from(buf[3]));
            self.w.push(f32x8::from(buf[4]));
            self.low.push(low);
            self.high.push(high);
        }
    }

    /// Whether the colour field at `R d` exceeds the level. Every term of the sum is
    /// non-negative, so the partial sums only grow: the answer does not depend on where
    /// the early exit looks, nor on the groups left out, whose lanes all lie farther than
    /// `h` from the sample along the normal alone (with a margin of 1e-3 h, so that their
    /// rounded distances exceed `h` too and they would add exactly 0).
    #[inline]
    fn covers(&self, d: Vec3A) -> bool {
        let (dx, dy, dz) = (
            f32x8::splat(d.x * self.two_r),
            f32x8::splat(d.y * self.two_r),
            f32x8::splat(d.z * self.two_r),
        );
        let (h2, zero) = (f32x8::splat(self.h2), f32x8::ZERO);
        let height = 0.5 * self.two_r * d.dot(self.normal);
        let reach = self.h * (1.0 + 1e-3);
        let (lo, hi) = (height - reach, height + reach);
        let mut c = f32x8::ZERO;
        let mut summed = 0u32;
        // From the groups at the sample's own height outwards, nearer side first: the
        // nearest neighbours weigh most, so a covered sample stops soonest.
        let n = self.a.len();
        let mut up = self.low.iter().position(|&l| l >= height).unwrap_or(n);
        let mut down = up;
        loop {
            let up_open = up < n && self.low[up] <= hi;
            let down_open = down > 0 && self.high[down - 1] >= lo;
            let k = match (up_open, down_open) {
                (false, false) => break,
                (true, false) => up,
                (false, true) => down - 1,
                (true, true) if self.low[up] - height <= height - self.high[down - 1] => up,
                (true, true) => down - 1,
            };
            if k == up {
                up += 1;
            } else {
                down -= 1;
            }
            if self.high[k] < lo || self.low[k] > hi {
                continue;
            }
            let r2 = self.a[k] - (dx * self.ox[k] + dy * self.oy[k] + dz * self.oz[k]);
            let q = (h2 - r2).max(zero);
            c += self.w[k] * q * q * q;
            summed += 1;
            if summed.is_multiple_of(2) && c.reduce_add() > self.level {
                return true;
            }
        }
        c.reduce_add() > self.level
    }
}

/// Neighbour offsets of one particle in SIMD lanes, with the coverage threshold of each:
/// `t = (R^2 + |o|^2 - r_c^2) / (2 R)`; padding lanes never cover.
#[derive(Default)]
struct Lanes {
    ox: Vec<f32x8>,
    oy: Vec<f32x8>,
    oz: Vec<f32x8>,
    t: Vec<f32x8>,
}

impl Lanes {
    fn clear(&mut self) {
        self.ox.clear();
        self.oy.clear();
        self.oz.clear();
        self.t.clear();
    }

    fn load(&mut self, offsets: impl Iterator<Item = Vec3A>, radius: Real, cover: Real) {
        let (mut bx, mut by, mut bz, mut bt) = ([0.0; 8], [0.0; 8], [0.0; 8], [Real::INFINITY; 8]);
        let mut k = 0;
        self.clear();
        let (r2, c2, inv2r) = (radius * radius, cover * cover, 0.5 / radius);
        for o in offsets {
            bx[k] = o.x;
            by[k] = o.y;
            bz[k] = o.z;
            bt[k] = (r2 + o.length_squared() - c2) * inv2r;
            k += 1;
            if k == 8 {
                self.push(&mut bx, &mut by, &mut bz, &mut bt);
                k = 0;
            }
        }
        if k > 0 {
            self.push(&mut bx, &mut by, &mut bz, &mut bt);
        }
    }

    fn push(&mut self, bx: &mut [f32; 8], by: &mut [f32; 8], bz: &mut [f32; 8], bt: &mut [f32; 8]) {
        self.ox.push(f32x8::from(*bx));
        self.oy.push(f32x8::from(*by));
        self.oz.push(f32x8::from(*bz));
        self.t.push(f32x8::from(*bt));
        *bt = [Real::INFINITY; 8];
    }

    /// Whether some neighbour's ball covers the sample point `R d`.
    #[inline]
    fn covers(&self, d: Vec3A) -> bool {
        let (dx, dy, dz) = (f32x8::splat(d.x), f32x8::splat(d.y), f32x8::splat(d.z));
        for k in 0..self.t.len() {
            let dot = dx * self.ox[k] + dy * self.oy[k] + dz * self.oz[k];
            if dot.simd_gt(self.t[k]).any() {
                return true;
            }
        }
        false
    }
}

/// The `[zorilla2020]` table of a scene file: every key optional, defaults of
/// [`Zorilla2020Params`]. `classifier` is the path of a coefficient file (relative to
/// the working directory) replacing the shipped one.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Zorilla2020Section {
    /// Coefficient file; default the shipped `data/zorilla2020_classifier.json`.
    pub classifier: Option<std::path::PathBuf>,
    /// See [`Zorilla2020Params::samples`].
    pub samples: Option<u32>,
    /// See [`Zorilla2020Params::sample_radius`].
    pub sample_radius: Option<Real>,
    /// See [`Zorilla2020Params::cover_radius`].
    pub cover_radius: Option<Real>,
    /// See [`Zorilla2020Params::normal_smoothing`].
    pub normal_smoothing: Option<u32>,
    /// See [`Zorilla2020Params::curvature_smoothing`].
    pub curvature_smoothing: Option<u32>,
    /// See [`Zorilla2020Params::flat_fraction`].
    pub flat_fraction: Option<Real>,
    /// See [`Zorilla2020Params::curvature_gain`].
    pub curvature_gain: Option<Real>,
    /// See [`Zorilla2020Params::force_scale`].
    pub force_scale: Option<Real>,
    /// See [`Zorilla2020Params::exposure_cap`].
    pub exposure_cap: Option<Real>,
    /// See [`Zorilla2020Params::coverage`]: `"balls"` or `"color_field"`.
    pub coverage: Option<Coverage>,
    /// See [`Zorilla2020Params::color_level`].
    pub color_level: Option<Real>,
    /// See [`Zorilla2020Params::delta_gain`].
    pub delta_gain: Option<Real>,
    /// See [`Zorilla2020Params::seed`].
    pub seed: Option<u32>,
    /// See [`Zorilla2020Params::refresh_steps`].
    pub refresh_steps: Option<u32>,
}

impl Zorilla2020Section {
    /// The parameters, or the key and the reason a value is invalid.
    pub fn params(&self) -> Result<Zorilla2020Params, (&'static str, String)> {
        let d = Zorilla2020Params::default();
        let classifier = match &self.classifier {
            Some(path) => {
                LinearClassifier::from_json_file(path).map_err(|e| ("zorilla2020.classifier", e))?
            }
            None => d.classifier,
        };
        let p = Zorilla2020Params {
            classifier,
            samples: self.samples.unwrap_or(d.samples),
            sample_radius: self.sample_radius.unwrap_or(d.sample_radius),
            cover_radius: self.cover_radius.unwrap_or(d.cover_radius),
            normal_smoothing: self.normal_smoothing.unwrap_or(d.normal_smoothing),
            curvature_smoothing: self.curvature_smoothing.unwrap_or(d.curvature_smoothing),
            flat_fraction: self.flat_fraction.unwrap_or(d.flat_fraction),
            curvature_gain: self.curvature_gain.unwrap_or(d.curvature_gain),
            force_scale: self.force_scale.unwrap_or(d.force_scale),
            exposure_cap: self.exposure_cap.unwrap_or(d.exposure_cap),
            coverage: self.coverage.unwrap_or(d.coverage),
            color_level: self.color_level.unwrap_or(d.color_level),
            delta_gain: self.delta_gain.unwrap_or(d.delta_gain),
            seed: self.seed.unwrap_or(d.seed),
            refresh_steps: self.refresh_steps.unwrap_or(d.refresh_steps),
        };
        if !(1..=64).contains(&p.refresh_steps) {
            return Err((
                "zorilla2020.refresh_steps",
                format!("{} is not valid: must lie in 1..=64", p.refresh_steps),
            ));
        }
        if !(1..=1024).contains(&p.samples) {
            return Err((
                "zorilla2020.samples",
                format!("{} is not valid: must lie in 1..=1024", p.samples),
            ));
        }
        let positive = [
            ("zorilla2020.sample_radius", p.sample_radius),
            ("zorilla2020.cover_radius", p.cover_radius),
            ("zorilla2020.flat_fraction", p.flat_fraction),
            ("zorilla2020.curvature_gain", p.curvature_gain),
            ("zorilla2020.exposure_cap", p.exposure_cap),
            ("zorilla2020.color_level", p.color_level),
            ("zorilla2020.delta_gain", p.delta_gain),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((key, format!("{v} is not valid: must be positive")));
            }
        }
        if p.coverage == Coverage::ColorField && p.sample_radius > 2.0 {
            return Err((
                "zorilla2020.sample_radius",
                format!("{} is not valid: at most 2", p.sample_radius),
            ));
        }
        if p.coverage == Coverage::Balls && p.sample_radius + p.cover_radius > 2.0 + 1e-6 {
            return Err((
                "zorilla2020.sample_radius",
                format!(
                    "sample_radius + cover_radius = {} exceeds 2: the coverage looks at most two support radii far",
                    p.sample_radius + p.cover_radius
                ),
            ));
        }
        if !(p.force_scale.is_finite() && p.force_scale >= 0.0) {
            return Err((
                "zorilla2020.force_scale",
                format!("{} is not valid: must be zero or positive", p.force_scale),
            ));
        }
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_section_gives_the_defaults_and_bad_values_name_their_key() {
        let s: Zorilla2020Section = toml::from_str("").unwrap();
        assert_eq!(s.params().unwrap(), Zorilla2020Params::default());
        let s: Zorilla2020Section = toml::from_str("samples = 128\nseed = 3").unwrap();
        let p = s.params().unwrap();
        assert_eq!((p.samples, p.seed), (128, 3));
        let s: Zorilla2020Section = toml::from_str("sample_radius = 2.5").unwrap();
        assert_eq!(s.params().unwrap_err().0, "zorilla2020.sample_radius");
        let s: Zorilla2020Section = toml::from_str("classifier = \"/nonexistent.json\"").unwrap();
        assert_eq!(s.params().unwrap_err().0, "zorilla2020.classifier");
        assert!(toml::from_str::<Zorilla2020Section>("sampels = 3").is_err());
    }

    /// The height-ordered lanes leave out only groups that add nothing: every sample's
    /// answer equals the colour field summed over all neighbours, away from the level by
    /// more than the rounding.
    #[test]
    fn the_coverage_lanes_answer_as_the_full_sum_does() {
        let (h, radius) = (0.02, 1.25 * 0.02);
        let reach = radius + h;
        let mut next = crate::test_support::lcg(11);
        // A half-filled ball of neighbours below a tilted surface, with uneven weights.
        let normal = Vec3A::new(0.3, -0.4, 0.866).normalize();
        let mut neighbours = Vec::new();
        while neighbours.len() < 300 {
            let o = (Vec3A::new(next(), next(), next()) * 2.0 - Vec3A::ONE) * reach;
            if o.length() < reach && o.dot(normal) < 0.2 * h {
                neighbours.push((o, 0.5 + next()));
            }
        }
        let field = |p: Vec3A| -> f64 {
            neighbours
                .iter()
                .map(|&(o, w)| {
                    let q = (h * h - (p - o).length_squared()).max(0.0) as f64;
                    w as f64 * q * q * q
                })
                .sum()
        };
        let table = halton_table();
        let dirs = &table[..2000];
        let mut values: Vec<f64> = dirs.iter().map(|&d| field(radius * d)).collect();
        let level = {
            let mut v = values.clone();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let mut lanes = ColorLanes::default();
        lanes.begin(radius, h, level as Real, normal);
        for &(o, w) in &neighbours {
            lanes.push(o, w);
        }
        lanes.finish();
        let (mut checked, mut covered) = (0, 0);
        for (&d, c) in dirs.iter().zip(values.drain(..)) {
            if (c - level).abs() < 1e-4 * level {
                continue;
            }
            assert_eq!(
                lanes.covers(d),
                c > level,
                "sample {d}: field {c}, level {level}"
            );
            checked += 1;
            covered += usize::from(c > level);
        }
        assert!(checked > 1900 && covered > 500 && checked - covered > 500);
    }

    #[test]
    fn the_ghost_bit_is_the_engines() {
        assert_eq!(GHOST_BIT, crate::simulation::GHOST_ID_FLAG);
        assert_eq!(key(7 | GHOST_BIT), 7);
    }

    #[test]
    fn sample_blocks_depend_on_seed_step_and_position_only() {
        let x = Vec3A::new(0.1, -0.2, 0.3);
        let a = sample_start(0, 5, x, 64);
        assert_eq!(a, sample_start(0, 5, x, 64));
        assert_ne!(a, sample_start(1, 5, x, 64));
        assert_ne!(a, sample_start(0, 6, x, 64));
        assert!(a + 64 <= TABLE);
    }
}
