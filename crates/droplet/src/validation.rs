//! Validation cases against the reference data of `shared/reference/validation-data.md`:
//! hydrostatic column, dam break (Martin & Moyce 1952), zero-gravity blob (a cube to a sphere), and
//! the oscillating drop (Rayleigh). Each case builds its scene for a given solver and
//! resolution, runs it and returns measured metrics with their references and
//! tolerances, plus time series for plots. `droplet validate` writes the report; the test
//! suite runs quick versions.

use crate::Real;
use crate::analysis::asphericity;
use crate::backend::{self, Backend, BackendKind, Threads};
use crate::boundary::WallModel;
use crate::scene::Scene;
use crate::setup::Setup;
use crate::solver::PressureSolver;
use crate::{BlowUp, BuildError};

/// One measured quantity.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Metric {
    /// What it is.
    pub name: String,
    /// Measured value.
    pub value: f64,
    /// Reference value, if any.
    pub reference: Option<f64>,
    /// Largest acceptable |value - reference| / |reference| (or |value| if no reference).
    pub tolerance: Option<f64>,
}

impl Metric {
    /// Relative error against the reference.
    pub fn relative_error(&self) -> Option<f64> {
        self.reference
            .map(|r| (self.value - r).abs() / r.abs().max(1e-300))
    }

    /// Whether the tolerance is met (None if there is no tolerance).
    pub fn passed(&self) -> Option<bool> {
        let tol = self.tolerance?;
        Some(match self.relative_error() {
            Some(e) => e <= tol,
            None => self.value.abs() <= tol,
        })
    }
}

/// A named series of (x, y) points, with an optional reference series.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Series {
    /// Title (used as file name stem).
    pub name: String,
    /// Axis labels.
    pub x_label: String,
    /// Axis labels.
    pub y_label: String,
    /// Simulated points.
    pub simulated: Vec<(f64, f64)>,
    /// Reference points.
    pub reference: Vec<(f64, f64)>,
}

/// The result of one case with one solver.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CaseReport {
    /// Case name.
    pub case: String,
    /// Solver name.
    pub solver: String,
    /// Wall model (`planes` or `particles`).
    pub walls: String,
    /// Particles.
    pub particles: usize,
    /// Steps run.
    pub steps: u64,
    /// Metrics.
    pub metrics: Vec<Metric>,
    /// Series for plots.
    pub series: Vec<Series>,
    /// A blow-up, if the run stopped early.
    pub failure: Option<String>,
}

impl CaseReport {
    /// Whether every metric with a tolerance passed and the run completed.
    pub fn passed(&self) -> bool {
        self.failure.is_none() && self.metrics.iter().all(|m| m.passed().unwrap_or(true))
    }
}

/// The cases, by name.
pub const CASES: [&str; 4] = ["hydrostatic", "dam_break", "blob", "oscillating_drop"];

/// Resolution of a run: `quick` for the test suite, `full` for the report.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Resolution {
    /// Small and short (seconds on 2 cores).
    Quick,
    /// The report's resolution (minutes).
    Full,
}

/// Solver name as in scene files.
pub fn solver_name(s: PressureSolver) -> &'static str {
    match s {
        PressureSolver::Muller2003 => "muller2003",
        PressureSolver::Wcsph => "wcsph",
        PressureSolver::Dfsph => "dfsph",
    }
}

/// Wall model name as in scene files.
pub fn walls_name(w: WallModel) -> &'static str {
    match w {
        WallModel::Planes => "planes",
        WallModel::Particles => "particles",
    }
}

/// Runs a case by name with the given box-wall model (the zero-gravity cases do not
/// touch the walls).
pub fn run_case(
    case: &str,
    solver: PressureSolver,
    resolution: Resolution,
    walls: WallModel,
    backend: BuildBackend,
) -> Option<CaseReport> {
    let mut r = match case {
        "hydrostatic" => hydrostatic(solver, resolution, walls, backend),
        "dam_break" => dam_break(solver, resolution, walls, backend),
        "blob" => blob(solver, resolution, walls, backend),
        "oscillating_drop" => oscillating_drop(solver, resolution, walls, backend),
        _ => return None,
    };
    r.walls = walls_name(walls).into();
    Some(r)
}

fn solver_toml(solver: PressureSolver, walls: WallModel) -> String {
    format!(
        "[solver]\npressure = \"{}\"\nsound_speed = 25.0\nmax_time_step = 2e-3\n[boundary]\nwalls = \"{}\"\n",
        solver_name(solver),
        walls_name(walls)
    )
}

/// Why a metric that misses its target does, as far as it was measured; `None` if
/// there is no note for it. Printed under the table of `droplet validate`.
pub fn known_deviation(
    case: &str,
    solver: &str,
    walls: &str,
    metric: &str,
) -> Option<&'static str> {
    Some(match (case, solver, walls) {
        ("hydrostatic", "muller2003" | "wcsph", "planes") if metric.ends_with("wall layer") => {
            "Plane walls hold the seed's and WCSPH's wall layer by clamping positions, not by a \
             pressure force, so its pressure is not a hydrostatic one (slope 1.87 with the seed's \
             solver, 0.88 with WCSPH, full resolution)."
        }
        ("hydrostatic", _, _) if metric.ends_with("wall layer") => {
            "Fluid particles within a support radius of a side wall, where the pressure rises \
             faster than rho_0 g d (the interior, the target, meets it). The walls (boundary \
             particles, or DFSPH's half spaces on planes) enter the pressure force with the fluid \
             particle's own pressure mirrored (Akinci et al. 2012, as BK17 and SPlisHSPlasH \
             do), which carries no vertical \
             gradient, so a first-layer particle's weight is held by its fluid neighbours alone: \
             their vertical moment sum V_j (y_j - y_i) dW/dy is 0.667 in the first layer and \
             0.999 in the second (DFSPH, full resolution, after 3 s), so the first layer's \
             pressure grows 1.5 times as fast and the band of two layers fits 1.28. The wall \
             feels the column's weight all the same (the force is antisymmetric). Extrapolating \
             the pressure to the boundary samples (Band et al. 2018) would remove it; not built."
        }
        ("hydrostatic", "muller2003", _) if metric.starts_with("pressure gradient") => {
            "The seed's symmetric force -sum m_j (p_i + p_j) / (2 rho_j) grad W estimates only half of \
             grad p: the p_i half sums to p_i sum V_j grad W_ij, which vanishes inside the fluid, and \
             the p_j half is 0.95 grad p / 2 (the spiky gradient's consistency on a lattice with \
             h = 2 s, computed: 0.947). At rest the equation-of-state pressure therefore grows at \
             about 2.1 rho_0 g (measured in the interior: 2.19 at the quick and the full resolution on \
             particle walls, 2.09 on planes at the full one). The seed's method is kept as it is; \
             WCSPH and DFSPH use consistent forms."
        }
        ("hydrostatic", "wcsph", "planes") if metric.starts_with("pressure gradient") => {
            "Plane walls hold the column by clamping positions, not by pressure, so the bottom \
             layers carry less pressure and the fitted slope is low (0.94 at the full resolution); \
             with particle walls it is 0.984, within the target."
        }
        ("dam_break", "muller2003", _) => {
            "The seed's front starts late (Z <= 1 until T = 0.4 on particle walls, 0.6 on planes) \
             and then runs ahead (11-17 % for T = 2.2-2.5 on particle walls). What differs from \
             WCSPH, which meets the target on the same walls, is the seed's pressure stage: the \
             linear equation of state (k = 2000, c = 45 m/s) and the symmetric force that acts \
             with half the pressure gradient (hydrostatic note)."
        }
        ("dam_break", _, "planes") => {
            "With plane walls the seed and WCSPH fronts lag at first (Z < 1 until T = 0.6) and \
             DFSPH's runs ahead by up to 28 % around T = 0.8; the cause was not isolated. With \
             particle walls (the default of `droplet validate`) WCSPH is 8.6 % and DFSPH 8.2 % \
             off at the quick resolution."
        }
        ("dam_break", "dfsph", "particles") => {
            "DFSPH's front leads Martin & Moyce at T = 0.8-1.6 and meets it within 3 % from \
             T = 2. With its default viscosity model, ihmsen2014, the quick case leads by 9.0 %, \
             as SPlisHSPlasH 2.19's DFSPH does on it (8.9 %, peers/splishsplash/dam_break_front.py); \
             with muller2003 it led by 11.3 % (quick) and 11.9 % (full). The early points of the \
             experiment are commonly read as delayed by the gate's opening."
        }
        ("blob", "dfsph", _) if metric.starts_with("largest asphericity from 3 s") => {
            "With DFSPH the blob rounds more slowly than with the compressible solvers: an \
             incompressible viscous drop relaxes at its viscous time, not faster through \
             compression (with muller2003 viscosity 0.026 at 3 s on the shipped scene; with \
             DFSPH's default ihmsen2014 0.020, within the target; docs/surface-tension.md). \
             Not a drift: the centre of mass stays within 1e-7 m."
        }
        ("oscillating_drop", "muller2003", _) => {
            "Settled at rest for 1 s first, the quick drop swings out to 4.3e-3 m^2 at 1.08 s \
             (twice the linear amplitude, 2.1e-3 at 0.56 s) and first crosses zero at 2.37 s \
             (Rayleigh 1.11 s). The seed's pressure force has an extra p_i sum_j V_j grad W_ij \
             term, a surface force proportional to the pressure, and the settled drop's interior \
             sits at the few hundred pascal of Akinci's cohesion, so that term weakens the \
             restoring force from the start (started from the lattice at once it crossed at \
             1.30 s; docs/surface-tension.md)."
        }
        ("oscillating_drop", "wcsph", _) => {
            "Settled at rest for 1 s first (the lattice ball's surface layer rearranges; started \
             at once the first swing was 35 % slow). Quick: peak 1.83e-3 m^2 at 0.55 s (linear \
             theory 2.12e-3 at 0.56 s), zero crossings 1.30 and 2.38 s, period 2.17 s (-2.3 %), \
             then two more crossings below the noise floor (a tenth of the first swing): the drop \
             damps by about 2.5 per half swing where the physical viscosity would take 5 %. The \
             first half swing ends 17 % late. Full: peak 1.51e-3 at 0.48 s, crossings 1.26 and \
             2.12 s, and the lobe after them is 4 % of the first swing, so the period is not \
             measured (the report shows twice the first crossing). The drop's dynamics depend \
             on the viscosity far beyond its physical damping (5 nu / R^2 = 0.1 1/s): at the \
             full resolution with mu = 0.05 Pa s it damps alike, with mu = 0 it swings to \
             3.1e-3 m^2 and rings slowly (crossings 1.67, 2.91, 4.64 s). The case's swing \
             stretches the poles by 35 %, far outside Rayleigh's linear law: at eps = 0.1 1/s \
             (7 %) the quick drop rings 22 % fast and the full one 39 % fast, and it sets \
             (oscillates about a lasting prolate offset). Akinci's cohesion between interior \
             pairs presses the ball at 300-350 Pa and locks its packing into a soft, \
             elastic-plastic solid; with the cohesion kept to the surface layer (an experiment \
             not kept) the drop rings smoothly and does not set. SPlisHSPlasH 2.19's Akinci drop on \
             the same small swing rings 31 % fast (WCSPH) and 33 % fast (DFSPH) at the same \
             viscosity (peers/oscillating_drop.sh with EPS=0.1; docs/surface-tension.md, \
             \"The cause\")."
        }
        ("oscillating_drop", _, _) => {
            "DFSPH, settled at rest for 1 s first. Quick: peak 1.76e-3 m^2 at 0.52 s, one zero \
             crossing at 1.48 s, and the lobes after it are 8.5, 4.3 and 2.7 % of the first swing \
             (below the noise floor). Full: no crossing; the drop stays prolate at 2.7e-4 m^2. \
             SPlisHSPlasH 2.19's DFSPH on the same particles with the same Akinci coefficient \
             (peers/oscillating_drop.sh): peak 1.61e-3 at 0.50 s, crossings 1.22 and 1.75 s, \
             then prolate at 3-5e-4 m^2: neither code's DFSPH rings on this case. The prolate \
             set is plastic: Akinci's bulk cohesion locks the packing (at eps = 0.1 1/s the \
             quick DFSPH drop swings about a growing prolate offset; with the cohesion kept to \
             the surface layer, an experiment not kept, it rings with no set). On the small swing \
             SPlisHSPlasH's DFSPH rings 33 % fast (1.48 s), Droplet's 26 % (1.64 s); at nu = 0 \
             both ring slow and cross zero within 0.02 s of each other (docs/surface-tension.md, \
             \"The cause\")."
        }
        _ => return None,
    })
}

/// How a case builds its backend from the case's setup: [`cpu`], or what a front end
/// passes (`droplet validate --backend gpu` passes `droplet_gpu::build`, which this crate
/// cannot call).
pub type BuildBackend<'a> = &'a (dyn Fn(Setup) -> Result<Box<dyn Backend>, BuildError> + Sync);

/// The CPU backend with `threads`, as a [`BuildBackend`].
pub fn cpu(threads: Threads) -> impl Fn(Setup) -> Result<Box<dyn Backend>, BuildError> + Sync {
    move |setup| backend::build(setup, BackendKind::Cpu, threads)
}

fn build(text: &str, backend: BuildBackend) -> Result<Box<dyn Backend>, BuildError> {
    let setup = Scene::from_toml_str(text, "(validation)")
        .expect("validation scenes are valid")
        .resolve()
        .expect("resolves");
    backend(setup)
}

/// The report of a case whose backend refused its scene (a method it does not support).
fn refused(case: &str, solver: PressureSolver, e: BuildError) -> CaseReport {
    CaseReport {
        case: case.into(),
        solver: solver_name(solver).into(),
        walls: String::new(),
        particles: 0,
        steps: 0,
        metrics: Vec::new(),
        series: Vec::new(),
        failure: Some(format!("not run: {e}")),
    }
}

/// Positions in id order (m).
fn positions(sim: &dyn Backend) -> Vec<glam::Vec3A> {
    sim.frame().positions.iter().map(|&p| p.into()).collect()
}

fn report(case: &str, solver: PressureSolver, sim: &dyn Backend) -> CaseReport {
    CaseReport {
        case: case.into(),
        solver: solver_name(solver).into(),
        walls: String::new(),
        particles: sim.len(),
        steps: sim.step_count(),
        metrics: Vec::new(),
        series: Vec::new(),
        failure: None,
    }
}

/// Runs until `t_end`, calling `observe` after every step; stops on a blow-up.
fn run_until(
    sim: &mut dyn Backend,
    t_end: f64,
    mut observe: impl FnMut(&dyn Backend),
) -> Result<(), BlowUp> {
    while sim.time() < t_end {
        sim.step()?;
        observe(&*sim);
    }
    Ok(())
}

/// Hydrostatic column: pressure against depth after settling, against $p = \rho_0 g d$,
/// and the average density error (WCSPH target 1 %, DFSPH 0.1 %). The slope is fitted to
/// the particles more than a support radius from the side walls (the interior); the wall
/// layer's is reported apart (see [`known_deviation`]: with the mirrored wall pressure the
/// first layer's pressure gradient carries its weight with two thirds of the fluid's
/// moment, so it rises 1.5 times as fast).
pub fn hydrostatic(
    solver: PressureSolver,
    resolution: Resolution,
    walls: WallModel,
    backend: BuildBackend,
) -> CaseReport {
    // The column's pressure breathes with its slowest modes (a single step's interior slope
    // spans 0.82-1.14 at the full resolution): the profile is averaged over the second half
    // of a 3 s settling, long enough for the mean to hold within 1 % (1.5-3 s: 0.996;
    // 2-3 s: 1.000; 1-4 s: 1.005, DFSPH on particle walls).
    let (spacing, settle, start, slope_tolerance) = match resolution {
        Resolution::Quick => (0.025, 1.0, 0.75, 0.15),
        Resolution::Full => (0.0125, 3.0, 0.5, 0.02),
    };
    let height = 0.3;
    let half_width = 0.2;
    let text = format!(
        "version = 1\n[simulation]\nparticle_spacing = {spacing}\ntime_step = 4e-4\n[material]\nstiffness = 1000.0\n\
         viscosity = 5.0\n{}[container]\nsize = 0.4\nrestitution = 0.1\n\
         [[fluid]]\nshape = \"box\"\nmin = [-0.2, -0.2, -0.2]\nmax = [0.2, {}, 0.2]\n",
        solver_toml(solver, walls),
        -0.2 + height
    );
    let mut sim = match build(&text, backend) {
        Ok(sim) => sim,
        Err(e) => return refused("hydrostatic", solver, e),
    };
    let g = 9.81;
    let rho_0 = 1000.0;
    let bins = 10;
    let h = sim.params().support_radius as f64;
    // Pressure against depth below the free surface (the mean height of the top layer),
    // binned and averaged over every step of the averaging window, for the interior and for
    // the wall layer (within a support radius of a side wall): the solvers' per-step
    // pressure carries noise (DFSPH's is determined only up to its density tolerance), the
    // hydrostatic profile is its mean.
    let mut interior_sum = vec![(0.0f64, 0usize); bins];
    let mut wall_sum = vec![(0.0f64, 0usize); bins];
    let mut accumulate = |sim: &dyn Backend| {
        let frame = sim.frame();
        let ys: Vec<f32> = frame.positions.iter().map(|p| p[1]).collect();
        let mut sorted = ys.clone();
        sorted.sort_by(f32::total_cmp);
        let surface = sorted[(0.995 * (sorted.len() - 1) as f64) as usize] as f64 + 0.5 * spacing;
        for (k, x) in frame.positions.iter().enumerate() {
            let depth = surface - x[1] as f64;
            let to_wall = half_width - (x[0].abs().max(x[2].abs()) as f64);
            let b = ((depth / height) * bins as f64).floor();
            if (0.0..bins as f64).contains(&b) {
                let sum = if to_wall > h {
                    &mut interior_sum
                } else {
                    &mut wall_sum
                };
                sum[b as usize].0 += frame.pressures[k] as f64;
                sum[b as usize].1 += 1;
            }
        }
    };
    let mut avg_error = Vec::new();
    let result = run_until(sim.as_mut(), settle, |s| {
        if s.time() > 0.5 * settle {
            avg_error.push(s.last_report().average_density_error as f64);
        }
        if s.time() > start * settle {
            accumulate(s);
        }
    });
    let mut out = report("hydrostatic", solver, sim.as_ref());
    if let Err(e) = result {
        out.failure = Some(e.to_string());
        return out;
    }
    let profile = |sum: &[(f64, usize)]| -> Vec<(f64, f64)> {
        sum.iter()
            .enumerate()
            .filter(|(_, (_, c))| *c > 0)
            .map(|(b, &(s, c))| ((b as f64 + 0.5) / bins as f64 * height, s / c as f64))
            .collect()
    };
    let interior = profile(&interior_sum);
    let wall_layer = profile(&wall_sum);
    let reference: Vec<(f64, f64)> = interior.iter().map(|&(d, _)| (d, rho_0 * g * d)).collect();
    // Least-squares slope of p against depth (with an intercept: the free-surface layer
    // below rest density carries no pressure, which shifts the line by about a spacing),
    // over the bins below the surface layer and above the floor's.
    let slope = |profile: &[(f64, f64)]| -> f64 {
        let fit: Vec<&(f64, f64)> = profile
            .iter()
            .filter(|(d, _)| *d > 0.1 * height && *d < 0.8 * height)
            .collect();
        let count = fit.len().max(1) as f64;
        let mean_d = fit.iter().map(|(d, _)| d).sum::<f64>() / count;
        let mean_p = fit.iter().map(|(_, p)| p).sum::<f64>() / count;
        fit.iter()
            .map(|(d, p)| (d - mean_d) * (p - mean_p))
            .sum::<f64>()
            / fit.iter().map(|(d, _)| (d - mean_d).powi(2)).sum::<f64>()
    };
    let mean_error = avg_error.iter().sum::<f64>() / avg_error.len().max(1) as f64;
    let density_target = match solver {
        PressureSolver::Dfsph => 1e-3,
        PressureSolver::Wcsph => 1e-2,
        PressureSolver::Muller2003 => 2e-2,
    };
    out.metrics = vec![
        Metric {
            name: "pressure gradient / (rho_0 g), interior".into(),
            value: slope(&interior) / (rho_0 * g),
            reference: Some(1.0),
            tolerance: Some(slope_tolerance),
        },
        Metric {
            name: "pressure gradient / (rho_0 g), wall layer".into(),
            value: slope(&wall_layer) / (rho_0 * g),
            reference: Some(1.0),
            tolerance: None,
        },
        Metric {
            name: "average density error (second half)".into(),
            value: mean_error,
            reference: None,
            tolerance: Some(density_target),
        },
    ];
    out.series.push(Series {
        name: "hydrostatic_pressure".into(),
        x_label: "depth (m)".into(),
        y_label: "pressure (Pa), interior".into(),
        simulated: interior,
        reference,
    });
    out.series.push(Series {
        name: "hydrostatic_pressure_wall_layer".into(),
        x_label: "depth (m)".into(),
        y_label: "pressure (Pa), within h of a side wall".into(),
        simulated: wall_layer.clone(),
        reference: wall_layer
            .iter()
            .map(|&(d, _)| (d, rho_0 * g * d))
            .collect(),
    });
    out
}

/// Martin & Moyce (1952), surge front Z = x / a against T = t sqrt(2 g / a).
pub const MARTIN_MOYCE_FRONT: [(f64, f64); 15] = [
    (0.41, 1.11),
    (0.84, 1.22),
    (1.19, 1.44),
    (1.43, 1.67),
    (1.63, 1.89),
    (1.83, 2.11),
    (1.98, 2.33),
    (2.20, 2.56),
    (2.32, 2.78),
    (2.51, 3.00),
    (2.65, 3.22),
    (2.83, 3.44),
    (2.98, 3.67),
    (3.11, 3.89),
    (3.33, 4.11),
];

/// Dam break: a column a x 2a across the full depth of the box (a quasi-2D slab between
/// the front and back walls); the surge front against Martin & Moyce for T <= 2.5.
pub fn dam_break(
    solver: PressureSolver,
    resolution: Resolution,
    walls: WallModel,
    backend: BuildBackend,
) -> CaseReport {
    let (spacing, a): (f64, f64) = match resolution {
        Resolution::Quick => (0.025, 0.25),
        Resolution::Full => (0.0125, 0.25),
    };
    let g: f64 = 9.81;
    let wall = -0.5;
    let text = format!(
        "version = 1\n[simulation]\nparticle_spacing = {spacing}\ntime_step = 2e-4\n[material]\nstiffness = 2000.0\n\
         viscosity = 1.0\n{}[container]\nsize = 1.0\nrestitution = 0.0\n\
         [[fluid]]\nshape = \"box\"\nmin = [-0.5, -0.5, -0.5]\nmax = [{}, {}, 0.5]\n",
        solver_toml(solver, walls),
        wall + a,
        -0.5 + 2.0 * a
    );
    let mut sim = match build(&text, backend) {
        Ok(sim) => sim,
        Err(e) => return refused("dam_break", solver, e),
    };
    let t_scale = (2.0 * g / a).sqrt();
    let t_end = 3.0 / t_scale;
    let mut simulated = vec![(0.0, 1.0)];
    let result = run_until(sim.as_mut(), t_end, |s| {
        // Front: the largest x among particles near the floor (within two spacings), so
        // that single splashing droplets above do not count.
        let front = positions(s)
            .iter()
            .filter(|p| p.y < -0.5 + 2.0 * spacing as f32)
            .map(|p| p.x)
            .fold(f32::MIN, f32::max);
        simulated.push((s.time() * t_scale, (front as f64 - wall) / a));
    });
    let mut out = report("dam_break", solver, sim.as_ref());
    if let Err(e) = result {
        out.failure = Some(e.to_string());
    }
    let interp = |t: f64| -> Option<f64> {
        simulated
            .windows(2)
            .find(|w| w[0].0 <= t && t <= w[1].0)
            .map(|w| {
                let f = (t - w[0].0) / (w[1].0 - w[0].0).max(1e-12);
                w[0].1 + f * (w[1].1 - w[0].1)
            })
    };
    let mut worst: f64 = 0.0;
    for &(t, z) in MARTIN_MOYCE_FRONT.iter().filter(|(t, _)| *t <= 2.5) {
        if let Some(zs) = interp(t) {
            worst = worst.max((zs - z).abs() / z);
        } else {
            worst = f64::INFINITY;
        }
    }
    out.metrics = vec![Metric {
        name: "largest relative front error, T <= 2.5".into(),
        value: worst,
        reference: None,
        tolerance: Some(0.10),
    }];
    out.series.push(Series {
        name: "dam_break_front".into(),
        x_label: "T = t sqrt(2g/a)".into(),
        y_label: "Z = x_front / a".into(),
        simulated,
        reference: MARTIN_MOYCE_FRONT.to_vec(),
    });
    out
}

/// The seed's experiment (issue #14): a zero-gravity cube of water (stiffness 100, 10 Pa s,
/// sigma = 1 N/m, the default surface tension method) must become a sphere and stay one.
/// Metrics per resolution: the smallest asphericity reached (target 0.02), the largest
/// from 3 s on (target 0.025; a lattice-sampled ball reads about 0.012) and the drift of
/// the centre of mass (target 0.1 mm). Quick: a 1,000-particle cube for 3 s (targets 0.025
/// and 0.03: a coarse ball reads higher and 3 s is short); full: the shipped
/// `scenes/zero_gravity_blob.toml`
/// (8,000 particles, spacing 0.01 m) and the same cube at spacing 0.0125 m (4,096), 10 s.
pub fn blob(
    solver: PressureSolver,
    resolution: Resolution,
    walls: WallModel,
    backend: BuildBackend,
) -> CaseReport {
    let runs: &[(Real, Real, f64, Real, Real)] = match resolution {
        // (half size, spacing, duration, target reached, target from 3 s)
        Resolution::Quick => &[(0.05, 0.01, 3.0, 0.025, 0.03)],
        Resolution::Full => &[
            (0.1, 0.01, 10.0, 0.02, 0.025),
            (0.1, 0.0125, 10.0, 0.02, 0.025),
        ],
    };
    let mut out: Option<CaseReport> = None;
    let mut metrics = Vec::new();
    let mut series = Vec::new();
    for &(half, spacing, t_end, reached, held) in runs {
        let text = format!(
            "version = 1\n[simulation]\nparticle_spacing = {spacing}\nsupport_radius = {}\ntime_step = 5e-4\n\
             [material]\nstiffness = 100.0\nviscosity = 10.0\nsurface_tension = 3.0\nsurface_threshold = {}\n{}\
             [container]\nsize = 0.6\n[gravity]\nmode = \"off\"\n\
             [[fluid]]\nshape = \"box\"\nmin = [-{half}, -{half}, -{half}]\nmax = [{half}, {half}, {half}]\n",
            2.0 * spacing,
            0.3 / (2.0 * spacing),
            solver_toml(solver, walls).replace("sound_speed = 25.0", "sound_speed = 10.0")
        );
        let mut sim = match build(&text, backend) {
            Ok(sim) => sim,
            Err(e) => return refused("blob", solver, e),
        };
        let c0 = sim.diagnostics().center_of_mass;
        let a0 = asphericity(&positions(sim.as_ref()), 512);
        let mut simulated = vec![(0.0, a0)];
        let (mut next, mut drift) = (0.05, 0.0f64);
        let result = run_until(sim.as_mut(), t_end, |s| {
            let c = s.diagnostics().center_of_mass;
            drift = drift.max(
                ((c[0] - c0[0]).powi(2) + (c[1] - c0[1]).powi(2) + (c[2] - c0[2]).powi(2)).sqrt(),
            );
            if s.time() >= next {
                next += 0.05;
                simulated.push((s.time(), asphericity(&positions(s), 512)));
            }
        });
        let mut r = report("blob", solver, sim.as_ref());
        if let Err(e) = result {
            r.failure = Some(e.to_string());
        }
        let lowest = simulated.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        let late = simulated
            .iter()
            .filter(|p| p.0 >= 3.0 - 1e-9)
            .map(|p| p.1)
            .fold(0.0, f64::max);
        let at = format!("{} particles", sim.len());
        metrics.extend([
            Metric {
                name: format!("initial asphericity ({at})"),
                value: a0,
                reference: None,
                tolerance: None,
            },
            Metric {
                name: format!("lowest asphericity ({at})"),
                value: lowest,
                reference: None,
                tolerance: Some(reached as f64),
            },
            Metric {
                name: format!("largest asphericity from 3 s on ({at})"),
                value: late,
                reference: None,
                tolerance: Some(held as f64),
            },
            Metric {
                name: format!("centre-of-mass drift, m ({at})"),
                value: drift,
                reference: None,
                tolerance: Some(1e-4),
            },
        ]);
        series.push(Series {
            name: format!("blob_asphericity_{}", sim.len()),
            x_label: "time (s)".into(),
            y_label: "asphericity".into(),
            simulated,
            reference: Vec::new(),
        });
        out = Some(match out {
            None => r,
            Some(mut first) => {
                first.failure = first.failure.or(r.failure);
                first.particles += r.particles;
                first.steps += r.steps;
                first
            }
        });
    }
    let mut out = out.expect("at least one run");
    out.metrics = metrics;
    out.series = series;
    out
}

/// Seconds the oscillating drop rests before its flow starts: the lattice ball's surface
/// layer rearranges under the surface tension, and started at once that rearrangement
/// delayed the first half swing (docs/surface-tension.md, "The settled start").
pub const DROP_SETTLE: f64 = 1.0;

/// Oscillating drop, mode n = 2 (Rayleigh/Lamb): a sphere of radius R without gravity
/// rests for [`DROP_SETTLE`] s, then is given the potential-flow velocity
/// $v = \epsilon(-x, -y, 2z)$ about its centre of mass (added to what it kept from
/// settling); the period of the oscillation of its second moments against
/// $T = 2\pi / \sqrt{8\sigma / (\rho R^3)}$, from the zero crossings of
/// [`oscillation_crossings`].
pub fn oscillating_drop(
    solver: PressureSolver,
    resolution: Resolution,
    walls: WallModel,
    backend: BuildBackend,
) -> CaseReport {
    let (spacing, periods) = match resolution {
        // Two periods and a quarter: four zero crossings when the drop rings.
        Resolution::Quick => (0.0125, 2.25),
        Resolution::Full => (0.00625, 2.5),
    };
    let (radius, sigma, rho): (f64, f64, f64) = (0.1, 1.0, 1000.0);
    let period_ref = 2.0 * std::f64::consts::PI / (8.0 * sigma / (rho * radius.powi(3))).sqrt();
    let text = format!(
        "version = 1\n[simulation]\nparticle_spacing = {spacing}\nsupport_radius = {}\ntime_step = 5e-4\n\
         [material]\nstiffness = 100.0\nviscosity = {DROP_VISCOSITY}\nsurface_tension = {sigma}\nsurface_threshold = {}\n{}\
         [container]\nsize = 0.6\n[gravity]\nmode = \"off\"\n\
         [[fluid]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = {radius}\n",
        2.0 * spacing,
        0.3 / (2.0 * spacing),
        solver_toml(solver, walls).replace("sound_speed = 25.0", "sound_speed = 10.0")
    );
    let scene = Scene::from_toml_str(&text, "(validation)").expect("valid");
    let (x, v) = scene.sample_particles();
    // The free drop without boundary particles, whatever the walls.
    let setup = |x, v| {
        backend(Setup::new(
            scene.params(),
            scene.container(),
            scene.gravity_mode(),
            x,
            v,
        ))
    };
    let mut settling = match setup(x, vec![glam::Vec3A::ZERO; v.len()]) {
        Ok(sim) => sim,
        Err(e) => return refused("oscillating_drop", solver, e),
    };
    if let Err(e) = run_until(settling.as_mut(), DROP_SETTLE, |_| {}) {
        let mut out = report("oscillating_drop", solver, settling.as_ref());
        out.failure = Some(format!("while settling: {e}"));
        return out;
    }
    let settled = settling.frame();
    let x: Vec<glam::Vec3A> = settled.positions.iter().map(|&p| p.into()).collect();
    let c = x.iter().fold(glam::Vec3A::ZERO, |a, &p| a + p) / x.len().max(1) as f32;
    // The mode-2 flow of strain rate `eps` (1/s) added to what the drop kept from settling,
    // run for the case's periods: the simulation at its end, the deformation series and
    // how the run ended.
    let ring = |eps: f32| {
        let v: Vec<glam::Vec3A> = x
            .iter()
            .zip(&settled.velocities)
            .map(|(&p, &v)| {
                let d = p - c;
                glam::Vec3A::from(v) + glam::Vec3A::new(-d.x, -d.y, 2.0 * d.z) * eps
            })
            .collect();
        let mut sim = setup(x.clone(), v)?;
        let mut simulated = Vec::new();
        let result = run_until(sim.as_mut(), periods * period_ref, |s| {
            if s.step_count() % 20 == 0 {
                // Second moments about the centre of mass: <z^2> - (<x^2> + <y^2>) / 2,
                // smooth where the extents are dominated by single surface particles.
                let c = s.diagnostics().center_of_mass;
                let (mut zz, mut xy) = (0.0f64, 0.0f64);
                for p in positions(s) {
                    let (dx, dy, dz) = (p.x as f64 - c[0], p.y as f64 - c[1], p.z as f64 - c[2]);
                    zz += dz * dz;
                    xy += 0.5 * (dx * dx + dy * dy);
                }
                let n = s.len() as f64;
                simulated.push((s.time(), (zz - xy) / n));
            }
        });
        Ok((sim, simulated, result))
    };
    // The large swing is far outside Rayleigh's linear law, the small one inside it.
    let (sim, simulated, result) = match ring(LARGE_DROP_STRAIN_RATE) {
        Ok(run) => run,
        Err(e) => return refused("oscillating_drop", solver, e),
    };
    let (_, small, small_result) = match ring(SMALL_DROP_STRAIN_RATE) {
        Ok(run) => run,
        Err(e) => return refused("oscillating_drop", solver, e),
    };
    let mut out = report("oscillating_drop", solver, sim.as_ref());
    if let Err(e) = result {
        out.failure = Some(e.to_string());
    } else if let Err(e) = small_result {
        out.failure = Some(format!("small swing: {e}"));
    }
    let small_extrema = oscillation_extrema(&small, EXTREMA_HYSTERESIS);
    // The deformation starts at zero growing (z elongates), so successive zero crossings
    // are half a period apart; the period is twice the mean spacing of the crossings.
    let crossings = oscillation_crossings(&simulated, CROSSING_FLOOR);
    let period = if crossings.len() >= 2 {
        2.0 * (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64
    } else if let Some(&c) = crossings.first() {
        // One crossing: the drop went out and back once, half a period.
        2.0 * c
    } else {
        f64::INFINITY
    };
    out.metrics = vec![
        Metric {
            name: "mode-2 period (s)".into(),
            value: period,
            reference: Some(period_ref),
            tolerance: Some(0.10),
        },
        // The first half swing alone: robust where later crossings linger near zero or
        // come faster as the amplitude decays (docs/surface-tension.md).
        Metric {
            name: "first zero crossing (s)".into(),
            value: crossings.first().copied().unwrap_or(f64::INFINITY),
            reference: Some(0.5 * period_ref),
            tolerance: Some(0.10),
        },
        // Inside the linear regime, from the extrema (the drop may swing about an offset
        // it keeps; docs/surface-tension.md, "The cause").
        Metric {
            name: format!("mode-2 period at eps = {SMALL_DROP_STRAIN_RATE} 1/s (s)"),
            value: period_from_extrema(&small_extrema).unwrap_or(f64::INFINITY),
            reference: Some(period_ref),
            tolerance: Some(0.10),
        },
    ];
    // Linear theory for each swing: D = (6 eps R^2 / 5) / omega sin(omega t) e^(-t / tau),
    // the initial rate of the uniform ball's second moments over Rayleigh's omega, damped
    // at Lamb's rate 1 / tau = 5 nu / R^2 (nu = 0.2 Pa s / rho).
    let omega = 2.0 * std::f64::consts::PI / period_ref;
    let damping = 5.0 * (DROP_VISCOSITY / rho) / (radius * radius);
    let linear = |eps: f64, series: &[(f64, f64)]| -> Vec<(f64, f64)> {
        let amplitude = 6.0 * eps * radius * radius / 5.0 / omega;
        series
            .iter()
            .map(|&(t, _)| (t, amplitude * (omega * t).sin() * (-damping * t).exp()))
            .collect()
    };
    let references = [
        linear(LARGE_DROP_STRAIN_RATE as f64, &simulated),
        linear(SMALL_DROP_STRAIN_RATE as f64, &small),
    ];
    for ((name, simulated), reference) in [
        ("oscillating_drop_deformation", simulated),
        ("oscillating_drop_deformation_small_swing", small),
    ]
    .into_iter()
    .zip(references)
    {
        out.series.push(Series {
            name: name.into(),
            x_label: "time (s)".into(),
            y_label: "<z^2> - (<x^2> + <y^2>)/2 (m^2)".into(),
            simulated,
            reference,
        });
    }
    out
}

/// Strain rate (1/s) of the oscillating drop's first, large swing: 0.1 m/s at the poles,
/// which at Rayleigh's frequency takes them about 35 % out.
pub const LARGE_DROP_STRAIN_RATE: f32 = 0.5;

/// Strain rate (1/s) of the oscillating drop's second, small swing: a linear amplitude
/// of 4.2e-4 m^2, the poles 7 % out (the first swing's 0.5 1/s takes them 35 % out).
pub const SMALL_DROP_STRAIN_RATE: f32 = 0.1;

/// Dynamic viscosity of the oscillating drop (Pa s).
const DROP_VISCOSITY: f64 = 0.2;

/// Fraction of the first lobe's largest |deformation| below which a lobe is taken for
/// noise by [`oscillation_crossings`].
pub const CROSSING_FLOOR: f64 = 0.1;

/// The zero crossings of an oscillation's series `(t, value)` (linear interpolation
/// between samples) that belong to the oscillation, from where the series first reaches
/// `floor` of its largest |value| (at least 5 % of it) on: each lobe between two crossings must
/// reach `floor` times the largest |value| of the first lobe (before the first crossing).
/// The crossings end at the first lobe below it: a decayed oscillation's noise about zero
/// crosses often and at random (the quick zorilla2020 drop's period read -15 % over all
/// five of its crossings and -4.5 % over the three above the floor, docs/surface-tension.md).
/// The last lobe, cut by the end
/// of the series, counts while it is still growing at its end.
pub fn oscillation_crossings(series: &[(f64, f64)], floor: f64) -> Vec<f64> {
    // The series starts near zero: crossings before it first reaches the floor of its
    // largest |value| are the start's noise, not the oscillation's.
    let largest = series.iter().fold(0.0f64, |m, s| m.max(s.1.abs()));
    let start = series
        .iter()
        .position(|s| s.1.abs() >= floor.max(0.05) * largest)
        .unwrap_or(series.len());
    let series = &series[start..];
    let mut crossings = Vec::new();
    let mut lobes = vec![0.0f64];
    for w in series.windows(2) {
        let (a, b) = (w[0], w[1]);
        if a.1 > 0.0 && b.1 <= 0.0 || a.1 < 0.0 && b.1 >= 0.0 {
            let f = a.1 / (a.1 - b.1);
            crossings.push(a.0 + f * (b.0 - a.0));
            lobes.push(0.0);
        }
        let lobe = lobes.last_mut().expect("one lobe at least");
        *lobe = lobe.max(b.1.abs());
    }
    if let Some(&(_, first)) = series.first() {
        lobes[0] = lobes[0].max(first.abs());
    }
    let threshold = floor * lobes[0];
    let still_growing = series
        .windows(2)
        .last()
        .is_some_and(|w| w[1].1.abs() >= w[0].1.abs());
    let last = lobes.len() - 1;
    let kept = (1..lobes.len())
        .take_while(|&k| lobes[k] >= threshold || (k == last && still_growing))
        .count();
    crossings.truncate(kept);
    crossings
}

/// The times of the alternating maxima and minima of an oscillation's series `(t, value)`,
/// by peak detection with hysteresis: an extremum counts once the series has moved back
/// from it by `hysteresis` times the largest |value - first value|. Unlike
/// [`oscillation_crossings`] it does not need the oscillation to be about zero: a drop
/// that sets (keeps part of its deformation) swings about a drifting offset. Successive
/// extrema are half a period apart; a lobe smaller than the hysteresis is not seen.
pub fn oscillation_extrema(series: &[(f64, f64)], hysteresis: f64) -> Vec<f64> {
    let Some(&(_, first)) = series.first() else {
        return Vec::new();
    };
    let scale = series
        .iter()
        .fold(0.0f64, |m, s| m.max((s.1 - first).abs()));
    let band = hysteresis * scale;
    let mut extrema = Vec::new();
    // The candidate extremum (t, value) and whether it is a maximum.
    let mut candidate = series[0];
    let mut rising: Option<bool> = None;
    for &(t, v) in &series[1..] {
        match rising {
            None => {
                // The first move beyond the band sets the direction.
                if (v - first).abs() > band {
                    rising = Some(v > first);
                    candidate = (t, v);
                }
            }
            Some(up) => {
                if (up && v > candidate.1) || (!up && v < candidate.1) {
                    candidate = (t, v);
                } else if (candidate.1 - v).abs() > band {
                    extrema.push(candidate.0);
                    rising = Some(!up);
                    candidate = (t, v);
                }
            }
        }
    }
    extrema
}

/// Twice the mean spacing of successive extrema ([`oscillation_extrema`]), with at least
/// three of them (a whole period).
pub fn period_from_extrema(extrema: &[f64]) -> Option<f64> {
    (extrema.len() >= 3)
        .then(|| 2.0 * (extrema[extrema.len() - 1] - extrema[0]) / (extrema.len() - 1) as f64)
}

/// Hysteresis of [`oscillation_extrema`] for the oscillating drop: a tenth of its largest
/// swing, as [`CROSSING_FLOOR`] is for its crossings.
pub const EXTREMA_HYSTERESIS: f64 = 0.1;

#[cfg(test)]
mod tests {
    use super::*;

    /// `sin(2 pi t / period) exp(-t / tau)` sampled every `dt` until `t_end`, plus a
    /// deterministic wobble of amplitude `noise`.
    fn ringing(period: f64, tau: f64, noise: f64, t_end: f64) -> Vec<(f64, f64)> {
        let dt = 0.01;
        (0..=(t_end / dt) as usize)
            .map(|k| {
                let t = k as f64 * dt;
                let w = 2.0 * std::f64::consts::PI / period;
                (
                    t,
                    (w * t).sin() * (-t / tau).exp() + noise * (37.0 * t).sin(),
                )
            })
            .collect()
    }

    #[test]
    fn extrema_find_the_period_of_a_swing_about_a_drifting_offset() {
        // A drop that sets: the swing decays about an offset that grows, so it never crosses
        // zero after its first half period; the extrema still come every half period.
        let series: Vec<(f64, f64)> = ringing(1.6, 3.0, 0.01, 6.0)
            .into_iter()
            .map(|(t, v)| (t, v + 1.0 - (-2.0 * t).exp()))
            .collect();
        assert!(oscillation_crossings(&series, CROSSING_FLOOR).len() <= 1);
        let extrema = oscillation_extrema(&series, EXTREMA_HYSTERESIS);
        assert!(extrema.len() >= 4, "{extrema:?}");
        let period = period_from_extrema(&extrema).expect("a whole period");
        assert!(
            (period - 1.6).abs() < 0.05 * 1.6,
            "{period} from {extrema:?}"
        );
        // Without a whole period there is no period.
        assert_eq!(period_from_extrema(&extrema[..2]), None);
    }

    #[test]
    fn extrema_ignore_a_wobble_inside_the_hysteresis() {
        // A 3 % wobble at 37 rad/s on a slow swing: only the swing's extrema count.
        let extrema = oscillation_extrema(&ringing(2.0, 50.0, 0.03, 4.6), EXTREMA_HYSTERESIS);
        // (The wobble's slope moves each extremum by up to 0.11 s.)
        assert_eq!(extrema.len(), 4, "{extrema:?}");
        for (k, e) in extrema.iter().enumerate() {
            assert!((e - (0.5 + k as f64)).abs() < 0.12, "{extrema:?}");
        }
        let period = period_from_extrema(&extrema).expect("a whole period");
        assert!((period - 2.0).abs() < 0.03 * 2.0, "{period}");
    }

    #[test]
    fn the_crossings_of_a_ringing_series_are_half_periods_apart() {
        let crossings = oscillation_crossings(&ringing(2.0, 20.0, 0.0, 4.5), CROSSING_FLOOR);
        assert_eq!(crossings.len(), 4, "{crossings:?}");
        for (k, c) in crossings.iter().enumerate() {
            assert!((c - (k + 1) as f64).abs() < 1e-3, "{crossings:?}");
        }
    }

    #[test]
    fn crossings_end_where_the_oscillation_has_decayed_into_noise() {
        // Decays by e in one period: by 4 s the lobes are below a tenth of the first, and
        // the wobble (3 % of the first peak) then crosses zero many times.
        let series = ringing(2.0, 2.0, 0.03, 8.0);
        let all = oscillation_crossings(&series, 0.0);
        let kept = oscillation_crossings(&series, CROSSING_FLOOR);
        assert!(all.len() > 8, "{all:?}");
        assert!((3..=4).contains(&kept.len()), "{kept:?}");
        for (k, c) in kept.iter().enumerate() {
            assert!((c - (k + 1) as f64).abs() < 0.05, "{kept:?}");
        }
    }

    #[test]
    fn noise_about_zero_before_the_first_swing_is_not_a_crossing() {
        let mut series = vec![(0.0, -1e-3), (0.005, 1e-3), (0.008, -1e-3)];
        series.extend(ringing(2.0, 20.0, 0.0, 2.5).into_iter().skip(1));
        let crossings = oscillation_crossings(&series, CROSSING_FLOOR);
        assert_eq!(crossings.len(), 2, "{crossings:?}");
        assert!((crossings[0] - 1.0).abs() < 1e-3, "{crossings:?}");
    }

    #[test]
    fn a_last_lobe_cut_by_the_end_counts_while_it_grows() {
        // Ends at 2.2 s, just after the second crossing: the last lobe is small but still
        // growing, so the crossing at 2 s counts.
        let crossings = oscillation_crossings(&ringing(2.0, 20.0, 0.0, 2.2), CROSSING_FLOOR);
        assert_eq!(crossings.len(), 2, "{crossings:?}");
    }
}
