//! Writes the labelled dataset of the surface classifier (issue 6).
//!
//! `dataset OUT.csv [--quick]` runs the shipped scenes and randomised variants (blobs,
//! splashes, pools, thin sheets), takes snapshots at a few times, and writes one row per
//! particle and snapshot: the classifier's features and the ground-truth label of
//! `droplet::surface::ground_truth` (uncovered fraction of a sphere, sampled densely).
//! Everything is seeded, so the file is reproducible.

use droplet::Scene;
use droplet::datasets::dataset_rows;
use droplet::surface::ground_truth::GroundTruthParams;
use std::io::Write;
use std::path::Path;

/// A scene to run: its name, the split it belongs to, its text and snapshot times.
struct Case {
    name: String,
    split: &'static str,
    text: String,
    times: Vec<f64>,
}

/// A small deterministic generator (64-bit LCG, top bits).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

fn header(name: &str, spacing: f64, sigma: f64, gravity: &str, size: f64) -> String {
    format!(
        "version = 1\nname = \"{name}\"\n[simulation]\nparticle_spacing = {spacing}\ntime_step = 4e-4\n\
         [material]\nstiffness = 1000.0\nviscosity = 5.0\nsurface_tension = {sigma}\n\
         [container]\nsize = {size}\nrestitution = 0.3\n[gravity]\n{gravity}\n"
    )
}

const G: &str = "mode = \"fixed\"\nvector = [0.0, -9.81, 0.0]";

fn variants(quick: bool) -> Vec<Case> {
    let mut rng = Lcg(20200329);
    let mut cases = Vec::new();
    let n = if quick { 1 } else { 3 };
    for k in 0..n {
        // Blob: a cube or a ball without gravity, colour-field tension, random spin.
        let a = rng.range(0.06, 0.1);
        let shape = if k % 2 == 0 {
            format!(
                "shape = \"box\"\nmin = [{}, {}, {}]\nmax = [{a}, {a}, {a}]",
                -a,
                -a * 0.8,
                -a
            )
        } else {
            format!("shape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = {a}")
        };
        let v = rng.range(-0.3, 0.3);
        cases.push(Case {
            name: format!("blob{k}"),
            split: "train",
            text: header("blob", 0.01, 1.0, "mode = \"off\"", 0.6)
                .replace(
                    "time_step = 4e-4",
                    "time_step = 4e-4\nsupport_radius = 0.02",
                )
                .replace("stiffness = 1000.0", "stiffness = 100.0")
                + &format!("[[fluid]]\n{shape}\nvelocity = [{v}, 0.0, {}]\n", -v),
            times: vec![0.0, 0.2, 0.6],
        });
        // Splash: a ball thrown into a pool.
        let r = rng.range(0.06, 0.12);
        let depth = rng.range(0.08, 0.2);
        let vx = rng.range(-1.0, 1.0);
        cases.push(Case {
            name: format!("splash{k}"),
            split: "train",
            text: header("splash", 0.02, 0.5, G, 1.0)
                + &format!(
                    "[[fluid]]\nshape = \"box\"\nmin = [-0.5, -0.5, -0.5]\nmax = [0.5, {}, 0.5]\n\
                     [[fluid]]\nshape = \"sphere\"\ncenter = [0.0, 0.1, 0.0]\nradius = {r}\nvelocity = [{vx}, -2.0, 0.0]\n",
                    -0.5 + depth
                ),
            times: vec![0.15, 0.3, 0.5],
        });
        // Pool: a sloshing layer released with a shear velocity.
        let depth = rng.range(0.1, 0.3);
        cases.push(Case {
            name: format!("pool{k}"),
            split: "train",
            text: header("pool", 0.025, 0.0, G, 1.0)
                + &format!(
                    "[[fluid]]\nshape = \"box\"\nmin = [-0.5, -0.5, -0.5]\nmax = [0.0, {}, 0.5]\nvelocity = [1.5, 0.0, 0.0]\n\
                     [[fluid]]\nshape = \"box\"\nmin = [0.05, -0.5, -0.5]\nmax = [0.5, {}, 0.5]\n",
                    -0.5 + depth,
                    -0.5 + 0.5 * depth
                ),
            times: vec![0.0, 0.3, 0.6],
        });
        // Thin sheet: two to four layers falling and hitting the floor.
        let t = 0.02 * (2.0 + (k % 3) as f64) + 0.001;
        cases.push(Case {
            name: format!("sheet{k}"),
            split: "train",
            text: header("sheet", 0.02, 0.2, G, 1.0)
                + &format!(
                    "[[fluid]]\nshape = \"box\"\nmin = [-0.3, -0.2, -0.3]\nmax = [0.3, {}, 0.3]\nvelocity = [0.0, -1.0, 0.5]\n",
                    -0.2 + t
                ),
            times: vec![0.0, 0.15, 0.3],
        });
    }
    cases
}

fn shipped(quick: bool) -> Vec<Case> {
    // Held out: dam_break and drop_into_pool are never used for training.
    let list: [(&str, &'static str, Vec<f64>); 5] = [
        ("default", "train", vec![0.0, 0.3, 0.6]),
        ("rotating_box", "train", vec![0.3, 0.6]),
        ("zero_gravity_blob", "train", vec![0.0, 0.5, 1.0]),
        ("dam_break", "test", vec![0.2, 0.4, 0.6]),
        ("drop_into_pool", "test", vec![0.2, 0.35, 0.5]),
    ];
    list.into_iter()
        .map(|(name, split, times)| Case {
            name: name.to_string(),
            split,
            text: std::fs::read_to_string(format!("scenes/{name}.toml"))
                .expect("run from the repository root"),
            times: if quick { times[..1].to_vec() } else { times },
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let out = args
        .get(1)
        .map(String::as_str)
        .unwrap_or("tools/classifier/out/dataset.csv");
    let quick = args.iter().any(|a| a == "--quick");
    let gt = GroundTruthParams::default();
    if let Some(dir) = Path::new(out).parent() {
        std::fs::create_dir_all(dir).unwrap();
    }
    let mut w = std::io::BufWriter::new(std::fs::File::create(out).unwrap());
    writeln!(
        w,
        "scene,split,time,id,neighbour_count,com_distance_over_h,uncovered,label"
    )
    .unwrap();
    for case in shipped(quick).into_iter().chain(variants(quick)) {
        let scene = Scene::from_toml_str(&case.text, &case.name).unwrap();
        let mut sim = scene.build().unwrap();
        let started = std::time::Instant::now();
        let (mut rows_total, mut surface_total) = (0usize, 0usize);
        for &t in &case.times {
            while sim.time() + 1e-9 < t {
                sim.step().unwrap();
            }
            for r in dataset_rows(&sim, &gt) {
                writeln!(
                    w,
                    "{},{},{:.3},{},{},{:.6},{:.5},{}",
                    case.name,
                    case.split,
                    sim.time(),
                    r.id,
                    r.features[0],
                    r.features[1],
                    r.uncovered,
                    r.surface as u8
                )
                .unwrap();
                rows_total += 1;
                surface_total += r.surface as usize;
            }
        }
        eprintln!(
            "{:<18} {:<5} {} particles, {} rows, {:.1} % surface, {:.1} s",
            case.name,
            case.split,
            sim.len(),
            rows_total,
            100.0 * surface_total as f64 / rows_total.max(1) as f64,
            started.elapsed().as_secs_f64()
        );
    }
}
