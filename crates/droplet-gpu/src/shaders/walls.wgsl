// The end of a step, shared by the force pass (forces.wgsl) and DFSPH's integration
// (dfsph.wgsl): the rotating box's reflecting walls and the particle's figures.
// Concatenated after common.wgsl and partial.wgsl.

fn is_finite3(a: vec3<f32>) -> bool {
    // NaN fails every comparison; infinities exceed the largest f32.
    let m = 3.4028234e38;
    return all(abs(a) <= vec3<f32>(m));
}

// BoxFrame::collide: clamp into the box (in its frame, at the pose after this step's turn)
// and reflect the normal velocity relative to the moving wall with the restitution.
// Returns 1 if the particle was outside.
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

// Particle i's figures of the step: the compression it started with (density rho), its
// new speed, or i as the first bad slot if its new state is not finite, |a| (0 if not
// finite), whether the walls clamped it, its neighbours and its surface flag.
fn step_figures(i: u32, rho: f32, x_new: vec3<f32>, v_new: vec3<f32>, a: vec3<f32>,
                clamped: u32, neighbours: u32, flag: f32) -> Partial {
    var f = no_figures();
    let rho_0 = sim.material.x;
    let error = max(rho - rho_0, 0.0) / rho_0;
    f.max_density_error = error;
    f.sum_density_error = error;
    if (is_finite3(x_new) && is_finite3(v_new)) {
        f.max_speed = length(v_new);
    } else {
        f.first_bad = i;
    }
    let acc_len = length(a);
    if (acc_len <= 3.4028234e38) {
        f.max_acceleration = acc_len;
    }
    f.wall_clamps = clamped;
    f.neighbours = neighbours;
    f.surface_particles = u32(flag);
    return f;
}
