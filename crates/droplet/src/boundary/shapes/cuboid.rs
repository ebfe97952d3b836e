//! Boxes: lattice samples of a box's faces (and of the simulation cube's walls) and the
//! box's exact signed distance.

use super::intervals_at_most;
use crate::Real;
use glam::Vec3A;

/// Samples of the faces of the box `center ± half_extents`: a regular lattice on each face
/// with the largest spacing <= `spacing` that divides the edge (a flat box, a half extent
/// of 0, is sampled as a rectangle); see [`super::Solid::sample_surface`].
pub(super) fn sample_box(center: Vec3A, half_extents: Vec3A, spacing: Real) -> Vec<Vec3A> {
    let h = half_extents.abs();
    let n = [0, 1, 2].map(|axis| {
        if h[axis] == 0.0 {
            0
        } else {
            intervals_at_most(2.0 * h[axis], spacing)
        }
    });
    lattice_box_surface(center - h, center + h, n)
}

/// Points on the six faces of the cube `[-half_size, half_size]^3`, on a regular lattice
/// with `round(2 half_size / spacing)` intervals per edge (at least 1), each point once
/// (edges and corners not duplicated).
///
/// `half_size` and `spacing` are in metres. With `n` intervals there are
/// `(n + 1)³ - (n - 1)³` points.
///
/// # Panics
///
/// If `spacing` is not positive and finite.
pub fn sample_cube_walls(half_size: Real, spacing: Real) -> Vec<Vec3A> {
    assert!(
        spacing.is_finite() && spacing > 0.0,
        "sample spacing must be positive and finite, got {spacing}"
    );
    let n = (f64::from(2.0 * half_size) / f64::from(spacing))
        .round()
        .max(1.0) as usize;
    lattice_box_surface(Vec3A::splat(-half_size), Vec3A::splat(half_size), [n; 3])
}

/// The lattice points on the surface of the box `[min, max]` with `n[axis]` intervals along
/// each axis (0: the box is flat along that axis), each point once, ordered by z, y, x.
fn lattice_box_surface(min: Vec3A, max: Vec3A, n: [usize; 3]) -> Vec<Vec3A> {
    let coordinate = |axis: usize, i: usize| -> Real {
        if i == 0 {
            min[axis]
        } else if i == n[axis] {
            max[axis]
        } else {
            let t = i as f64 / n[axis] as f64;
            (f64::from(min[axis]) + t * (f64::from(max[axis]) - f64::from(min[axis]))) as Real
        }
    };
    let [nx, ny, nz] = n;
    let mut out = Vec::new();
    for k in 0..=nz {
        for j in 0..=ny {
            let on_side = j == 0 || j == ny || k == 0 || k == nz;
            let (y, z) = (coordinate(1, j), coordinate(2, k));
            if on_side {
                out.extend((0..=nx).map(|i| Vec3A::new(coordinate(0, i), y, z)));
            } else {
                out.push(Vec3A::new(min.x, y, z));
                if nx > 0 {
                    out.push(Vec3A::new(max.x, y, z));
                }
            }
        }
    }
    out
}

/// Exact signed distance and outward normal of the box `center ± h` (`h >= 0`).
pub(super) fn box_signed_distance(center: Vec3A, h: Vec3A, x: Vec3A) -> (Real, Vec3A) {
    let p = x - center;
    let q = p.abs() - h;
    let outside = q.max(Vec3A::ZERO);
    let distance = outside.length();
    if distance > 0.0 {
        return (distance, p.signum() * outside / distance);
    }
    // Inside or on the surface: the nearest face is the one with the largest q.
    let depth = q.max_element();
    let axis = (0..3).find(|&i| q[i] == depth).unwrap_or(0);
    let mut normal = Vec3A::ZERO;
    normal[axis] = p[axis].signum();
    (depth, normal)
}

#[cfg(test)]
mod tests {
    use super::super::Solid;
    use super::super::testing::*;
    use super::*;

    #[test]
    fn box_lattice_spacing_is_at_most_the_requested_one() {
        // 2 * 0.35 / 0.1 = 7 intervals along x, 2 * 0.26 / 0.1 = 5.2 -> 6 along y, 1 along z.
        let solid = Solid::Box {
            center: Vec3A::ZERO,
            half_extents: Vec3A::new(0.35, 0.26, 0.04),
        };
        let samples = solid.sample_surface(0.1);
        let n = [7usize, 6, 1];
        let expected = (n[0] + 1) * (n[1] + 1) * (n[2] + 1) - (n[0] - 1) * (n[1] - 1) * (n[2] - 1);
        assert_eq!(samples.len(), expected);
        assert_no_exact_duplicates(&samples, "box");
    }

    #[test]
    fn cube_walls_are_a_duplicate_free_lattice_with_the_expected_count() {
        let mut rng = Rng(2);
        for (half_size, spacing) in [(0.5, 0.1), (0.5, 0.14), (1.0, 0.07), (0.01, 0.1)] {
            let n = ((2.0 * half_size / spacing) as f64).round().max(1.0) as usize;
            let walls = sample_cube_walls(half_size, spacing);
            let what = format!("cube walls {half_size}/{spacing}");
            assert_eq!(walls.len(), (n + 1).pow(3) - (n - 1).pow(3), "{what}");
            assert_no_exact_duplicates(&walls, &what);
            for p in &walls {
                assert!(
                    (p.abs().max_element() - half_size).abs() < 1e-6,
                    "{what}: {p}"
                );
            }
            let step = 2.0 * half_size / n as Real;
            let surface = random_on_box(&mut rng, Vec3A::ZERO, Vec3A::splat(half_size), 3000);
            let gap = max_gap(&walls, &surface);
            // The lattice step is round(2 h / s) -> within a factor 1.5 of s; the farthest a
            // face point can be from a lattice point is step / sqrt 2.
            assert!(gap <= step / Real::sqrt(2.0) + 1e-6, "{what}: gap {gap}");
            if step >= spacing {
                assert!(gap <= 1.0 * step, "{what}");
            }
            let closest = min_pair_distance(&walls);
            assert!(
                (closest - step).abs() < 1e-5,
                "{what}: closest {closest}, step {step}"
            );
            if 2.0 * half_size >= spacing {
                assert!(closest >= 0.5 * spacing, "{what}: closest {closest}");
            }
        }
    }
}
