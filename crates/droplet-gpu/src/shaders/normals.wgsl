// Akinci et al. 2013's colour-field normals n_i = h sum_{j != i} V_j grad W_poly6(x_ij), in
// a pass of their own after the density pass (the force passes read the neighbours'):
// xyz = n_i, w = 1 where the unscaled normal is longer than the threshold (the surface
// flag, for display; the forces act on every particle). surface/akinci2013.rs.

@group(0) @binding(0) var<uniform> sim: Sim;
@group(0) @binding(1) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> counts: array<u32>;
@group(0) @binding(3) var<storage, read> starts: array<u32>;
@group(0) @binding(4) var<storage, read> rho_p: array<vec2<f32>>;
@group(0) @binding(5) var<storage, read_write> normals: array<vec4<f32>>;

@compute @workgroup_size(256)
fn surface_normals(@builtin(workgroup_id) wid: vec3<u32>,
                   @builtin(num_workgroups) nwg: vec3<u32>,
                   @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    if (i >= sim.n) {
        return;
    }
    let x_i = x[i].xyz;
    let h2 = sim.kernel.y;
    let m = sim.kernel2.w;
    let c = cell_coord(x_i);
    var sum = vec3<f32>(0.0);
    for (var dz = -1; dz <= 1; dz++) {
        for (var dy = -1; dy <= 1; dy++) {
            let range = row_range(c, dy, dz);
            for (var j = range.x; j < range.y; j++) {
                let x_ij = x_i - x[j].xyz;
                let r2 = dot(x_ij, x_ij);
                if (r2 < h2) {
                    let q = h2 - r2;
                    sum += (sim.kernel.w * q * q * (m / rho_p[j].x)) * x_ij;
                }
            }
        }
    }
    let surface = dot(sum, sum) > sim.akinci.w && sim.akinci.x > 0.0;
    normals[i] = vec4<f32>(sim.kernel.x * sum, select(0.0, 1.0, surface));
}
