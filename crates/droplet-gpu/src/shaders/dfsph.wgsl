// Divergence-free SPH (Bender & Koschier 2017) on the GPU: the CPU's solver::dfsph pass by
// pass, gather only. After the sort (and the warm-start pressures scattered with it):
//
// dfsph_density      cubic-spline density + the walls' half spaces (rho_0 (1 - prod(1 - Phi))),
//                    G_i = sum_j m grad W_ij + sum_walls rho_0 A(d) n, alpha_i, neighbour count
// solve_source       the solve's excess: dt (D rho/Dt)(v) (divergence) or
//                    rho + dt (D rho/Dt)(v*) - rho_0 (density); the warm start of its pressure
// solve_accel        a_i = -(q_i G_i + m sum_j q_j grad W_ij)           } relaxed Jacobi, run in
// solve_update       predicted compression, residual, q update, sums    } batches by the host;
// solve_check        the iteration's error, iteration count, done flag  } no-ops once done
// solve_apply        v (or v*) += dt a(q)
// nonpressure        viscosity, colour field, gravity; the bound |v + dt_v a| folded per workgroup
// predict            v* = v + dt a
// dfsph_integrate    a = (v* - v)/dt, symplectic Euler, walls, the step's pressure and figures
//
// q = p / rho^2: x holds the density solve's, y the divergence solve's (kept as warm starts).

struct SolveParams {
    // 0: the divergence solve (on v, pressure q.y), 1: the density solve (on v*, q.x).
    mode: u32,
    min_iterations: u32,
    max_iterations: u32,
    // Workgroups of a particle dispatch (the residual sums to fold).
    groups: u32,
    // dt, dt^2, tolerance, warm start fraction.
    dt: vec4<f32>,
    // Jacobi relaxation, 1 / n.
    factors: vec4<f32>,
}

struct Control {
    iterations: u32,
    done: u32,
    error: f32,
    converged: u32,
}

@group(0) @binding(0) var<uniform> sim: Sim;
@group(0) @binding(1) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> v: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> counts: array<u32>;
@group(0) @binding(4) var<storage, read> starts: array<u32>;
@group(0) @binding(5) var<storage, read_write> rho_p: array<vec2<f32>>;
@group(0) @binding(6) var<storage, read_write> q: array<vec2<f32>>;
@group(0) @binding(7) var<storage, read_write> grad_alpha: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> accel: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> a_np: array<vec4<f32>>;
@group(0) @binding(10) var<storage, read_write> v_star: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read_write> excess: array<vec2<f32>>;
@group(0) @binding(12) var<storage, read_write> solve_partials: array<f32>;
@group(0) @binding(13) var<storage, read_write> control: array<Control>;
@group(0) @binding(14) var<uniform> solve: SolveParams;
@group(0) @binding(15) var<storage, read_write> partials: array<Partial>;
@group(0) @binding(16) var<storage, read_write> x_out: array<vec4<f32>>;
@group(0) @binding(17) var<storage, read_write> v_out: array<vec4<f32>>;
@group(0) @binding(18) var<storage, read> q_prev: array<vec2<f32>>;
@group(0) @binding(19) var<storage, read> cell_of: array<u32>;
@group(0) @binding(20) var<storage, read> rank: array<u32>;
// (Phi(d), A(d)) of the cubic spline at d = k h / (len - 1): the CPU's half-space and
// plane integrals, tabulated by the host (interpolated linearly here).
@group(0) @binding(21) var<storage, read> wall_table: array<vec2<f32>>;
// Akinci et al. 2013's normals (normals.wgsl), read when sim.surface == 2.
@group(0) @binding(22) var<storage, read> normals: array<vec4<f32>>;

var<workgroup> residual_sums: array<f32, 256>;

fn wall_integrals(d: f32) -> vec2<f32> {
    let last = arrayLength(&wall_table) - 1u;
    let s = clamp(d * sim.cubic.y, 0.0, 1.0) * f32(last);
    let k = min(u32(s), last - 1u);
    return mix(wall_table[k], wall_table[k + 1u], s - f32(k));
}

struct WallSums {
    // prod over the walls in reach of (1 - Phi(d)).
    outside: f32,
    // sum of rho_0 A(d) n (outward normals).
    grad: vec3<f32>,
    // sum of (v_i - w) . rho_0 A(d) n, w the wall's velocity at x_i.
    rate: f32,
}

// The walls within h of x_i as half spaces of fluid at rest (solver::dfsph's module docs),
// at the pose before this step's turn.
fn wall_sums(x_i: vec3<f32>, v_i: vec3<f32>) -> WallSums {
    var s = WallSums(1.0, vec3<f32>(0.0), 0.0);
    if (sim.dfsph.z == 0.0) {
        return s;
    }
    let to_box = mat3x3<f32>(sim.wall_to_box0.xyz, sim.wall_to_box1.xyz, sim.wall_to_box2.xyz);
    var axes = array<vec3<f32>, 3>(sim.wall_to_world0.xyz, sim.wall_to_world1.xyz,
        sim.wall_to_world2.xyz);
    let r = x_i - sim.box_center.xyz;
    let y = to_box * r;
    let l = sim.box_center.w;
    let w = cross(sim.omega.xyz, r);
    let h = sim.kernel.x;
    let rho_0 = sim.material.x;
    for (var k = 0; k < 3; k++) {
        for (var side = 0; side < 2; side++) {
            var d: f32;
            var n: vec3<f32>;
            if (side == 0) {
                d = l - y[k];
                n = axes[k];
            } else {
                d = l + y[k];
                n = -axes[k];
            }
            if (d < h) {
                let t = wall_integrals(max(d, 0.0));
                s.outside *= 1.0 - t.x;
                let g = n * (rho_0 * t.y);
                s.grad += g;
                s.rate += dot(v_i - w, g);
            }
        }
    }
    return s;
}

@compute @workgroup_size(256)
fn scatter_warm_start(@builtin(workgroup_id) wid: vec3<u32>,
                      @builtin(num_workgroups) nwg: vec3<u32>,
                      @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    if (i >= sim.n) {
        return;
    }
    q[starts[cell_of[i]] + rank[i]] = q_prev[i];
}

@compute @workgroup_size(256)
fn dfsph_density(@builtin(workgroup_id) wid: vec3<u32>,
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
    var sum = 0.0;
    var grad = vec3<f32>(0.0);
    var squares = 0.0;
    var count = 0u;
    for (var dz = -1; dz <= 1; dz++) {
        for (var dy = -1; dy <= 1; dy++) {
            let range = row_range(c, dy, dz);
            for (var j = range.x; j < range.y; j++) {
                let x_ij = x_i - x[j].xyz;
                let r2 = dot(x_ij, x_ij);
                if (r2 < h2) {
                    count += 1u;
                    let r = sqrt(r2);
                    sum += cubic_shape(r);
                    let g = m * cubic_gradient(x_ij, r);
                    grad += g;
                    squares += dot(g, g);
                }
            }
        }
    }
    let walls = wall_sums(x_i, vec3<f32>(0.0));
    // (m * k) * sum, as the CPU rounds it.
    let rho = m * sim.cubic.x * sum + sim.material.x * (1.0 - walls.outside);
    grad += walls.grad;
    let denominator = dot(grad, grad) + squares;
    var alpha = 0.0;
    if (denominator > sim.cubic.w) {
        alpha = 1.0 / denominator;
    }
    rho_p[i] = vec2<f32>(rho, 0.0);
    grad_alpha[i] = vec4<f32>(grad, alpha);
    excess[i] = vec2<f32>(0.0, f32(count));
}

// The velocity the current solve corrects.
fn solve_velocity(j: u32) -> vec3<f32> {
    if (solve.mode == 0u) {
        return v[j].xyz;
    }
    return v_star[j].xyz;
}

// The current solve's pressure q = p / rho^2.
fn solve_pressure(j: u32) -> f32 {
    if (solve.mode == 0u) {
        return q[j].y;
    }
    return q[j].x;
}

fn set_solve_pressure(i: u32, value: f32) {
    if (solve.mode == 0u) {
        q[i].y = value;
    } else {
        q[i].x = value;
    }
}

// A particle whose divergence is resolved (enough neighbours): its error counts, and it
// starts warm. Every particle takes part in the density solve.
fn resolved(i: u32) -> bool {
    return solve.mode == 1u || excess[i].y >= sim.dfsph.w;
}

// (WGSL has no closures: each pass below writes the 27-cell loop with its own sums.)

@compute @workgroup_size(256)
fn solve_source(@builtin(workgroup_id) wid: vec3<u32>,
                @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    if (i >= sim.n) {
        return;
    }
    let x_i = x[i].xyz;
    let v_i = solve_velocity(i);
    let h2 = sim.kernel.y;
    let m = sim.kernel2.w;
    let c = cell_coord(x_i);
    var rate = 0.0;
    for (var dz = -1; dz <= 1; dz++) {
        for (var dy = -1; dy <= 1; dy++) {
            let range = row_range(c, dy, dz);
            for (var j = range.x; j < range.y; j++) {
                let x_ij = x_i - x[j].xyz;
                let r2 = dot(x_ij, x_ij);
                if (r2 < h2) {
                    rate += m * dot(v_i - solve_velocity(j), cubic_gradient(x_ij, sqrt(r2)));
                }
            }
        }
    }
    rate += wall_sums(x_i, v_i).rate;
    let dt = solve.dt.x;
    var e: f32;
    if (solve.mode == 0u) {
        e = dt * rate;
    } else {
        e = rho_p[i].x + dt * rate - sim.material.x;
    }
    excess[i].x = e;
    var start = 0.0;
    if (e > 0.0 && resolved(i)) {
        start = solve.dt.w * solve_pressure(i);
    }
    set_solve_pressure(i, start);
}

// -(q_i G_i + m sum_j q_j grad W_ij): the pressure acceleration of the current iterate.
fn pressure_acceleration(i: u32) -> vec3<f32> {
    let x_i = x[i].xyz;
    let h2 = sim.kernel.y;
    let c = cell_coord(x_i);
    var sum = vec3<f32>(0.0);
    for (var dz = -1; dz <= 1; dz++) {
        for (var dy = -1; dy <= 1; dy++) {
            let range = row_range(c, dy, dz);
            for (var j = range.x; j < range.y; j++) {
                let x_ij = x_i - x[j].xyz;
                let r2 = dot(x_ij, x_ij);
                if (r2 < h2) {
                    sum += solve_pressure(j) * cubic_gradient(x_ij, sqrt(r2));
                }
            }
        }
    }
    return -(solve_pressure(i) * grad_alpha[i].xyz + sim.kernel2.w * sum);
}

@compute @workgroup_size(256)
fn solve_accel(@builtin(workgroup_id) wid: vec3<u32>,
               @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    if (i >= sim.n || control[solve.mode].done != 0u) {
        return;
    }
    accel[i] = vec4<f32>(pressure_acceleration(i), 0.0);
}

@compute @workgroup_size(256)
fn solve_update(@builtin(workgroup_id) wid: vec3<u32>,
                @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    var residual = 0.0;
    if (i < sim.n && control[solve.mode].done == 0u) {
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
                        sum += dot(accel[j].xyz, cubic_gradient(x_ij, sqrt(r2)));
                    }
                }
            }
        }
        let g = grad_alpha[i];
        let dt2 = solve.dt.y;
        let predicted = excess[i].x + dt2 * (dot(accel[i].xyz, g.xyz) - sim.kernel2.w * sum);
        if (resolved(i)) {
            residual = max(predicted, 0.0) / sim.material.x;
        }
        set_solve_pressure(i, max(solve_pressure(i) + solve.factors.x * predicted * g.w / dt2, 0.0));
    }
    residual_sums[lid] = residual;
    workgroupBarrier();
    for (var stride = 128u; stride > 0u; stride = stride / 2u) {
        if (lid < stride) {
            residual_sums[lid] += residual_sums[lid + stride];
        }
        workgroupBarrier();
    }
    if (lid == 0u) {
        solve_partials[wid.y * nwg.x + wid.x] = residual_sums[0];
    }
}

// One workgroup: the iteration's error (the average predicted compression), the count,
// and done = (converged and at least min_iterations) or max_iterations reached.
@compute @workgroup_size(256)
fn solve_check(@builtin(local_invocation_index) lid: u32) {
    var sum = 0.0;
    for (var k = lid; k < solve.groups; k += 256u) {
        sum += solve_partials[k];
    }
    residual_sums[lid] = sum;
    workgroupBarrier();
    for (var stride = 128u; stride > 0u; stride = stride / 2u) {
        if (lid < stride) {
            residual_sums[lid] += residual_sums[lid + stride];
        }
        workgroupBarrier();
    }
    if (lid == 0u && control[solve.mode].done == 0u) {
        let error = residual_sums[0] * solve.factors.y;
        let iterations = control[solve.mode].iterations + 1u;
        let converged = error <= solve.dt.z;
        control[solve.mode].iterations = iterations;
        control[solve.mode].error = error;
        control[solve.mode].converged = u32(converged);
        if ((converged && iterations >= solve.min_iterations) || iterations >= solve.max_iterations) {
            control[solve.mode].done = 1u;
        }
    }
}

@compute @workgroup_size(256)
fn solve_apply(@builtin(workgroup_id) wid: vec3<u32>,
               @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    if (i >= sim.n) {
        return;
    }
    let dv = solve.dt.x * pressure_acceleration(i);
    if (solve.mode == 0u) {
        v[i] = vec4<f32>(v[i].xyz + dv, v[i].w);
    } else {
        v_star[i] = vec4<f32>(v_star[i].xyz + dv, 0.0);
    }
}

// Viscosity, the colour field and gravity on the divergence-free velocities; w = the
// surface flag. Folds max |v + dt_v a| (BK17's speed bound of the adaptive step) in
// max_speed.
@compute @workgroup_size(256)
fn nonpressure(@builtin(workgroup_id) wid: vec3<u32>,
               @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    var mine = no_figures();
    if (i < sim.n) {
        let x_i = x[i].xyz;
        let v_i = v[i].xyz;
        let rho_i = rho_p[i].x;
        let h2 = sim.kernel.y;
        let m = sim.kernel2.w;
        var f_v = vec3<f32>(0.0);
        var normal = vec3<f32>(0.0);
        var lap_color = 0.0;
        var akinci = vec3<f32>(0.0);
        var n_i = vec3<f32>(0.0);
        if (sim.surface == 2u) {
            n_i = normals[i].xyz;
        }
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
                    let rho_j = rho_p[j].x;
                    let vol = m / rho_j;
                    let r = sqrt(r2);
                    f_v += viscous_term(vol, r, r2, x_ij, v[j].xyz - v_i);
                    if (sim.surface == 1u) {
                        let q2 = h2 - r2;
                        let gq = vol * q2;
                        normal += (gq * q2) * x_ij;
                        lap_color += gq * (3.0 * h2 - 7.0 * r2);
                    } else if (sim.surface == 2u) {
                        akinci += akinci_term(x_ij, r, rho_i, rho_j, n_i, normals[j].xyz);
                    }
                }
            }
        }
        var force = sim.material.w * (viscosity_factor() * f_v);
        var flag = 0.0;
        if (sim.surface == 1u) {
            let f_s = color_field_force(normal, lap_color);
            force += f_s.xyz;
            flag = f_s.w;
        } else if (sim.surface == 2u) {
            flag = normals[i].w;
        }
        let a = force / rho_i + sim.gravity.xyz - sim.akinci.x * akinci;
        a_np[i] = vec4<f32>(a, flag);
        let bound = length(v_i + sim.dfsph.x * a);
        if (bound <= 3.4028234e38) {
            mine.max_speed = bound;
        }
    }
    let all = fold_workgroup(lid, mine);
    if (lid == 0u) {
        partials[wid.y * nwg.x + wid.x] = all;
    }
}

@compute @workgroup_size(256)
fn predict(@builtin(workgroup_id) wid: vec3<u32>,
           @builtin(num_workgroups) nwg: vec3<u32>,
           @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    if (i >= sim.n) {
        return;
    }
    v_star[i] = vec4<f32>(v[i].xyz + sim.surface_dt.z * a_np[i].xyz, 0.0);
}

@compute @workgroup_size(256)
fn dfsph_integrate(@builtin(workgroup_id) wid: vec3<u32>,
                   @builtin(num_workgroups) nwg: vec3<u32>,
                   @builtin(local_invocation_index) lid: u32) {
    let i = global_index(wid, nwg, lid);
    var mine = no_figures();
    if (i < sim.n) {
        let dt = sim.surface_dt.z;
        let v_i = v[i].xyz;
        let a = (v_star[i].xyz - v_i) / dt;
        var v_new = v_i + dt * a;
        var x_new = x[i].xyz + dt * v_new;
        let clamped = collide(&x_new, &v_new);
        let flag = a_np[i].w;
        x_out[i] = vec4<f32>(x_new, 0.0);
        v_out[i] = vec4<f32>(v_new, flag);
        let rho = rho_p[i].x;
        let p = q[i];
        rho_p[i].y = rho * rho * (p.x + sim.dfsph.y * p.y);
        mine = step_figures(i, rho, x_new, v_new, a, clamped, u32(excess[i].y), flag);
    }
    let all = fold_workgroup(lid, mine);
    if (lid == 0u) {
        partials[wid.y * nwg.x + wid.x] = all;
    }
}
