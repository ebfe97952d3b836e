// One pass over the 27 cells per particle: pressure, viscosity, the colour field and
// gravity (Müller et al. 2003, eqs. 10, 14, 15-19; WCSPH's pressure force Becker &
// Teschner 2007 eq. 6 with the poly6 gradient, as the CPU; Ihmsen et al. 2014's viscosity
// if chosen), then symplectic Euler and the rotating box's reflecting walls, and the
// step's health figures folded per workgroup. Gather only: each invocation writes its own
// particle.
//
// Deviation from the CPU in form, not in value: the CPU sums over the neighbour lists of
// its density pass; here the grid is searched again (the positions have not moved).

@group(0) @binding(0) var<uniform> sim: Sim;
@group(0) @binding(1) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> v: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> counts: array<u32>;
@group(0) @binding(4) var<storage, read> starts: array<u32>;
@group(0) @binding(5) var<storage, read> rho_p: array<vec2<f32>>;
@group(0) @binding(6) var<storage, read_write> x_out: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> v_out: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> partials: array<Partial>;
// Akinci et al. 2013's normals (normals.wgsl), read when sim.surface == 2.
@group(0) @binding(9) var<storage, read> normals: array<vec4<f32>>;

@compute @workgroup_size(256)
fn forces_and_integrate(@builtin(workgroup_id) wid: vec3<u32>,
                        @builtin(num_workgroups) nwg: vec3<u32>,
                        @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    var mine = no_figures();
    if (i < sim.n) {
        let x_i = x[i].xyz;
        let v_i = v[i].xyz;
        let rho_i = rho_p[i].x;
        let p_i = rho_p[i].y;
        let h = sim.kernel.x;
        let h2 = sim.kernel.y;
        let m = sim.kernel2.w;
        let r_min = sim.kernel2.z;
        let three_h2 = 3.0 * h2;
        let p_over_rho_i = p_i / rho_i;
        var f_p = vec3<f32>(0.0);
        var f_v = vec3<f32>(0.0);
        var normal = vec3<f32>(0.0);
        var lap_color = 0.0;
        var akinci = vec3<f32>(0.0);
        var n_i = vec3<f32>(0.0);
        if (sim.surface == 2u) {
            n_i = normals[i].xyz;
        }
        var neighbours = 0u;
        let c = cell_coord(x_i);
        for (var dz = -1; dz <= 1; dz++) {
            for (var dy = -1; dy <= 1; dy++) {
                let range = row_range(c, dy, dz);
                for (var j = range.x; j < range.y; j++) {
                    let x_ij = x_i - x[j].xyz;
                    let r2 = dot(x_ij, x_ij);
                    if (r2 >= h2) {
                        continue;
                    }
                    neighbours += 1u;
                    let rho_j = rho_p[j].x;
                    let p_j = rho_p[j].y;
                    let vol = m / rho_j;
                    let r = sqrt(r2);
                    let dd = max(h - r, 0.0);
                    let q = max(h2 - r2, 0.0);
                    if (sim.pressure_force == 0u) {
                        // -(p_i + p_j)/2 V_j grad W_spiky; constants applied below.
                        f_p += ((p_i + p_j) * vol * dd * dd / max(r, r_min)) * x_ij;
                    } else {
                        // m rho_i (p_i / rho_i^2 + p_j / rho_j^2) grad W_poly6.
                        f_p += (m * (p_over_rho_i + rho_i * p_j / (rho_j * rho_j)) * q * q) * x_ij;
                    }
                    f_v += viscous_term(vol, r, r2, x_ij, v[j].xyz - v_i);
                    if (sim.surface == 1u) {
                        let gq = vol * q;
                        normal += (gq * q) * x_ij;
                        lap_color += gq * (three_h2 - 7.0 * r2);
                    } else if (sim.surface == 2u) {
                        akinci += akinci_term(x_ij, r, rho_i, rho_j, n_i, normals[j].xyz);
                    }
                }
            }
        }
        var pressure_factor: f32;
        if (sim.pressure_force == 0u) {
            pressure_factor = -0.5 * sim.kernel2.x;
        } else {
            pressure_factor = -sim.kernel.w;
        }
        var force = pressure_factor * f_p + sim.material.w * (viscosity_factor() * f_v);
        var flag = 0.0;
        if (sim.surface == 1u) {
            let f_s = color_field_force(normal, lap_color);
            force += f_s.xyz;
            flag = f_s.w;
        } else if (sim.surface == 2u) {
            flag = normals[i].w;
        }
        let a = force / rho_i + sim.gravity.xyz - sim.akinci.x * akinci;
        // Symplectic Euler, then the walls.
        let dt = sim.surface_dt.z;
        var v_new = v_i + dt * a;
        var x_new = x_i + dt * v_new;
        let clamped = collide(&x_new, &v_new);
        x_out[i] = vec4<f32>(x_new, 0.0);
        v_out[i] = vec4<f32>(v_new, flag);
        mine = step_figures(i, rho_i, x_new, v_new, a, clamped, neighbours, flag);
    }
    let all = fold_workgroup(lid, mine);
    if (lid == 0u) {
        partials[wid.y * nwg.x + wid.x] = all;
    }
}
