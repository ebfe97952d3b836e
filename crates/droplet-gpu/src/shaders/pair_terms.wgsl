// Pair terms shared by the force pass (forces.wgsl) and DFSPH's passes (dfsph.wgsl): the
// cubic spline (kernel::CubicSpline), one pair's term of the viscosity sums and the colour
// field's force. Concatenated after common.wgsl.

// f(q) of the cubic spline W = k f(q), q = r / h.
fn cubic_shape(r: f32) -> f32 {
    let q = r * sim.cubic.y;
    if (q <= 0.5) {
        return 6.0 * q * q * (q - 1.0) + 1.0;
    }
    let a = max(1.0 - q, 0.0);
    return 2.0 * a * a * a;
}

// grad W of the cubic spline at x_ij, |x_ij| = r: zero at r = 0 and from r = h on.
fn cubic_gradient(x_ij: vec3<f32>, r: f32) -> vec3<f32> {
    let q = r * sim.cubic.y;
    if (r <= 0.0 || q >= 1.0) {
        return vec3<f32>(0.0);
    }
    var d: f32;
    if (q <= 0.5) {
        d = 18.0 * q * q - 12.0 * q;
    } else {
        d = -6.0 * (1.0 - q) * (1.0 - q);
    }
    return x_ij * (sim.cubic.x * sim.cubic.y * d / r);
}

// One pair's term of the viscosity sum, before the sum's constant factor
// (viscosity_factor), with V_j = m / rho_j and v_ji = v_j - v_i: Müller 2003's Laplacian
// (h - r) V_j v_ji, the poly6 Laplacian (h^2 - r^2)(3 h^2 - 7 r^2) V_j v_ji, or Ihmsen et
// al. 2014's V_j (v_ij . x_ij) / (r^2 + eps h^2) grad W_cubic (the CPU's viscosity.rs).
fn viscous_term(vol: f32, r: f32, r2: f32, x_ij: vec3<f32>, v_ji: vec3<f32>) -> vec3<f32> {
    let h = sim.kernel.x;
    let h2 = sim.kernel.y;
    switch sim.viscosity_kernel {
        case 0u: {
            return (vol * max(h - r, 0.0)) * v_ji;
        }
        case 1u: {
            return (vol * max(h2 - r2, 0.0) * (3.0 * h2 - 7.0 * r2)) * v_ji;
        }
        default: {
            return (vol * dot(-v_ji, x_ij) / (r2 + sim.cubic.z)) * cubic_gradient(x_ij, r);
        }
    }
}

// The constant factor of the viscosity sum: Müller's 45/(pi h^6), the poly6 Laplacian's
// -945/(32 pi h^9), Ihmsen's 2(d + 2).
fn viscosity_factor() -> f32 {
    switch sim.viscosity_kernel {
        case 0u: {
            return sim.kernel2.y;
        }
        case 1u: {
            return sim.kernel.w;
        }
        default: {
            return sim.viscous.x;
        }
    }
}

// The colour field's force (Müller et al. 2003, eq. 19) from the pair sums
// normal = sum V_j (h^2 - r^2)^2 x_ij and lap = sum V_j (h^2 - r^2)(3 h^2 - 7 r^2):
// f_s = -sigma lap C n / |n| where |n| > threshold; w = 1 where it acts (a surface particle).
fn color_field_force(normal_sum: vec3<f32>, lap_sum: f32) -> vec4<f32> {
    let n = sim.kernel.w * normal_sum;
    let lap = sim.kernel.w * lap_sum;
    let len = length(n);
    if (len > sim.surface_dt.y && len > 0.0) {
        let f_s = n * (-sim.surface_dt.x * lap / len);
        return vec4<f32>(f_s, select(0.0, 1.0, any(f_s != vec3<f32>(0.0))));
    }
    return vec4<f32>(0.0);
}

// One pair's term of Akinci et al. 2013's surface acceleration on i, before -gamma:
// K_ij (x_ij m C(r)/r + n_i - n_j), K_ij = 2 rho_0 / (rho_i + rho_j), with their cohesion
// spline C (akinci2013.rs's CohesionSpline; akinci = (gamma, m 32 / (pi h^9), h^6 / 64,
// threshold^2)). Zero for j = i.
fn akinci_term(x_ij: vec3<f32>, r: f32, rho_i: f32, rho_j: f32, n_i: vec3<f32>,
               n_j: vec3<f32>) -> vec3<f32> {
    let h = sim.kernel.x;
    var over_r = 0.0;
    if (r > 0.0 && r <= h) {
        let u = h - r;
        let c = u * u * u * r * r;
        if (2.0 * r > h) {
            over_r = sim.akinci.y * c;
        } else {
            over_r = sim.akinci.y * (2.0 * c - sim.akinci.z / r);
        }
    }
    let k_ij = 2.0 * sim.material.x / (rho_i + rho_j);
    return (x_ij * over_r + (n_i - n_j)) * k_ij;
}
