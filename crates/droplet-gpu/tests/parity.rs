//! The GPU backend against the CPU backend on small scenes (issue 17's parity list). They
//! need a wgpu adapter: here Mesa's lavapipe (a Vulkan driver that runs on the CPU), which
//! `scripts/test.sh` installs. Without an adapter each test prints why it skips, unless
//! `DROPLET_REQUIRE_GPU_ADAPTER=1` (set by `scripts/test.sh`), which makes a missing
//! adapter a failure.
//!
//! The two backends sum the same terms in another order (the GPU searches 27 cells of its
//! own grid, the CPU its neighbour lists; f32 both), so states agree to round-off at first
//! and then drift apart as far as the dynamics amplify round-off. Each tolerance below
//! says why it is what it is.

use droplet::backend::{Backend, BackendKind, Threads};
use droplet::{BuildError, Scene, Setup};
use droplet_gpu::GpuBackend;
use glam::Vec3A;

fn setup(toml: &str) -> Setup {
    Scene::from_toml_str(toml, "(test)")
        .expect("scene parses")
        .resolve()
        .expect("scene resolves")
}

/// The GPU backend, or `None` (with the reason printed) where no adapter exists and the
/// environment does not require one.
fn gpu(setup: Setup) -> Option<GpuBackend> {
    match GpuBackend::new(setup) {
        Ok(b) => Some(b),
        Err(e @ BuildError::Backend { .. }) => {
            if std::env::var("DROPLET_REQUIRE_GPU_ADAPTER").as_deref() == Ok("1") {
                panic!("DROPLET_REQUIRE_GPU_ADAPTER=1 but the GPU backend did not start: {e}");
            }
            eprintln!(
                "skipped: no GPU backend here ({e}); set DROPLET_REQUIRE_GPU_ADAPTER=1 to fail instead"
            );
            None
        }
        Err(e) => panic!("the GPU backend refused a supported scene: {e}"),
    }
}

fn cpu(setup: Setup) -> Box<dyn Backend> {
    droplet::backend::build(setup, BackendKind::Cpu, Threads::Count(2)).expect("CPU builds")
}

fn v3(a: [f32; 3]) -> Vec3A {
    Vec3A::from(a)
}

/// A thrown block's momentum and centre of mass on both backends at `step`: momentum
/// within 1 % of the block's initial momentum m N |v0| (1.8 m/s; wall hits change it by
/// O(1) of that, and 1 % absorbs the drift of splash trajectories over a few hundred
/// steps), the centre of mass within a tenth of a spacing (2 mm), no particle outside.
fn assert_thrown_block_agrees(step: u32, c: &dyn Backend, g: &dyn Backend) {
    let (dc, dg) = (c.diagnostics(), g.diagnostics());
    let scale = c.params().particle_mass as f64 * c.len() as f64 * 1.8;
    for k in 0..3 {
        assert!(
            (dc.momentum[k] - dg.momentum[k]).abs() < 0.01 * scale,
            "step {step}: momentum {:?} (GPU) vs {:?} (CPU)",
            dg.momentum,
            dc.momentum
        );
        assert!(
            (dc.center_of_mass[k] - dg.center_of_mass[k]).abs() < 2e-3,
            "step {step}: centre of mass {:?} (GPU) vs {:?} (CPU)",
            dg.center_of_mass,
            dc.center_of_mass
        );
    }
    assert_eq!(dg.particles_outside, 0);
}

/// A water column at rest in a box, the seed's method: 8 x 12 x 8 = 768 particles.
const COLUMN: &str = "version = 1\n[simulation]\nparticle_spacing = 0.02\ntime_step = 4e-4\n\
    [material]\nviscosity = 5.0\n[container]\nsize = 0.4\nrestitution = 0.3\n\
    [[fluid]]\nshape = \"box\"\nmin = [-0.2, -0.2, -0.2]\nmax = [-0.04, 0.04, -0.04]\n";

/// A layer of water 16 cm deep on the floor of a 20 cm box, wall to wall, the seed's
/// method: 10 x 8 x 10 = 800 particles.
const LAYER: &str = "version = 1\n[simulation]\nparticle_spacing = 0.02\ntime_step = 4e-4\n\
    [material]\nviscosity = 5.0\n[container]\nsize = 0.2\nrestitution = 0.3\n\
    [[fluid]]\nshape = \"box\"\nmin = [-0.1, -0.1, -0.1]\nmax = [0.1, 0.06, 0.1]\n";

/// A cube of fluid without gravity under the seed's colour field: 10^3 = 1000 particles.
const BLOB: &str = "version = 1\n[simulation]\nparticle_spacing = 0.01\nsupport_radius = 0.02\n\
    time_step = 5e-4\n[material]\nstiffness = 100.0\nviscosity = 10.0\nsurface_tension = 1.0\n\
    surface_tension_method = \"color_field\"\nsurface_threshold = 15.0\n\
    [container]\nsize = 0.6\nrestitution = 0.5\n[gravity]\nmode = \"off\"\n\
    [[fluid]]\nshape = \"box\"\nmin = [-0.05, -0.05, -0.05]\nmax = [0.05, 0.05, 0.05]\n";

#[test]
fn the_particle_count_and_ids_survive_the_sort() {
    let s = setup(COLUMN);
    let initial = s.positions.clone();
    let Some(mut g) = gpu(s) else { return };
    // Before any step the GPU has sorted the particles once: frame() must undo it exactly.
    let f = g.frame();
    assert_eq!(f.positions.len(), initial.len());
    for (id, x) in initial.iter().enumerate() {
        assert_eq!(
            v3(f.positions[id]),
            *x,
            "particle {id} moved or was mislabelled"
        );
    }
    for _ in 0..20 {
        g.step().unwrap();
    }
    let f = g.frame();
    assert_eq!(g.len(), initial.len());
    assert_eq!(f.positions.len(), initial.len());
    // Every id appears once: after 20 steps of a resting column each particle is still
    // within a spacing (0.02 m) of where it started.
    for (id, x) in initial.iter().enumerate() {
        let moved = (v3(f.positions[id]) - *x).length();
        assert!(
            moved < 0.02,
            "particle {id} moved {moved} m in 20 steps of a resting column"
        );
    }
}

/// Per step, the density of every particle of the column against the CPU's, by id.
#[test]
fn lattice_densities_match_the_cpu_every_step() {
    let s = setup(COLUMN);
    let mut c = cpu(s.clone());
    let Some(mut g) = gpu(s) else { return };
    let mut worst = 0.0f32;
    for step in 0..=100 {
        if step > 0 {
            c.step().unwrap();
            g.step().unwrap();
        }
        let (fc, fg) = (c.frame(), g.frame());
        for (id, (rc, rg)) in fc.densities.iter().zip(&fg.densities).enumerate() {
            let rel = (rc - rg).abs() / rc;
            worst = worst.max(rel);
            // Step 0 is one density pass on identical positions: only the order of ~30 f32
            // terms differs (relative round-off ~1e-6). Later the positions differ by the
            // round-off of the steps before; a resting column under a stiff EOS amplifies
            // it mildly. 1e-4 of rho_0 (0.1 kg/m^3) is 50x what lavapipe shows at step 100.
            let tolerance = if step == 0 { 1e-5 } else { 1e-4 };
            assert!(
                rel < tolerance,
                "step {step}, particle {id}: density {rg} on the GPU, {rc} on the CPU"
            );
        }
    }
    eprintln!("largest relative density difference over 100 steps: {worst:.2e}");
}

/// Momentum, centre of mass and the density-error statistics of a block thrown at a wall
/// (walls, restitution and gravity at work), step by step.
#[test]
fn momentum_centre_of_mass_and_density_errors_match_the_cpu() {
    let mut s = setup(COLUMN);
    for v in &mut s.velocities {
        *v = Vec3A::new(1.5, 0.5, 0.8);
    }
    let mut c = cpu(s.clone());
    let Some(mut g) = gpu(s) else { return };
    for step in 1..=200 {
        let (rc, rg) = (c.step().unwrap(), g.step().unwrap());
        assert_eq!(rc.time_step, rg.time_step);
        // The statistics of the density pass: the average over 768 particles is smooth,
        // the maximum is one particle's; the splash against the wall makes both move
        // fast, so they are compared to 2 % of the CPU's value plus 1e-4 (0.01 % of
        // rho_0, the size of the round-off's effect on a single density).
        let close = |a: f32, b: f32| (a - b).abs() <= 0.02 * a.abs() + 1e-4;
        assert!(
            close(rc.average_density_error, rg.average_density_error),
            "step {step}: average density error {} (GPU) vs {} (CPU)",
            rg.average_density_error,
            rc.average_density_error
        );
        if step <= 100 {
            assert!(
                close(rc.max_density_error, rg.max_density_error),
                "step {step}: max density error {} (GPU) vs {} (CPU)",
                rg.max_density_error,
                rc.max_density_error
            );
        }
        if step % 20 == 0 {
            assert_thrown_block_agrees(step, c.as_ref(), &g);
            let (dc, dg) = (c.diagnostics(), g.diagnostics());
            // Neighbour counts are integers over the same positions up to round-off.
            assert!(
                (dc.average_neighbours - dg.average_neighbours).abs()
                    < 0.05 * dc.average_neighbours
            );
        }
    }
}

/// A resting layer settles the same way: its centre of mass and its r.m.s. speed.
#[test]
fn a_resting_column_rests_on_both_backends() {
    let s = setup(LAYER);
    let mut c = cpu(s.clone());
    let Some(mut g) = gpu(s) else { return };
    for _ in 0..300 {
        c.step().unwrap();
        g.step().unwrap();
    }
    let rms = |b: &dyn Backend| {
        let f = b.frame();
        let sum: f64 = f
            .velocities
            .iter()
            .map(|&v| v3(v).length_squared() as f64)
            .sum();
        (sum / f.velocities.len() as f64).sqrt()
    };
    let (vc, vg) = (rms(c.as_ref()), rms(&g));
    let (dc, dg) = (c.diagnostics(), g.diagnostics());
    eprintln!(
        "r.m.s. speed after 300 steps: GPU {vg} m/s, CPU {vc} m/s; centre of mass {:?} vs {:?}",
        dg.center_of_mass, dc.center_of_mass
    );
    // The layer sinks a little under the EOS' compression and rings: the height of its
    // centre of mass agrees to 0.1 mm (a two-hundredth of a spacing) on both.
    assert!(
        (dc.center_of_mass[1] - dg.center_of_mass[1]).abs() < 1e-4,
        "{:?} vs {:?}",
        dg.center_of_mass,
        dc.center_of_mass
    );
    // Both are near rest to the same degree: the r.m.s. speed is well below the 1.8 m/s
    // of a fall over the layer's height (it still rings at ~0.26 m/s after 0.12 s), on
    // both, and agrees within 5 % (lavapipe: 1e-4).
    assert!(vg < 0.5 && vc < 0.5, "GPU {vg} m/s, CPU {vc} m/s");
    assert!((vg - vc).abs() < 0.05 * vc, "GPU {vg} m/s, CPU {vc} m/s");
    assert_eq!(dg.momentum.map(f64::is_finite), [true; 3]);
}

/// The zero-gravity cube under the colour field rounds off the same way on both.
#[test]
fn the_zero_gravity_blob_rounds_off_the_same_way() {
    let s = setup(BLOB);
    let start: Vec<Vec3A> = s.positions.clone();
    let mut c = cpu(s.clone());
    let Some(mut g) = gpu(s) else { return };
    let a0 = droplet::analysis::asphericity(&start, 200);
    for _ in 0..200 {
        c.step().unwrap();
        g.step().unwrap();
    }
    let points =
        |b: &dyn Backend| -> Vec<Vec3A> { b.frame().positions.into_iter().map(v3).collect() };
    let (pc, pg) = (points(c.as_ref()), points(&g));
    let (ac, ag) = (
        droplet::analysis::asphericity(&pc, 200),
        droplet::analysis::asphericity(&pg, 200),
    );
    // The cube's corners pull in: asphericity falls on both...
    assert!(
        ac < 0.9 * a0 && ag < 0.9 * a0,
        "start {a0}, CPU {ac}, GPU {ag}"
    );
    // ...by the same amount, within 5 % of the CPU's value (a shape measure of the
    // outermost particles in 200 directions, which round-off moves first).
    assert!((ac - ag).abs() < 0.05 * ac, "CPU {ac}, GPU {ag}");
    let (dc, dg) = (c.diagnostics(), g.diagnostics());
    for k in 0..3 {
        // The colour field is not momentum-conserving; both drift the same way: the
        // centre of mass agrees to a tenth of a spacing (1 mm).
        assert!(
            (dc.center_of_mass[k] - dg.center_of_mass[k]).abs() < 1e-3,
            "{:?} vs {:?}",
            dg.center_of_mass,
            dc.center_of_mass
        );
    }
    assert!(
        g.surface_flags().contains(&1),
        "the colour field found a surface"
    );
}

/// WCSPH with its adaptive step: the same time steps (to 1 %) and densities.
#[test]
fn wcsph_with_the_adaptive_step_matches_the_cpu() {
    let s = setup(&format!("{COLUMN}[solver]\npressure = \"wcsph\"\n"));
    assert!(s.params.adaptive_time_step.is_some());
    let mut c = cpu(s.clone());
    let Some(mut g) = gpu(s) else { return };
    for step in 1..=100 {
        let (rc, rg) = (c.step().unwrap(), g.step().unwrap());
        // The step follows max speed and max acceleration, one particle's each: 1 %.
        assert!(
            (rc.time_step - rg.time_step).abs() <= 0.01 * rc.time_step,
            "step {step}: dt {} (GPU) vs {} (CPU)",
            rg.time_step,
            rc.time_step
        );
    }
    let (fc, fg) = (c.frame(), g.frame());
    for (rc, rg) in fc.densities.iter().zip(&fg.densities) {
        // As in the seed's lattice test, with Tait's seventh power amplifying density
        // round-off into pressure: 1e-3 of rho_0.
        assert!((rc - rg).abs() < 1e-3 * rc, "{rg} vs {rc}");
    }
}

/// A turning box keeps every particle inside on the GPU too.
#[test]
fn a_turning_box_keeps_the_particles_inside() {
    let s = setup(&format!(
        "{}[container]\nsize = 0.4\nrestitution = 0.3\nangular_velocity = [0.0, 0.0, 3.0]\n",
        COLUMN.replace("[container]\nsize = 0.4\nrestitution = 0.3\n", "")
    ));
    let Some(mut g) = gpu(s) else { return };
    for _ in 0..150 {
        g.step().unwrap();
    }
    assert!(g.container().orientation.to_axis_angle().1 > 0.1);
    assert_eq!(g.diagnostics().particles_outside, 0);
}

/// What the GPU does not implement is refused at build time, by name (no adapter needed).
#[test]
fn unsupported_methods_are_refused_by_name() {
    let refused = |toml: &str| match GpuBackend::new(setup(toml)) {
        Err(BuildError::Unsupported {
            what, supported, ..
        }) => format!("{what} | {supported}"),
        other => panic!("expected a refusal, got {other:?}"),
    };
    let e = refused(&format!(
        "{COLUMN}[solver]\npressure = \"dfsph\"\n[boundary]\nwalls = \"particles\"\n"
    ));
    assert!(e.contains("walls \"particles\""), "{e}");
    // The kernel the scene builder pairs with each solver, and no other.
    let mut s = setup(COLUMN);
    s.params.pressure_solver = droplet::solver::PressureSolver::Dfsph;
    let e = match GpuBackend::new(s) {
        Err(BuildError::Unsupported { what, .. }) => what,
        other => panic!("expected a refusal, got {other:?}"),
    };
    assert!(
        e.contains("Poly6 density kernel") && e.contains("\"dfsph\""),
        "{e}"
    );
    let e = refused(&format!("{COLUMN}[boundary]\nwalls = \"particles\"\n"));
    assert!(e.contains("walls \"particles\""), "{e}");
    let e = refused(&BLOB.replace("\"color_field\"", "\"zorilla2020\""));
    assert!(
        e.contains("\"zorilla2020\" with surface_tension > 0")
            && e.contains("\"color_field\", \"akinci2013\""),
        "{e}"
    );
}

/// The grid search against a brute-force O(N^2) oracle: every particle's first density
/// (the build's density pass: count, multi-level scan, scatter, 27-cell sums) equals the
/// poly6 sum over all pairs, in f64, to f32 round-off. Random points, a clump of 64 in one
/// cell, and 40 points outside the box (they land in the grid's border cells).
#[test]
fn the_grid_search_finds_every_neighbour() {
    use droplet::params::{GravityMode, Params};
    let mut state = 12345u64;
    let mut random = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 40) as f32) / (1u64 << 24) as f32
    };
    let mut x = Vec::new();
    for _ in 0..1500 {
        x.push(Vec3A::new(random(), random(), random()) * 0.24 - Vec3A::splat(0.12));
    }
    for _ in 0..64 {
        x.push(Vec3A::new(random(), random(), random()) * 0.004 + Vec3A::new(0.05, -0.03, 0.01));
    }
    for k in 0..40 {
        // Beyond the walls at +-0.15 by up to 0.2 m, in every direction.
        let d = Vec3A::new(random() - 0.5, random() - 0.5, random() - 0.5).normalize();
        x.push(d * (0.27 + 0.2 * (k as f32 / 40.0)));
    }
    let params = Params::default();
    let h = params.support_radius;
    let s = Setup::new(
        params,
        droplet::CubeBox::new(Vec3A::ZERO, 0.3),
        GravityMode::Off,
        x.clone(),
        vec![Vec3A::ZERO; x.len()],
    );
    let Some(g) = gpu(s) else { return };
    let f = g.frame();
    let (h2, m) = ((h * h) as f64, params.particle_mass as f64);
    let norm = 315.0 / (64.0 * std::f64::consts::PI * (h as f64).powi(9));
    for (i, x_i) in x.iter().enumerate() {
        let sum: f64 = x
            .iter()
            .map(|x_j| {
                let r2 = (*x_i - *x_j).as_dvec3().length_squared();
                if r2 < h2 { (h2 - r2).powi(3) } else { 0.0 }
            })
            .sum();
        let expected = m * norm * sum;
        let got = f.densities[i] as f64;
        // One missed neighbour changes a density by at least m W(h - 1e-3) / rho ~ 1e-4
        // here; f32 sums of ~60 terms round at ~1e-6.
        assert!(
            (got - expected).abs() <= 1e-5 * expected,
            "particle {i} at {x_i}: GPU density {got}, all pairs {expected}"
        );
    }
}

/// Controls reach the GPU as the CPU: gravity following a camera whose up is +x pulls
/// the block towards -x on both, by the same momentum; a box pose is normalised.
#[test]
fn controls_reach_the_gpu_as_the_cpu() {
    use droplet::backend::Control;
    use droplet::params::GravityMode;
    let s = setup(COLUMN);
    let mut c = cpu(s.clone());
    let Some(mut g) = gpu(s) else { return };
    for b in [c.as_mut(), &mut g as &mut dyn Backend] {
        b.apply(Control::Gravity(GravityMode::FollowCamera {
            magnitude: 9.81,
        }))
        .unwrap();
        b.apply(Control::CameraUp(Vec3A::new(2.0, 0.0, 0.0)))
            .unwrap();
        assert_eq!(b.gravity(), Vec3A::new(-9.81, 0.0, 0.0));
    }
    for _ in 0..30 {
        c.step().unwrap();
        g.step().unwrap();
    }
    let (pc, pg) = (c.diagnostics().momentum, g.diagnostics().momentum);
    assert!(pg[0] < 0.0, "{pg:?}");
    // 30 steps of free fall and a first touch of the -x wall: 1 % of the x momentum.
    for k in 0..3 {
        assert!(
            (pc[k] - pg[k]).abs() < 0.01 * pc[0].abs(),
            "GPU {pg:?}, CPU {pc:?}"
        );
    }
    g.apply(Control::BoxPose {
        orientation: glam::Quat::from_xyzw(0.0, 0.0, 2.0, 2.0),
        angular_velocity: Vec3A::ZERO,
    })
    .unwrap();
    assert!((g.container().orientation.length() - 1.0).abs() < 1e-6);
}

/// A time step far above the CFL bound blows up with a diagnosis naming a real particle
/// and the CFL bound, as on the CPU, instead of running on with garbage.
#[test]
fn a_blow_up_is_reported_with_the_particle_and_the_cause() {
    let s = setup(&COLUMN.replace("time_step = 4e-4", "time_step = 2e-2"));
    let n = s.len() as u32;
    let Some(mut g) = gpu(s) else { return };
    let blow_up = (0..100)
        .find_map(|_| g.step().err())
        .expect("a 50x CFL step blows up within 100 steps");
    assert!(blow_up.particle < n, "{blow_up}");
    assert!(blow_up.to_string().contains("CFL bound"), "{blow_up}");
}

/// DFSPH on the layer of water wall to wall (the walls act as half spaces): the first
/// density pass, then 100 steps side by side.
#[test]
fn dfsph_matches_the_cpu_step_by_step() {
    let s = setup(&format!("{LAYER}[solver]\npressure = \"dfsph\"\n"));
    let mut c = cpu(s.clone());
    let Some(mut g) = gpu(s) else { return };
    let relative = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs() / x)
            .fold(0.0f32, f32::max)
    };
    // The build's density pass on identical positions: the cubic spline's sum in another
    // order and the walls' integrals from the GPU's table (interpolated over 1024
    // intervals: ~1e-7). Without the walls' term the corner particles lose half their
    // density.
    let start = relative(&c.frame().densities, &g.frame().densities);
    assert!(start < 1e-5, "step 0: densities differ by {start:.2e}");
    let (mut iterations_cpu, mut iterations_gpu) = (0u32, 0u32);
    for step in 1..=100 {
        let (rc, rg) = (c.step().unwrap(), g.step().unwrap());
        // The step follows max |v + dt a|, one particle's (1 %; lavapipe: equal to 4
        // digits).
        assert!(
            (rc.time_step - rg.time_step).abs() <= 0.01 * rc.time_step,
            "step {step}: dt {} (GPU) vs {} (CPU)",
            rg.time_step,
            rc.time_step
        );
        for solve in [
            (rc.density_solve, rg.density_solve),
            (rc.divergence_solve, rg.divergence_solve),
        ] {
            let (sc, sg) = (solve.0.unwrap(), solve.1.unwrap());
            iterations_cpu += sc.iterations;
            iterations_gpu += sg.iterations;
            assert!(sg.converged, "step {step}: {sg:?}");
        }
        // The density statistics: 2 % of the CPU's value plus 1e-5 of rho_0.
        let close = |a: f32, b: f32| (a - b).abs() <= 0.02 * a.abs() + 1e-5;
        assert!(
            close(rc.average_density_error, rg.average_density_error),
            "step {step}: average density error {} (GPU) vs {} (CPU)",
            rg.average_density_error,
            rc.average_density_error
        );
    }
    // The solves stop on the same rule: the iteration counts agree except where round-off
    // moves an error across the tolerance (5 %; lavapipe: 625 and 625).
    let (ic, ig) = (iterations_cpu as f64, iterations_gpu as f64);
    assert!(
        (ic - ig).abs() <= 0.05 * ic,
        "iterations {ig} (GPU) vs {ic} (CPU)"
    );
    let after = relative(&c.frame().densities, &g.frame().densities);
    // 1e-3 of rho_0 after 100 steps (lavapipe: 2.4e-5).
    assert!(
        after < 1e-3,
        "after 100 steps: densities differ by {after:.2e}"
    );
    let (dc, dg) = (c.diagnostics(), g.diagnostics());
    // The layer settles onto the floor: the floor's half space takes the weight. Its
    // momentum against 1e-4 of m N g t, what the walls absorbed (a missing wall term
    // lets the layer fall: 15x the CPU's momentum).
    let scale = c.params().particle_mass as f64 * c.len() as f64 * 9.81 * c.time();
    for k in 0..3 {
        assert!(
            (dc.momentum[k] - dg.momentum[k]).abs() < 1e-4 * scale,
            "momentum {:?} (GPU) vs {:?} (CPU)",
            dg.momentum,
            dc.momentum
        );
        assert!(
            (dc.center_of_mass[k] - dg.center_of_mass[k]).abs() < 1e-4,
            "centre of mass {:?} (GPU) vs {:?} (CPU)",
            dg.center_of_mass,
            dc.center_of_mass
        );
    }
    eprintln!(
        "DFSPH, 100 steps: iterations {ig}/{ic}, densities {after:.2e}, centre of mass {:?} / {:?}",
        dg.center_of_mass, dc.center_of_mass
    );
}

/// DFSPH with a block thrown across a turning box (the walls move: their velocity enters
/// the solves' density rates), Ihmsen's viscosity (DFSPH's default) and the colour field.
#[test]
fn dfsph_in_a_turning_box_matches_the_cpu() {
    let text = format!(
        "{}[container]\nsize = 0.4\nrestitution = 0.3\nangular_velocity = [0.0, 0.0, 2.0]\n\
         [solver]\npressure = \"dfsph\"\n",
        COLUMN
            .replace("[container]\nsize = 0.4\nrestitution = 0.3\n", "")
            .replace(
                "viscosity = 5.0",
                "viscosity = 1.0\nsurface_tension = 0.5\nsurface_tension_method = \"color_field\""
            )
    );
    let mut s = setup(&text);
    assert_eq!(
        s.params.viscosity_kernel,
        droplet::params::ViscosityKernel::Ihmsen2014
    );
    for v in &mut s.velocities {
        *v = Vec3A::new(1.5, 0.5, 0.8);
    }
    let mut c = cpu(s.clone());
    let Some(mut g) = gpu(s) else { return };
    for step in 1..=150 {
        let (rc, rg) = (c.step().unwrap(), g.step().unwrap());
        // One particle's speed sets the step: after the splash (step ~100) round-off has
        // moved single particles apart, and the statistics below take over.
        assert!(
            step > 100 || (rc.time_step - rg.time_step).abs() <= 0.01 * rc.time_step,
            "step {step}: dt {} (GPU) vs {} (CPU)",
            rg.time_step,
            rc.time_step
        );
        if step % 25 == 0 {
            assert_thrown_block_agrees(step, c.as_ref(), &g);
        }
    }
    assert!(g.container().orientation.to_axis_angle().1 > 0.1);
    let (fc, fg) = (c.surface_flags(), g.surface_flags());
    let (sc, sg) = (
        fc.iter().filter(|&&f| f == 1).count() as f64,
        fg.iter().filter(|&&f| f == 1).count() as f64,
    );
    // The colour field's surface: the same count within 5 %.
    assert!(
        sc > 0.0 && (sc - sg).abs() <= 0.05 * sc,
        "surface particles {sg} (GPU) vs {sc} (CPU)"
    );
}

/// Frames read back with their step (`prefetch_frame`) are exactly the frames read after
/// it, for the seed's step and DFSPH; a prefetched frame nobody read is dropped at the
/// next step, never served for a later one.
#[test]
fn prefetched_frames_are_the_frames_read_after_the_step() {
    for text in [
        COLUMN.to_string(),
        format!("{LAYER}[solver]\npressure = \"dfsph\"\n"),
    ] {
        let Some(mut g) = gpu(setup(&text)) else {
            return;
        };
        let mut frames = 0;
        for k in 1..=30 {
            let due = k % 5 == 0;
            if due {
                g.prefetch_frame();
            }
            g.step().unwrap();
            if due {
                let (ahead, now) = (g.frame(), g.frame_read_now());
                assert_eq!((ahead.step, ahead.time), (now.step, now.time));
                assert_eq!(ahead.step, g.step_count());
                assert_eq!(ahead.positions, now.positions, "step {k}");
                assert_eq!(ahead.velocities, now.velocities, "step {k}");
                assert_eq!(ahead.densities, now.densities, "step {k}");
                assert_eq!(ahead.pressures, now.pressures, "step {k}");
                frames += 1;
            }
        }
        assert_eq!(g.frames_read_ahead(), frames);
        g.prefetch_frame();
        g.step().unwrap();
        g.step().unwrap();
        let late = g.frame();
        assert_eq!(late.step, g.step_count());
        assert_eq!(g.frames_read_ahead(), frames, "a stale prefetch was served");
        assert_eq!(late.positions, g.frame_read_now().positions);
    }
}

/// Akinci et al. 2013's surface tension (the default method) on the zero-gravity cube, with
/// the seed's solver and with DFSPH: it rounds off as on the CPU, and its pairwise forces
/// keep the blob's momentum at zero (the colour field's do not).
#[test]
fn akinci_surface_tension_matches_the_cpu() {
    for solver in ["muller2003", "dfsph"] {
        let text = format!(
            "{}[solver]\npressure = \"{solver}\"\n",
            BLOB.replace("\"color_field\"", "\"akinci2013\"")
                .replace("surface_tension = 1.0", "surface_tension = 3.0")
        );
        let s = setup(&text);
        let start: Vec<Vec3A> = s.positions.clone();
        let mut c = cpu(s.clone());
        let Some(mut g) = gpu(s) else { return };
        let a0 = droplet::analysis::asphericity(&start, 200);
        for _ in 0..200 {
            c.step().unwrap();
            g.step().unwrap();
        }
        let points =
            |b: &dyn Backend| -> Vec<Vec3A> { b.frame().positions.into_iter().map(v3).collect() };
        let (ac, ag) = (
            droplet::analysis::asphericity(&points(c.as_ref()), 200),
            droplet::analysis::asphericity(&points(&g), 200),
        );
        let (dc, dg) = (c.diagnostics(), g.diagnostics());
        let m = c.params().particle_mass as f64 * c.len() as f64;
        let speed = |d: &droplet::backend::Diagnostics| {
            (d.momentum.iter().map(|p| p * p).sum::<f64>()).sqrt() / m
        };
        eprintln!(
            "{solver}: asphericity {a0:.4} -> CPU {ac:.4}, GPU {ag:.4}; centre-of-mass speed CPU {:.2e}, GPU {:.2e} m/s; com {:?} / {:?}",
            speed(&dc),
            speed(&dg),
            dg.center_of_mass,
            dc.center_of_mass
        );
        // The cube's corners pull in on both (DFSPH's incompressible blob more slowly: it
        // relaxes at its viscous time, docs/surface-tension.md), by the same amount within
        // 5 % (lavapipe: equal to 4 digits).
        assert!(
            ac < a0 - 0.005 && ag < a0 - 0.005,
            "{solver}: start {a0}, CPU {ac}, GPU {ag}"
        );
        assert!((ac - ag).abs() < 0.05 * ac, "{solver}: CPU {ac}, GPU {ag}");
        // Pairwise and antisymmetric: the blob's centre of mass does not start to move
        // (lavapipe: 3e-9 m/s, the CPU's size; the surface accelerations are ~1 m/s^2, so
        // a one-per-mille imbalance over these 0.1 s would show as 1e-4 m/s).
        assert!(
            speed(&dg) < 1e-6,
            "{solver}: the blob moves at {} m/s",
            speed(&dg)
        );
        assert!(g.surface_flags().contains(&1), "{solver}: no surface found");
    }
}
