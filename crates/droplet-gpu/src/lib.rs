//! Droplet's GPU backend: the seed's step (Müller, Charypar & Gross 2003, "Particle-based
//! fluid simulation for interactive applications", SCA 2003) and WCSPH's Tait equation
//! (Becker & Teschner 2007, "Weakly compressible SPH for free surface flows", SCA 2007) in
//! WGSL compute shaders through wgpu (Vulkan, Metal, DX12), behind
//! [`droplet::backend::Backend`].
//!
//! One step is four compute passes (`src/shaders/`):
//!
//! 1. **grid and sort**: a uniform grid of cells of size h over the cube that the turning
//!    box sweeps; per particle its cell and its rank among the particles of that cell
//!    (atomic counts), an exclusive prefix sum of the counts (blocks of 256, any cell count
//!    in log_256 levels), and a scatter of positions, velocities and ids into cell order:
//!    the particles are reordered every step, as on the CPU;
//! 2. **density**: poly6 sums over the 27 cells (9 ranges: a row of three cells along x is
//!    contiguous) and the equation of state;
//! 3. **forces**: pressure, viscosity, the colour field and gravity, then symplectic Euler
//!    and the box walls, written to the other position/velocity buffers (gather only: an
//!    invocation writes only its particle; WGSL has no float atomics), with the step's
//!    figures reduced per workgroup;
//! 4. **reduce**: one workgroup folds those into the step's report, read back each step
//!    (32 bytes; it also drives the adaptive time step on the host).
//!
//! Layout: positions and velocities as `vec4<f32>` (the velocity's `w` carries the surface
//! flag), density and pressure as one `vec2<f32>`, ids `u32`; buffer `A` (index 0) holds
//! the state between steps, buffer `B` (index 1) the cell-ordered copy; the ids alternate
//! between their two buffers. Slot `i` of `A` after a step is slot `i` of the sorted order,
//! so the density, pressure and id of slot `i` belong to the same particle.
//!
//! Frames are read back only when asked for ([`Backend::frame`]; cached until the next
//! step) through one staging buffer. Results match the CPU to f32 round-off, not to the
//! bit: sums run in another order, and the order of particles within a cell depends on the
//! order in which the atomic counts were taken (so two GPU runs may also differ in the last
//! bits).

use bytemuck::{Pod, Zeroable};
use droplet::backend::{Backend, BackendKind, Capabilities, Control, Diagnostics, Threads};
use droplet::boundary::WallModel;
use droplet::kernel::{CubicSpline, DensityKernel, Poly6, Spiky, Viscosity};
use droplet::params::{GravityMode, Params, ViscosityKernel};
use droplet::report::{BlowUp, Frame, StageTimings, StepReport};
use droplet::solver::SolveReport;
use droplet::solver::{PressureSolver, dfsph};
use droplet::surface::SurfaceTensionMethod;
use droplet::surface::akinci2013::{CohesionSpline, akinci_gamma};
use droplet::{BuildError, CubeBox, Real, Setup};
use glam::{Mat3A, Vec3A, Vec4};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use wgpu::util::DeviceExt;

mod dfsph_gpu;

const BACKEND: &str = "gpu";
/// Invocations per workgroup of every kernel.
const WG: u32 = 256;
/// Timestamp queries: begin and end of the four passes.
const QUERIES: u32 = 8;

/// Builds a backend of `kind`: the GPU backend here, the others through
/// [`droplet::backend::build`]. The one dispatch front ends call.
pub fn build(
    setup: Setup,
    kind: BackendKind,
    threads: Threads,
) -> Result<Box<dyn Backend>, BuildError> {
    match kind {
        BackendKind::Gpu => Ok(Box::new(GpuBackend::new(setup)?)),
        other => droplet::backend::build(setup, other, threads),
    }
}

/// What the GPU backend implements: the seed's solver, WCSPH and DFSPH, the colour field
/// (and any method at `surface_tension = 0`, which then adds nothing), reflecting plane
/// walls (DFSPH's half spaces), no obstacles; Müller's, the poly6 and Ihmsen's viscosity,
/// the poly6 density kernel (the cubic spline with DFSPH), the fixed and the adaptive time
/// step.
pub fn capabilities() -> Capabilities {
    Capabilities::new(
        vec![
            PressureSolver::Muller2003,
            PressureSolver::Wcsph,
            PressureSolver::Dfsph,
        ],
        vec![
            SurfaceTensionMethod::ColorField,
            SurfaceTensionMethod::Akinci2013,
        ],
        vec![WallModel::Planes],
        false,
    )
}

/// Refuses what the GPU backend does not implement, naming it and what is supported.
pub fn check_supported(
    params: &Params,
    walls: WallModel,
    obstacles: bool,
) -> Result<(), BuildError> {
    let unsupported = |what: String, supported: &str| BuildError::Unsupported {
        backend: BACKEND,
        what,
        supported: supported.into(),
    };
    // Any surface-tension method adds nothing at sigma = 0 (the CPU adds a zero force).
    let mut checked = *params;
    if params.surface_tension <= 0.0 {
        checked.surface_tension_method = SurfaceTensionMethod::ColorField;
    }
    capabilities()
        .check(BACKEND, &checked, walls, obstacles)
        .map_err(|e| match e {
            BuildError::Unsupported {
                backend,
                what,
                supported,
            } if what.starts_with("surface tension") => BuildError::Unsupported {
                backend,
                what: format!("{what} with surface_tension > 0"),
                supported: format!("{supported}, or any method with surface_tension = 0"),
            },
            BuildError::Unsupported {
                backend,
                what,
                supported,
            } if what == "obstacles" => BuildError::Unsupported {
                backend,
                what,
                supported: format!("{supported} (the box walls only)"),
            },
            e => e,
        })?;
    // The kernel the scene builder pairs with each solver (scene/build.rs).
    let paired = match params.pressure_solver {
        PressureSolver::Dfsph => DensityKernel::CubicSpline,
        PressureSolver::Muller2003 | PressureSolver::Wcsph => DensityKernel::Poly6,
    };
    if params.density_kernel != paired {
        return Err(unsupported(
            format!(
                "the {:?} density kernel with the pressure solver {}",
                params.density_kernel,
                serde_json::to_string(&params.pressure_solver).unwrap_or_default()
            ),
            "poly6 with muller2003 and wcsph, the cubic spline with dfsph",
        ));
    }
    Ok(())
}

/// The uniforms of the particle kernels (`Sim` in `shaders/common.wgsl`, same layout).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
struct Uniforms {
    n: u32,
    cells: u32,
    dims: [u32; 3],
    eos: u32,
    pressure_force: u32,
    viscosity_kernel: u32,
    clamp_negative: u32,
    surface: u32,
    pad: [u32; 2],
    origin: [f32; 4],
    kernel: [f32; 4],
    kernel2: [f32; 4],
    material: [f32; 4],
    surface_dt: [f32; 4],
    gravity: [f32; 4],
    box_center: [f32; 4],
    omega: [f32; 4],
    to_box: [[f32; 4]; 3],
    to_world: [[f32; 4]; 3],
    cubic: [f32; 4],
    dfsph: [f32; 4],
    viscous: [f32; 4],
    akinci: [f32; 4],
    wall_to_box: [[f32; 4]; 3],
    wall_to_world: [[f32; 4]; 3],
}

/// One workgroup's (or the whole step's) figures (`Partial` in shaders/partial.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
struct Partial {
    max_speed: f32,
    max_density_error: f32,
    sum_density_error: f32,
    max_acceleration: f32,
    first_bad: u32,
    wall_clamps: u32,
    neighbours: u32,
    surface_particles: u32,
}

/// The grid over the cube the turning box sweeps: its lower corner, cell size h, cells
/// per axis.
#[derive(Clone, Copy, Debug, PartialEq)]
struct GridShape {
    origin: Vec3A,
    cell_size: Real,
    dims: [u32; 3],
}

impl GridShape {
    /// Cells of size `h` over the cube of half size `sqrt(3) L + h` around the box centre
    /// (the box's corners in any orientation, and a cell of margin).
    fn new(container: &CubeBox, h: Real, max_cells: u64) -> Result<Self, BuildError> {
        let reach = container.half_size * 3f32.sqrt() * (1.0 + 1e-4) + h;
        let per_axis = ((2.0 * reach / h).ceil() as f64).max(1.0);
        let cells = per_axis.powi(3);
        // Cell indices are u32 in the shaders.
        let max_cells = max_cells.min(u64::from(u32::MAX / 2));
        if !per_axis.is_finite() || cells > max_cells as f64 {
            return Err(BuildError::Backend {
                backend: BACKEND,
                message: format!(
                    "the grid would need {cells:.3e} cells (box of {:.3} m at support radius \
                     {h:.3e} m); this device allows at most {max_cells}",
                    2.0 * container.half_size
                ),
            });
        }
        let d = per_axis as u32;
        Ok(Self {
            origin: container.center - Vec3A::splat(reach),
            cell_size: h,
            dims: [d, d, d],
        })
    }

    fn cells(&self) -> u32 {
        self.dims[0] * self.dims[1] * self.dims[2]
    }
}

/// A dispatch of `items` invocations split over x and y (at most `max_dim` workgroups per
/// dimension): the workgroup counts.
fn groups(items: u32, max_dim: u32) -> (u32, u32) {
    let total = items.div_ceil(WG).max(1);
    let x = total.min(max_dim);
    (x, total.div_ceil(x))
}

/// One level of the prefix sum.
#[derive(Debug)]
struct ScanLevel {
    len: u32,
    groups: (u32, u32),
    sums: wgpu::Buffer,
    output: wgpu::Buffer,
    scan: wgpu::BindGroup,
    /// Adds the next level's scanned sums to this level's output (none on the top level).
    add: Option<wgpu::BindGroup>,
}

/// The grid's buffers and the bind groups that use them (rebuilt when h changes).
#[derive(Debug)]
struct Grid {
    shape: GridShape,
    counts: wgpu::Buffer,
    levels: Vec<ScanLevel>,
    count: wgpu::BindGroup,
    scatter: [wgpu::BindGroup; 2],
    density: wgpu::BindGroup,
    forces: wgpu::BindGroup,
    normals: wgpu::BindGroup,
    bytes: u64,
}

#[derive(Debug)]
struct Pipelines {
    count: wgpu::ComputePipeline,
    scan: wgpu::ComputePipeline,
    add: wgpu::ComputePipeline,
    scatter: wgpu::ComputePipeline,
    density: wgpu::ComputePipeline,
    forces: wgpu::ComputePipeline,
    normals: wgpu::ComputePipeline,
    reduce: wgpu::ComputePipeline,
}

/// Particle buffers (fixed for the backend's life).
#[derive(Debug)]
struct ParticleBuffers {
    x: [wgpu::Buffer; 2],
    v: [wgpu::Buffer; 2],
    ids: [wgpu::Buffer; 2],
    rho_p: wgpu::Buffer,
    /// Akinci et al. 2013's normals and surface flags (normals.wgsl).
    normals: wgpu::Buffer,
    cell_of: wgpu::Buffer,
    rank: wgpu::Buffer,
    partials: wgpu::Buffer,
    total: wgpu::Buffer,
    reduce_params: wgpu::Buffer,
    uniforms: wgpu::Buffer,
    /// Frames: one array at a time (MAP_READ).
    staging: wgpu::Buffer,
    /// The step's figures and timestamps (MAP_READ).
    stats_staging: wgpu::Buffer,
    bytes: u64,
}

/// Timestamp queries of the four passes, if the adapter has them.
#[derive(Debug)]
struct Timestamps {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    period_ns: f32,
}

impl Timestamps {
    /// The seconds between query `2 k` and `2 k + 1` of resolved `ticks`.
    fn seconds(&self, ticks: &[u64], k: usize) -> f64 {
        ticks[2 * k + 1].saturating_sub(ticks[2 * k]) as f64 * f64::from(self.period_ns) * 1e-9
    }
}

/// A frame's read-back started with a step ([`Backend::prefetch_frame`]): one buffer for
/// the whole state (positions, velocities, ids, density and pressure: 44 B a particle,
/// made on first use), copied in a submission of its own after the step's, so that the step
/// waits only for its own figures and the copy runs on while the host goes on.
///
/// One buffer is enough: `frame()` and `step()` never overlap (`step` takes `&mut self`),
/// so a staged frame is either consumed before the next step or stale after it and
/// unmapped; the next copy never meets a buffer a reader still holds.
#[derive(Debug, Default)]
struct Prefetch {
    /// Set by `prefetch_frame`: stage the state after the next step.
    wanted: bool,
    buffer: Option<wgpu::Buffer>,
    /// A copy in flight or mapped: the step whose state it holds, its submission, and the
    /// map's outcome once known.
    pending: Option<(u64, wgpu::SubmissionIndex, MapOutcome)>,
}

/// Set by a buffer's map callback: whether the map succeeded (`None` until it ran).
type MapOutcome = Arc<Mutex<Option<bool>>>;

/// The state read back from the GPU, in slot order.
#[derive(Debug)]
struct State {
    x: Vec<[f32; 4]>,
    v: Vec<[f32; 4]>,
    ids: Vec<u32>,
    rho_p: Vec<[f32; 2]>,
}

/// The wgpu compute backend (see the crate docs).
#[derive(Debug)]
pub struct GpuBackend {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: String,
    limits: wgpu::Limits,
    pipelines: Pipelines,
    buffers: ParticleBuffers,
    grid: Grid,
    reduce: wgpu::BindGroup,
    timestamps: Option<Timestamps>,
    n: u32,
    /// Which id buffer holds the current ids.
    ids_current: usize,
    params: Params,
    container: CubeBox,
    gravity_mode: GravityMode,
    camera_up: Vec3A,
    step: u64,
    time: f64,
    last_report: StepReport,
    /// The last step's largest speed and acceleration (the adaptive step's inputs).
    max_speed: Real,
    max_acceleration: Real,
    average_neighbours: f64,
    timings: StageTimings,
    cache: Mutex<Option<Arc<State>>>,
    /// DFSPH's buffers and passes, when the scene's solver is DFSPH.
    dfsph: Option<dfsph_gpu::Dfsph>,
    prefetch: Mutex<Prefetch>,
    frames_read_ahead: std::sync::atomic::AtomicU64,
}

fn backend_error(message: impl Into<String>) -> BuildError {
    BuildError::Backend {
        backend: BACKEND,
        message: message.into(),
    }
}

fn shader(device: &wgpu::Device, label: &str, parts: &[&str]) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(parts.concat().into()),
    })
}

fn pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    entry: &str,
) -> wgpu::ComputePipeline {
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: None,
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

fn bind_group(
    device: &wgpu::Device,
    pipeline: &wgpu::ComputePipeline,
    entries: &[(u32, &wgpu::Buffer)],
) -> wgpu::BindGroup {
    bind_group_with_layout(device, &pipeline.get_bind_group_layout(0), entries)
}

fn bind_group_with_layout(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    entries: &[(u32, &wgpu::Buffer)],
) -> wgpu::BindGroup {
    let entries: Vec<_> = entries
        .iter()
        .map(|&(binding, buffer)| wgpu::BindGroupEntry {
            binding,
            resource: buffer.as_entire_binding(),
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout,
        entries: &entries,
    })
}

fn storage(
    device: &wgpu::Device,
    label: &str,
    size: u64,
    extra: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage: wgpu::BufferUsages::STORAGE | extra,
        mapped_at_creation: false,
    })
}

/// The adapter: `WGPU_ADAPTER_NAME` / `WGPU_BACKEND` pick one if set, else the
/// high-performance one.
fn open_device() -> Result<(wgpu::Device, wgpu::Queue, String, wgpu::Limits, bool), BuildError> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
        &instance, None,
    ))
    .map_err(|e| {
        backend_error(format!(
            "no GPU adapter found ({e}); install a Vulkan driver (on Debian, \
             `apt-get install mesa-vulkan-drivers` gives lavapipe, a CPU implementation)"
        ))
    })?;
    let info = adapter.get_info();
    let adapter_name = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
    // The adapter's own limits instead of the defaults (128 MiB storage bindings, 256 MiB
    // buffers): large scenes fit where the device allows.
    let limits = adapter.limits();
    let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
    let features = if timestamps {
        wgpu::Features::TIMESTAMP_QUERY
    } else {
        wgpu::Features::empty()
    };
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("droplet"),
        required_features: features,
        required_limits: limits.clone(),
        experimental_features: Default::default(),
        memory_hints: wgpu::MemoryHints::Performance,
        trace: Default::default(),
    }))
    .map_err(|e| backend_error(format!("the adapter {adapter_name} refused a device: {e}")))?;
    Ok((device, queue, adapter_name, limits, timestamps))
}

impl GpuBackend {
    /// Builds the backend from `setup` on the first suitable adapter: refuses, by name,
    /// what it does not implement ([`check_supported`]), and a scene whose buffers exceed
    /// the device's limits.
    pub fn new(setup: Setup) -> Result<Self, BuildError> {
        if setup.positions.len() != setup.velocities.len() {
            return Err(BuildError::InvalidSetup(format!(
                "{} positions but {} velocities",
                setup.positions.len(),
                setup.velocities.len()
            )));
        }
        check_supported(&setup.params, setup.wall_model(), setup.has_obstacles())?;
        let n = u32::try_from(setup.len())
            .ok()
            .filter(|&n| n < u32::MAX / 2)
            .ok_or_else(|| backend_error(format!("{} particles are too many", setup.len())))?;
        let (device, queue, adapter, limits, has_timestamps) = open_device()?;
        let binding = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        let largest = 16 * u64::from(n.max(1));
        if largest > binding {
            return Err(backend_error(format!(
                "{n} particles need storage buffers of {largest} bytes; the adapter {adapter} \
                 binds at most {binding} bytes"
            )));
        }
        let max_dim = limits.max_compute_workgroups_per_dimension;
        // Dispatches split over x and y: y must fit too.
        if groups(n, max_dim).1 > max_dim {
            return Err(backend_error(format!(
                "{n} particles need more workgroups than the adapter dispatches ({max_dim} per \
                 dimension)"
            )));
        }
        let pipelines = Self::pipelines(&device);
        let buffers = Self::particle_buffers(&device, &setup, n, max_dim);
        let reduce = bind_group(
            &device,
            &pipelines.reduce,
            &[
                (0, &buffers.reduce_params),
                (1, &buffers.partials),
                (2, &buffers.total),
            ],
        );
        let shape = GridShape::new(&setup.container, setup.params.support_radius, binding / 4)?;
        let grid = Self::grid(&device, &pipelines, &buffers, shape, max_dim);
        let dfsph = (setup.params.pressure_solver == PressureSolver::Dfsph).then(|| {
            let (gx, gy) = groups(n, max_dim);
            let mut d = dfsph_gpu::Dfsph::new(&device, &setup.params, n, gx * gy);
            d.bind(&device, &buffers, &grid);
            d
        });
        let timestamps = has_timestamps.then(|| Timestamps {
            set: device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("stage timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count: QUERIES,
            }),
            resolve: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamp resolve"),
                size: 8 * u64::from(QUERIES),
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
            period_ns: queue.get_timestamp_period(),
        });
        let max_speed = setup
            .velocities
            .iter()
            .map(|v| v.length())
            .fold(0.0, Real::max);
        let mut backend = Self {
            device,
            queue,
            adapter,
            limits,
            pipelines,
            buffers,
            grid,
            reduce,
            timestamps,
            n,
            ids_current: 0,
            params: setup.params,
            container: setup.container,
            gravity_mode: setup.gravity,
            camera_up: Vec3A::Y,
            step: 0,
            time: 0.0,
            last_report: StepReport::default(),
            max_speed,
            max_acceleration: 0.0,
            average_neighbours: 0.0,
            timings: StageTimings::default(),
            cache: Mutex::new(None),
            dfsph,
            prefetch: Mutex::new(Prefetch::default()),
            frames_read_ahead: Default::default(),
        };
        // Sorted, with densities and pressures of the initial state, as the CPU builds it
        // (frame 0 carries real values).
        backend.sort_and_density_only();
        Ok(backend)
    }

    fn pipelines(device: &wgpu::Device) -> Pipelines {
        let common = include_str!("shaders/common.wgsl");
        let neighbours = include_str!("shaders/neighbours.wgsl");
        let partial = include_str!("shaders/partial.wgsl");
        let sort = shader(device, "sort", &[common, include_str!("shaders/sort.wgsl")]);
        let scatter = shader(
            device,
            "scatter",
            &[common, include_str!("shaders/scatter.wgsl")],
        );
        let scan = shader(device, "scan", &[include_str!("shaders/scan.wgsl")]);
        let density = shader(
            device,
            "density",
            &[common, neighbours, include_str!("shaders/density.wgsl")],
        );
        let forces = shader(
            device,
            "forces",
            &[
                common,
                neighbours,
                partial,
                include_str!("shaders/pair_terms.wgsl"),
                include_str!("shaders/walls.wgsl"),
                include_str!("shaders/forces.wgsl"),
            ],
        );
        let normals = shader(
            device,
            "normals",
            &[common, neighbours, include_str!("shaders/normals.wgsl")],
        );
        let reduce = shader(
            device,
            "reduce",
            &[partial, include_str!("shaders/reduce.wgsl")],
        );
        Pipelines {
            count: pipeline(device, &sort, "count_cells"),
            scan: pipeline(device, &scan, "scan_blocks"),
            add: pipeline(device, &scan, "add_offsets"),
            scatter: pipeline(device, &scatter, "scatter"),
            density: pipeline(device, &density, "compute_densities"),
            forces: pipeline(device, &forces, "forces_and_integrate"),
            normals: pipeline(device, &normals, "surface_normals"),
            reduce: pipeline(device, &reduce, "reduce_partials"),
        }
    }

    fn particle_buffers(
        device: &wgpu::Device,
        setup: &Setup,
        n: u32,
        max_dim: u32,
    ) -> ParticleBuffers {
        use wgpu::BufferUsages as U;
        let copy = U::COPY_SRC | U::COPY_DST;
        let x0: Vec<[f32; 4]> = setup
            .positions
            .iter()
            .map(|p| [p.x, p.y, p.z, 0.0])
            .collect();
        let v0: Vec<[f32; 4]> = setup
            .velocities
            .iter()
            .map(|v| [v.x, v.y, v.z, 0.0])
            .collect();
        let ids0: Vec<u32> = (0..n).collect();
        let init = |label: &str, bytes: &[u8], len: u64| {
            if bytes.is_empty() {
                storage(device, label, len, copy)
            } else {
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents: bytes,
                    usage: U::STORAGE | copy,
                })
            }
        };
        let n64 = u64::from(n);
        let (gx, gy) = groups(n, max_dim);
        let partial_count = u64::from(gx * gy);
        let psize = std::mem::size_of::<Partial>() as u64;
        ParticleBuffers {
            x: [
                init("x A", bytemuck::cast_slice(&x0), 16 * n64),
                storage(device, "x B", 16 * n64, copy),
            ],
            v: [
                init("v A", bytemuck::cast_slice(&v0), 16 * n64),
                storage(device, "v B", 16 * n64, copy),
            ],
            ids: [
                init("ids 0", bytemuck::cast_slice(&ids0), 4 * n64),
                storage(device, "ids 1", 4 * n64, copy),
            ],
            rho_p: storage(device, "density and pressure", 8 * n64, copy),
            normals: storage(device, "surface normals", 16 * n64, U::empty()),
            cell_of: storage(device, "cell of", 4 * n64, U::empty()),
            rank: storage(device, "rank", 4 * n64, U::empty()),
            partials: storage(device, "partials", psize * partial_count, U::empty()),
            total: storage(device, "total", psize, U::COPY_SRC),
            reduce_params: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("reduce params"),
                contents: bytemuck::cast_slice(&[partial_count as u32, 0, 0, 0]),
                usage: U::UNIFORM,
            }),
            uniforms: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("uniforms"),
                size: std::mem::size_of::<Uniforms>() as u64,
                usage: U::UNIFORM | U::COPY_DST,
                mapped_at_creation: false,
            }),
            staging: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("frame staging"),
                size: (16 * n64).max(16),
                usage: U::MAP_READ | U::COPY_DST,
                mapped_at_creation: false,
            }),
            stats_staging: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("stats staging"),
                size: 256 + 8 * u64::from(QUERIES),
                usage: U::MAP_READ | U::COPY_DST,
                mapped_at_creation: false,
            }),
            bytes: n64 * (16 * 4 + 4 * 2 + 8 + 16 + 4 * 2 + 16) + psize * partial_count,
        }
    }

    fn grid(
        device: &wgpu::Device,
        p: &Pipelines,
        b: &ParticleBuffers,
        shape: GridShape,
        max_dim: u32,
    ) -> Grid {
        let cells = shape.cells();
        let counts = storage(
            device,
            "cell counts",
            4 * u64::from(cells),
            wgpu::BufferUsages::COPY_DST,
        );
        let mut bytes = 4 * u64::from(cells);
        // Level 0 scans the counts into the cell starts; level k + 1 scans level k's block
        // totals, until one block holds everything.
        let mut levels: Vec<ScanLevel> = Vec::new();
        let mut len = cells;
        loop {
            let blocks = len.div_ceil(WG);
            let g = groups(len, max_dim);
            let output = storage(
                device,
                "scan output",
                4 * u64::from(len),
                wgpu::BufferUsages::empty(),
            );
            let sums = storage(
                device,
                "scan sums",
                4 * u64::from(g.0 * g.1),
                wgpu::BufferUsages::empty(),
            );
            bytes += 4 * u64::from(len) + 4 * u64::from(g.0 * g.1);
            let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("scan params"),
                contents: bytemuck::cast_slice(&[len, 0, 0, 0]),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let input = levels.last().map_or(&counts, |l| &l.sums);
            let scan = bind_group(
                device,
                &p.scan,
                &[(0, &params), (1, input), (2, &output), (3, &sums)],
            );
            levels.push(ScanLevel {
                len,
                groups: g,
                sums,
                output,
                scan,
                add: None,
            });
            if blocks <= 1 {
                break;
            }
            len = blocks;
        }
        // Now each level below the top adds the scanned totals of the level above.
        for k in 0..levels.len().saturating_sub(1) {
            let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("add params"),
                contents: bytemuck::cast_slice(&[levels[k].len, 0, 0, 0]),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let add = bind_group(
                device,
                &p.add,
                &[
                    (0, &params),
                    (4, &levels[k + 1].output),
                    (5, &levels[k].output),
                ],
            );
            levels[k].add = Some(add);
        }
        let starts = &levels[0].output;
        let count = bind_group(
            device,
            &p.count,
            &[
                (0, &b.uniforms),
                (1, &b.x[0]),
                (2, &counts),
                (3, &b.cell_of),
                (4, &b.rank),
            ],
        );
        let scatter = [0, 1].map(|parity| {
            bind_group(
                device,
                &p.scatter,
                &[
                    (0, &b.uniforms),
                    (1, &b.x[0]),
                    (2, &b.v[0]),
                    (3, &b.ids[parity]),
                    (4, starts),
                    (5, &b.cell_of),
                    (6, &b.rank),
                    (7, &b.x[1]),
                    (8, &b.v[1]),
                    (9, &b.ids[1 - parity]),
                ],
            )
        });
        let density = bind_group(
            device,
            &p.density,
            &[
                (0, &b.uniforms),
                (1, &b.x[1]),
                (2, &counts),
                (3, starts),
                (4, &b.rho_p),
            ],
        );
        let forces = bind_group(
            device,
            &p.forces,
            &[
                (0, &b.uniforms),
                (1, &b.x[1]),
                (2, &b.v[1]),
                (3, &counts),
                (4, starts),
                (5, &b.rho_p),
                (6, &b.x[0]),
                (7, &b.v[0]),
                (8, &b.partials),
                (9, &b.normals),
            ],
        );
        let normals = bind_group(
            device,
            &p.normals,
            &[
                (0, &b.uniforms),
                (1, &b.x[1]),
                (2, &counts),
                (3, starts),
                (4, &b.rho_p),
                (5, &b.normals),
            ],
        );
        Grid {
            shape,
            counts,
            levels,
            count,
            scatter,
            density,
            forces,
            normals,
            bytes,
        }
    }

    /// The uniforms of a step with time step `dt`, the container's current pose for the
    /// clamp and `walls`' pose for DFSPH's half spaces; `divergence_dt` is the time step of
    /// DFSPH's divergence solve (the last step's).
    fn uniforms(&self, dt: Real, walls: &CubeBox, divergence_dt: Real) -> Uniforms {
        let p = &self.params;
        let h = p.support_radius;
        let (poly6, spiky, visc) = (Poly6::new(h), Spiky::new(h), Viscosity::new(h));
        let cubic = CubicSpline::new(h);
        let c = &self.container;
        // As CubeBox::frame builds them.
        let col = |m: Mat3A, k: usize| {
            let v = m.col(k);
            [v.x, v.y, v.z, 0.0]
        };
        let rotations = |b: &CubeBox| {
            let to_box = Mat3A::from_quat(b.orientation.inverse());
            let to_world = Mat3A::from_quat(b.orientation);
            (
                [col(to_box, 0), col(to_box, 1), col(to_box, 2)],
                [col(to_world, 0), col(to_world, 1), col(to_world, 2)],
            )
        };
        let (to_box, to_world) = rotations(c);
        let (wall_to_box, wall_to_world) = rotations(walls);
        let g = self.gravity();
        let s = &self.grid.shape;
        Uniforms {
            n: self.n,
            cells: s.cells(),
            dims: s.dims,
            eos: match p.pressure_solver {
                PressureSolver::Wcsph => 1,
                _ => 0,
            },
            pressure_force: match p.pressure_solver {
                PressureSolver::Wcsph => 1,
                _ => 0,
            },
            viscosity_kernel: match p.viscosity_kernel {
                ViscosityKernel::Muller2003 => 0,
                ViscosityKernel::Poly6 => 1,
                ViscosityKernel::Ihmsen2014 => 2,
            },
            clamp_negative: p.clamp_negative_pressure as u32,
            surface: match p.surface_tension_method {
                _ if p.surface_tension <= 0.0 => 0,
                SurfaceTensionMethod::Akinci2013 => 2,
                // check_supported lets only these two through with sigma > 0.
                _ => 1,
            },
            pad: [0; 2],
            origin: [s.origin.x, s.origin.y, s.origin.z, 1.0 / s.cell_size],
            kernel: [h, h * h, poly6.normalisation(), poly6.gradient_norm()],
            kernel2: [
                spiky.gradient_factor_norm(),
                visc.laplacian_norm(),
                1e-6 * h,
                p.particle_mass,
            ],
            material: [
                p.rest_density,
                p.stiffness,
                p.rest_density * p.sound_speed * p.sound_speed / 7.0,
                p.viscosity,
            ],
            surface_dt: [p.surface_tension, p.surface_threshold, dt, c.restitution],
            gravity: [g.x, g.y, g.z, 0.0],
            box_center: [c.center.x, c.center.y, c.center.z, c.half_size],
            omega: [
                c.angular_velocity.x,
                c.angular_velocity.y,
                c.angular_velocity.z,
                0.0,
            ],
            to_box,
            to_world,
            cubic: [
                cubic.normalisation(),
                cubic.inverse_support_radius(),
                droplet::viscosity::EPSILON * h * h,
                dfsph::alpha_floor(p.particle_mass, &cubic),
            ],
            dfsph: [
                divergence_dt,
                divergence_dt / dt,
                // Boundary particles are refused, so the walls are always half spaces.
                1.0,
                dfsph::MIN_DIVERGENCE_NEIGHBOURS as f32,
            ],
            viscous: [droplet::viscosity::FACTOR, 0.0, 0.0, 0.0],
            akinci: {
                let (norm, offset) = CohesionSpline::new(h, p.particle_mass).constants();
                let gamma = akinci_gamma(p.surface_tension, p.particle_mass, p.rest_density, h);
                [
                    gamma,
                    norm,
                    offset,
                    p.surface_threshold * p.surface_threshold,
                ]
            },
            wall_to_box,
            wall_to_world,
        }
    }

    fn timestamp_writes(&self, pass: u32) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        self.timestamps
            .as_ref()
            .map(|t| wgpu::ComputePassTimestampWrites {
                query_set: &t.set,
                beginning_of_pass_write_index: Some(2 * pass),
                end_of_pass_write_index: Some(2 * pass + 1),
            })
    }

    fn dispatch(pass: &mut wgpu::ComputePass<'_>, (x, y): (u32, u32)) {
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Stage 1: counts, prefix sum, scatter (ids from `ids_current` to the other buffer);
    /// DFSPH's warm-start pressures with them.
    fn encode_sort(&self, encoder: &mut wgpu::CommandEncoder, dfsph: Option<&dfsph_gpu::Dfsph>) {
        let max_dim = self.limits.max_compute_workgroups_per_dimension;
        let particles = groups(self.n, max_dim);
        encoder.clear_buffer(&self.grid.counts, 0, None);
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("grid and sort"),
            timestamp_writes: self.timestamp_writes(0),
        });
        pass.set_pipeline(&self.pipelines.count);
        pass.set_bind_group(0, &self.grid.count, &[]);
        Self::dispatch(&mut pass, particles);
        pass.set_pipeline(&self.pipelines.scan);
        for level in &self.grid.levels {
            pass.set_bind_group(0, &level.scan, &[]);
            Self::dispatch(&mut pass, level.groups);
        }
        pass.set_pipeline(&self.pipelines.add);
        for level in self.grid.levels.iter().rev() {
            if let Some(add) = &level.add {
                pass.set_bind_group(0, add, &[]);
                Self::dispatch(&mut pass, level.groups);
            }
        }
        pass.set_pipeline(&self.pipelines.scatter);
        pass.set_bind_group(0, &self.grid.scatter[self.ids_current], &[]);
        Self::dispatch(&mut pass, particles);
        drop(pass);
        if let Some(d) = dfsph {
            d.encode_scatter(encoder, particles);
        }
    }

    /// Stage 2: the density pass (DFSPH's, with `G_i` and `alpha_i`, if given).
    fn encode_density(&self, encoder: &mut wgpu::CommandEncoder, dfsph: Option<&dfsph_gpu::Dfsph>) {
        let max_dim = self.limits.max_compute_workgroups_per_dimension;
        if let Some(d) = dfsph {
            d.encode_density(encoder, groups(self.n, max_dim), self.timestamp_writes(1));
        } else {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("density"),
                timestamp_writes: self.timestamp_writes(1),
            });
            pass.set_pipeline(&self.pipelines.density);
            pass.set_bind_group(0, &self.grid.density, &[]);
            Self::dispatch(&mut pass, groups(self.n, max_dim));
        }
        let p = &self.params;
        if p.surface_tension > 0.0 && p.surface_tension_method == SurfaceTensionMethod::Akinci2013 {
            // Akinci's normals, from the densities just summed (the force passes read the
            // neighbours').
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("surface normals"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipelines.normals);
            pass.set_bind_group(0, &self.grid.normals, &[]);
            Self::dispatch(&mut pass, groups(self.n, max_dim));
        }
    }

    /// The initial sort and density pass of a new backend; the sorted copy becomes the
    /// state.
    fn sort_and_density_only(&mut self) {
        let dt = self.params.time_step;
        let u = self.uniforms(dt, &self.container, dt);
        self.queue
            .write_buffer(&self.buffers.uniforms, 0, bytemuck::bytes_of(&u));
        let mut encoder = self.device.create_command_encoder(&Default::default());
        if self.n > 0 {
            self.encode_sort(&mut encoder, self.dfsph.as_ref());
            self.encode_density(&mut encoder, self.dfsph.as_ref());
            let bytes = 16 * u64::from(self.n);
            encoder.copy_buffer_to_buffer(&self.buffers.x[1], 0, &self.buffers.x[0], 0, bytes);
            encoder.copy_buffer_to_buffer(&self.buffers.v[1], 0, &self.buffers.v[0], 0, bytes);
            self.ids_current = 1 - self.ids_current;
        }
        self.queue.submit([encoder.finish()]);
        let _ = self.device.poll(wgpu::PollType::wait_indefinitely());
        self.invalidate();
    }

    fn invalidate(&self) {
        if let Ok(mut c) = self.cache.lock() {
            *c = None;
        }
    }

    /// Maps `buffer` (MAP_READ), copies out `len` bytes and unmaps it.
    fn map_read(&self, buffer: &wgpu::Buffer, len: u64) -> Vec<u8> {
        self.map_read_after(buffer, len, None)
    }

    /// [`GpuBackend::map_read`] waiting only for `submission` (and those before it) where
    /// given, else for every submission so far.
    fn map_read_after(
        &self,
        buffer: &wgpu::Buffer,
        len: u64,
        submission: Option<wgpu::SubmissionIndex>,
    ) -> Vec<u8> {
        let slice = buffer.slice(0..len.max(4));
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        let _ = self.device.poll(wgpu::PollType::Wait {
            submission_index: submission,
            timeout: None,
        });
        let ok = matches!(rx.recv(), Ok(Ok(())));
        let out = if ok {
            slice
                .get_mapped_range()
                .map(|view| view[..len as usize].to_vec())
                .unwrap_or_default()
        } else {
            Vec::new()
        };
        if ok {
            buffer.unmap();
        }
        out
    }

    /// Copies `len` bytes of `src` through the staging buffer.
    fn read_buffer(&self, src: &wgpu::Buffer, len: u64) -> Vec<u8> {
        if len == 0 {
            return Vec::new();
        }
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(src, 0, &self.buffers.staging, 0, len);
        self.queue.submit([encoder.finish()]);
        self.map_read(&self.buffers.staging, len)
    }

    /// The state in slot order (read back once per step at most, cached).
    fn state(&self) -> Arc<State> {
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(s) = cache.as_ref() {
            return s.clone();
        }
        if let Some(state) = self.take_staged() {
            let state = Arc::new(state);
            *cache = Some(state.clone());
            return state;
        }
        let n = u64::from(self.n);
        let b = &self.buffers;
        let fetch = |buffer: &wgpu::Buffer, bytes: u64| self.read_buffer(buffer, bytes * n);
        let x = fetch(&b.x[0], 16);
        let v = fetch(&b.v[0], 16);
        let ids = fetch(&b.ids[self.ids_current], 4);
        let rho_p = fetch(&b.rho_p, 8);
        let state = Arc::new(State {
            x: bytemuck::pod_collect_to_vec(&x),
            v: bytemuck::pod_collect_to_vec(&v),
            ids: bytemuck::pod_collect_to_vec(&ids),
            rho_p: bytemuck::pod_collect_to_vec(&rho_p),
        });
        *cache = Some(state.clone());
        state
    }

    /// If a frame was asked for ahead, copies the state after the step just submitted
    /// (the step `step`) into the prefetch buffer in a submission of its own and maps it
    /// without waiting (see [`Prefetch`]).
    fn stage_frame(&self, step: u64) {
        let mut p = self.prefetch.lock().unwrap_or_else(|e| e.into_inner());
        if !std::mem::take(&mut p.wanted) || self.n == 0 {
            return;
        }
        Self::discard_staged(&mut p);
        let n = u64::from(self.n);
        let buffer = p
            .buffer
            .get_or_insert_with(|| {
                self.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("frame prefetch"),
                    size: 44 * n,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            })
            .clone();
        let b = &self.buffers;
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(&b.x[0], 0, &buffer, 0, 16 * n);
        encoder.copy_buffer_to_buffer(&b.v[0], 0, &buffer, 16 * n, 16 * n);
        encoder.copy_buffer_to_buffer(&b.ids[self.ids_current], 0, &buffer, 32 * n, 4 * n);
        encoder.copy_buffer_to_buffer(&b.rho_p, 0, &buffer, 36 * n, 8 * n);
        let submission = self.queue.submit([encoder.finish()]);
        let outcome = Arc::new(Mutex::new(None));
        let o = outcome.clone();
        buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            if let Ok(mut o) = o.lock() {
                *o = Some(r.is_ok());
            }
        });
        p.pending = Some((step, submission, outcome));
    }

    /// Unmaps a staged frame nobody read (a pending map is aborted; a failed one left
    /// nothing mapped).
    fn discard_staged(p: &mut Prefetch) {
        if let Some((_, _, outcome)) = p.pending.take()
            && outcome.lock().map_or(true, |o| *o != Some(false))
            && let Some(b) = &p.buffer
        {
            b.unmap();
        }
    }

    /// The staged state of the current step, if one was prefetched (waits for its copy
    /// only if it is still running).
    fn take_staged(&self) -> Option<State> {
        let mut p = self.prefetch.lock().unwrap_or_else(|e| e.into_inner());
        let (step, submission, outcome) = p.pending.clone()?;
        if step != self.step {
            Self::discard_staged(&mut p);
            return None;
        }
        let _ = self.device.poll(wgpu::PollType::Wait {
            submission_index: Some(submission),
            timeout: None,
        });
        let mapped = outcome.lock().is_ok_and(|o| *o == Some(true));
        let buffer = p.buffer.clone()?;
        let state = if mapped {
            let n = self.n as usize;
            buffer.slice(..).get_mapped_range().ok().map(|view| State {
                x: bytemuck::pod_collect_to_vec(&view[..16 * n]),
                v: bytemuck::pod_collect_to_vec(&view[16 * n..32 * n]),
                ids: bytemuck::pod_collect_to_vec(&view[32 * n..36 * n]),
                rho_p: bytemuck::pod_collect_to_vec(&view[36 * n..44 * n]),
            })
        } else {
            None
        };
        Self::discard_staged(&mut p);
        if state.is_some() {
            self.frames_read_ahead
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        state
    }

    /// Frames served from a read-back started with their step ([`Backend::prefetch_frame`]).
    pub fn frames_read_ahead(&self) -> u64 {
        self.frames_read_ahead
            .load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The current state read back now, by the path without prefetch and without the
    /// cache (the tests' reference for prefetched frames).
    #[doc(hidden)]
    pub fn frame_read_now(&self) -> Frame {
        if let Ok(mut c) = self.cache.lock() {
            *c = None;
        }
        let prefetched = std::mem::take(
            &mut self
                .prefetch
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .pending,
        );
        let frame = self.frame();
        if let Some(p) = prefetched {
            self.prefetch
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .pending = Some(p);
        }
        frame
    }

    /// The adapter: name, API and type.
    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    /// Whether the stage timings are GPU timestamps (the adapter has
    /// `TIMESTAMP_QUERY`); without them the whole step's wall time is billed to `forces`.
    pub fn has_timestamps(&self) -> bool {
        self.timestamps.is_some()
    }

    /// GPU memory the backend allocated (bytes): particle buffers, grid and scan levels,
    /// staging.
    pub fn gpu_memory_bytes(&self) -> u64 {
        let prefetch = self
            .prefetch
            .lock()
            .map_or(0, |p| p.buffer.as_ref().map_or(0, |b| b.size()));
        self.buffers.bytes + self.grid.bytes + self.dfsph.as_ref().map_or(0, |d| d.bytes) + prefetch
    }

    /// The adaptive time step (if enabled), as the CPU's `adapt_time_step`: the CFL bound
    /// with the current speeds, Monaghan's force bound with the last step's accelerations,
    /// the viscous bound, clamped to the configured range.
    fn adapt_time_step(&mut self) {
        if let Some(dt) = self
            .params
            .adapted_time_step(self.max_speed, self.max_acceleration)
        {
            self.params.time_step = dt;
        }
    }

    /// The seed's and WCSPH's step: the adaptive time step on the host, the box turned,
    /// four passes, the step's figures read back (32 bytes, and the timestamps).
    fn step_state_equation(&mut self) -> Result<StepReport, BlowUp> {
        let t0 = Instant::now();
        self.adapt_time_step();
        let dt = self.params.time_step;
        self.container.advance(dt);
        let u = self.uniforms(dt, &self.container, dt);
        self.queue
            .write_buffer(&self.buffers.uniforms, 0, bytemuck::bytes_of(&u));
        let mut encoder = self.device.create_command_encoder(&Default::default());
        let max_dim = self.limits.max_compute_workgroups_per_dimension;
        if self.n > 0 {
            self.encode_sort(&mut encoder, None);
            self.encode_density(&mut encoder, None);
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("forces and integration"),
                    timestamp_writes: self.timestamp_writes(2),
                });
                pass.set_pipeline(&self.pipelines.forces);
                pass.set_bind_group(0, &self.grid.forces, &[]);
                Self::dispatch(&mut pass, groups(self.n, max_dim));
            }
            self.encode_reduce(&mut encoder, self.timestamp_writes(3));
            self.encode_timestamps(&mut encoder, QUERIES);
        }
        let submission = self.queue.submit([encoder.finish()]);
        if self.n > 0 {
            self.ids_current = 1 - self.ids_current;
        }
        self.invalidate();
        self.stage_frame(self.step + 1);
        let (total, ticks) = self.read_figures(Some(submission));
        match (&self.timestamps, ticks) {
            (Some(t), Some(ticks)) => {
                let seconds = |k: usize| t.seconds(&ticks, k);
                self.timings.grid_and_sort += seconds(0);
                self.timings.density += seconds(1);
                self.timings.forces += seconds(2);
                self.timings.integration += seconds(3);
            }
            _ => self.timings.forces += t0.elapsed().as_secs_f64(),
        }
        self.finish_step(dt, total, None, None)
    }

    /// The reduce pass over the per-workgroup figures and their copy to the staging
    /// buffer.
    fn encode_reduce(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("reduce"),
                timestamp_writes: timestamps,
            });
            pass.set_pipeline(&self.pipelines.reduce);
            pass.set_bind_group(0, &self.reduce, &[]);
            pass.dispatch_workgroups(1, 1, 1);
        }
        let psize = std::mem::size_of::<Partial>() as u64;
        encoder.copy_buffer_to_buffer(
            &self.buffers.total,
            0,
            &self.buffers.stats_staging,
            0,
            psize,
        );
    }

    /// Resolves the first `queries` timestamps into the staging buffer (at byte 256).
    fn encode_timestamps(&self, encoder: &mut wgpu::CommandEncoder, queries: u32) {
        if let Some(t) = &self.timestamps {
            encoder.resolve_query_set(&t.set, 0..queries, &t.resolve, 0);
            encoder.copy_buffer_to_buffer(
                &t.resolve,
                0,
                &self.buffers.stats_staging,
                256,
                8 * u64::from(queries),
            );
        }
    }

    /// The reduced figures and the timestamps' ticks from the staging buffer (waits for
    /// `submission`, the one that copied them, where given; else for the GPU).
    fn read_figures(
        &self,
        submission: Option<wgpu::SubmissionIndex>,
    ) -> (Partial, Option<Vec<u64>>) {
        let bytes = if self.n > 0 {
            self.map_read_after(
                &self.buffers.stats_staging,
                256 + 8 * u64::from(QUERIES),
                submission,
            )
        } else {
            Vec::new()
        };
        let total: Partial = bytes
            .get(..std::mem::size_of::<Partial>())
            .map(bytemuck::pod_read_unaligned)
            .unwrap_or(Partial {
                first_bad: u32::MAX,
                ..Partial::default()
            });
        let ticks = bytes
            .get(256..256 + 8 * QUERIES as usize)
            .map(bytemuck::pod_collect_to_vec);
        (total, ticks)
    }

    /// The step's report from its figures: the adaptive step's inputs kept, the count and
    /// clock advanced, the blow-up checks.
    fn finish_step(
        &mut self,
        dt: Real,
        total: Partial,
        density_solve: Option<SolveReport>,
        divergence_solve: Option<SolveReport>,
    ) -> Result<StepReport, BlowUp> {
        self.max_speed = total.max_speed;
        self.max_acceleration = total.max_acceleration;
        self.average_neighbours = f64::from(total.neighbours) / f64::from(self.n.max(1));
        self.step += 1;
        self.time += dt as f64;
        let cfl = self.params.cfl_time_step(total.max_speed);
        let report = StepReport {
            max_speed: total.max_speed,
            max_density_error: total.max_density_error,
            average_density_error: total.sum_density_error / self.n.max(1) as Real,
            time_step: dt,
            density_solve,
            divergence_solve,
            cfl_exceeded: dt > cfl,
            cfl_time_step: cfl,
            wall_clamps: total.wall_clamps as usize,
            ..StepReport::default()
        };
        self.last_report = report;
        self.blow_up(total.first_bad, &report)?;
        Ok(report)
    }

    fn blow_up(&self, bad: u32, report: &StepReport) -> Result<(), BlowUp> {
        let dt = self.params.time_step;
        let h = self.params.support_radius;
        let cause = |runaway: bool| {
            self.params
                .blow_up_cause(report.cfl_exceeded, report.max_speed, runaway)
        };
        let runaway = report.max_speed * dt > h;
        if bad == u32::MAX && !runaway {
            return Ok(());
        }
        let s = self.state();
        let vec = |a: [f32; 4]| Vec3A::new(a[0], a[1], a[2]);
        if bad != u32::MAX {
            let k = bad as usize;
            return Err(BlowUp::non_finite(
                (self.step, self.time),
                s.ids.get(k).copied().unwrap_or(0),
                vec(s.x[k]),
                vec(s.v[k]),
                cause(false),
            ));
        }
        let slot =
            s.v.iter()
                .position(|&v| vec(v).length() * dt > h)
                .unwrap_or(0);
        Err(BlowUp::runaway(
            (self.step, self.time),
            s.ids.get(slot).copied().unwrap_or(0),
            vec(s.v[slot]).length(),
            (dt, h),
            cause(true),
        ))
    }
}

impl Backend for GpuBackend {
    fn name(&self) -> &'static str {
        BackendKind::Gpu.name()
    }

    fn capabilities(&self) -> Capabilities {
        capabilities()
    }

    /// One step: the seed's and WCSPH's (below) or DFSPH's (`dfsph_gpu.rs`).
    fn step(&mut self) -> Result<StepReport, BlowUp> {
        if self.dfsph.is_some() && self.n > 0 {
            self.step_dfsph()
        } else {
            self.step_state_equation()
        }
    }

    fn prefetch_frame(&mut self) {
        if let Ok(mut p) = self.prefetch.lock() {
            p.wanted = true;
        }
    }

    fn frame(&self) -> Frame {
        let s = self.state();
        let n = (self.n as usize).min(s.ids.len());
        Frame::in_id_order(self.step, self.time, &s.ids[..n], |k| {
            let (x, v) = (s.x[k], s.v[k]);
            (
                [x[0], x[1], x[2]],
                [v[0], v[1], v[2]],
                s.rho_p[k][0],
                s.rho_p[k][1],
            )
        })
    }

    fn apply(&mut self, control: Control) -> Result<(), BuildError> {
        match control {
            Control::Gravity(mode) => self.gravity_mode = mode,
            Control::CameraUp(up) => {
                let largest = up.abs().max_element();
                if up.is_finite() && largest > 0.0 {
                    self.camera_up = (up / largest).normalize();
                }
            }
            Control::BoxPose {
                orientation,
                angular_velocity,
            } => {
                let largest = Vec4::from(orientation).abs().max_element();
                if orientation.is_finite() && largest > 0.0 {
                    self.container.orientation = (orientation / largest).normalize();
                }
                self.container.angular_velocity = angular_velocity;
            }
            Control::Params(params) => {
                check_supported(&params, WallModel::Planes, false)?;
                let dfsph = |p: &Params| p.pressure_solver == PressureSolver::Dfsph;
                if dfsph(&params) != dfsph(&self.params) {
                    return Err(BuildError::Unsupported {
                        backend: BACKEND,
                        what: "switching to or from the pressure solver \"dfsph\" while running"
                            .into(),
                        supported: "a new backend built for the other solver".into(),
                    });
                }
                if params.support_radius != self.params.support_radius {
                    let binding = self
                        .limits
                        .max_storage_buffer_binding_size
                        .min(self.limits.max_buffer_size);
                    let shape =
                        GridShape::new(&self.container, params.support_radius, binding / 4)?;
                    self.grid = Self::grid(
                        &self.device,
                        &self.pipelines,
                        &self.buffers,
                        shape,
                        self.limits.max_compute_workgroups_per_dimension,
                    );
                    if self.dfsph.is_some() {
                        // The walls' table is per support radius (the warm start is lost).
                        let (gx, gy) =
                            groups(self.n, self.limits.max_compute_workgroups_per_dimension);
                        let mut d = dfsph_gpu::Dfsph::new(&self.device, &params, self.n, gx * gy);
                        d.bind(&self.device, &self.buffers, &self.grid);
                        self.dfsph = Some(d);
                    }
                }
                self.params = params;
            }
            _ => {
                return Err(BuildError::Unsupported {
                    backend: BACKEND,
                    what: format!("the control {control:?}"),
                    supported: "gravity, camera up, box pose, parameters".into(),
                });
            }
        }
        Ok(())
    }

    fn params(&self) -> &Params {
        &self.params
    }

    fn container(&self) -> &CubeBox {
        &self.container
    }

    fn gravity_mode(&self) -> GravityMode {
        self.gravity_mode
    }

    fn gravity(&self) -> Vec3A {
        match self.gravity_mode {
            GravityMode::Fixed(g) => g,
            GravityMode::Off => Vec3A::ZERO,
            GravityMode::FollowCamera { magnitude } => -magnitude * self.camera_up,
        }
    }

    fn len(&self) -> usize {
        self.n as usize
    }

    fn step_count(&self) -> u64 {
        self.step
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn last_report(&self) -> StepReport {
        self.last_report
    }

    fn timings(&self) -> StageTimings {
        self.timings
    }

    fn reset_timings(&mut self) {
        self.timings = StageTimings::default();
    }

    /// From a read-back of the state, summed in f64 in slot order as the CPU does.
    fn diagnostics(&self) -> Diagnostics {
        let s = self.state();
        let m = self.params.particle_mass as f64;
        let (mut momentum, mut center) = ([0.0f64; 3], [0.0f64; 3]);
        for (x, v) in s.x.iter().zip(&s.v) {
            for k in 0..3 {
                momentum[k] += m * v[k] as f64;
                center[k] += x[k] as f64;
            }
        }
        let count = (self.n as f64).max(1.0);
        let mut d = Diagnostics::default();
        d.momentum = momentum;
        d.center_of_mass = center.map(|c| c / count);
        d.particles_outside =
            s.x.iter()
                .filter(|x| !self.container.contains(Vec3A::new(x[0], x[1], x[2])))
                .count();
        d.average_neighbours = self.average_neighbours;
        d.memory_bytes = self.gpu_memory_bytes() as usize;
        d
    }

    fn boundary_positions(&self) -> Vec<[Real; 3]> {
        Vec::new()
    }

    /// The host thread that drives the GPU.
    fn threads(&self) -> usize {
        1
    }

    fn surface_flags(&self) -> Vec<u8> {
        let s = self.state();
        let mut flags = vec![0; self.n as usize];
        for (&id, v) in s.ids.iter().zip(&s.v) {
            if let Some(f) = flags.get_mut(id as usize) {
                *f = (v[3] != 0.0) as u8;
            }
        }
        flags
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The grid covers the turned box's corners: a corner of a box turned 45 degrees about
    /// z and then about x lies inside, a cell from the grid's edge or more.
    #[test]
    fn the_grid_covers_the_box_in_any_orientation() {
        let mut b = CubeBox::new(Vec3A::new(0.1, -0.2, 0.3), 1.0);
        let h = 0.05;
        let g = GridShape::new(&b, h, 1 << 30).unwrap();
        b.orientation = glam::Quat::from_rotation_x(0.7) * glam::Quat::from_rotation_z(0.8);
        let upper = g.origin + Vec3A::splat(g.dims[0] as f32 * h);
        for k in 0..8 {
            let corner = Vec3A::new(
                if k & 1 == 0 { -0.5 } else { 0.5 },
                if k & 2 == 0 { -0.5 } else { 0.5 },
                if k & 4 == 0 { -0.5 } else { 0.5 },
            );
            let x = b.center + b.orientation * corner;
            assert!(
                x.cmpge(g.origin + h).all() && x.cmple(upper - h).all(),
                "{x}"
            );
        }
    }

    /// A grid larger than a storage binding is refused with the sizes, not allocated.
    #[test]
    fn a_grid_too_large_for_the_device_is_refused_with_its_size() {
        let e = GridShape::new(&CubeBox::new(Vec3A::ZERO, 100.0), 0.001, 1 << 28).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("cells") && text.contains("support radius") && text.contains("268435456"),
            "{text}"
        );
    }

    /// Dispatches split over y once x is full, and cover every item.
    #[test]
    fn dispatches_cover_every_item_within_the_limits() {
        for (items, max_dim) in [
            (1, 65535),
            (256, 65535),
            (257, 65535),
            (10_000_000, 65535),
            (1 << 30, 65535),
            (5000, 4),
        ] {
            let (x, y) = groups(items, max_dim);
            assert!(x <= max_dim);
            assert!(u64::from(x) * u64::from(y) * u64::from(WG) >= u64::from(items));
            assert!(u64::from(x) * u64::from(y - 1) * u64::from(WG) < u64::from(items).max(1));
        }
    }
}
