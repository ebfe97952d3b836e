//! `mpirun -n 2` and `-n 3` on slabs, and `-n 3` and `-n 4` on RCB, against one process
//! (feature `mpi`; scripts/test.sh builds it and installs OpenMPI). A collapsing column
//! whose slabs are horizontal: the water falls through the cuts (migration), the counts
//! drift apart (rebalance), the adaptive WCSPH step checks the global time step, and DFSPH
//! the exchanges within its solves. RCB cuts the column across y and then across z, so its
//! ranks also meet at edges.
//!
//! The decomposed run steps every owned particle with the same neighbours as one process,
//! but its slots are in another order, so neighbour sums round differently (f32) and the
//! differences grow with the flow's sensitivity: over 300 steps to 7e-5 spacings (RMS
//! position, id by id) for muller2003 at a fixed step, to 1.2e-2 for WCSPH with its
//! adaptive step and akinci2013 surface tension (the same growth with a halo 1.5 times
//! as wide: it is rounding, not a missing neighbour). The tolerances ([`Tolerance`]) are
//! 4 to 30 times the differences measured, per solver, and far below what a missing ghost
//! layer does: the last test runs with no halo (mean density 1.8 % low after 100 steps,
//! particles 0.35 spacings off at 300) and, for muller2003, with a halo of one support
//! radius instead of two (the ghosts' densities then miss their outer neighbours; only
//! kernel tails carry that, so it shows late: 0.018 spacings at step 300, 250 times the
//! rounding) and checks that each fails the comparison.

#![cfg(feature = "mpi")]

mod common;

use common::{droplet, write};
use std::path::Path;
use std::process::Command;

/// 12 x 20 x 16 = 3840 particles at 0.025 m, a column twice as high as wide in a 1 m box;
/// tall, so the slabs are cut along y. DFSPH steps at the fixed 0.4 ms (see
/// [`Tolerance::of`]).
fn column(solver: &str, surface_tension: f32) -> String {
    let fixed = if solver == "dfsph" {
        "adaptive_time_step = false\n"
    } else {
        ""
    };
    format!(
        "version = 1\nname = \"mpi column\"\n[simulation]\nparticle_spacing = 0.025\n\
         time_step = 4e-4\n[material]\nviscosity = 2.0\nsurface_tension = {surface_tension}\n\
         [solver]\npressure = \"{solver}\"\n{fixed}[[fluid]]\nshape = \"box\"\n\
         min = [-0.5, -0.5, -0.2]\nmax = [-0.2, 0.0, 0.2]\n"
    )
}

const STEPS: &str = "300";
const PARTICLES: usize = 3840;

/// A PLY frame of droplet's (binary little endian; x y z vx vy vz density pressure as f32)
/// in id order.
struct Frame {
    x: Vec<[f64; 3]>,
    v: Vec<[f64; 3]>,
    density: Vec<f64>,
}

fn read_frame(path: &Path) -> Frame {
    let bytes = std::fs::read(path).unwrap();
    let end = b"end_header\n";
    let start = bytes.windows(end.len()).position(|w| w == end).unwrap() + end.len();
    let body = &bytes[start..];
    assert_eq!(body.len() % 32, 0, "{}", path.display());
    let mut frame = Frame {
        x: Vec::new(),
        v: Vec::new(),
        density: Vec::new(),
    };
    for record in body.chunks_exact(32) {
        let f = |k: usize| f32::from_le_bytes(record[4 * k..4 * k + 4].try_into().unwrap()) as f64;
        frame.x.push([f(0), f(1), f(2)]);
        frame.v.push([f(3), f(4), f(5)]);
        frame.density.push(f(6));
    }
    frame
}

/// Runs the scene (with `ranks` under mpirun, or alone) into `out`; returns summary.json.
fn run(scene: &Path, out: &Path, ranks: usize, extra: &[&str]) -> serde_json::Value {
    let exe = env!("CARGO_BIN_EXE_droplet");
    let mut args: Vec<String> = vec![
        "run".into(),
        scene.to_str().unwrap().into(),
        "--steps".into(),
        STEPS.into(),
        "--every".into(),
        "100".into(),
        "--threads".into(),
        "1".into(),
        "--out".into(),
        out.to_str().unwrap().into(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let output = if ranks == 0 {
        droplet().args(&args).output().unwrap()
    } else {
        // More ranks than cores are allowed (--oversubscribe): the test machine may have
        // two cores, or one.
        Command::new("mpirun")
            .args([
                "--allow-run-as-root",
                "--oversubscribe",
                "-n",
                &ranks.to_string(),
            ])
            .arg(exe)
            .args(&args)
            .output()
            .unwrap()
    };
    assert!(
        output.status.success(),
        "{ranks} ranks: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// How far a decomposed run's last frame is from the single process's.
#[derive(Debug)]
struct Differences {
    /// |P_1 - P_n| / (M v_rms): momentum, relative to the flow's.
    momentum: f64,
    /// |c_1 - c_n| / spacing: centre of mass.
    center_of_mass: f64,
    /// |mean rho_1 - mean rho_n| / rho_0.
    mean_density: f64,
    /// |max rho_1 - max rho_n| / rho_0.
    max_density: f64,
    /// RMS over particles of |x_1 - x_n| / spacing, id by id.
    positions: f64,
}

fn compare(one: &Frame, many: &Frame) -> Differences {
    let n = one.x.len() as f64;
    let sum = |f: &dyn Fn(usize) -> f64| (0..one.x.len()).map(f).sum::<f64>();
    let norm = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let total = |vs: &[[f64; 3]]| {
        let mut t = [0.0; 3];
        for v in vs {
            for k in 0..3 {
                t[k] += v[k];
            }
        }
        t
    };
    let diff = |a: [f64; 3], b: [f64; 3]| norm([a[0] - b[0], a[1] - b[1], a[2] - b[2]]);
    let v_rms = (sum(&|i| norm(one.v[i]).powi(2)) / n).sqrt();
    let mean = |f: &Frame| f.density.iter().sum::<f64>() / n;
    let max = |f: &Frame| f.density.iter().copied().fold(0.0, f64::max);
    let spacing = 0.025;
    Differences {
        momentum: diff(total(&one.v), total(&many.v)) / (n * v_rms).max(1e-12),
        center_of_mass: diff(total(&one.x), total(&many.x)) / n / spacing,
        mean_density: (mean(one) - mean(many)).abs() / 1000.0,
        max_density: (max(one) - max(many)).abs() / 1000.0,
        positions: (sum(&|i| diff(one.x[i], many.x[i]).powi(2)) / n).sqrt() / spacing,
    }
}

/// Bounds on [`Differences`], per solver (see the module docs; the tests print the
/// differences they measure).
struct Tolerance(Differences);

impl Tolerance {
    fn of(solver: &str) -> Self {
        Tolerance(match solver {
            // Measured (2 and 3 ranks, worst frame): 8.9e-6, 1.0e-6, 9.8e-7, 1.3e-5, 7.4e-5.
            "muller2003" => Differences {
                momentum: 1e-4,
                center_of_mass: 1e-5,
                mean_density: 1e-5,
                max_density: 2e-4,
                positions: 2e-3,
            },
            // DFSPH at a fixed 0.4 ms. The bounds sit about 10 times above what a
            // rounding-size change does to one process (the column moved by 1e-7 m:
            // 1.5e-4, 2.6e-4, 8.9e-6, 5.5e-7, 1.0e-2 at step 300) and well below 2 ranks
            // without the exchanges within the solves (4.8e-2, 0.34, 1.4e-2, 6.6e-4, 0.95).
            // Decomposed runs measured: 2 ranks 8.7e-6, 3.6e-6, 7.3e-8, 6.1e-7, 4.6e-4;
            // 3 ranks (slabs and RCB alike) up to 1.6e-4 in momentum at step 200 while
            // the positions agree to 1.3e-4 spacings: as large as the rounding change's.
            // With its adaptive step (3.4 ms here) the collapse turns chaotic within the
            // 300 steps: 2 ranks and the moved column both differ from one process by
            // 3.6-3.7 spacings at step 300, so the comparison runs at a fixed step.
            "dfsph" => Differences {
                momentum: 2e-3,
                center_of_mass: 2e-3,
                mean_density: 1e-4,
                max_density: 1e-4,
                positions: 5e-2,
            },
            // Measured: 6.2e-4, 1.3e-4, 9.9e-5, 1.2e-3, 1.2e-2.
            _ => Differences {
                momentum: 5e-3,
                center_of_mass: 1e-3,
                mean_density: 1e-3,
                max_density: 1e-2,
                positions: 5e-2,
            },
        })
    }

    fn holds(&self, d: &Differences) -> bool {
        let t = &self.0;
        d.momentum < t.momentum
            && d.center_of_mass < t.center_of_mass
            && d.mean_density < t.mean_density
            && d.max_density < t.max_density
            && d.positions < t.positions
    }
}

/// `ranks` ranks with `--decomposition decomposition` against one process.
fn decomposed_matches_one_process(
    solver: &str,
    surface_tension: f32,
    decomposition: &str,
    ranks_list: &[usize],
) {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "column.toml", &column(solver, surface_tension));
    let reference = dir.path().join("one");
    let summary = run(&scene, &reference, 0, &[]);
    assert_eq!(summary["ranks"], 1);
    let last = |dir: &Path| read_frame(&dir.join("frame_000003.ply"));
    let one = last(&reference);
    assert_eq!(one.x.len(), PARTICLES);
    for &ranks in ranks_list {
        let out = dir.path().join(format!("ranks{ranks}"));
        let summary = run(&scene, &out, ranks, &["--decomposition", decomposition]);
        assert_eq!(summary["ranks"], ranks);
        assert_eq!(summary["particles"], PARTICLES);
        let per_rank: Vec<usize> = summary["particles_per_rank"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_u64().unwrap() as usize)
            .collect();
        assert_eq!(per_rank.len(), ranks);
        assert_eq!(per_rank.iter().sum::<usize>(), PARTICLES, "{per_rank:?}");
        // A real share each: within the balance tolerance of the mean, plus a lattice
        // layer's worth of slack (cuts do not split a layer of equal coordinates).
        for &c in &per_rank {
            assert!(c > PARTICLES / ranks / 2, "{per_rank:?}");
        }
        let mpi = &summary["mpi"];
        assert_eq!(mpi["decomposition"], decomposition, "{mpi}");
        if decomposition == "rcb" {
            // A box per rank, finite (clipped to the particles), and no slab axis.
            assert!(mpi["axis"].is_null(), "{mpi}");
            let boxes = mpi["boxes"].as_array().unwrap();
            assert_eq!(boxes.len(), ranks);
            for b in boxes {
                let corners = b.as_array().unwrap();
                assert_eq!(corners.len(), 2);
                assert!(
                    corners
                        .iter()
                        .flat_map(|c| c.as_array().unwrap())
                        .all(|v| v.is_f64())
                );
            }
        } else {
            // The axis at the end: y at the start, x or z once the column has spread and
            // the cuts moved.
            assert!(mpi["axis"].as_u64() < Some(3), "{mpi}");
            assert!(mpi.get("boxes").is_none(), "{mpi}");
        }
        assert!(
            mpi["ghosts_per_rank"]
                .as_array()
                .unwrap()
                .iter()
                .all(|g| g.as_u64() > Some(0))
        );
        let many = last(&out);
        assert_eq!(many.x.len(), PARTICLES);
        // Every id came back once: a missing one would leave its zero density in place.
        assert!(many.density.iter().all(|&rho| rho > 0.0));
        for k in 0..4 {
            let frame = |d: &Path| read_frame(&d.join(format!("frame_{k:06}.ply")));
            let d = compare(&frame(&reference), &frame(&out));
            eprintln!(
                "{solver}, {decomposition}, {ranks} ranks, frame {k}: {d:?}, rebalances {}, \
                 per rank {per_rank:?}, ghosts {}",
                mpi["rebalances"], mpi["ghosts_per_rank"]
            );
            assert!(
                Tolerance::of(solver).holds(&d),
                "{solver}, {decomposition}, {ranks} ranks, frame {k}: {d:?}"
            );
        }
        // The column's collapse drifted the counts apart and the cuts moved (the results
        // above include the rebalances' migrations).
        assert!(mpi["rebalances"].as_u64() > Some(0), "{mpi}");
        // The flow moved particles across the cuts.
        assert!(
            mpi["migration_bytes_per_step"]
                .as_array()
                .unwrap()
                .iter()
                .any(|b| b.as_f64() > Some(0.0))
        );
    }
}

#[test]
fn muller2003_on_2_and_3_ranks_matches_one_process() {
    decomposed_matches_one_process("muller2003", 0.0, "slabs", &[2, 3]);
}

/// Recursive coordinate bisection: with 3 ranks the column is cut across y, then its upper
/// part across z; with 4, across y and then both halves across z.
#[test]
fn muller2003_rcb_on_3_and_4_ranks_matches_one_process() {
    decomposed_matches_one_process("muller2003", 0.0, "rcb", &[3, 4]);
}

/// DFSPH's exchanges within its solves on the bisection's boxes (a rank there has
/// neighbours across two kinds of cut).
#[test]
fn dfsph_rcb_on_3_ranks_matches_one_process() {
    decomposed_matches_one_process("dfsph", 0.0, "rcb", &[3]);
}

/// With akinci2013 surface tension, whose normals need a third support radius of halo.
#[test]
fn wcsph_on_2_and_3_ranks_matches_one_process() {
    decomposed_matches_one_process("wcsph", 0.05, "slabs", &[2, 3]);
}

/// DFSPH, whose solves exchange the ghosts' pressures in every iteration and reduce their
/// errors over all ranks.
#[test]
fn dfsph_on_2_and_3_ranks_matches_one_process() {
    decomposed_matches_one_process("dfsph", 0.0, "slabs", &[2, 3]);
}

/// The tolerances catch a missing ghost layer: with no halo, or (muller2003) a halo of one
/// support radius where the force pass needs two, or (DFSPH) ghosts whose pressures are
/// not refreshed within the solves, the comparison fails.
#[test]
fn a_missing_ghost_layer_fails_the_comparison() {
    // halo_width is 1.01 x 2 h for these: 0.495 of it is one support radius.
    let cases: [(&str, &[&str]); 4] = [
        ("muller2003", &["--halo-scale", "0"]),
        ("muller2003", &["--halo-scale", "0.495"]),
        ("wcsph", &["--halo-scale", "0"]),
        ("dfsph", &["--skip-solver-exchanges"]),
    ];
    for (solver, extra) in cases {
        let dir = tempfile::tempdir().unwrap();
        let scene = write(dir.path(), "column.toml", &column(solver, 0.0));
        let reference = dir.path().join("one");
        run(&scene, &reference, 0, &[]);
        let out = dir.path().join("halo");
        run(&scene, &out, 2, extra);
        let last = |d: &Path| read_frame(&d.join("frame_000003.ply"));
        let d = compare(&last(&reference), &last(&out));
        eprintln!("{solver}, {extra:?}: {d:?}");
        assert!(
            !Tolerance::of(solver).holds(&d),
            "{solver}, {extra:?}: {d:?}"
        );
    }
}
