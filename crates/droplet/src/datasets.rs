//! Dataset rows for the zorilla2020 surface classifier (`tools/classifier`): the
//! features and ground-truth labels of every particle of a simulation's state. Above the
//! engine (it builds a [`Simulation`]); the labelling itself is
//! [`crate::surface::ground_truth`].

use crate::simulation::Simulation;
use crate::surface::classifier::features;
use crate::surface::ground_truth::{GroundTruthParams, Row, uncovered_fractions};

/// Features and ground-truth labels of every particle of `sim`'s current state, in id
/// order. The state is re-sorted into a fresh simulation first, so that the neighbour
/// lists belong to the current positions.
pub fn dataset_rows(sim: &Simulation, params: &GroundTruthParams) -> Vec<Row> {
    let fresh = Simulation::new(
        sim.params,
        sim.container,
        sim.gravity_mode(),
        sim.positions().to_vec(),
        sim.velocities().to_vec(),
    )
    .expect("one position per velocity");
    let h = fresh.params.support_radius;
    let x = fresh.positions();
    let lists = fresh.neighbour_lists();
    let uncovered = uncovered_fractions(x, lists, h, params);
    let mut rows: Vec<Row> = (0..x.len())
        .map(|i| {
            let nb = lists.others(i).map(|j| x[j]);
            Row {
                id: fresh.ids()[i],
                features: features(x[i], nb, h),
                uncovered: uncovered[i],
                surface: uncovered[i] > params.threshold,
            }
        })
        .collect();
    rows.sort_by_key(|r| r.id);
    rows
}
