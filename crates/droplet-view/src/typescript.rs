//! The page's TypeScript types of the protocol, `viewer/src/generated/protocol.ts`, rendered
//! from the Rust types of [`crate::protocol`] by ts-rs. The test below fails while the
//! checked-in file differs from what the types give; to rewrite it, run
//!
//! ```text
//! DROPLET_UPDATE_TS=1 cargo test -p droplet-view --lib typescript
//! ```

use crate::protocol::{
    AckMessage, BoxState, ColorBy, Control, ErrorMessage, EventKind, EventMessage, GeometryMessage,
    GravityModeName, GravityState, ParamsState, PressureSolver, SceneListEntry, ScenesMessage,
    SolidShape, SolverState, StateMessage, SurfaceTensionMethod, WallModel,
};
use std::path::{Path, PathBuf};
use ts_rs::{Config, TS};

/// The generated file, in the repository.
const GENERATED: &str = "viewer/src/generated/protocol.ts";

/// Set to rewrite the generated file instead of comparing it.
const UPDATE_VAR: &str = "DROPLET_UPDATE_TS";

const HEADER: &str = "\
// Generated from the Rust types of the viewer protocol (crates/droplet-view/src/protocol.rs
// and the droplet enums it uses) by ts-rs: do not edit. After changing the Rust types, run
//   DROPLET_UPDATE_TS=1 cargo test -p droplet-view --lib typescript
// (`cargo test -p droplet-view` fails while this file is not what the types give).
";

/// A declaration and the names of the declared types it refers to.
struct Decl {
    name: String,
    text: String,
    dependencies: Vec<String>,
}

fn decl<T: TS + 'static>(cfg: &Config) -> Decl {
    Decl {
        name: T::ident(cfg),
        text: format!("{}export {}\n", T::docs().unwrap_or_default(), T::decl(cfg)),
        dependencies: T::dependencies(cfg)
            .into_iter()
            .map(|d| d.ts_name)
            .collect(),
    }
}

/// The text of `viewer/src/generated/protocol.ts`.
fn render() -> String {
    // u64 counters (step, generation) are numbers on the page, as JSON.parse gives them.
    let cfg = Config::new().with_large_int("number");
    // What the server sends (`ServerMessage`), the controls, and what they refer to.
    let server = [
        decl::<StateMessage>(&cfg),
        decl::<GeometryMessage>(&cfg),
        decl::<ScenesMessage>(&cfg),
        decl::<AckMessage<'static>>(&cfg),
        decl::<ErrorMessage>(&cfg),
        decl::<EventMessage>(&cfg),
    ];
    let others = [
        decl::<Control>(&cfg),
        decl::<GravityState>(&cfg),
        decl::<BoxState>(&cfg),
        decl::<ParamsState>(&cfg),
        decl::<SolverState>(&cfg),
        decl::<SceneListEntry>(&cfg),
        decl::<SolidShape>(&cfg),
        decl::<GravityModeName>(&cfg),
        decl::<ColorBy>(&cfg),
        decl::<SurfaceTensionMethod>(&cfg),
        decl::<PressureSolver>(&cfg),
        decl::<WallModel>(&cfg),
        decl::<EventKind>(&cfg),
    ];
    let decls: Vec<&Decl> = server.iter().chain(&others).collect();
    // The file imports nothing: every type a declaration names is declared in it.
    for d in &decls {
        for dep in &d.dependencies {
            assert!(
                decls.iter().any(|k| k.name == *dep),
                "{} refers to {dep}: add {dep} to the declarations in typescript.rs",
                d.name
            );
        }
    }

    let mut out = String::from(HEADER);
    let names: Vec<&str> = server.iter().map(|d| d.name.as_str()).collect();
    out.push_str(&format!(
        "\n/**\n * A message from the server (a JSON text frame).\n */\n\
         export type ServerMessage = {};\n",
        names.join(" | ")
    ));
    for d in &decls {
        out.push('\n');
        out.push_str(&d.text);
    }
    out.push('\n');
    out.push_str(&gravity_modes(&cfg));
    // ts-rs ends some lines with a space.
    out.lines().map(|l| format!("{}\n", l.trim_end())).collect()
}

/// `GRAVITY_MODES`: the gravity mode names as a value, in the Rust enum's order (the
/// page's G key steps through them).
fn gravity_modes(cfg: &Config) -> String {
    let union = GravityModeName::inline(cfg);
    let names: Vec<&str> = union.split(" | ").collect();
    for name in &names {
        let unquoted = name
            .strip_prefix('"')
            .and_then(|n| n.strip_suffix('"'))
            .unwrap_or_else(|| panic!("{name} in {union} is not a string literal"));
        let parsed: Result<GravityModeName, _> = serde_json::from_str(name);
        assert!(parsed.is_ok(), "{unquoted} is not a gravity mode name");
    }
    format!(
        "/**\n * The gravity modes, in the order of the Rust enum.\n */\n\
         export const GRAVITY_MODES = Object.freeze([{}] as const) satisfies readonly {}[];\n",
        names.join(", "),
        GravityModeName::ident(cfg)
    )
}

fn generated_path() -> PathBuf {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .unwrap();
    repo.join(GENERATED)
}

#[test]
fn generated_typescript_is_up_to_date() {
    let path = generated_path();
    let want = render();
    if std::env::var_os(UPDATE_VAR).is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &want).unwrap();
        eprintln!("wrote {}", path.display());
        return;
    }
    let have = std::fs::read_to_string(&path).unwrap_or_default();
    if have != want {
        let (line, (h, w)) = have
            .lines()
            .chain(std::iter::repeat("(end of file)"))
            .zip(want.lines())
            .enumerate()
            .find(|(_, (h, w))| h != w)
            .unwrap_or((want.lines().count(), ("(more lines)", "(end of file)")));
        panic!(
            "{} is not what the Rust types of the protocol give. Regenerate it with\n  \
             {UPDATE_VAR}=1 cargo test -p droplet-view --lib typescript\n\
             first difference, line {}:\n  file:  {h}\n  types: {w}",
            path.display(),
            line + 1,
        );
    }
}
