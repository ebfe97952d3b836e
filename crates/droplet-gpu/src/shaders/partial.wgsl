// One workgroup's (or the whole step's) figures: written per workgroup by the pass that
// ends a step (forces.wgsl, or DFSPH's integration in dfsph.wgsl; DFSPH's force pass puts
// its speed bound in max_speed), folded by the reduction (Partial in lib.rs, same layout).
// Concatenated in front of those shaders and reduce.wgsl.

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

fn no_figures() -> Partial {
    return Partial(0.0, 0.0, 0.0, 0.0, 0xffffffffu, 0u, 0u, 0u);
}

fn combine(a: Partial, b: Partial) -> Partial {
    return Partial(max(a.max_speed, b.max_speed), max(a.max_density_error, b.max_density_error),
        a.sum_density_error + b.sum_density_error, max(a.max_acceleration, b.max_acceleration),
        min(a.first_bad, b.first_bad), a.wall_clamps + b.wall_clamps, a.neighbours + b.neighbours,
        a.surface_particles + b.surface_particles);
}

var<workgroup> fold_scratch: array<Partial, 256>;

// The workgroup's 256 figures folded into one (read it in invocation 0). Every invocation
// of the workgroup must call it (it has barriers).
fn fold_workgroup(lid: u32, mine: Partial) -> Partial {
    fold_scratch[lid] = mine;
    workgroupBarrier();
    for (var stride = 128u; stride > 0u; stride = stride / 2u) {
        if (lid < stride) {
            fold_scratch[lid] = combine(fold_scratch[lid], fold_scratch[lid + stride]);
        }
        workgroupBarrier();
    }
    return fold_scratch[0];
}
