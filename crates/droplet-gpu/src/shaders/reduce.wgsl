// The step's figures: one workgroup folds the per-workgroup partials.

struct ReduceParams {
    len: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<uniform> params: ReduceParams;
@group(0) @binding(1) var<storage, read> partials: array<Partial>;
@group(0) @binding(2) var<storage, read_write> total: array<Partial>;

@compute @workgroup_size(256)
fn reduce_partials(@builtin(local_invocation_index) lid: u32) {
    var acc = no_figures();
    for (var k = lid; k < params.len; k += 256u) {
        acc = combine(acc, partials[k]);
    }
    let all = fold_workgroup(lid, acc);
    if (lid == 0u) {
        total[0] = all;
    }
}
