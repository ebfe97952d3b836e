// The per-step uniforms every particle kernel reads (GpuUniforms in lib.rs, same layout)
// and the helpers of the uniform grid. Concatenated in front of each particle shader.

struct Sim {
    // n: particles; cells: dim_x * dim_y * dim_z.
    n: u32,
    cells: u32,
    dim_x: u32,
    dim_y: u32,
    dim_z: u32,
    // 0: the seed's linear EOS, 1: Tait (WCSPH).
    eos: u32,
    // 0: the seed's symmetric spiky pressure force, 1: WCSPH's poly6 form.
    pressure_force: u32,
    // 0: Müller 2003's viscosity Laplacian, 1: the poly6 Laplacian, 2: Ihmsen et al. 2014.
    viscosity_kernel: u32,
    clamp_negative: u32,
    // 1: the colour-field surface tension, 2: Akinci et al. 2013's (sigma > 0); 0: none.
    surface: u32,
    pad0: u32,
    pad1: u32,
    // xyz: the grid's lower corner (m); w: 1 / cell size (1/m).
    origin: vec4<f32>,
    // h, h^2, poly6 normalisation 315/(64 pi h^9), poly6 gradient -945/(32 pi h^9).
    kernel: vec4<f32>,
    // spiky gradient -45/(pi h^6), viscosity Laplacian 45/(pi h^6), r_min = 1e-6 h, m.
    kernel2: vec4<f32>,
    // rho_0, stiffness k, Tait's B = rho_0 c^2 / 7, viscosity mu.
    material: vec4<f32>,
    // sigma, colour-field threshold, dt, restitution.
    surface_dt: vec4<f32>,
    gravity: vec4<f32>,
    // xyz: box centre, w: half size.
    box_center: vec4<f32>,
    // the box's angular velocity (world frame).
    omega: vec4<f32>,
    // columns of the world-to-box and box-to-world rotations.
    to_box0: vec4<f32>,
    to_box1: vec4<f32>,
    to_box2: vec4<f32>,
    to_world0: vec4<f32>,
    to_world1: vec4<f32>,
    to_world2: vec4<f32>,
    // The cubic spline (DFSPH's kernel, Ihmsen's viscosity): k = 8 / (pi h^3), 1 / h, the
    // viscosity's eps h^2, the smallest denominator of DFSPH's alpha.
    cubic: vec4<f32>,
    // DFSPH: the divergence solve's time step (the last step's), its ratio to this step's,
    // 1 if the walls act as half spaces, the neighbours a particle needs to take part in
    // the divergence solve.
    dfsph: vec4<f32>,
    // x: Ihmsen's viscosity factor 2 (d + 2).
    viscous: vec4<f32>,
    // Akinci et al. 2013: gamma, m 32 / (pi h^9), h^6 / 64 (their cohesion spline), the
    // squared threshold of the surface flag.
    akinci: vec4<f32>,
    // The box's rotations at the pose before this step's turn (DFSPH's walls act in the
    // solves at that pose; to_box/to_world above are the pose after it, for the clamp).
    wall_to_box0: vec4<f32>,
    wall_to_box1: vec4<f32>,
    wall_to_box2: vec4<f32>,
    wall_to_world0: vec4<f32>,
    wall_to_world1: vec4<f32>,
    wall_to_world2: vec4<f32>,
}

const WG: u32 = 256u;

// The linear index of an invocation in a dispatch split over x and y (a dispatch has at
// most 65535 workgroups per dimension).
fn global_index(wid: vec3<u32>, nwg: vec3<u32>, lid: u32) -> u32 {
    return (wid.y * nwg.x + wid.x) * WG + lid;
}

fn dims() -> vec3<i32> {
    return vec3<i32>(i32(sim.dim_x), i32(sim.dim_y), i32(sim.dim_z));
}

// cell = floor((x - origin) / h), clamped into the grid: a particle outside (or NaN)
// lands in a border cell; clamping keeps any two particles closer than h in the same or
// adjacent cells, so the 27-cell search stays exact.
fn cell_coord(x: vec3<f32>) -> vec3<i32> {
    let c = vec3<i32>(floor((x - sim.origin.xyz) * sim.origin.w));
    return clamp(c, vec3<i32>(0), dims() - vec3<i32>(1));
}

fn cell_index(c: vec3<i32>) -> u32 {
    return u32(c.x) + sim.dim_x * (u32(c.y) + sim.dim_y * u32(c.z));
}
