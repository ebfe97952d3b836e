//! Quick versions of the validation cases (`droplet validate --quick`), asserting the
//! targets the solvers meet. The full report is `droplet validate`.

use droplet::Threads;
use droplet::boundary::WallModel;
use droplet::solver::PressureSolver;
use droplet::validation::{CROSSING_FLOOR, Resolution, cpu, oscillation_crossings, run_case};

/// A metric of a quick case on particle walls (the default of `droplet validate`).
fn metric(case: &str, solver: PressureSolver, name: &str) -> f64 {
    let r = run_case(
        case,
        solver,
        Resolution::Quick,
        WallModel::Particles,
        &cpu(Threads::PerCore),
    )
    .expect("known case");
    assert!(r.failure.is_none(), "{case} {}: {:?}", r.solver, r.failure);
    r.metrics
        .iter()
        .find(|m| m.name.starts_with(name))
        .unwrap_or_else(|| panic!("no metric {name}"))
        .value
}

#[test]
fn dfsph_keeps_a_resting_column_at_its_density_tolerance_and_hydrostatic_pressure() {
    // Targets (validation-data.md): the solver's tolerance, 0.1 % average compression, and
    // the pressure in the frames against rho_0 g d in the interior within the quick case's
    // 15 % (0.976 at this resolution, 1.003 at the full one where the target is 2 %; the
    // first DFSPH wrote a per-step correction with a slope of 0.05).
    let r = run_case(
        "hydrostatic",
        PressureSolver::Dfsph,
        Resolution::Quick,
        WallModel::Particles,
        &cpu(Threads::PerCore),
    )
    .expect("known case");
    assert!(r.failure.is_none(), "{:?}", r.failure);
    assert!(r.passed(), "{:?}", r.metrics);
}

#[test]
fn wcsph_keeps_a_resting_column_within_one_percent() {
    // Target: 1 % with c = 25 m/s, about 10 x the largest speed of the settling column.
    let e = metric(
        "hydrostatic",
        PressureSolver::Wcsph,
        "average density error",
    );
    assert!(e <= 1e-2, "WCSPH average density error {e}");
}

#[test]
fn the_seed_solver_rounds_the_zero_gravity_cube() {
    let r = run_case(
        "blob",
        PressureSolver::Muller2003,
        Resolution::Quick,
        WallModel::Particles,
        &cpu(Threads::PerCore),
    )
    .unwrap();
    assert!(r.passed(), "{:?}", r.metrics);
}

/// Issue #14 item 3 for akinci2013 at the quick resolution, the case's large swing (eps =
/// 0.5 1/s, the poles 35 % out): the WCSPH drop, settled at rest first, rings at Rayleigh's
/// period within 10 % (measured 2.17 s against 2.22 s, from its first two zero crossings),
/// and its deformation crosses zero four times in 2.25 periods. The two later crossings are
/// below the noise floor of `oscillation_crossings` (a tenth of the first swing; the drop
/// damps by about 2.5 per half swing) and do not count in the period. This is a guard on the
/// model's large-amplitude behaviour, not a pass of Rayleigh's linear law: the small swing
/// of the same case (eps = 0.1, the third metric) rings about 20 % fast, because
/// Akinci's bulk cohesion makes the settled ball a soft elastic-plastic solid
/// (docs/surface-tension.md, "The cause").
#[test]
fn the_wcsph_drop_rings_at_rayleighs_period_on_its_large_swing() {
    let r = run_case(
        "oscillating_drop",
        PressureSolver::Wcsph,
        Resolution::Quick,
        WallModel::Particles,
        &cpu(Threads::PerCore),
    )
    .expect("known case");
    assert!(r.failure.is_none(), "{:?}", r.failure);
    let series = &r.series[0].simulated;
    let all = oscillation_crossings(series, 0.0);
    let kept = oscillation_crossings(series, CROSSING_FLOOR);
    let period = r
        .metrics
        .iter()
        .find(|m| m.name == "mode-2 period (s)")
        .expect("period metric");
    let small = r
        .metrics
        .iter()
        .find(|m| m.name.starts_with("mode-2 period at eps"))
        .expect("small-swing period metric");
    eprintln!("small swing: period {:.3} s", small.value);
    // The small swing rings (a whole period of extrema), whatever its period.
    assert!(small.value.is_finite(), "{small:?}");
    eprintln!(
        "zero crossings {all:?}, above the floor {kept:?}; period {:.3} s against {:?} s",
        period.value, period.reference
    );
    assert!(all.len() >= 4, "{all:?}: fewer than two periods");
    assert!(
        kept.len() >= 2,
        "{kept:?}: not one period above the noise floor"
    );
    assert_eq!(period.passed(), Some(true), "{period:?}");
}

#[test]
fn wcsph_and_dfsph_dam_break_fronts_follow_martin_and_moyce() {
    // Target: surge front within 10 % of Martin & Moyce (1952) for T <= 2.5, in a slab
    // between the front and back walls (boundary particles). WCSPH meets it (7.8 %).
    let e = metric(
        "dam_break",
        PressureSolver::Wcsph,
        "largest relative front error",
    );
    assert!(e <= 0.10, "Wcsph: front error {e}");
    // DFSPH meets it with its default viscosity model, ihmsen2014 (9.0 %; with muller2003
    // 11.3 %): its front leads the experiment at T = 0.8-1.6 and meets it from T = 2, as
    // SPlisHSPlasH 2.19's DFSPH does on the same case (8.9 %,
    // peers/splishsplash/dam_break_front.py). Issue #13's 5 % is not met.
    let e = metric(
        "dam_break",
        PressureSolver::Dfsph,
        "largest relative front error",
    );
    assert!(e <= 0.10, "Dfsph: front error {e}");
}

#[test]
fn wcsph_column_rests_at_low_viscosity_on_both_wall_models() {
    // With the poly6 pressure gradient (consistent with the density sum) a resting column
    // at mu = 0.5 Pa s calms down to 0.015-0.03 m/s r.m.s. by 2 s; with the spiky gradient it
    // boiled at 3.2 m/s (docs/method.md). Tolerance: 0.06 m/s in the lower half at 2 s.
    for walls in ["planes", "particles"] {
        let text = format!(
            "version = 1\n[simulation]\nparticle_spacing = 0.02\n[material]\nviscosity = 0.5\n\
             [solver]\npressure = \"wcsph\"\n[boundary]\nwalls = \"{walls}\"\n[container]\nsize = 0.4\n\
             [[fluid]]\nshape = \"box\"\nmin = [-0.2, -0.2, -0.2]\nmax = [0.2, 0.1, 0.2]\n"
        );
        let mut sim = droplet::Scene::from_toml_str(&text, "column.toml")
            .unwrap()
            .build()
            .unwrap();
        while sim.time() < 2.0 {
            sim.step().unwrap();
        }
        let (sum, n) = sim
            .positions()
            .iter()
            .zip(sim.velocities())
            .filter(|(x, _)| x.y < 0.0)
            .fold((0.0f32, 0usize), |(s, n), (_, v)| {
                (s + v.length_squared(), n + 1)
            });
        let rms = (sum / n as f32).sqrt();
        eprintln!("WCSPH column on {walls}: rms speed of the lower half {rms:.4} m/s");
        assert!(rms < 0.06, "{walls}: rms {rms} m/s");
    }
}
