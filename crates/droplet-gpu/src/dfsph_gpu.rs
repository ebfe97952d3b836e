//! DFSPH on the GPU (Bender & Koschier 2017): the buffers, pipelines and host side of the
//! step whose passes are `shaders/dfsph.wgsl`, the CPU's `solver::dfsph` pass by pass.
//!
//! A step is four submissions, each waited for:
//!
//! 1. sort (with the warm-start pressures), density with the walls' half spaces, `G_i` and
//!    `alpha_i`, the divergence solve's source and a batch of its iterations;
//! 2. more batches until the solve's `done` flag is set (the iterations' passes are no-ops
//!    once it is, so a batch may overrun without changing the result), then the divergence
//!    solve's velocity change and the non-pressure forces, whose bound `max |v + dt a|`
//!    is read back: the host chooses the step's time step from it
//!    ([`droplet::params::Params::adapted_time_step`], every backend's formula);
//! 3. `v* = v + dt a`, the density solve's source and its batches, as above;
//! 4. its velocity change, symplectic Euler and the walls, the step's figures.
//!
//! The solves stop on the same rule as the CPU's (average predicted compression at most
//! the tolerance and at least `min_iterations`, or `max_iterations`), checked on the GPU
//! after each iteration.

use super::{GpuBackend, Grid, ParticleBuffers, bind_group_with_layout, groups, storage};
use bytemuck::{Pod, Zeroable};
use droplet::kernel::CubicSpline;
use droplet::params::Params;
use droplet::report::{BlowUp, StepReport};
use droplet::solver::SolveReport;
use droplet::solver::dfsph::{JACOBI_RELAXATION, WARM_START};
use std::time::Instant;
use wgpu::util::DeviceExt;

/// Entries of the walls' table over `d` in `[0, h]`.
const WALL_TABLE: usize = 1025;

/// Iterations a batch submits after the first (which submits `max(min_iterations, 2)`).
const BATCH: u32 = 4;

/// `SolveParams` in shaders/dfsph.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
struct SolveParams {
    mode: u32,
    min_iterations: u32,
    max_iterations: u32,
    groups: u32,
    dt: [f32; 4],
    factors: [f32; 4],
}

/// `Control` in shaders/dfsph.wgsl: one per solve.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
struct Control {
    iterations: u32,
    done: u32,
    error: f32,
    converged: u32,
}

/// Which solve: the index of its `SolveParams`, `Control` and bind group.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Solve {
    Divergence = 0,
    Density = 1,
}

#[derive(Debug)]
pub(crate) struct Pipelines {
    layout: wgpu::BindGroupLayout,
    scatter: wgpu::ComputePipeline,
    density: wgpu::ComputePipeline,
    source: wgpu::ComputePipeline,
    accel: wgpu::ComputePipeline,
    update: wgpu::ComputePipeline,
    check: wgpu::ComputePipeline,
    apply: wgpu::ComputePipeline,
    nonpressure: wgpu::ComputePipeline,
    predict: wgpu::ComputePipeline,
    integrate: wgpu::ComputePipeline,
}

/// The solver's buffers and bind groups.
#[derive(Debug)]
pub(crate) struct Dfsph {
    pipelines: Pipelines,
    /// `q = p / rho^2` of both solves: 0 in state order (between steps), 1 in cell order.
    q: [wgpu::Buffer; 2],
    grad_alpha: wgpu::Buffer,
    accel: wgpu::Buffer,
    a_np: wgpu::Buffer,
    v_star: wgpu::Buffer,
    excess: wgpu::Buffer,
    solve_partials: wgpu::Buffer,
    control: wgpu::Buffer,
    control_staging: wgpu::Buffer,
    solve_params: [wgpu::Buffer; 2],
    wall_table: wgpu::Buffer,
    /// One per solve (they differ in the solve's parameters).
    bind: Option<[wgpu::BindGroup; 2]>,
    pub(crate) bytes: u64,
}

/// The layout entries of shaders/dfsph.wgsl: uniforms at 0 and 14, read-only storage at
/// the bindings in `read_only`, read-write storage elsewhere up to 22.
fn layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    let read_only = [1, 3, 4, 18, 19, 20, 21, 22];
    let entries: Vec<_> = (0..=22u32)
        .map(|binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: if binding == 0 || binding == 14 {
                    wgpu::BufferBindingType::Uniform
                } else {
                    wgpu::BufferBindingType::Storage {
                        read_only: read_only.contains(&binding),
                    }
                },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        })
        .collect();
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("dfsph"),
        entries: &entries,
    })
}

impl Dfsph {
    /// The pipelines and buffers for `n` particles (`partial_groups` workgroups per
    /// particle dispatch) with the walls' table for `params`.
    pub(crate) fn new(device: &wgpu::Device, params: &Params, n: u32, partial_groups: u32) -> Self {
        let module = super::shader(
            device,
            "dfsph",
            &[
                include_str!("shaders/common.wgsl"),
                include_str!("shaders/neighbours.wgsl"),
                include_str!("shaders/partial.wgsl"),
                include_str!("shaders/pair_terms.wgsl"),
                include_str!("shaders/walls.wgsl"),
                include_str!("shaders/dfsph.wgsl"),
            ],
        );
        let layout = layout(device);
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("dfsph"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let pipelines = Pipelines {
            scatter: pipeline("scatter_warm_start"),
            density: pipeline("dfsph_density"),
            source: pipeline("solve_source"),
            accel: pipeline("solve_accel"),
            update: pipeline("solve_update"),
            check: pipeline("solve_check"),
            apply: pipeline("solve_apply"),
            nonpressure: pipeline("nonpressure"),
            predict: pipeline("predict"),
            integrate: pipeline("dfsph_integrate"),
            layout,
        };
        use wgpu::BufferUsages as U;
        let n64 = u64::from(n);
        let copy = U::COPY_SRC | U::COPY_DST;
        let cubic = CubicSpline::new(params.support_radius);
        let h = params.support_radius;
        let table: Vec<[f32; 2]> = (0..WALL_TABLE)
            .map(|k| {
                let d = h * k as f32 / (WALL_TABLE - 1) as f32;
                [cubic.half_space_integral(d), cubic.plane_integral(d)]
            })
            .collect();
        let solve_params = [0, 1].map(|_| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("solve params"),
                size: std::mem::size_of::<SolveParams>() as u64,
                usage: U::UNIFORM | U::COPY_DST,
                mapped_at_creation: false,
            })
        });
        let groups = u64::from(partial_groups);
        Self {
            pipelines,
            q: [
                storage(device, "q A", 8 * n64, copy),
                storage(device, "q B", 8 * n64, copy),
            ],
            grad_alpha: storage(device, "G and alpha", 16 * n64, U::empty()),
            accel: storage(device, "pressure acceleration", 16 * n64, U::empty()),
            a_np: storage(device, "non-pressure acceleration", 16 * n64, U::empty()),
            v_star: storage(device, "v*", 16 * n64, U::empty()),
            excess: storage(device, "excess", 8 * n64, U::empty()),
            solve_partials: storage(device, "residual sums", 4 * groups, U::empty()),
            control: storage(device, "solve control", 32, copy),
            control_staging: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("control staging"),
                size: 32,
                usage: U::MAP_READ | U::COPY_DST,
                mapped_at_creation: false,
            }),
            solve_params,
            wall_table: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("wall table"),
                contents: bytemuck::cast_slice(&table),
                usage: U::STORAGE,
            }),
            bind: None,
            bytes: n64 * (2 * 8 + 4 * 16 + 8) + 4 * groups + 8 * WALL_TABLE as u64,
        }
    }

    /// (Re)builds the bind groups on the particle buffers and the grid's.
    pub(crate) fn bind(&mut self, device: &wgpu::Device, b: &ParticleBuffers, grid: &Grid) {
        let starts = &grid.levels[0].output;
        let bind = |solve: usize| {
            bind_group_with_layout(
                device,
                &self.pipelines.layout,
                &[
                    (0, &b.uniforms),
                    (1, &b.x[1]),
                    (2, &b.v[1]),
                    (3, &grid.counts),
                    (4, starts),
                    (5, &b.rho_p),
                    (6, &self.q[1]),
                    (7, &self.grad_alpha),
                    (8, &self.accel),
                    (9, &self.a_np),
                    (10, &self.v_star),
                    (11, &self.excess),
                    (12, &self.solve_partials),
                    (13, &self.control),
                    (14, &self.solve_params[solve]),
                    (15, &b.partials),
                    (16, &b.x[0]),
                    (17, &b.v[0]),
                    (18, &self.q[0]),
                    (19, &b.cell_of),
                    (20, &b.rank),
                    (21, &self.wall_table),
                    (22, &b.normals),
                ],
            )
        };
        self.bind = Some([bind(0), bind(1)]);
    }

    fn group(&self, solve: Solve) -> &wgpu::BindGroup {
        &self.bind.as_ref().expect("bound with the grid")[solve as usize]
    }

    fn pass<'e>(
        encoder: &'e mut wgpu::CommandEncoder,
        label: &str,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'e>>,
    ) -> wgpu::ComputePass<'e> {
        encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(label),
            timestamp_writes: timestamps,
        })
    }

    /// Dispatches `pipeline` over the particles with the bind group of `solve`.
    fn particles(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        pipeline: &wgpu::ComputePipeline,
        solve: Solve,
        dispatch: (u32, u32),
    ) {
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, self.group(solve), &[]);
        pass.dispatch_workgroups(dispatch.0, dispatch.1, 1);
    }

    /// The warm-start pressures into cell order (after the sort's scan).
    pub(crate) fn encode_scatter(&self, encoder: &mut wgpu::CommandEncoder, dispatch: (u32, u32)) {
        let mut pass = Self::pass(encoder, "dfsph warm start", None);
        self.particles(
            &mut pass,
            &self.pipelines.scatter,
            Solve::Divergence,
            dispatch,
        );
    }

    /// Density, `G_i`, `alpha_i`.
    pub(crate) fn encode_density(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        dispatch: (u32, u32),
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        let mut pass = Self::pass(encoder, "dfsph density", timestamps);
        self.particles(
            &mut pass,
            &self.pipelines.density,
            Solve::Divergence,
            dispatch,
        );
    }

    /// Writes the solve's parameters (before the submission that starts it).
    pub(crate) fn set_solve(
        &self,
        queue: &wgpu::Queue,
        solve: Solve,
        params: &Params,
        dt: f32,
        n: u32,
        partial_groups: u32,
    ) {
        let it = &params.iterative;
        let (tolerance, min) = match solve {
            Solve::Divergence => (it.divergence_tolerance, 1),
            Solve::Density => (it.density_tolerance, it.min_iterations),
        };
        let p = SolveParams {
            mode: solve as u32,
            min_iterations: min,
            max_iterations: it.max_iterations,
            groups: partial_groups,
            dt: [dt, dt * dt, tolerance, WARM_START],
            factors: [JACOBI_RELAXATION, 1.0 / n.max(1) as f32, 0.0, 0.0],
        };
        queue.write_buffer(
            &self.solve_params[solve as usize],
            0,
            bytemuck::bytes_of(&p),
        );
    }

    /// Resets the solve's control, computes its source (after `predict` for the density
    /// solve) and submits its first batch of iterations.
    pub(crate) fn encode_start(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        solve: Solve,
        params: &Params,
        dispatch: (u32, u32),
    ) {
        encoder.clear_buffer(&self.control, 16 * solve as u64, Some(16));
        let mut pass = Self::pass(encoder, "dfsph source", None);
        if solve == Solve::Density {
            self.particles(&mut pass, &self.pipelines.predict, solve, dispatch);
        }
        self.particles(&mut pass, &self.pipelines.source, solve, dispatch);
        drop(pass);
        let min = match solve {
            Solve::Divergence => 1,
            Solve::Density => params.iterative.min_iterations,
        };
        self.encode_iterations(encoder, solve, min.max(2), dispatch);
    }

    /// `count` iterations (each a no-op once the solve is done).
    pub(crate) fn encode_iterations(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        solve: Solve,
        count: u32,
        dispatch: (u32, u32),
    ) {
        let mut pass = Self::pass(encoder, "dfsph iterations", None);
        for _ in 0..count {
            self.particles(&mut pass, &self.pipelines.accel, solve, dispatch);
            self.particles(&mut pass, &self.pipelines.update, solve, dispatch);
            pass.set_pipeline(&self.pipelines.check);
            pass.dispatch_workgroups(1, 1, 1);
        }
    }

    /// The solve's report so far and whether it is done, read back (waits for the GPU).
    fn read_control(&self, gpu: &super::GpuBackend, solve: Solve) -> (SolveReport, bool) {
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(&self.control, 0, &self.control_staging, 0, 32);
        gpu.queue.submit([encoder.finish()]);
        let bytes = gpu.map_read(&self.control_staging, 32);
        let c: Control = bytes
            .get(16 * solve as usize..16 * solve as usize + 16)
            .map(bytemuck::pod_read_unaligned)
            .unwrap_or_default();
        let report = SolveReport {
            iterations: c.iterations,
            error: c.error,
            converged: c.converged != 0,
        };
        (report, c.done != 0)
    }

    /// Submits batches of iterations until the solve is done; its report.
    pub(crate) fn finish(&self, gpu: &super::GpuBackend, solve: Solve) -> SolveReport {
        let dispatch = groups(gpu.n, gpu.limits.max_compute_workgroups_per_dimension);
        loop {
            let (report, done) = self.read_control(gpu, solve);
            if done {
                return report;
            }
            let mut encoder = gpu.device.create_command_encoder(&Default::default());
            self.encode_iterations(&mut encoder, solve, BATCH, dispatch);
            gpu.queue.submit([encoder.finish()]);
        }
    }

    /// The solve's velocity change (`v` for the divergence solve, `v*` for the density
    /// solve).
    pub(crate) fn encode_apply(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        solve: Solve,
        dispatch: (u32, u32),
    ) {
        let mut pass = Self::pass(encoder, "dfsph apply", None);
        self.particles(&mut pass, &self.pipelines.apply, solve, dispatch);
    }

    /// Viscosity, colour field, gravity; the speed bound per workgroup.
    pub(crate) fn encode_nonpressure(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        dispatch: (u32, u32),
    ) {
        let mut pass = Self::pass(encoder, "dfsph non-pressure forces", None);
        self.particles(
            &mut pass,
            &self.pipelines.nonpressure,
            Solve::Divergence,
            dispatch,
        );
    }

    /// Symplectic Euler with `a = (v* - v)/dt`, the walls, the step's pressure and figures;
    /// the pressures back into state order.
    pub(crate) fn encode_integrate(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        n: u32,
        dispatch: (u32, u32),
    ) {
        {
            let mut pass = Self::pass(encoder, "dfsph integration", None);
            self.particles(
                &mut pass,
                &self.pipelines.integrate,
                Solve::Density,
                dispatch,
            );
        }
        encoder.copy_buffer_to_buffer(&self.q[1], 0, &self.q[0], 0, 8 * u64::from(n));
    }
}

impl GpuBackend {
    /// DFSPH's step (see the module docs).
    pub(super) fn step_dfsph(&mut self) -> Result<StepReport, BlowUp> {
        let t0 = Instant::now();
        let d = self
            .dfsph
            .take()
            .expect("step_dfsph runs on a DFSPH backend");
        let dispatch = groups(self.n, self.limits.max_compute_workgroups_per_dimension);
        let partial_groups = dispatch.0 * dispatch.1;
        // The divergence solve runs on the last step's time step, the walls at the pose
        // before this step's turn (as the CPU's sub-step).
        let dt_v = self.params.time_step;
        let walls = self.container;
        let u = self.uniforms(dt_v, &walls, dt_v);
        self.queue
            .write_buffer(&self.buffers.uniforms, 0, bytemuck::bytes_of(&u));
        d.set_solve(
            &self.queue,
            Solve::Divergence,
            &self.params,
            dt_v,
            self.n,
            partial_groups,
        );
        let mut encoder = self.device.create_command_encoder(&Default::default());
        self.encode_sort(&mut encoder, Some(&d));
        self.encode_density(&mut encoder, Some(&d));
        self.encode_timestamps(&mut encoder, 4);
        d.encode_start(&mut encoder, Solve::Divergence, &self.params, dispatch);
        self.queue.submit([encoder.finish()]);
        let divergence = d.finish(self, Solve::Divergence);
        let t1 = Instant::now();

        let mut encoder = self.device.create_command_encoder(&Default::default());
        d.encode_apply(&mut encoder, Solve::Divergence, dispatch);
        d.encode_nonpressure(&mut encoder, dispatch);
        self.encode_reduce(&mut encoder, None);
        let submission = self.queue.submit([encoder.finish()]);
        let (bound, _) = self.read_figures(Some(submission));
        let t2 = Instant::now();

        if let Some(dt) = self
            .params
            .adapted_time_step(bound.max_speed, self.max_acceleration)
        {
            self.params.time_step = dt;
        }
        let dt = self.params.time_step;
        self.container.advance(dt);
        let u = self.uniforms(dt, &walls, dt_v);
        self.queue
            .write_buffer(&self.buffers.uniforms, 0, bytemuck::bytes_of(&u));
        d.set_solve(
            &self.queue,
            Solve::Density,
            &self.params,
            dt,
            self.n,
            partial_groups,
        );
        let mut encoder = self.device.create_command_encoder(&Default::default());
        d.encode_start(&mut encoder, Solve::Density, &self.params, dispatch);
        self.queue.submit([encoder.finish()]);
        let density = d.finish(self, Solve::Density);
        let t3 = Instant::now();

        let mut encoder = self.device.create_command_encoder(&Default::default());
        d.encode_apply(&mut encoder, Solve::Density, dispatch);
        d.encode_integrate(&mut encoder, self.n, dispatch);
        self.encode_reduce(&mut encoder, None);
        let submission = self.queue.submit([encoder.finish()]);
        self.ids_current = 1 - self.ids_current;
        self.invalidate();
        self.stage_frame(self.step + 1);
        let (total, ticks) = self.read_figures(Some(submission));
        self.dfsph = Some(d);

        let wall = |a: Instant, b: Instant| (b - a).as_secs_f64();
        let first = wall(t0, t1);
        let solves = match (&self.timestamps, ticks) {
            (Some(t), Some(ticks)) => {
                let (sort, density) = (t.seconds(&ticks, 0), t.seconds(&ticks, 1));
                self.timings.grid_and_sort += sort;
                self.timings.density += density;
                (first - sort - density).max(0.0)
            }
            _ => first,
        };
        self.timings.pressure_solve += solves + wall(t2, t3);
        self.timings.forces += wall(t1, t2);
        self.timings.integration += t3.elapsed().as_secs_f64();
        self.finish_step(dt, total, Some(density), Some(divergence))
    }
}
