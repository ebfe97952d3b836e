// The scatter of the counting sort: slot = start of the particle's cell + its rank.

@group(0) @binding(0) var<uniform> sim: Sim;
@group(0) @binding(1) var<storage, read> x_in: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> v_in: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> id_in: array<u32>;
@group(0) @binding(4) var<storage, read> starts: array<u32>;
@group(0) @binding(5) var<storage, read> cell_of: array<u32>;
@group(0) @binding(6) var<storage, read> rank: array<u32>;
@group(0) @binding(7) var<storage, read_write> x_out: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> v_out: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> id_out: array<u32>;

@compute @workgroup_size(256)
fn scatter(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
           @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    if (i >= sim.n) {
        return;
    }
    let slot = starts[cell_of[i]] + rank[i];
    x_out[slot] = x_in[i];
    v_out[slot] = v_in[i];
    id_out[slot] = id_in[i];
}
