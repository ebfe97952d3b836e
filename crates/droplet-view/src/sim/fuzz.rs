//! Control messages fuzzed: random bytes and random JSON (every control type and some
//! unknown ones, with random fields and values of every JSON kind) go through the
//! server's parser and, when accepted, through [`Runner::apply`] and two steps. No
//! input may panic, and no accepted control may leave a parameter non-finite or out
//! of the range the parser documents. `DROPLET_FUZZ_CASES` sets the cases (default 3,000).

use super::*;
use crate::protocol::parse_control;
use proptest::prelude::*;
use serde_json::{Map, Value};

const TYPES: &[&str] = &[
    "gravity",
    "camera_up",
    "box_rotation",
    "box_angular_velocity",
    "params",
    "spacing",
    "pause",
    "resume",
    "step",
    "reset",
    "scene",
    "list_scenes",
    "color",
    "encoding",
    "speed",
    "warp",
    "",
];
const FIELDS: &[&str] = &[
    "mode",
    "vector",
    "up",
    "quaternion",
    "omega",
    "surface_tension",
    "viscosity",
    "stiffness",
    "time_step",
    "surface_tension_method",
    "particle_spacing",
    "name",
    "by",
    "compact",
    "speed",
    "type",
    "extra",
];

fn value() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        prop::sample::select(vec![
            0.0f64, -0.0, -1.0, 1.0, 0.5, 1e-3, 0.02, 0.1, 3.0, 1e6, 9.0e15, 1e300, -1e300, 1e-300,
        ])
        .prop_map(|x| serde_json::json!(x)),
        prop::sample::select(vec![
            "",
            "fixed",
            "off",
            "camera",
            "nan",
            "inf",
            "density",
            "speed",
            "none",
            "zorilla2020",
            "color_field",
            "akinci2013",
            "color_field_conserving",
            "zorilla2020_conserving",
            "default",
            "ball",
            "../ball",
        ])
        .prop_map(|s| Value::String(s.into())),
    ];
    leaf.prop_recursive(3, 24, 5, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            prop::collection::vec((prop::sample::select(FIELDS), inner), 0..4).prop_map(|kv| {
                Value::Object(kv.into_iter().map(|(k, v)| (k.to_string(), v)).collect())
            }),
        ]
    })
}

/// A control-shaped object: a type and up to four fields (vectors of three or four
/// numbers are likelier than chance would make them).
fn control() -> impl Strategy<Value = String> {
    let numbers = prop::collection::vec(
        prop::sample::select(vec![0.0f64, 1.0, -1.0, 0.5, 1e30, -1e30, 1e-30]),
        3..5,
    )
    .prop_map(|v| serde_json::json!(v));
    let field_value = prop_oneof![2 => value(), 1 => numbers];
    (
        prop::sample::select(TYPES),
        prop::collection::vec(
            (
                any::<bool>(),
                any::<prop::sample::Index>(),
                prop::sample::select(FIELDS),
                field_value,
            ),
            0..4,
        ),
    )
        .prop_map(|(kind, fields)| {
            let mut m = Map::new();
            m.insert("type".into(), Value::String(kind.into()));
            for (own, index, any_field, v) in fields {
                // Half the fields are the type's own, so that many messages parse
                // and reach `apply`.
                let mine = own_fields(kind);
                let k = if own && !mine.is_empty() {
                    *index.get(mine)
                } else {
                    any_field
                };
                m.insert(k.into(), v);
            }
            Value::Object(m).to_string()
        })
}

fn own_fields(kind: &str) -> &'static [&'static str] {
    match kind {
        "gravity" => &["mode", "vector"],
        "camera_up" => &["up"],
        "box_rotation" => &["quaternion"],
        "box_angular_velocity" => &["omega"],
        "params" => &[
            "surface_tension",
            "viscosity",
            "stiffness",
            "time_step",
            "surface_tension_method",
        ],
        "spacing" => &["particle_spacing"],
        "scene" => &["name"],
        "color" => &["by"],
        "encoding" => &["compact"],
        "speed" => &["speed"],
        _ => &[],
    }
}

fn runner() -> Runner {
    // One folder per call: the tests run in parallel, and a file another test is rewriting
    // can be read half-written (CI saw an empty ball.toml once).
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("droplet-view-fuzz-{}-{call}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ball.toml");
    std::fs::write(
        &path,
        "version = 1\n[simulation]\nparticle_spacing = 0.03\n[[fluid]]\nshape = \"sphere\"\n\
         center = [0.0, 0.2, 0.0]\nradius = 0.1\n",
    )
    .unwrap();
    let mut scenes = SceneList::scan(&dir);
    let scene = Scene::load(&path).unwrap();
    scenes.push(&path, &scene);
    Runner::new(
        scenes,
        "ball".into(),
        scene,
        None,
        (Threads::Count(1), Default::default()),
    )
    .unwrap()
}

/// The properties every state must have, whatever was applied.
fn check(runner: &Runner, text: &str) {
    let p = runner.backend.params();
    for (bound, v) in [
        (controls::STIFFNESS, p.stiffness),
        (controls::VISCOSITY, p.viscosity),
        (controls::SURFACE_TENSION, p.surface_tension),
    ] {
        assert!(bound.contains(v), "{} = {v} after {text}", bound.name);
    }
    // The adaptive step may change it within the solver's bounds.
    assert!(
        p.time_step.is_finite() && p.time_step > 0.0,
        "time_step = {} after {text}",
        p.time_step
    );
    let b = runner.backend.container();
    assert!(
        b.orientation.is_finite() && b.orientation.is_normalized(),
        "{text}"
    );
    assert!(b.angular_velocity.is_finite(), "{text}");
    assert!(runner.backend.gravity().is_finite(), "{text}");
    if let Some(speed) = runner.pace.speed() {
        assert!((crate::protocol::MIN_SPEED..=crate::protocol::MAX_SPEED).contains(&speed));
    }
    serde_json::to_string(&runner.state()).expect("the state serialises");
}

/// Controls parsed and applied (accepted by `apply`), over all cases.
static APPLIED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

fn apply_and_step(runner: &mut Runner, text: &str) {
    match parse_control(text) {
        Ok(control) => {
            if runner.apply(&control).is_ok() {
                APPLIED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
            for _ in 0..2 {
                if runner.backend.step().is_err() {
                    let (name, scene) = (runner.scene_name.clone(), runner.scene.clone());
                    runner.rebuild(name, scene).unwrap();
                }
            }
        }
        Err(message) => assert!(!message.is_empty()),
    }
    check(runner, text);
}

fn config() -> ProptestConfig {
    let cases = std::env::var("DROPLET_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3000);
    ProptestConfig {
        cases,
        fork: false,
        timeout: 0,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Found by the fuzzer: components near 1e30 overflowed the normalisation.
#[test]
fn huge_quaternions_and_camera_ups_are_normalised_not_turned_into_nan() {
    let mut runner = runner();
    let q = r#"{"type":"box_rotation","quaternion":[1e30,-1.0,1.0,1e-30]}"#;
    apply_and_step(&mut runner, q);
    let o = runner.backend.container().orientation;
    assert!((o.x - 1.0).abs() < 1e-6, "{o}");
    apply_and_step(&mut runner, r#"{"type":"gravity","mode":"camera"}"#);
    apply_and_step(&mut runner, r#"{"type":"camera_up","up":[0.0,1e30,0.0]}"#);
    let g = runner.backend.gravity();
    assert!(
        (g.y + 9.81).abs() < 1e-4,
        "gravity {g} after a camera up of 1e30"
    );
}

#[test]
fn random_controls_never_panic_nor_leave_an_invalid_state() {
    let runner = std::cell::RefCell::new(runner());
    let before = APPLIED.load(std::sync::atomic::Ordering::Relaxed);
    proptest!(config(), |(text in control())| {
        apply_and_step(&mut runner.borrow_mut(), &text);
    });
    let applied = APPLIED.load(std::sync::atomic::Ordering::Relaxed) - before;
    eprintln!(
        "fuzzed {} control messages: {applied} accepted and applied",
        config().cases
    );
    // The generator must reach `apply`, not only the parser's refusals.
    assert!(
        applied >= u64::from(config().cases) / 20,
        "only {applied} applied"
    );
}

#[test]
fn random_bytes_and_truncated_json_never_panic() {
    let runner = std::cell::RefCell::new(runner());
    let base = r#"{"type":"params","viscosity":1.0,"time_step":0.0004}"#;
    proptest!(config(), |(bytes in prop::collection::vec(any::<u8>(), 0..300), cut in 0..base.len())| {
        apply_and_step(&mut runner.borrow_mut(), &String::from_utf8_lossy(&bytes));
        apply_and_step(&mut runner.borrow_mut(), &base[..cut]);
    });
}
