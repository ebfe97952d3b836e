// Density by summation with poly6 over the 27 cells (Müller et al. 2003, eq. 3), then
// the equation of state: the seed's p = k (rho - rho_0) (eq. 12) or Tait's
// p = B ((rho / rho_0)^7 - 1) (Becker & Teschner 2007, eq. 7), clamped at zero if asked.
// The particles are in cell order, so the three cells of a row along x are one range.

@group(0) @binding(0) var<uniform> sim: Sim;
@group(0) @binding(1) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> counts: array<u32>;
@group(0) @binding(3) var<storage, read> starts: array<u32>;
@group(0) @binding(4) var<storage, read_write> rho_p: array<vec2<f32>>;

fn equation_of_state(rho: f32) -> f32 {
    let rho_0 = sim.material.x;
    var p: f32;
    if (sim.eos == 0u) {
        p = sim.material.y * (rho - rho_0);
    } else {
        let q = rho / rho_0;
        let q2 = q * q;
        let q4 = q2 * q2;
        p = sim.material.z * (q4 * q2 * q - 1.0);
    }
    if (sim.clamp_negative != 0u) {
        p = max(p, 0.0);
    }
    return p;
}

@compute @workgroup_size(256)
fn compute_densities(@builtin(workgroup_id) wid: vec3<u32>,
                     @builtin(num_workgroups) nwg: vec3<u32>,
                     @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    if (i >= sim.n) {
        return;
    }
    let x_i = x[i].xyz;
    let h2 = sim.kernel.y;
    let c = cell_coord(x_i);
    var sum = 0.0;
    for (var dz = -1; dz <= 1; dz++) {
        for (var dy = -1; dy <= 1; dy++) {
            let range = row_range(c, dy, dz);
            for (var j = range.x; j < range.y; j++) {
                let x_ij = x_i - x[j].xyz;
                let r2 = dot(x_ij, x_ij);
                if (r2 < h2) {
                    let q = h2 - r2;
                    sum += q * q * q;
                }
            }
        }
    }
    // (m * norm) * sum, as the CPU rounds it.
    let rho = sim.kernel2.w * sim.kernel.z * sum;
    rho_p[i] = vec2<f32>(rho, equation_of_state(rho));
}
