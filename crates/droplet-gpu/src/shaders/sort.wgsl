// Counting sort of the particles by cell: count (atomic per cell, the rank of each
// particle within its cell), then, after the prefix sum of the counts (scan.wgsl),
// scatter positions, velocities and ids into cell order.

@group(0) @binding(0) var<uniform> sim: Sim;
@group(0) @binding(1) var<storage, read> x_in: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> counts: array<atomic<u32>>;
@group(0) @binding(3) var<storage, read_write> cell_of: array<u32>;
@group(0) @binding(4) var<storage, read_write> rank: array<u32>;

@compute @workgroup_size(256)
fn count_cells(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    if (i >= sim.n) {
        return;
    }
    let c = cell_index(cell_coord(x_in[i].xyz));
    cell_of[i] = c;
    rank[i] = atomicAdd(&counts[c], 1u);
}
