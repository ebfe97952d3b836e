//! [`MpiBackend`]: the decomposition over MPI (see the crate docs).

use droplet::backend::{
    Backend, BuildError, Capabilities, Control, CpuBackend, Diagnostics, Threads,
};
use droplet::boundary::WallModel;
use droplet::container::CubeBox;
use droplet::coupling::Coupling;
use droplet::params::{GravityMode, Params};
use droplet::report::{BlowUp, Frame, StageTimings, StepReport};
use droplet::setup::Setup;
use droplet::simulation::GHOST_ID_FLAG;
use droplet::solver::PressureSolver;
use droplet::surface::SurfaceTensionMethod;
use droplet::{Real, Simulation};
use glam::Vec3A;
use mpi::datatype::{Partition, PartitionMut};
use mpi::request::WaitGuard;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::{Count, collective::SystemOperation};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use crate::decomposition::{Decomposition, DecompositionKind};
use crate::rcb::Rcb;
use crate::slabs::{self, Slabs};

/// The backend's name.
pub const NAME: &str = "mpi";

/// Default load-balance tolerance: re-cut when the largest owned count exceeds the mean
/// by more than 10 %.
pub const DEFAULT_BALANCE_TOLERANCE: f64 = 0.10;

/// What the decomposition supports: the state-equation solvers (one neighbour exchange per
/// step is enough for them), DFSPH (the ghosts' pressures refreshed in every iteration of
/// its solves and their predicted velocities before the density solve, through
/// `MpiCoupling`), the fused colour field and akinci2013 (one more support radius of halo
/// for its normals), plane walls, no obstacles. The conserving methods need a global sum
/// per body, zorilla2020 a classification and Monte Carlo samples around each particle,
/// and boundary particles the rank's share of the walls: not done yet, refused by name.
pub fn capabilities() -> Capabilities {
    use SurfaceTensionMethod as S;
    Capabilities::new(
        vec![
            PressureSolver::Muller2003,
            PressureSolver::Wcsph,
            PressureSolver::Dfsph,
        ],
        vec![S::Akinci2013, S::ColorField],
        vec![WallModel::Planes],
        false,
    )
}

/// Halo width (m): the chained neighbour passes of a step times the support radius $h$.
/// The force on an owned particle reads its neighbours' densities (within $h$), whose
/// density sums read their neighbours (another $h$): $2h$. akinci2013's curvature term
/// reads the neighbours' colour-field normals, each a sum over *its* neighbours' densities:
/// $3h$. A 1 % margin covers the f32 rounding of the coordinates along the axis. DFSPH
/// needs no more: its solves chain neighbour passes once per iteration, but the coupling
/// refreshes the ghosts' pressures before every pass that reads them, and their predicted
/// velocities before the density solve; what remains is what its force pass reads (the
/// neighbours' velocities after the divergence solve, right for every ghost within $h$ of
/// the slab when the halo is $2h$, and their densities and normals, as above).
pub fn halo_width(params: &Params) -> Real {
    let passes = if params.surface_tension > 0.0
        && params.surface_tension_method == SurfaceTensionMethod::Akinci2013
    {
        3.0
    } else {
        2.0
    };
    1.01 * passes * params.support_radius
}

/// How a decomposed run is set up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpiOptions {
    /// Re-cut when the largest owned count exceeds the mean by more than this fraction.
    /// Default [`DEFAULT_BALANCE_TOLERANCE`].
    pub balance_tolerance: f64,
    /// The halo as a multiple of [`halo_width`]. Default 1; below 1 owned particles near a
    /// cut miss neighbours and the results are wrong: only for the tests that show that
    /// their tolerances catch a missing ghost layer.
    pub halo_scale: Real,
    /// Whether the ghosts' values are refreshed within the step (DFSPH's pressures in each
    /// iteration, its predicted velocities). Default true; false leaves the ghosts with
    /// stale values and the results wrong: only for the test that shows its tolerances
    /// catch that.
    pub solver_exchanges: bool,
    /// Slabs, RCB, or `auto` (chosen at the start from the fluid's extent; the choice is
    /// kept when the cuts move). Default `auto`.
    pub decomposition: DecompositionKind,
}

impl Default for MpiOptions {
    fn default() -> Self {
        Self {
            balance_tolerance: DEFAULT_BALANCE_TOLERANCE,
            halo_scale: 1.0,
            solver_exchanges: true,
            decomposition: DecompositionKind::Auto,
        }
    }
}

/// Communication and balance figures of one rank, accumulated over the steps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MpiStats {
    /// Steps taken.
    pub steps: u64,
    /// Particles this rank owns now.
    pub owned: usize,
    /// Ghosts received in the last step.
    pub ghosts: usize,
    /// Bytes of ghosts this rank sent at the start of the steps (all steps).
    pub ghost_bytes_sent: u64,
    /// Bytes of ghost values this rank sent within the steps (DFSPH's pressures in each
    /// solver iteration and its predicted velocities; all steps).
    pub solver_exchange_bytes_sent: u64,
    /// Exchanges within the steps (all steps).
    pub solver_exchanges: u64,
    /// Bytes of migrating particles this rank sent (all steps, rebalances included).
    pub migration_bytes_sent: u64,
    /// Wall time in the ghost and migration exchanges (s).
    pub exchange_seconds: f64,
    /// Wall time waiting in the step's global reductions after the local step (s): the
    /// load imbalance plus the reductions' latency.
    pub wait_seconds: f64,
    /// Wall time of the local step (owned + ghosts) on the CPU engine (s).
    pub compute_seconds: f64,
    /// Times the cuts were moved after the counts drifted apart.
    pub rebalances: u64,
    /// Wall time of those rebalances (quantiles and the migration to the new cuts; s).
    pub rebalance_seconds: f64,
}

/// Values per particle a solver may carry between steps (DFSPH's two warm-start pressures;
/// [`Simulation::carried_width`]).
const CARRIED: usize = droplet::simulation::MAX_CARRIED_WIDTH;

/// An owned particle between steps.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Owned {
    id: u32,
    x: Vec3A,
    v: Vec3A,
    density: Real,
    pressure: Real,
    surface_flag: u8,
    /// What the pressure solver carries to the next step (zeros for the state equations).
    carried: [Real; CARRIED],
}

/// f32 words per migrating (or gathered) particle: id bits, x, v, density, pressure, flag,
/// carried state.
const OWNED_WORDS: usize = 10 + CARRIED;
/// f32 words per ghost: id bits, x, v.
const GHOST_WORDS: usize = 7;

impl Owned {
    fn push_to(&self, out: &mut Vec<f32>) {
        out.push(f32::from_bits(self.id));
        out.extend_from_slice(&self.x.to_array());
        out.extend_from_slice(&self.v.to_array());
        out.extend_from_slice(&[self.density, self.pressure, self.surface_flag as f32]);
        out.extend_from_slice(&self.carried);
    }

    fn read(w: &[f32]) -> Self {
        Self {
            id: w[0].to_bits(),
            x: Vec3A::new(w[1], w[2], w[3]),
            v: Vec3A::new(w[4], w[5], w[6]),
            density: w[7],
            pressure: w[8],
            surface_flag: w[9] as u8,
            carried: std::array::from_fn(|k| w[10 + k]),
        }
    }
}

/// Who sends which ghosts to whom in the current step (recorded by the ghost exchange).
#[derive(Clone, Debug, Default)]
struct GhostPlan {
    /// Per rank, the ids of the owned particles sent to it as ghosts, in the order sent.
    sent: Vec<Vec<u32>>,
    /// The ghosts received (ids with [`GHOST_ID_FLAG`]), in arrival order: rank by rank,
    /// each rank's in the order it sent them.
    received: Vec<u32>,
    /// How many of `received` came from each rank.
    received_from: Vec<usize>,
}

/// The [`Coupling`] of a decomposed step: the exchanges within the engine's step (DFSPH's
/// pressures and predicted velocities of the ghosts) follow the step's ghost plan,
/// mapped onto the slots of the engine's sort; maxima and means are reduced over all
/// ranks. It is called from the engine's thread pool, one call at a time (MPI is started
/// with `MPI_THREAD_SERIALIZED`).
pub(crate) struct MpiCoupling<'a> {
    plan: &'a GhostPlan,
    /// [`MpiOptions::solver_exchanges`].
    enabled: bool,
    /// Per rank, the slots of the values to send it.
    send_slots: Vec<Vec<u32>>,
    /// The slots that take the received values, in arrival order.
    recv_slots: Vec<u32>,
    /// Per slot, whether this rank owns it.
    owned: Vec<bool>,
    /// Exchanges made, the bytes sent in them, and the time spent in them and in the
    /// reductions (s).
    exchanges: u64,
    bytes: u64,
    seconds: f64,
}

impl<'a> MpiCoupling<'a> {
    fn new(plan: &'a GhostPlan, enabled: bool) -> Self {
        Self {
            plan,
            enabled,
            exchanges: 0,
            send_slots: Vec::new(),
            recv_slots: Vec::new(),
            owned: Vec::new(),
            bytes: 0,
            seconds: 0.0,
        }
    }

    /// Sends `width` words per slot of `words` to the ranks that hold the slots as ghosts
    /// and writes what arrives into this rank's ghost slots. Point to point: messages go
    /// only to the ranks this one sent ghosts to and come only from those it received
    /// ghosts from (both known from the step's plan), so the cost does not grow with the
    /// number of ranks as an all-to-all's does.
    fn refresh(&mut self, words: &mut [f32], width: usize) {
        if !self.enabled {
            return;
        }
        self.exchanges += 1;
        let t0 = Instant::now();
        let send: Vec<Vec<f32>> = (self.send_slots.iter())
            .map(|slots| {
                let mut out = Vec::with_capacity(width * slots.len());
                for &k in slots {
                    let k = k as usize * width;
                    out.extend_from_slice(&words[k..k + width]);
                }
                out
            })
            .collect();
        self.bytes += 4 * send.iter().map(Vec::len).sum::<usize>() as u64;
        let mut received = vec![0.0f32; width * self.recv_slots.len()];
        let world = world();
        mpi::request::scope(|scope| {
            let _sends: Vec<_> = (send.iter().enumerate())
                .filter(|(_, buffer)| !buffer.is_empty())
                .map(|(r, buffer)| {
                    let process = world.process_at_rank(r as i32);
                    WaitGuard::from(process.immediate_send_with_tag(
                        scope,
                        &buffer[..],
                        REFRESH_TAG,
                    ))
                })
                .collect();
            let mut rest = &mut received[..];
            for (r, &count) in self.plan.received_from.iter().enumerate() {
                let (mine, next) = rest.split_at_mut(width * count);
                if count > 0 {
                    let process = world.process_at_rank(r as i32);
                    process.receive_into_with_tag(mine, REFRESH_TAG);
                }
                rest = next;
            }
        });
        for (&k, w) in self.recv_slots.iter().zip(received.chunks_exact(width)) {
            let k = k as usize * width;
            words[k..k + width].copy_from_slice(w);
        }
        self.seconds += t0.elapsed().as_secs_f64();
    }
}

/// The tag of the exchanges within a step (the collectives use their own channel).
const REFRESH_TAG: mpi::Tag = 18;

impl Coupling for MpiCoupling<'_> {
    fn begin(&mut self, ids: &[u32]) {
        let mut by_id: Vec<(u32, u32)> = (ids.iter().enumerate())
            .map(|(slot, &id)| (id, slot as u32))
            .collect();
        by_id.sort_unstable();
        let slot = |id: u32| {
            let k = by_id
                .binary_search_by_key(&id, |e| e.0)
                .expect("every sent and received ghost is in the engine");
            by_id[k].1
        };
        self.send_slots = (self.plan.sent.iter())
            .map(|ids| ids.iter().map(|&id| slot(id)).collect())
            .collect();
        self.recv_slots = self.plan.received.iter().map(|&id| slot(id)).collect();
        self.owned = ids.iter().map(|id| id & GHOST_ID_FLAG == 0).collect();
    }

    fn refresh_scalars(&mut self, values: &mut [Real]) {
        self.refresh(values, 1);
    }

    fn refresh_vectors(&mut self, values: &mut [Vec3A]) {
        let mut words: Vec<f32> = values.iter().flat_map(|v| v.to_array()).collect();
        self.refresh(&mut words, 3);
        for (v, w) in values.iter_mut().zip(words.chunks_exact(3)) {
            *v = Vec3A::new(w[0], w[1], w[2]);
        }
    }

    fn max(&mut self, values: [Real; 2]) -> [Real; 2] {
        let t0 = Instant::now();
        let mut global = [0.0 as Real; 2];
        world().all_reduce_into(&values[..], &mut global[..], SystemOperation::max());
        self.seconds += t0.elapsed().as_secs_f64();
        global
    }

    fn mean(&mut self, n: usize, f: &(dyn Fn(usize) -> f64 + Sync)) -> f64 {
        let t0 = Instant::now();
        let mut local = [0.0f64; 2];
        for i in (0..n).filter(|&i| self.owned[i]) {
            local[0] += f(i);
            local[1] += 1.0;
        }
        let mut global = [0.0f64; 2];
        world().all_reduce_into(&local[..], &mut global[..], SystemOperation::sum());
        self.seconds += t0.elapsed().as_secs_f64();
        global[0] / global[1].max(1.0)
    }
}

/// The world communicator. Not kept in the backend: rsmpi's communicators are not `Send`,
/// and [`Backend`] is; MPI_COMM_WORLD is a process-wide handle, valid between
/// `mpi::initialize` and the universe's drop, which the front end holds.
fn world() -> SimpleCommunicator {
    SimpleCommunicator::world()
}

fn displacements(counts: &[Count]) -> Vec<Count> {
    counts
        .iter()
        .scan(0, |acc, &c| {
            let d = *acc;
            *acc += c;
            Some(d)
        })
        .collect()
}

/// Sends `send[r]` to rank `r` (all to all, variable counts); returns what arrived,
/// rank by rank.
fn exchange(world: &SimpleCommunicator, send: &[Vec<f32>]) -> Vec<f32> {
    exchange_counted(world, send).0
}

/// [`exchange`], with the number of words that came from each rank.
fn exchange_counted(world: &SimpleCommunicator, send: &[Vec<f32>]) -> (Vec<f32>, Vec<usize>) {
    let counts: Vec<Count> = send.iter().map(|b| b.len() as Count).collect();
    let mut recv_counts = vec![0 as Count; send.len()];
    world.all_to_all_into(&counts[..], &mut recv_counts[..]);
    let flat: Vec<f32> = send.concat();
    let total: usize = recv_counts.iter().map(|&c| c as usize).sum();
    let mut out = vec![0.0f32; total];
    let (send_displs, recv_displs) = (displacements(&counts), displacements(&recv_counts));
    {
        let sent = Partition::new(&flat[..], &counts[..], &send_displs[..]);
        let mut received = PartitionMut::new(&mut out[..], &recv_counts[..], &recv_displs[..]);
        world.all_to_all_varcount_into(&sent, &mut received);
    }
    (out, recv_counts.iter().map(|&c| c as usize).collect())
}

/// Gathers every rank's `local` words on rank 0 (empty elsewhere).
fn gather_to_root(world: &SimpleCommunicator, local: &[f32]) -> Vec<f32> {
    let root = world.process_at_rank(0);
    let count = local.len() as Count;
    if world.rank() == 0 {
        let mut counts = vec![0 as Count; world.size() as usize];
        root.gather_into_root(&count, &mut counts[..]);
        let displs = displacements(&counts);
        let mut out = vec![0.0f32; counts.iter().map(|&c| c as usize).sum()];
        {
            let mut p = PartitionMut::new(&mut out[..], &counts[..], &displs[..]);
            root.gather_varcount_into_root(local, &mut p);
        }
        out
    } else {
        root.gather_into(&count);
        root.gather_varcount_into(local);
        Vec::new()
    }
}

/// Every rank's `local` words, rank by rank, on every rank.
fn gather_to_all(world: &SimpleCommunicator, local: &[f32]) -> Vec<f32> {
    let count = local.len() as Count;
    let mut counts = vec![0 as Count; world.size() as usize];
    world.all_gather_into(&count, &mut counts[..]);
    let displs = displacements(&counts);
    let mut out = vec![0.0f32; counts.iter().map(|&c| c as usize).sum()];
    {
        let mut p = PartitionMut::new(&mut out[..], &counts[..], &displs[..]);
        world.all_gather_varcount_into(local, &mut p);
    }
    out
}

/// Broadcasts `text` from `root` (its value elsewhere is ignored).
fn broadcast_string(world: &SimpleCommunicator, root: i32, text: &str) -> String {
    let process = world.process_at_rank(root);
    let mut len = text.len() as u64;
    process.broadcast_into(&mut len);
    let mut bytes = if world.rank() == root {
        text.as_bytes().to_vec()
    } else {
        vec![0u8; len as usize]
    };
    process.broadcast_into(&mut bytes[..]);
    String::from_utf8_lossy(&bytes).into_owned()
}

/// The CPU engine decomposed over the ranks of MPI_COMM_WORLD (see the crate docs). Every
/// method that communicates ([`Backend::step`], [`Backend::frame`],
/// [`Backend::diagnostics`], [`Backend::surface_flags`], [`MpiBackend::particles_per_rank`])
/// is collective: every rank calls it, in the same order. Frames and surface flags are
/// whole on rank 0 and empty elsewhere.
#[derive(Debug)]
pub struct MpiBackend {
    cpu: CpuBackend,
    rank: usize,
    ranks: usize,
    /// Particles over all ranks.
    total: usize,
    decomposition: Decomposition,
    /// A copy of `decomposition` for the front end (updated when the cuts move).
    shared: Arc<Mutex<Decomposition>>,
    halo: Real,
    options: MpiOptions,
    owned: Vec<Owned>,
    /// How far the largest owned count was above the mean right after the last cut
    /// (fraction of the mean): the floor the cuts could reach.
    balance_floor: f64,
    /// The ghosts of the current step.
    plan: GhostPlan,
    last_report: StepReport,
    stats: Arc<Mutex<MpiStats>>,
}

impl MpiBackend {
    /// Builds rank `world.rank()`'s part of `setup`: every rank resolves the same scene, so
    /// every rank cuts the same decomposition from the full particle set and keeps its own.
    /// MPI must be initialised (the front end holds the universe).
    pub fn new(setup: Setup, threads: Threads, options: MpiOptions) -> Result<Self, BuildError> {
        capabilities().check(
            NAME,
            &setup.params,
            setup.wall_model(),
            setup.has_obstacles(),
        )?;
        let tolerance = options.balance_tolerance;
        if !(tolerance.is_finite() && tolerance > 0.0) {
            return Err(BuildError::InvalidSetup(format!(
                "load-balance tolerance {tolerance} must be a positive fraction"
            )));
        }
        if !(options.halo_scale.is_finite() && options.halo_scale >= 0.0) {
            return Err(BuildError::InvalidSetup(format!(
                "halo scale {} must be a finite number >= 0",
                options.halo_scale
            )));
        }
        if setup.len() >= GHOST_ID_FLAG as usize {
            return Err(BuildError::InvalidSetup(format!(
                "{} particles: the decomposition flags ghosts in bit 31 of the 32-bit ids, so \
                 it takes fewer than 2^31",
                setup.len()
            )));
        }
        let world = world();
        let (rank, ranks) = (world.rank() as usize, world.size() as usize);
        let total = setup.len();
        let halo = options.halo_scale * halo_width(&setup.params);
        // `auto` is resolved with the halo the methods need, whatever the halo scale.
        let kind =
            options
                .decomposition
                .resolve(&setup.positions, ranks, halo_width(&setup.params));
        let decomposition = Decomposition::at_quantiles(kind, &setup.positions, ranks, halo);
        let rest = setup.params.rest_density;
        let owned: Vec<Owned> = (setup.positions.iter().zip(&setup.velocities))
            .enumerate()
            .filter(|(_, (x, _))| decomposition.owner(**x) == rank)
            .map(|(id, (&x, &v))| Owned {
                id: id as u32,
                x,
                v,
                density: rest,
                pressure: 0.0,
                surface_flag: 0,
                carried: [0.0; CARRIED],
            })
            .collect();
        let mut local = setup;
        local.positions = owned.iter().map(|p| p.x).collect();
        local.velocities = owned.iter().map(|p| p.v).collect();
        let cpu = CpuBackend::new(local, threads)?;
        let stats = MpiStats {
            owned: owned.len(),
            ..Default::default()
        };
        let mut backend = Self {
            cpu,
            rank,
            ranks,
            total,
            shared: Arc::new(Mutex::new(decomposition.clone())),
            decomposition,
            halo,
            options,
            owned,
            balance_floor: 0.0,
            plan: GhostPlan::default(),
            last_report: StepReport::default(),
            stats: Arc::new(Mutex::new(stats)),
        };
        // Densities and pressures of the initial state (frame 0), with ghosts.
        backend.load_with_ghosts(&world)?;
        backend.cpu.install(Simulation::recompute_densities);
        backend.keep_owned();
        backend.balance_floor = slabs::imbalance(&backend.particles_per_rank());
        Ok(backend)
    }

    /// This rank and the number of ranks.
    pub fn rank(&self) -> (usize, usize) {
        (self.rank, self.ranks)
    }

    /// The halo width in use (m).
    pub fn halo(&self) -> Real {
        self.halo
    }

    /// The current decomposition.
    pub fn decomposition(&self) -> &Decomposition {
        &self.decomposition
    }

    /// A handle on the current decomposition, updated when the cuts move (it stays valid
    /// after the backend is boxed as a `dyn Backend`).
    pub fn shared_decomposition(&self) -> Arc<Mutex<Decomposition>> {
        Arc::clone(&self.shared)
    }

    /// A handle on this rank's figures, updated every step (it stays valid after the
    /// backend is boxed as a `dyn Backend`).
    pub fn stats(&self) -> Arc<Mutex<MpiStats>> {
        Arc::clone(&self.stats)
    }

    /// Owned particles per rank (collective).
    pub fn particles_per_rank(&self) -> Vec<usize> {
        counts_per_rank(self.owned.len())
    }

    fn update_stats(&self, f: impl FnOnce(&mut MpiStats)) {
        let mut stats = self.stats.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut stats);
    }

    /// Sends every owned particle to the rank whose slab holds it; returns the bytes sent.
    fn migrate(&mut self, world: &SimpleCommunicator) -> u64 {
        let mut send = vec![Vec::new(); self.ranks];
        let mut kept = Vec::with_capacity(self.owned.len());
        for p in &self.owned {
            let r = self.decomposition.owner(p.x);
            if r == self.rank {
                kept.push(*p);
            } else {
                p.push_to(&mut send[r]);
            }
        }
        let bytes = 4 * send.iter().map(Vec::len).sum::<usize>() as u64;
        let received = exchange(world, &send);
        kept.extend(received.chunks_exact(OWNED_WORDS).map(Owned::read));
        self.owned = kept;
        bytes
    }

    /// Moves the cuts to the quantiles of the current positions if the counts have drifted
    /// apart by more than the tolerance, and migrates to them; returns the bytes sent, if
    /// it did. Slabs gather the coordinates along the current longest axis, RCB all three;
    /// every rank cuts the same set (gathered rank by rank) the same way.
    fn balance(&mut self, world: &SimpleCommunicator) -> Option<u64> {
        let counts = counts_per_rank_on(world, self.owned.len());
        // Cuts that keep lattice layers whole may not get below the tolerance (a slab of 7
        // layers where the mean is 6.25 is 12 % over): then the counts must drift half a
        // tolerance beyond what the last cut reached, or every step would re-cut to the
        // same cuts (145 rebalances in 200 steps of the dam break on 8 slabs).
        let tolerance = self.options.balance_tolerance;
        let threshold = tolerance.max(self.balance_floor + 0.5 * tolerance);
        if !slabs::unbalanced(&counts, threshold) {
            return None;
        }
        let (mut lo, mut hi) = ([Real::INFINITY; 3], [Real::INFINITY; 3]);
        for p in &self.owned {
            for k in 0..3 {
                lo[k] = lo[k].min(p.x[k]);
                hi[k] = hi[k].min(-p.x[k]);
            }
        }
        let (mut glo, mut ghi) = ([0.0 as Real; 3], [0.0 as Real; 3]);
        world.all_reduce_into(&lo[..], &mut glo[..], SystemOperation::min());
        world.all_reduce_into(&hi[..], &mut ghi[..], SystemOperation::min());
        let gathered = match self.decomposition.kind() {
            DecompositionKind::Rcb => {
                let mine: Vec<f32> = self.owned.iter().flat_map(|p| p.x.to_array()).collect();
                let all = gather_to_all(world, &mine);
                let points: Vec<Vec3A> = all.chunks_exact(3).map(Vec3A::from_slice).collect();
                self.decomposition = Decomposition::Rcb(Rcb::at_quantiles(&points, self.ranks));
                mine.len()
            }
            _ => {
                let axis = slabs::longest_axis(Vec3A::from(glo), -Vec3A::from(ghi));
                let mine: Vec<f32> = self.owned.iter().map(|p| p.x[axis]).collect();
                let all = gather_to_all(world, &mine);
                self.decomposition =
                    Decomposition::Slabs(Slabs::at_quantiles(axis, all, self.ranks));
                mine.len()
            }
        };
        *self.shared.lock().unwrap_or_else(|e| e.into_inner()) = self.decomposition.clone();
        let bytes = 4 * gathered as u64 + self.migrate(world);
        self.balance_floor = slabs::imbalance(&counts_per_rank_on(world, self.owned.len()));
        Some(bytes)
    }

    /// Receives the ghosts and loads owned + ghosts into the engine; returns the bytes sent.
    fn load_with_ghosts(&mut self, world: &SimpleCommunicator) -> Result<u64, BuildError> {
        let mut send = vec![Vec::new(); self.ranks];
        let mut sent = vec![Vec::new(); self.ranks];
        for p in &self.owned {
            self.decomposition
                .for_ghost_ranks(p.x, self.rank, self.halo, |r| {
                    let s: &mut Vec<f32> = &mut send[r];
                    s.push(f32::from_bits(p.id | GHOST_ID_FLAG));
                    s.extend_from_slice(&p.x.to_array());
                    s.extend_from_slice(&p.v.to_array());
                    sent[r].push(p.id);
                });
        }
        let bytes = 4 * send.iter().map(Vec::len).sum::<usize>() as u64;
        let (received, words_from) = exchange_counted(world, &send);
        let ghosts = received.len() / GHOST_WORDS;
        let n = self.owned.len() + ghosts;
        let width = self.cpu.simulation().carried_width();
        let mut carried = Vec::with_capacity(width * n);
        for p in &self.owned {
            carried.extend_from_slice(&p.carried[..width]);
        }
        carried.resize(width * n, 0.0);
        let (mut ids, mut x, mut v) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for p in &self.owned {
            ids.push(p.id);
            x.push(p.x);
            v.push(p.v);
        }
        for w in received.chunks_exact(GHOST_WORDS) {
            ids.push(w[0].to_bits());
            x.push(Vec3A::new(w[1], w[2], w[3]));
            v.push(Vec3A::new(w[4], w[5], w[6]));
        }
        self.plan = GhostPlan {
            sent,
            received: ids[self.owned.len()..].to_vec(),
            received_from: words_from.iter().map(|w| w / GHOST_WORDS).collect(),
        };
        (self.cpu.simulation_mut()).replace_particles(ids, x, v, carried)?;
        self.update_stats(|s| s.ghosts = ghosts);
        Ok(bytes)
    }

    /// Keeps the engine's owned particles (ghosts are discarded).
    fn keep_owned(&mut self) {
        let sim = self.cpu.simulation();
        let (ids, x, v) = (sim.ids(), sim.positions(), sim.velocities());
        let (rho, p, flags) = (sim.densities(), sim.pressures(), sim.surface_flags());
        let (width, state) = (sim.carried_width(), sim.carried_state());
        self.owned.clear();
        for k in 0..ids.len() {
            if ids[k] & GHOST_ID_FLAG == 0 {
                let mut carried = [0.0; CARRIED];
                carried[..width].copy_from_slice(&state[k * width..(k + 1) * width]);
                self.owned.push(Owned {
                    id: ids[k],
                    x: x[k],
                    v: v[k],
                    density: rho[k],
                    pressure: p[k],
                    surface_flag: flags.get(k).copied().unwrap_or(0),
                    carried,
                });
            }
        }
        let owned = self.owned.len();
        self.update_stats(|s| s.owned = owned);
    }

    /// The global report of a step from the ranks' local ones (collective). Returns the
    /// lowest failing rank's blow-up, on every rank, if any rank failed.
    fn reduce_report(
        &mut self,
        world: &SimpleCommunicator,
        local: Result<StepReport, BlowUp>,
    ) -> Result<StepReport, BlowUp> {
        let rho_0 = self.cpu.params().rest_density;
        let (mut max_speed, mut max_error, mut error_sum) = (0.0 as Real, 0.0 as Real, 0.0f64);
        for p in &self.owned {
            max_speed = max_speed.max(p.v.length());
            let e = (p.density - rho_0).max(0.0) / rho_0;
            max_error = max_error.max(e);
            error_sum += e as f64;
        }
        let (clamps, corrections) = match &local {
            Ok(r) => (r.wall_clamps as f64, r.boundary_corrections as f64),
            Err(_) => (0.0, 0.0),
        };
        let failed = if local.is_err() {
            self.rank as i32
        } else {
            self.ranks as i32
        };
        let maxima = [max_speed, max_error];
        let mut global_max = [0.0 as Real; 2];
        world.all_reduce_into(&maxima[..], &mut global_max[..], SystemOperation::max());
        let sums = [error_sum, clamps, corrections];
        let mut global_sums = [0.0f64; 3];
        world.all_reduce_into(&sums[..], &mut global_sums[..], SystemOperation::sum());
        let mut first_failed = 0i32;
        world.all_reduce_into(&failed, &mut first_failed, SystemOperation::min());
        if first_failed < self.ranks as i32 {
            let mine = local.as_ref().err();
            let text = |f: fn(&BlowUp) -> String| {
                broadcast_string(world, first_failed, &mine.map(f).unwrap_or_default())
            };
            let what = text(|b| b.what.clone());
            let cause = text(|b| b.cause.clone());
            let mut particle = mine.map_or(0, |b| b.particle);
            world
                .process_at_rank(first_failed)
                .broadcast_into(&mut particle);
            let sim = self.cpu.simulation();
            return Err(BlowUp {
                step: sim.step_count(),
                time: sim.time(),
                particle,
                what,
                cause,
            });
        }
        let local = local.expect("no rank failed");
        let params = self.cpu.params();
        let cfl = params.cfl_time_step(global_max[0]);
        Ok(StepReport {
            max_speed: global_max[0],
            max_density_error: global_max[1],
            average_density_error: (global_sums[0] / self.total.max(1) as f64) as Real,
            time_step: local.time_step,
            // The solves' errors are global (the coupling's means): the same on every rank.
            density_solve: local.density_solve,
            divergence_solve: local.divergence_solve,
            cfl_exceeded: local.time_step > cfl,
            cfl_time_step: cfl,
            boundary_corrections: global_sums[2] as usize,
            wall_clamps: global_sums[1] as usize,
        })
    }

    /// Gathers `f(particle)` of every owned particle on rank 0, in id order.
    fn gather_by_id<T>(&self, mut f: impl FnMut(&Owned) -> T) -> Vec<(u32, T)> {
        let mut local = Vec::with_capacity(self.owned.len() * OWNED_WORDS);
        for p in &self.owned {
            p.push_to(&mut local);
        }
        let all = gather_to_root(&world(), &local);
        all.chunks_exact(OWNED_WORDS)
            .map(|w| {
                let p = Owned::read(w);
                (p.id, f(&p))
            })
            .collect()
    }
}

/// Every rank's `count`, rank by rank (collective).
pub fn counts_per_rank(count: usize) -> Vec<usize> {
    counts_per_rank_on(&world(), count)
}

fn counts_per_rank_on(world: &SimpleCommunicator, count: usize) -> Vec<usize> {
    let mut counts = vec![0u64; world.size() as usize];
    world.all_gather_into(&(count as u64), &mut counts[..]);
    counts.into_iter().map(|c| c as usize).collect()
}

impl Backend for MpiBackend {
    fn name(&self) -> &'static str {
        NAME
    }

    fn capabilities(&self) -> Capabilities {
        capabilities()
    }

    fn step(&mut self) -> Result<StepReport, BlowUp> {
        let world = world();
        let t0 = Instant::now();
        let mut migration_bytes = self.migrate(&world);
        let t_balance = Instant::now();
        let rebalanced = self.balance(&world);
        let balance_seconds = t_balance.elapsed().as_secs_f64();
        if let Some(bytes) = rebalanced {
            migration_bytes += bytes;
        }
        let ghost_bytes = self
            .load_with_ghosts(&world)
            .expect("owned particles come from the engine, finite");
        let mut exchange_seconds = t0.elapsed().as_secs_f64();
        // The step on owned + ghosts; the coupling makes the adaptive time step's maxima
        // and DFSPH's errors global and refreshes the ghosts within DFSPH's solves.
        let t1 = Instant::now();
        let mut coupling = MpiCoupling::new(&self.plan, self.options.solver_exchanges);
        let local = self.cpu.install(|sim| sim.step_coupled(&mut coupling));
        let (solver_bytes, solver_exchanges) = (coupling.bytes, coupling.exchanges);
        exchange_seconds += coupling.seconds;
        let compute_seconds = t1.elapsed().as_secs_f64() - coupling.seconds;
        self.keep_owned();
        let t2 = Instant::now();
        let report = self.reduce_report(&world, local);
        let wait_seconds = t2.elapsed().as_secs_f64();
        if let Ok(r) = &report {
            self.last_report = *r;
        }
        self.update_stats(|s| {
            s.steps += 1;
            s.ghost_bytes_sent += ghost_bytes;
            s.solver_exchange_bytes_sent += solver_bytes;
            s.solver_exchanges += solver_exchanges;
            s.migration_bytes_sent += migration_bytes;
            s.exchange_seconds += exchange_seconds - balance_seconds;
            s.compute_seconds += compute_seconds;
            s.wait_seconds += wait_seconds;
            if rebalanced.is_some() {
                s.rebalances += 1;
                s.rebalance_seconds += balance_seconds;
            }
        });
        report
    }

    fn frame(&self) -> Frame {
        let sim = self.cpu.simulation();
        let gathered = self.gather_by_id(|p| *p);
        if self.rank != 0 {
            return Frame {
                step: sim.step_count(),
                time: sim.time(),
                ..Default::default()
            };
        }
        let slots: Vec<Owned> = gathered.iter().map(|(_, p)| *p).collect();
        let ids: Vec<u32> = gathered.iter().map(|(id, _)| *id).collect();
        Frame::in_id_order(sim.step_count(), sim.time(), &ids, |k| {
            let p = &slots[k];
            (p.x.into(), p.v.into(), p.density, p.pressure)
        })
    }

    fn apply(&mut self, control: Control) -> Result<(), BuildError> {
        if let Control::Params(params) = control {
            capabilities().check(NAME, &params, WallModel::Planes, false)?;
        }
        self.cpu.apply(control)?;
        self.halo = self.options.halo_scale * halo_width(self.cpu.params());
        Ok(())
    }

    fn params(&self) -> &Params {
        self.cpu.params()
    }

    fn container(&self) -> &CubeBox {
        self.cpu.container()
    }

    fn gravity_mode(&self) -> GravityMode {
        self.cpu.gravity_mode()
    }

    fn gravity(&self) -> Vec3A {
        self.cpu.gravity()
    }

    fn len(&self) -> usize {
        self.total
    }

    fn step_count(&self) -> u64 {
        self.cpu.step_count()
    }

    fn time(&self) -> f64 {
        self.cpu.time()
    }

    fn last_report(&self) -> StepReport {
        self.last_report
    }

    fn timings(&self) -> StageTimings {
        self.cpu.timings()
    }

    fn reset_timings(&mut self) {
        self.cpu.reset_timings();
    }

    fn diagnostics(&self) -> Diagnostics {
        let world = world();
        let m = self.cpu.params().particle_mass as f64;
        let container = *self.cpu.container();
        let mut local = [0.0f64; 8];
        for p in &self.owned {
            for k in 0..3 {
                local[k] += m * p.v[k] as f64;
                local[3 + k] += p.x[k] as f64;
            }
            local[6] += (!container.contains(p.x)) as u8 as f64;
        }
        local[7] = self.cpu.diagnostics().memory_bytes as f64;
        let mut global = [0.0f64; 8];
        world.all_reduce_into(&local[..], &mut global[..], SystemOperation::sum());
        let mut d = Diagnostics::default();
        let n = self.total.max(1) as f64;
        d.momentum = [global[0], global[1], global[2]];
        d.center_of_mass = [global[3] / n, global[4] / n, global[5] / n];
        d.particles_outside = global[6] as usize;
        d.average_neighbours = self.cpu.diagnostics().average_neighbours;
        d.memory_bytes = global[7] as usize;
        d
    }

    fn boundary_positions(&self) -> Vec<[Real; 3]> {
        Vec::new()
    }

    fn threads(&self) -> usize {
        self.cpu.threads()
    }

    fn surface_flags(&self) -> Vec<u8> {
        let gathered = self.gather_by_id(|p| p.surface_flag);
        if self.rank != 0 {
            return Vec::new();
        }
        let mut flags = vec![0u8; self.total];
        for (id, f) in gathered {
            if let Some(slot) = flags.get_mut(id as usize) {
                *slot = f;
            }
        }
        flags
    }
}

/// Every rank's figures, rank by rank, on every rank (collective).
pub fn all_stats(local: &MpiStats) -> Vec<MpiStats> {
    let s = local;
    let words = [
        s.steps as f64,
        s.owned as f64,
        s.ghosts as f64,
        s.ghost_bytes_sent as f64,
        s.migration_bytes_sent as f64,
        s.exchange_seconds,
        s.wait_seconds,
        s.compute_seconds,
        s.rebalances as f64,
        s.rebalance_seconds,
        s.solver_exchange_bytes_sent as f64,
        s.solver_exchanges as f64,
    ];
    let world = world();
    let mut all = vec![0.0f64; words.len() * world.size() as usize];
    world.all_gather_into(&words[..], &mut all[..]);
    all.chunks_exact(words.len())
        .map(|w| MpiStats {
            steps: w[0] as u64,
            owned: w[1] as usize,
            ghosts: w[2] as usize,
            ghost_bytes_sent: w[3] as u64,
            migration_bytes_sent: w[4] as u64,
            exchange_seconds: w[5],
            wait_seconds: w[6],
            compute_seconds: w[7],
            rebalances: w[8] as u64,
            rebalance_seconds: w[9],
            solver_exchange_bytes_sent: w[10] as u64,
            solver_exchanges: w[11] as u64,
        })
        .collect()
}
