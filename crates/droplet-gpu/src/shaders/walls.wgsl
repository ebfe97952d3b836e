// The end of a step, shared by the force pass (forces.wgsl) and DFSPH's integration
// (dfsph.wgsl): the finiteness check and the rotating box's reflecting walls.
// Concatenated after common.wgsl.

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
