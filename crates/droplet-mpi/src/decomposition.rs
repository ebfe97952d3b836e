//! The decomposition a run uses: [`Slabs`] or [`Rcb`], and the `auto` choice between them.
//! Pure functions of plain data (no MPI), shared by every rank.

use crate::rcb::Rcb;
use crate::slabs::{Slabs, longest_axis};
use droplet::Real;
use glam::Vec3A;
use std::fmt;
use std::str::FromStr;

/// Which decomposition to use (`droplet run --decomposition`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DecompositionKind {
    /// Slabs along the fluid's longest axis ([`Slabs`]).
    Slabs,
    /// Recursive coordinate bisection ([`Rcb`]).
    Rcb,
    /// Slabs when every slab would be at least [`AUTO_SLAB_HALOS`] halos thick along the
    /// fluid's longest axis, RCB otherwise ([`DecompositionKind::resolve`]).
    #[default]
    Auto,
}

/// `auto` chooses slabs when the fluid's extent along its longest axis divided by the
/// ranks is at least this many halo widths.
pub const AUTO_SLAB_HALOS: Real = 4.0;

impl DecompositionKind {
    /// The name on the command line and in summary.json.
    pub fn name(self) -> &'static str {
        match self {
            Self::Slabs => "slabs",
            Self::Rcb => "rcb",
            Self::Auto => "auto",
        }
    }

    /// Slabs or RCB for `points` over `ranks` ranks with a halo of `halo` (m): `auto`
    /// becomes slabs when `extent / ranks >= AUTO_SLAB_HALOS * halo` (the extent of the
    /// points' bounding box along its longest axis), or one rank; RCB otherwise.
    pub fn resolve(self, points: &[Vec3A], ranks: usize, halo: Real) -> Self {
        match self {
            Self::Auto => {
                let (mut lo, mut hi) =
                    (Vec3A::splat(Real::INFINITY), Vec3A::splat(-Real::INFINITY));
                for &x in points {
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
                let extent = if points.is_empty() {
                    0.0
                } else {
                    (hi - lo)[longest_axis(lo, hi)]
                };
                if ranks <= 1 || extent / ranks as Real >= AUTO_SLAB_HALOS * halo {
                    Self::Slabs
                } else {
                    Self::Rcb
                }
            }
            kind => kind,
        }
    }
}

impl fmt::Display for DecompositionKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for DecompositionKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "slabs" => Ok(Self::Slabs),
            "rcb" => Ok(Self::Rcb),
            "auto" => Ok(Self::Auto),
            _ => Err(format!(
                "unknown decomposition {s:?}: expected slabs, rcb or auto"
            )),
        }
    }
}

/// The regions of the ranks: who owns a position, who needs it as a ghost.
#[derive(Clone, Debug, PartialEq)]
pub enum Decomposition {
    /// Slabs along one axis.
    Slabs(Slabs),
    /// Recursive coordinate bisection.
    Rcb(Rcb),
}

impl Decomposition {
    /// The decomposition of `kind` (slabs or RCB; `auto` is resolved first with `halo`) of
    /// `points` over `ranks` ranks at the particle-count quantiles: slabs along the points'
    /// longest axis, or the bisection tree.
    pub fn at_quantiles(
        kind: DecompositionKind,
        points: &[Vec3A],
        ranks: usize,
        halo: Real,
    ) -> Self {
        match kind.resolve(points, ranks, halo) {
            DecompositionKind::Rcb => Self::Rcb(Rcb::at_quantiles(points, ranks)),
            _ => {
                let (mut lo, mut hi) =
                    (Vec3A::splat(Real::INFINITY), Vec3A::splat(-Real::INFINITY));
                for &x in points {
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
                let axis = longest_axis(lo, hi);
                let coordinates = points.iter().map(|x| x[axis]).collect();
                Self::Slabs(Slabs::at_quantiles(axis, coordinates, ranks))
            }
        }
    }

    /// Slabs or RCB.
    pub fn kind(&self) -> DecompositionKind {
        match self {
            Self::Slabs(_) => DecompositionKind::Slabs,
            Self::Rcb(_) => DecompositionKind::Rcb,
        }
    }

    /// Number of ranks.
    pub fn ranks(&self) -> usize {
        match self {
            Self::Slabs(s) => s.ranks(),
            Self::Rcb(t) => t.ranks(),
        }
    }

    /// The rank that owns position `x`.
    pub fn owner(&self, x: Vec3A) -> usize {
        match self {
            Self::Slabs(s) => s.owner(x),
            Self::Rcb(t) => t.owner(x),
        }
    }

    /// Calls `f(r)` for every rank `r` other than `owner` that needs position `x` as a ghost
    /// with a halo of `halo` (m), in increasing order ([`Slabs::for_ghost_ranks`],
    /// [`Rcb::for_ghost_ranks`]).
    pub fn for_ghost_ranks(&self, x: Vec3A, owner: usize, halo: Real, f: impl FnMut(usize)) {
        match self {
            Self::Slabs(s) => s.for_ghost_ranks(x, owner, halo, f),
            Self::Rcb(t) => t.for_ghost_ranks(x, owner, halo, f),
        }
    }

    /// The slabs' axis (0, 1, 2 for x, y, z), if slabs.
    pub fn axis(&self) -> Option<usize> {
        match self {
            Self::Slabs(s) => Some(s.axis),
            Self::Rcb(_) => None,
        }
    }

    /// RCB's boxes, rank by rank, clipped to the bounding box of the points it was built
    /// from ([`Rcb::clipped_extent`]), if RCB.
    pub fn boxes(&self) -> Option<Vec<(Vec3A, Vec3A)>> {
        match self {
            Self::Slabs(_) => None,
            Self::Rcb(t) => Some((0..t.ranks()).map(|r| t.clipped_extent(r)).collect()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn column(nx: usize, ny: usize, nz: usize, spacing: Real) -> Vec<Vec3A> {
        let mut points = Vec::new();
        for i in 0..nx {
            for j in 0..ny {
                for k in 0..nz {
                    points.push(Vec3A::new(i as Real, j as Real, k as Real) * spacing);
                }
            }
        }
        points
    }

    /// `auto` keeps slabs while they are at least four halos thick.
    #[test]
    fn auto_chooses_by_slab_thickness() {
        // 1.9 m along y.
        let points = column(5, 20, 5, 0.1);
        let auto = DecompositionKind::Auto;
        assert_eq!(auto.resolve(&points, 1, 10.0), DecompositionKind::Slabs);
        // 1.9 / 4 = 0.475 >= 4 x 0.1; 1.9 / 5 = 0.38 < 0.4.
        assert_eq!(auto.resolve(&points, 4, 0.1), DecompositionKind::Slabs);
        assert_eq!(auto.resolve(&points, 5, 0.1), DecompositionKind::Rcb);
        let rcb = DecompositionKind::Rcb;
        assert_eq!(rcb.resolve(&points, 1, 10.0), rcb);
        let d = Decomposition::at_quantiles(auto, &points, 4, 0.1);
        assert_eq!(d.kind(), DecompositionKind::Slabs);
        assert_eq!(d.axis(), Some(1));
        assert!(d.boxes().is_none());
        let d = Decomposition::at_quantiles(auto, &points, 5, 0.1);
        assert_eq!(d.kind(), DecompositionKind::Rcb);
        assert_eq!(d.axis(), None);
        let boxes = d.boxes().unwrap();
        assert_eq!(boxes.len(), 5);
        assert!(
            boxes
                .iter()
                .all(|(lo, hi)| lo.is_finite() && hi.is_finite())
        );
    }

    #[test]
    fn names_round_trip() {
        for kind in [
            DecompositionKind::Slabs,
            DecompositionKind::Rcb,
            DecompositionKind::Auto,
        ] {
            assert_eq!(kind.name().parse::<DecompositionKind>(), Ok(kind));
        }
        assert!("cubes".parse::<DecompositionKind>().is_err());
    }
}
