//! Scene files fuzzed: every shipped scene, shrunk to a small particle budget, mutated
//! (values swapped for 0, -1, huge, tiny, NaN, infinities, strings, arrays, tables; keys
//! deleted; solver, boundary, obstacle, fluid and zorilla2020 blocks inserted) and then
//! either refused with a [`SceneError`] that names a key and its line, or built and
//! stepped a few times without a panic (a blow-up is an allowed outcome: it is a report).
//!
//! `DROPLET_FUZZ_CASES` sets the number of mutated scenes (default 2,000). A watchdog
//! aborts the run if one case takes longer than `CASE_LIMIT` (a hang is a failure too).
//! proptest keeps any failing case in `proptest-regressions/` beside this file; found
//! crashes also become named cases in `regressions()` below.

use droplet::scene::{Scene, SceneError};
use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use toml::{Table, Value};

/// Fluid (and, separately, boundary) particles a fuzzed scene may hold: its
/// `simulation.max_particles`, whatever the mutations did.
const BUDGET: u64 = 20_000;
/// Fluid particles of the shipped scenes once shrunk.
const SHRUNK: f64 = 1_000.0;
/// Steps run on every scene that builds.
const STEPS: usize = 3;
/// The longest one case may take before the watchdog calls it a hang.
const CASE_LIMIT: Duration = Duration::from_secs(60);

fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes")
}

/// The shipped scenes, each with its particle spacing raised until it fits [`BUDGET`].
fn base_scenes() -> &'static [(String, Table)] {
    static BASES: std::sync::OnceLock<Vec<(String, Table)>> = std::sync::OnceLock::new();
    BASES.get_or_init(|| {
        let mut out = Vec::new();
        let mut paths: Vec<_> = std::fs::read_dir(scenes_dir())
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        paths.sort();
        for path in paths {
            let mut doc: Table = std::fs::read_to_string(&path).unwrap().parse().unwrap();
            let scene = Scene::load(&path).unwrap();
            let count = scene.sample_particles().0.len() as f64;
            let sim = doc
                .entry("simulation")
                .or_insert_with(|| Value::Table(Table::new()))
                .as_table_mut()
                .unwrap();
            let spacing = scene.file.simulation.particle_spacing as f64;
            let factor = (count / SHRUNK).cbrt().max(1.0);
            sim.insert("particle_spacing".into(), Value::Float(spacing * factor));
            if let Some(h) = scene.file.simulation.support_radius {
                sim.insert("support_radius".into(), Value::Float(h as f64 * factor));
            }
            sim.insert("max_particles".into(), Value::Integer(BUDGET as i64));
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            let text = toml::to_string(&doc).unwrap();
            let shrunk = Scene::parse_in(&text, &name, &scenes_dir())
                .unwrap_or_else(|e| panic!("{name} shrunk to the budget does not parse: {e}"));
            assert!(shrunk.sample_particles().0.len() as f64 <= 1.5 * SHRUNK);
            out.push((name, doc));
        }
        assert!(out.len() >= 5, "the shipped scenes were not found");
        out
    })
}

/// A replacement value.
#[derive(Clone, Debug)]
enum Replacement {
    Int(i64),
    Float(f64),
    Text(&'static str),
    Bool(bool),
    Array(Vec<f64>),
    EmptyTable,
}

impl Replacement {
    fn value(&self) -> Value {
        match self {
            Self::Int(i) => Value::Integer(*i),
            Self::Float(f) => Value::Float(*f),
            Self::Text(s) => Value::String((*s).into()),
            Self::Bool(b) => Value::Boolean(*b),
            Self::Array(a) => Value::Array(a.iter().map(|&f| Value::Float(f)).collect()),
            Self::EmptyTable => Value::Table(Table::new()),
        }
    }
}

fn replacement() -> impl Strategy<Value = Replacement> {
    use Replacement::*;
    prop_oneof![
        prop::sample::select(vec![0i64, -1, 1, 2, 7, 1000, 1 << 31, i64::MAX, i64::MIN])
            .prop_map(Int),
        prop::sample::select(vec![
            0.0f64,
            -0.0,
            -1.0,
            1e30,
            -1e30,
            1e-9,
            1e-4,
            0.5,
            3.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
        ])
        .prop_map(Float),
        prop::sample::select(vec![
            "",
            "x",
            "box",
            "sphere",
            "mesh",
            "dfsph",
            "wcsph",
            "particles",
            "zorilla2020",
            "camera",
            "off",
            "vtk",
            "../../../etc/passwd",
            "meshes/ramp.obj",
        ])
        .prop_map(Text),
        any::<bool>().prop_map(Bool),
        prop::collection::vec(
            prop::sample::select(vec![0.0f64, -0.3, 0.1, 0.3, 1.0, f64::NAN, 1e30]),
            0..5
        )
        .prop_map(Array),
        Just(EmptyTable),
    ]
}

/// A number for [`Mutation::Number`]: edge cases and scalings of plausible values.
fn number() -> impl Strategy<Value = f64> {
    prop::sample::select(vec![
        0.0f64,
        -0.0,
        -1.0,
        1.0,
        2.0,
        0.5,
        1e-9,
        1e-4,
        0.01,
        50.0,
        1e6,
        2147483648.0,
        1e30,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ])
}

/// A block a mutation may insert.
fn block() -> impl Strategy<Value = (String, Value)> {
    let triple = prop::collection::vec(
        prop::sample::select(vec![-0.45f64, -0.2, -0.05, 0.0, 0.05, 0.2, 0.45, 2.0]),
        3,
    )
    .prop_map(|v| Value::Array(v.into_iter().map(Value::Float).collect()));
    let small = prop::sample::select(vec![0.01f64, 0.03, 0.08, 0.2, 0.6]);
    (
        0..6usize,
        triple.clone(),
        triple,
        small,
        prop::sample::select(vec!["muller2003", "wcsph", "dfsph", "pcisph"]),
        prop::sample::select(vec!["box", "sphere", "cylinder", "mesh", "cone"]),
    )
        .prop_map(|(kind, a, b, r, pressure, shape)| {
            let mut t = Table::new();
            let key = match kind {
                0 => {
                    t.insert("pressure".into(), Value::String(pressure.into()));
                    t.insert("adaptive_time_step".into(), Value::Boolean(r > 0.05));
                    "solver"
                }
                1 => {
                    t.insert("walls".into(), Value::String("particles".into()));
                    "boundary"
                }
                2 | 3 => {
                    // The keys the shape takes (a block is tagged by its shape and refuses
                    // the keys of other shapes); an unknown shape gets all of them.
                    t.insert("shape".into(), Value::String(shape.into()));
                    let known = ["box", "sphere", "cylinder", "mesh"].contains(&shape);
                    if shape == "box" || !known {
                        t.insert("min".into(), a);
                        t.insert("max".into(), b);
                    }
                    if shape == "sphere" || shape == "cylinder" || !known {
                        t.insert("center".into(), Value::Array(vec![Value::Float(0.0); 3]));
                        t.insert("radius".into(), Value::Float(r));
                    }
                    if shape == "cylinder" || !known {
                        t.insert("height".into(), Value::Float(2.0 * r));
                    }
                    if shape == "mesh" || !known {
                        t.insert("path".into(), Value::String("meshes/ramp.obj".into()));
                    }
                    if kind == 2 { "obstacle" } else { "fluid" }
                }
                4 => {
                    t.insert("samples".into(), Value::Integer((r * 100.0) as i64));
                    "zorilla2020"
                }
                _ => {
                    t.insert(
                        "surface_tension_method".into(),
                        Value::String("zorilla2020".into()),
                    );
                    t.insert("surface_tension".into(), Value::Float(r));
                    "material"
                }
            };
            (key.to_string(), Value::Table(t))
        })
}

#[derive(Clone, Debug)]
enum Mutation {
    /// Replace the value at the `n`-th path (modulo the number of paths).
    Replace(usize, Replacement),
    /// Replace the `n`-th number (modulo the numbers in the file) by a number of the same
    /// type, so that the value passes serde and reaches validation and the engine.
    Number(usize, f64),
    /// Delete the `n`-th path.
    Delete(usize),
    /// Insert a block (tables of arrays are appended to).
    Insert(String, Value),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        3 => (any::<usize>(), replacement()).prop_map(|(n, r)| Mutation::Replace(n, r)),
        3 => (any::<usize>(), number()).prop_map(|(n, x)| Mutation::Number(n, x)),
        2 => any::<usize>().prop_map(Mutation::Delete),
        2 => block().prop_map(|(k, v)| Mutation::Insert(k, v)),
    ]
}

/// A step into a document: a table key or an array index.
#[derive(Clone, Debug)]
enum Step {
    Key(String),
    Index(usize),
}

/// Every path to a value in the document (tables, arrays and leaves), depth first.
fn paths(value: &Value, prefix: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    match value {
        Value::Table(t) => {
            for (k, v) in t {
                prefix.push(Step::Key(k.clone()));
                out.push(prefix.clone());
                paths(v, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                prefix.push(Step::Index(i));
                out.push(prefix.clone());
                paths(v, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

/// The parent of the last step of `path`, and that step.
fn parent_mut<'a>(root: &'a mut Value, path: &'a [Step]) -> (&'a mut Value, &'a Step) {
    let (last, init) = path.split_last().unwrap();
    let mut v = root;
    for s in init {
        v = match s {
            Step::Key(k) => v.as_table_mut().unwrap().get_mut(k).unwrap(),
            Step::Index(i) => &mut v.as_array_mut().unwrap()[*i],
        };
    }
    (v, last)
}

fn apply(doc: &mut Value, m: &Mutation) {
    let mut all = Vec::new();
    paths(doc, &mut Vec::new(), &mut all);
    match m {
        Mutation::Replace(n, _) | Mutation::Delete(n) if !all.is_empty() => {
            let path = all[n % all.len()].clone();
            let (parent, last) = parent_mut(doc, &path);
            match (parent, last, m) {
                (Value::Table(t), Step::Key(k), Mutation::Replace(_, _)) => {
                    t.insert(k.clone(), r_value(m));
                }
                (Value::Table(t), Step::Key(k), _) => {
                    t.remove(k);
                }
                (Value::Array(a), Step::Index(i), Mutation::Replace(_, _)) => {
                    a[*i] = r_value(m);
                }
                (Value::Array(a), Step::Index(i), _) => {
                    a.remove(*i);
                }
                _ => unreachable!("paths() pairs keys with tables and indices with arrays"),
            }
        }
        Mutation::Number(n, x) => {
            let numbers: Vec<_> = all
                .into_iter()
                .filter(|p| {
                    let (parent, last) = parent_mut(doc, p);
                    let v = match (parent, last) {
                        (Value::Table(t), Step::Key(k)) => &t[k],
                        (Value::Array(a), Step::Index(i)) => &a[*i],
                        _ => unreachable!(),
                    };
                    matches!(v, Value::Integer(_) | Value::Float(_))
                })
                .collect();
            if numbers.is_empty() {
                return;
            }
            let path = numbers[n % numbers.len()].clone();
            let (parent, last) = parent_mut(doc, &path);
            let slot = match (parent, last) {
                (Value::Table(t), Step::Key(k)) => t.get_mut(k).unwrap(),
                (Value::Array(a), Step::Index(i)) => &mut a[*i],
                _ => unreachable!(),
            };
            *slot = match slot {
                // Integers stay integers (a float there is a type error, covered above).
                Value::Integer(_) if x.is_finite() => Value::Integer(x.clamp(-9e18, 9e18) as i64),
                Value::Integer(_) => Value::Integer(i64::MAX),
                _ => Value::Float(*x),
            };
        }
        Mutation::Insert(key, value) => {
            let t = doc.as_table_mut().unwrap();
            if key == "obstacle" || key == "fluid" {
                let list = t
                    .entry(key.clone())
                    .or_insert_with(|| Value::Array(Vec::new()));
                match list {
                    Value::Array(a) => a.push(value.clone()),
                    other => *other = Value::Array(vec![value.clone()]),
                }
            } else {
                match t.get_mut(key) {
                    Some(Value::Table(existing)) => {
                        for (k, v) in value.as_table().unwrap() {
                            existing.insert(k.clone(), v.clone());
                        }
                    }
                    _ => {
                        t.insert(key.clone(), value.clone());
                    }
                }
            }
        }
        _ => {}
    }
}

fn r_value(m: &Mutation) -> Value {
    match m {
        Mutation::Replace(_, r) => r.value(),
        _ => unreachable!(),
    }
}

/// What one fuzzed scene came to.
#[derive(Debug, PartialEq, Eq)]
enum Outcome {
    Refused,
    Stepped,
    BlewUp,
}

/// Checks that a refusal names a key that the text holds at the line it gives.
fn check_refusal(text: &str, e: &SceneError) {
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(e.file, "fuzz.toml", "{e}");
    assert!(!e.message.trim().is_empty(), "no message: {e:?}");
    assert!(
        e.line >= 1 && e.line <= lines.len().max(1),
        "line {} outside the file of {} lines: {e}",
        e.line,
        lines.len()
    );
    assert!(
        !e.key.is_empty() && e.key != "(document)",
        "the error names no key: {e}\n--- scene ---\n{text}"
    );
    // The key's first part (a section, an array of tables or a top-level key) must be in
    // the file, unless the message says it is missing.
    let root = e.key.split(['.', '[']).next().unwrap();
    let missing = e.message.contains("missing") || e.message.contains("needs");
    assert!(
        missing || text.contains(root),
        "the error names `{}`, which the file does not hold: {e}\n--- scene ---\n{text}",
        e.key
    );
}

/// Parses, and if the scene is accepted builds and steps it.
fn run_case(text: &str) -> Outcome {
    let scene = match Scene::parse_in(text, "fuzz.toml", &scenes_dir()) {
        Ok(s) => s,
        Err(e) => {
            check_refusal(text, &e);
            return Outcome::Refused;
        }
    };
    // The budget of the file (a mutation may have replaced the simulation table by one that
    // serde reads as its defaults, such as an empty array).
    let limit = scene.file.simulation.max_particles;
    let n = scene.sample_particles().0.len() as u64;
    assert!(
        n <= limit,
        "{n} particles accepted with max_particles = {limit}"
    );
    let mut sim = match scene.build() {
        Ok(s) => s,
        Err(e) => {
            check_refusal(text, &e);
            return Outcome::Refused;
        }
    };
    for _ in 0..STEPS {
        if sim.step().is_err() {
            return Outcome::BlewUp;
        }
    }
    Outcome::Stepped
}

/// Aborts the process if a case runs past [`CASE_LIMIT`]: a hang must fail the test run,
/// not stall it.
struct Watchdog {
    started: Arc<Mutex<(Instant, String)>>,
}

impl Watchdog {
    fn new() -> Self {
        let started = Arc::new(Mutex::new((Instant::now(), String::new())));
        let watched = started.clone();
        std::thread::spawn(move || {
            loop {
                std::thread::sleep(Duration::from_secs(1));
                let (t, text) = &*watched.lock().unwrap();
                if t.elapsed() > CASE_LIMIT {
                    eprintln!(
                        "fuzz case ran {} s (a hang); scene:\n{text}",
                        t.elapsed().as_secs()
                    );
                    std::process::abort();
                }
            }
        });
        Self { started }
    }

    fn start(&self, text: &str) {
        *self.started.lock().unwrap() = (Instant::now(), text.to_string());
    }
}

fn cases() -> u32 {
    std::env::var("DROPLET_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2000)
}

#[test]
fn mutated_scenes_are_refused_with_key_and_line_or_step_without_panic() {
    let bases = base_scenes();
    let watchdog = Watchdog::new();
    let counts: [AtomicU64; 3] = Default::default();
    let config = ProptestConfig {
        cases: cases(),
        // The watchdog replaces proptest's timeout; no forking (the engine is pure Rust).
        fork: false,
        timeout: 0,
        max_shrink_iters: 200,
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::Direct(
                "tests/fuzz_scenes.proptest-regressions",
            ),
        )),
        ..ProptestConfig::default()
    };
    let started = Instant::now();
    proptest!(config, |(base in 0..bases.len(), mutations in prop::collection::vec(mutation(), 1..4))| {
        let mut doc = Value::Table(bases[base].1.clone());
        for m in &mutations {
            apply(&mut doc, m);
        }
        // The budget holds whatever the mutations did to the simulation table.
        let sim = doc
            .as_table_mut()
            .unwrap()
            .entry("simulation")
            .or_insert_with(|| Value::Table(Table::new()));
        if let Value::Table(sim) = sim {
            sim.insert("max_particles".into(), Value::Integer(BUDGET as i64));
        }
        let text = toml::to_string(&doc).unwrap();
        watchdog.start(&text);
        let outcome = run_case(&text);
        counts[outcome as usize].fetch_add(1, Ordering::Relaxed);
    });
    let [refused, stepped, blew_up] = counts.map(|c| c.into_inner());
    eprintln!(
        "fuzzed {} scenes in {:.1} s: {refused} refused with key and line, {stepped} stepped \
         {STEPS} times, {blew_up} blew up (reported), 0 panics, 0 hangs",
        refused + stepped + blew_up,
        started.elapsed().as_secs_f64()
    );
    // Both outcomes must be exercised, or the mutations are too weak or too strong.
    assert!(
        refused > 0 && stepped > 0,
        "refused {refused}, stepped {stepped}"
    );
}

/// Scenes that crashed or hung an earlier build, kept as fixed cases.
#[test]
fn regressions() {
    let watchdog = Watchdog::new();
    for (what, text) in REGRESSIONS {
        watchdog.start(text);
        let outcome = run_case(text);
        assert_eq!(outcome, Outcome::Refused, "{what}");
    }
}

const REGRESSIONS: &[(&str, &str)] = &[
    (
        // Sampling a 2e9 m cylinder ran out of memory (no boundary budget).
        "a cylinder 2^31 m long is refused before it is sampled",
        "version = 1\n[[obstacle]]\nshape = \"cylinder\"\ncenter = [0.0, -0.25, 0.0]\n\
         radius = 0.03\nheight = 2147483648.0\n[[fluid]]\nshape = \"box\"\n\
         min = [-0.2, 0.0, -0.12]\nmax = [0.2, 0.2, 0.12]\n",
    ),
    (
        // The lattice mass summed (2 h / s)^3 = 1.25e11 kernel values (a hang).
        "a support radius of 2,500 spacings is refused",
        "version = 1\n[simulation]\nsupport_radius = 50.0\n[[fluid]]\nshape = \"box\"\n\
         min = [-0.1, -0.1, -0.1]\nmax = [0.1, 0.1, 0.1]\n",
    ),
    (
        // serde's "missing field" in an array of tables came back with key "(document)".
        "a fluid block without a shape names fluid[0].shape",
        "version = 1\n[[fluid]]\nmin = [-0.1, -0.1, -0.1]\nmax = [0.1, 0.1, 0.1]\n",
    ),
];
