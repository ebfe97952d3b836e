// One pass over the 27 cells per particle: pressure, viscosity, the colour field and
// gravity (Müller et al. 2003, eqs. 10, 14, 15-19; WCSPH's pressure force Becker &
// Teschner 2007 eq. 6 with the poly6 gradient, as the CPU), then symplectic Euler and
// the rotating box's reflecting walls, and the step's health figures reduced per
// workgroup. Gather only: each invocation writes its own particle.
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

var<workgroup> red_speed: array<f32, 256>;
var<workgroup> red_error_max: array<f32, 256>;
var<workgroup> red_error_sum: array<f32, 256>;
var<workgroup> red_acc: array<f32, 256>;
var<workgroup> red_bad: array<u32, 256>;
var<workgroup> red_clamps: array<u32, 256>;
var<workgroup> red_neighbours: array<u32, 256>;
var<workgroup> red_surface: array<u32, 256>;

fn is_finite3(a: vec3<f32>) -> bool {
    // NaN fails every comparison; infinities exceed the largest f32.
    let m = 3.4028234e38;
    return all(abs(a) <= vec3<f32>(m));
}

// BoxFrame::collide: clamp into the box (in its frame) and reflect the normal velocity
// relative to the moving wall with the restitution. Returns 1 if the particle was outside.
fn collide(x_io: ptr<function, vec3<f32>>, v_io: ptr<function, vec3<f32>>) -> u32 {
    let to_box = mat3x3<f32>(sim.to_box0.xyz, sim.to_box1.xyz, sim.to_box2.xyz);
    let to_world = mat3x3<f32>(sim.to_world0.xyz, sim.to_world1.xyz, sim.to_world2.xyz);
    let center = sim.box_center.xyz;
    let l = sim.box_center.w;
    let r = *x_io - center;
    var y = to_box * r;
    if (max(max(abs(y.x), abs(y.y)), abs(y.z)) <= l) {
        return 0u;
    }
    let omega = sim.omega.xyz;
    var u = to_box * (*v_io - cross(omega, r));
    let e = sim.surface_dt.w;
    for (var k = 0; k < 3; k++) {
        if (y[k] > l) {
            y[k] = l;
            if (u[k] > 0.0) {
                u[k] *= -e;
            }
        } else if (y[k] < -l) {
            y[k] = -l;
            if (u[k] < 0.0) {
                u[k] *= -e;
            }
        }
    }
    let r_new = to_world * y;
    *x_io = center + r_new;
    *v_io = to_world * u + cross(omega, r_new);
    return 1u;
}

@compute @workgroup_size(256)
fn forces_and_integrate(@builtin(workgroup_id) wid: vec3<u32>,
                        @builtin(num_workgroups) nwg: vec3<u32>,
                        @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    var speed = 0.0;
    var error = 0.0;
    var acc_len = 0.0;
    var bad = 0xffffffffu;
    var clamped = 0u;
    var neighbours = 0u;
    var on_surface = 0u;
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
                    let v_ij = v[j].xyz - v_i;
                    if (sim.pressure_force == 0u) {
                        // -(p_i + p_j)/2 V_j grad W_spiky; constants applied below.
                        f_p += ((p_i + p_j) * vol * dd * dd / max(r, r_min)) * x_ij;
                    } else {
                        // m rho_i (p_i / rho_i^2 + p_j / rho_j^2) grad W_poly6.
                        f_p += (m * (p_over_rho_i + rho_i * p_j / (rho_j * rho_j)) * q * q) * x_ij;
                    }
                    if (sim.viscosity_kernel == 0u) {
                        f_v += (vol * dd) * v_ij;
                    } else {
                        f_v += (vol * q * (three_h2 - 7.0 * r2)) * v_ij;
                    }
                    if (sim.surface != 0u) {
                        let gq = vol * q;
                        normal += (gq * q) * x_ij;
                        lap_color += gq * (three_h2 - 7.0 * r2);
                    }
                }
            }
        }
        let poly6_grad = sim.kernel.w;
        var pressure_factor: f32;
        if (sim.pressure_force == 0u) {
            pressure_factor = -0.5 * sim.kernel2.x;
        } else {
            pressure_factor = -poly6_grad;
        }
        var viscosity_factor: f32;
        if (sim.viscosity_kernel == 0u) {
            viscosity_factor = sim.kernel2.y;
        } else {
            viscosity_factor = poly6_grad;
        }
        var force = pressure_factor * f_p + sim.material.w * (viscosity_factor * f_v);
        var flag = 0.0;
        if (sim.surface != 0u) {
            // f_s = -sigma lap C n / |n| where |n| > threshold (eq. 19).
            let n = poly6_grad * normal;
            let lap = poly6_grad * lap_color;
            let len = length(n);
            if (len > sim.surface_dt.y && len > 0.0) {
                let f_s = n * (-sim.surface_dt.x * lap / len);
                if (any(f_s != vec3<f32>(0.0))) {
                    flag = 1.0;
                    on_surface = 1u;
                }
                force += f_s;
            }
        }
        let a = force / rho_i + sim.gravity.xyz;
        // Symplectic Euler, then the walls.
        let dt = sim.surface_dt.z;
        var v_new = v_i + dt * a;
        var x_new = x_i + dt * v_new;
        clamped = collide(&x_new, &v_new);
        x_out[i] = vec4<f32>(x_new, 0.0);
        v_out[i] = vec4<f32>(v_new, flag);
        let rho_0 = sim.material.x;
        error = max(rho_i - rho_0, 0.0) / rho_0;
        if (is_finite3(x_new) && is_finite3(v_new)) {
            speed = length(v_new);
        } else {
            bad = i;
        }
        acc_len = length(a);
        if (!(acc_len <= 3.4028234e38)) {
            acc_len = 0.0;
        }
    }
    red_speed[lid] = speed;
    red_error_max[lid] = error;
    red_error_sum[lid] = error;
    red_acc[lid] = acc_len;
    red_bad[lid] = bad;
    red_clamps[lid] = clamped;
    red_neighbours[lid] = neighbours;
    red_surface[lid] = on_surface;
    workgroupBarrier();
    for (var stride = 128u; stride > 0u; stride = stride / 2u) {
        if (lid < stride) {
            let o = lid + stride;
            red_speed[lid] = max(red_speed[lid], red_speed[o]);
            red_error_max[lid] = max(red_error_max[lid], red_error_max[o]);
            red_error_sum[lid] = red_error_sum[lid] + red_error_sum[o];
            red_acc[lid] = max(red_acc[lid], red_acc[o]);
            red_bad[lid] = min(red_bad[lid], red_bad[o]);
            red_clamps[lid] = red_clamps[lid] + red_clamps[o];
            red_neighbours[lid] = red_neighbours[lid] + red_neighbours[o];
            red_surface[lid] = red_surface[lid] + red_surface[o];
        }
        workgroupBarrier();
    }
    if (lid == 0u) {
        partials[wid.y * nwg.x + wid.x] = Partial(red_speed[0], red_error_max[0], red_error_sum[0],
            red_acc[0], red_bad[0], red_clamps[0], red_neighbours[0], red_surface[0]);
    }
}
