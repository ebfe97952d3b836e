// The step's figures: one workgroup folds the force pass's per-workgroup partials.

struct ReduceParams {
    len: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<uniform> params: ReduceParams;
@group(0) @binding(1) var<storage, read> partials: array<Partial>;
@group(0) @binding(2) var<storage, read_write> total: array<Partial>;

var<workgroup> red: array<Partial, 256>;

fn combine(a: Partial, b: Partial) -> Partial {
    return Partial(max(a.max_speed, b.max_speed), max(a.max_density_error, b.max_density_error),
        a.sum_density_error + b.sum_density_error, max(a.max_acceleration, b.max_acceleration),
        min(a.first_bad, b.first_bad), a.wall_clamps + b.wall_clamps, a.neighbours + b.neighbours,
        a.surface_particles + b.surface_particles);
}

@compute @workgroup_size(256)
fn reduce_partials(@builtin(local_invocation_index) lid: u32) {
    var acc = Partial(0.0, 0.0, 0.0, 0.0, 0xffffffffu, 0u, 0u, 0u);
    for (var k = lid; k < params.len; k += 256u) {
        acc = combine(acc, partials[k]);
    }
    red[lid] = acc;
    workgroupBarrier();
    for (var stride = 128u; stride > 0u; stride = stride / 2u) {
        if (lid < stride) {
            red[lid] = combine(red[lid], red[lid + stride]);
        }
        workgroupBarrier();
    }
    if (lid == 0u) {
        total[0] = red[0];
    }
}
