//! `droplet run` under mpirun (feature `mpi`): this process is one rank of a run whose
//! scene is split into slabs or RCB boxes ([`droplet_mpi::MpiBackend`]); rank 0 writes the
//! frames and summary.json, with the per-rank figures of [`MpiSummary`]. docs/mpi.md.

use serde::Serialize;

/// The communication and balance figures of a decomposed run in summary.json: per rank,
/// rank by rank, averaged over the steps where it says "per step".
#[derive(Serialize, Debug, Clone, Default)]
pub struct MpiSummary {
    /// "slabs" or "rcb" (`--decomposition`; `auto` says which it chose).
    pub decomposition: &'static str,
    /// Axis of the slabs at the end (0, 1, 2 for x, y, z); null for RCB.
    pub axis: Option<usize>,
    /// RCB's boxes at the end, rank by rank, as `[lo, hi]` corners (m), clipped to the
    /// bounding box of the particles the cuts were last computed from; absent for slabs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub boxes: Option<Vec<[[f32; 3]; 2]>>,
    /// Halo width (m): ghosts come from this far beyond a rank's slab or box.
    pub halo_width: f32,
    /// The load-balance tolerance (fraction of the mean owned count).
    pub balance_tolerance: f64,
    /// Times the cuts moved.
    pub rebalances: u64,
    /// Wall time of those rebalances, the slowest rank's (s).
    pub rebalance_seconds: f64,
    /// Ghosts each rank received in the last step.
    pub ghosts_per_rank: Vec<usize>,
    /// Bytes of ghosts each rank sent per step, at its start.
    pub ghost_bytes_per_step: Vec<f64>,
    /// Bytes of ghost values each rank sent per step within it (DFSPH's pressures in every
    /// solver iteration and its predicted velocities; 0 for the state-equation solvers).
    pub solver_exchange_bytes_per_step: Vec<f64>,
    /// Exchanges within a step, per step (DFSPH: one per solver iteration, plus one per
    /// solve and the predicted velocities).
    pub solver_exchanges_per_step: f64,
    /// Bytes of migrating particles each rank sent per step (rebalances included).
    pub migration_bytes_per_step: Vec<f64>,
    /// Wall time of each rank's local step (owned + ghosts) per step (s).
    pub compute_seconds_per_step: Vec<f64>,
    /// Wall time of each rank's ghost and migration exchanges per step (s).
    pub exchange_seconds_per_step: Vec<f64>,
    /// Wall time each rank waited in the step's global reductions per step (s): the load
    /// imbalance plus the reductions' latency.
    pub wait_seconds_per_step: Vec<f64>,
}

/// This process's place in a decomposed run.
pub struct Rank {
    /// This rank.
    pub rank: usize,
    /// The number of ranks.
    pub ranks: usize,
    #[cfg(feature = "mpi")]
    backend: std::cell::RefCell<Option<Built>>,
    #[cfg(not(feature = "mpi"))]
    never: std::convert::Infallible,
}

#[cfg(feature = "mpi")]
struct Built {
    stats: std::sync::Arc<std::sync::Mutex<droplet_mpi::MpiStats>>,
    decomposition: std::sync::Arc<std::sync::Mutex<droplet_mpi::Decomposition>>,
    halo_width: f32,
    balance_tolerance: f64,
}

#[cfg(not(feature = "mpi"))]
impl Rank {
    pub fn build(
        &self,
        _setup: droplet::Setup,
        _args: &crate::run::RunArgs,
    ) -> anyhow::Result<Box<dyn droplet::Backend>> {
        match self.never {}
    }

    pub fn finish(&self) -> (usize, Vec<usize>, Option<MpiSummary>) {
        match self.never {}
    }
}

#[cfg(feature = "mpi")]
impl Rank {
    /// This rank's backend: its share of `setup` on the CPU engine.
    pub fn build(
        &self,
        setup: droplet::Setup,
        args: &crate::run::RunArgs,
    ) -> anyhow::Result<Box<dyn droplet::Backend>> {
        let options = droplet_mpi::MpiOptions {
            balance_tolerance: args.balance_tolerance,
            halo_scale: args.halo_scale,
            solver_exchanges: !args.skip_solver_exchanges,
            decomposition: args.decomposition,
        };
        let backend = droplet_mpi::MpiBackend::new(
            setup,
            droplet::Threads::from_count(args.threads),
            options,
        )?;
        *self.backend.borrow_mut() = Some(Built {
            stats: backend.stats(),
            decomposition: backend.shared_decomposition(),
            halo_width: backend.halo(),
            balance_tolerance: args.balance_tolerance,
        });
        Ok(Box::new(backend))
    }

    /// The ranks, the owned particles per rank and the figures of [`MpiSummary`]
    /// (collective).
    pub fn finish(&self) -> (usize, Vec<usize>, Option<MpiSummary>) {
        let built = self.backend.borrow();
        let built = built.as_ref().expect("finish() after build()");
        let local = *built.stats.lock().unwrap_or_else(|e| e.into_inner());
        let all = droplet_mpi::all_stats(&local);
        let per_step = |f: fn(&droplet_mpi::MpiStats) -> f64| -> Vec<f64> {
            all.iter().map(|s| f(s) / s.steps.max(1) as f64).collect()
        };
        let decomposition = built
            .decomposition
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let summary = MpiSummary {
            decomposition: decomposition.kind().name(),
            axis: decomposition.axis(),
            boxes: decomposition.boxes().map(|boxes| {
                (boxes.iter())
                    .map(|(lo, hi)| [lo.to_array(), hi.to_array()])
                    .collect()
            }),
            halo_width: built.halo_width,
            balance_tolerance: built.balance_tolerance,
            rebalances: all.first().map_or(0, |s| s.rebalances),
            rebalance_seconds: all.iter().map(|s| s.rebalance_seconds).fold(0.0, f64::max),
            ghosts_per_rank: all.iter().map(|s| s.ghosts).collect(),
            ghost_bytes_per_step: per_step(|s| s.ghost_bytes_sent as f64),
            solver_exchange_bytes_per_step: per_step(|s| s.solver_exchange_bytes_sent as f64),
            solver_exchanges_per_step: all
                .first()
                .map_or(0.0, |s| s.solver_exchanges as f64 / s.steps.max(1) as f64),
            migration_bytes_per_step: per_step(|s| s.migration_bytes_sent as f64),
            compute_seconds_per_step: per_step(|s| s.compute_seconds),
            exchange_seconds_per_step: per_step(|s| s.exchange_seconds),
            wait_seconds_per_step: per_step(|s| s.wait_seconds),
        };
        (
            self.ranks,
            all.iter().map(|s| s.owned).collect(),
            Some(summary),
        )
    }
}

/// Runs `droplet run` as one rank: starts MPI, runs the scene with `run_scene`, and on an
/// error prints it and aborts every rank (the others may be waiting in a collective call).
#[cfg(feature = "mpi")]
pub fn run(
    scene: &droplet::Scene,
    args: &crate::run::RunArgs,
    run_scene: fn(&droplet::Scene, &crate::run::RunArgs, Option<&Rank>) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    use droplet_mpi::mpi::traits::Communicator;
    if args.backend != droplet::BackendKind::Cpu {
        anyhow::bail!(
            "under mpirun the scene is decomposed on the cpu backend: --backend {} is not \
             supported there",
            args.backend.name()
        );
    }
    // The engine's thread pool makes the MPI calls of a step (DFSPH's exchanges within its
    // solves), one at a time: MPI_THREAD_SERIALIZED.
    use droplet_mpi::mpi::Threading;
    let Some((universe, threading)) =
        droplet_mpi::mpi::initialize_with_threading(Threading::Serialized)
    else {
        anyhow::bail!("MPI could not be initialised (was it initialised already?)");
    };
    if threading < Threading::Serialized {
        anyhow::bail!(
            "this MPI library provides thread support {threading:?}; the decomposed step \
             needs Serialized (MPI calls from the engine's worker thread, one at a time)"
        );
    }
    let world = universe.world();
    let rank = Rank {
        rank: world.rank() as usize,
        ranks: world.size() as usize,
        backend: Default::default(),
    };
    if let Err(e) = run_scene(scene, args, Some(&rank)) {
        eprintln!("error (rank {} of {}): {e:#}", rank.rank, rank.ranks);
        world.abort(1);
    }
    Ok(())
}
