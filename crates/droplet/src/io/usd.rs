//! USD text layers (`.usda`): particle frames as `UsdGeomPoints`, surfaces as
//! `UsdGeomMesh`, and the stage that plays a run's frames as value clips.
//!
//! Written as text by hand: no Rust USD crate fits this toolchain (openusd 0.7 and 0.8
//! need rust 1.96; 0.6.0 builds but its binary writer made a layer that usd-core refused
//! and its text writer prints each f32 through f64, 17 digits). The text is short and
//! tests/python/readback.py reads every file back with usd-core (Pixar's USD on PyPI).
//!
//! # A run as one stage, linear in its length
//!
//! Each frame is its own layer, `frame.000012.usda`, written once and atomically, whose
//! values are time samples at time code 12 (the frame's number). The stage `frames.usda`
//! holds no values: its prim `/Fluid/Particles` (and `/Fluid/Surface` for meshes) carries
//! *template value clips*, `frame.######.usda` from time code 0 to the last frame, so that
//! USD opens the frame layer that holds each time. After each frame the run rewrites the
//! stage with the new end time: a few hundred bytes whatever the length of the run, so
//! writing a run is linear in its frames, and a run killed at any moment leaves whole
//! files and a stage that plays every frame it names. A manifest layer
//! (`frames.manifest.usda`, written once) lists the attributes the clips provide, so USD
//! need not open every clip to find them. USD's template syntax wants the number after a
//! dot, hence `frame.000012.usda` where the other formats write `frame_000012.ply`.
//!
//! A frame written on its own ([`Timing::Static`]) holds default values instead, which
//! any USD reader shows without a time.
//!
//! # Prims and attributes
//!
//! `/Fluid` (Xform, the default prim; Y up, metres) holds `Particles` (Points: `points`,
//! `velocities` in m/s, `widths` = the particle spacing in m, `extent`, primvars
//! `density` (kg/m^3) and `pressure` (Pa) with vertex interpolation, and custom
//! `droplet:time` (simulated s) and `droplet:step`) or `Surface` (Mesh: `points`,
//! vertex `normals`, triangles as `faceVertexCounts` and `faceVertexIndices`, `extent`,
//! no subdivision).

use super::write_atomically;
use crate::simulation::Frame;
use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

/// The prim that holds everything, the stages' default prim.
pub const ROOT_PRIM: &str = "Fluid";

/// When a layer's values hold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Timing {
    /// Default values: a file that is read on its own.
    Static,
    /// One time sample at this time code: a value clip of a sequence.
    Sample(f64),
}

/// What a layer describes: the particles or the surface, each one prim under `/Fluid`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrimKind {
    /// `/Fluid/Particles`, a `Points` prim.
    Particles,
    /// `/Fluid/Surface`, a `Mesh` prim.
    Surface,
}

impl PrimKind {
    /// The prim's name under `/Fluid`.
    pub fn name(self) -> &'static str {
        match self {
            PrimKind::Particles => "Particles",
            PrimKind::Surface => "Surface",
        }
    }

    fn type_name(self) -> &'static str {
        match self {
            PrimKind::Particles => "Points",
            PrimKind::Surface => "Mesh",
        }
    }

    /// The attributes that vary per frame, as declared (type and name, with metadata).
    fn varying(self) -> &'static [Declaration] {
        match self {
            PrimKind::Particles => &POINTS_ATTRIBUTES,
            PrimKind::Surface => &MESH_ATTRIBUTES,
        }
    }
}

/// One attribute: its declaration before the name (`float[]`, `custom double`), its
/// name, and its metadata (`interpolation = "vertex"`) or "".
struct Declaration(&'static str, &'static str, &'static str);

const VERTEX: &str = "interpolation = \"vertex\"";

const POINTS_ATTRIBUTES: [Declaration; 8] = [
    Declaration("float3[]", "extent", ""),
    Declaration("point3f[]", "points", ""),
    Declaration("vector3f[]", "velocities", ""),
    Declaration("float[]", "widths", VERTEX),
    Declaration("float[]", "primvars:density", VERTEX),
    Declaration("float[]", "primvars:pressure", VERTEX),
    Declaration("custom double", "droplet:time", ""),
    Declaration("custom int64", "droplet:step", ""),
];

const MESH_ATTRIBUTES: [Declaration; 5] = [
    Declaration("float3[]", "extent", ""),
    Declaration("point3f[]", "points", ""),
    Declaration("normal3f[]", "normals", VERTEX),
    Declaration("int[]", "faceVertexCounts", ""),
    Declaration("int[]", "faceVertexIndices", ""),
];

/// The constant attribute of a mesh, written where the prim is defined.
const MESH_UNIFORM: &str = "uniform token subdivisionScheme = \"none\"";

/// A triangle surface as the USD writer takes it.
#[derive(Clone, Copy, Debug)]
pub struct MeshData<'a> {
    /// Vertex positions (m).
    pub vertices: &'a [[f32; 3]],
    /// Unit vertex normals (one per vertex, or none).
    pub normals: &'a [[f32; 3]],
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub triangles: &'a [[u32; 3]],
}

/// Appends `v` as USD text reads it: the shortest decimal that gives back the same f32,
/// and `nan`, `inf`, `-inf`.
fn push_float(out: &mut String, v: f32) {
    if v.is_nan() {
        out.push_str("nan");
    } else if v.is_infinite() {
        out.push_str(if v > 0.0 { "inf" } else { "-inf" });
    } else {
        let _ = write!(out, "{v}");
    }
}

fn push_vec3s(out: &mut String, values: &[[f32; 3]]) {
    out.push('[');
    for (i, [x, y, z]) in values.iter().enumerate() {
        out.push_str(if i == 0 { "(" } else { ", (" });
        push_float(out, *x);
        out.push_str(", ");
        push_float(out, *y);
        out.push_str(", ");
        push_float(out, *z);
        out.push(')');
    }
    out.push(']');
}

fn push_floats(out: &mut String, values: impl Iterator<Item = f32>) {
    out.push('[');
    for (i, v) in values.enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        push_float(out, v);
    }
    out.push(']');
}

fn push_ints(out: &mut String, values: impl Iterator<Item = u64>) {
    out.push('[');
    for (i, v) in values.enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let _ = write!(out, "{v}");
    }
    out.push(']');
}

/// The bounding box of `points` as USD's `extent` (NaNs ignored; zero when empty).
fn extent(points: &[[f32; 3]]) -> [[f32; 3]; 2] {
    if points.is_empty() {
        return [[0.0; 3]; 2];
    }
    let mut bounds = [[f32::INFINITY; 3], [f32::NEG_INFINITY; 3]];
    for p in points {
        for k in 0..3 {
            bounds[0][k] = bounds[0][k].min(p[k]);
            bounds[1][k] = bounds[1][k].max(p[k]);
        }
    }
    bounds
}

/// Text in a USD string: quotes, backslashes and line breaks escaped.
fn quoted(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 2);
    out.push('"');
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if c.is_control() => {}
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// The layer's header: default prim, units, axis, `doc`, and `extra` lines.
fn push_header(out: &mut String, doc: &str, extra: &[String]) {
    out.push_str("#usda 1.0\n(\n    defaultPrim = \"Fluid\"\n");
    let _ = writeln!(out, "    doc = {}", quoted(doc));
    for line in extra {
        let _ = writeln!(out, "    {line}");
    }
    out.push_str("    metersPerUnit = 1\n    upAxis = \"Y\"\n)\n\n");
}

/// Writes one attribute's value (`value` appends it) as a default or a time sample.
fn push_attribute(
    out: &mut String,
    decl: &Declaration,
    timing: Timing,
    value: impl FnOnce(&mut String),
) {
    let Declaration(kind, name, metadata) = decl;
    let metadata = if metadata.is_empty() {
        String::new()
    } else {
        format!(" (\n            {metadata}\n        )")
    };
    match timing {
        Timing::Static => {
            let _ = write!(out, "        {kind} {name} = ");
            value(out);
            let _ = writeln!(out, "{metadata}");
        }
        Timing::Sample(t) => {
            if !metadata.is_empty() {
                let _ = writeln!(out, "        {kind} {name}{metadata}");
            }
            let _ = write!(
                out,
                "        {kind} {name}.timeSamples = {{\n            {t}: "
            );
            value(out);
            out.push_str(",\n        }\n");
        }
    }
}

/// The layer of one prim of `kind` with its attributes' values (`values` appends them
/// in the order of [`PrimKind::varying`]).
fn layer(
    kind: PrimKind,
    doc: &str,
    timing: Timing,
    mut values: impl FnMut(usize, &mut String),
) -> String {
    let mut out = String::new();
    let extra = match timing {
        Timing::Static => vec![],
        Timing::Sample(t) => vec![format!("endTimeCode = {t}"), format!("startTimeCode = {t}")],
    };
    push_header(&mut out, doc, &extra);
    let _ = write!(
        out,
        "def Xform \"{ROOT_PRIM}\"\n{{\n    def {} \"{}\"\n    {{\n",
        kind.type_name(),
        kind.name()
    );
    if kind == PrimKind::Surface {
        let _ = writeln!(out, "        {MESH_UNIFORM}");
    }
    for (i, decl) in kind.varying().iter().enumerate() {
        push_attribute(&mut out, decl, timing, |s| values(i, s));
    }
    out.push_str("    }\n}\n");
    out
}

/// The USD text of a particle frame; `particle_width` (m, the particle spacing) is every
/// point's width.
pub fn points_layer(frame: &Frame, particle_width: f32, timing: Timing) -> String {
    let n = frame.positions.len();
    let doc = format!("droplet frame: step {}, time {} s", frame.step, frame.time);
    layer(PrimKind::Particles, &doc, timing, |i, out| match i {
        0 => push_vec3s(out, &extent(&frame.positions)),
        1 => push_vec3s(out, &frame.positions),
        2 => push_vec3s(out, &frame.velocities),
        3 => push_floats(out, std::iter::repeat_n(particle_width, n)),
        4 => push_floats(out, frame.densities.iter().copied()),
        5 => push_floats(out, frame.pressures.iter().copied()),
        6 => {
            let _ = write!(out, "{}", frame.time);
        }
        _ => {
            let _ = write!(out, "{}", frame.step);
        }
    })
}

/// The USD text of a triangle surface.
pub fn mesh_layer(mesh: &MeshData, timing: Timing) -> String {
    let doc = format!(
        "droplet surface: {} vertices, {} triangles",
        mesh.vertices.len(),
        mesh.triangles.len()
    );
    layer(PrimKind::Surface, &doc, timing, |i, out| match i {
        0 => push_vec3s(out, &extent(mesh.vertices)),
        1 => push_vec3s(out, mesh.vertices),
        2 => push_vec3s(out, mesh.normals),
        3 => push_ints(out, std::iter::repeat_n(3, mesh.triangles.len())),
        _ => push_ints(out, mesh.triangles.iter().flatten().map(|&k| u64::from(k))),
    })
}

/// Writes a particle frame as a `.usda` layer (see [`points_layer`]).
pub fn write_points(
    out: &mut dyn Write,
    frame: &Frame,
    particle_width: f32,
    timing: Timing,
) -> std::io::Result<()> {
    out.write_all(points_layer(frame, particle_width, timing).as_bytes())
}

/// Writes a particle frame atomically to `path` (see [`points_layer`]).
pub fn save_points(
    path: &Path,
    frame: &Frame,
    particle_width: f32,
    timing: Timing,
) -> std::io::Result<()> {
    write_atomically(path, |w| write_points(w, frame, particle_width, timing))
}

/// Writes a triangle surface atomically to `path` (see [`mesh_layer`]).
pub fn save_mesh(path: &Path, mesh: &MeshData, timing: Timing) -> std::io::Result<()> {
    let text = mesh_layer(mesh, timing);
    write_atomically(path, |w| w.write_all(text.as_bytes()))
}

/// Which layers a prim's value clips are.
#[derive(Clone, Debug, PartialEq)]
pub enum Clips {
    /// Layers named by a template such as `frame.######.usda` (the `#`s stand for the
    /// zero-padded time code), one for every time code from `start` to `end`: what a run
    /// writes, the same few lines whatever its length.
    Template {
        /// The file name template, relative to the stage.
        pattern: String,
        /// The first time code.
        start: u64,
        /// The last time code.
        end: u64,
    },
    /// `(time code, layer file name)` pairs in increasing time: for frames that are not
    /// numbered one after the other (`droplet mesh` on a chosen list).
    List(Vec<(f64, String)>),
}

/// One prim of a stage, whose values come from clips.
#[derive(Clone, Debug, PartialEq)]
pub struct ClipSet {
    /// The prim.
    pub kind: PrimKind,
    /// Its clips.
    pub clips: Clips,
    /// The manifest's file name, relative to the stage ([`save_manifest`]).
    pub manifest: String,
}

/// A stage that plays frame layers as value clips (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    /// What the stage is, for its `doc`.
    pub doc: String,
    /// Time codes per second of playback (the frames per simulated second), written to
    /// six significant digits.
    pub time_codes_per_second: f64,
    /// The first and last time code.
    pub time_codes: (f64, f64),
    /// The prims.
    pub prims: Vec<ClipSet>,
}

/// `name` as a USD asset path `@./name@`, or an error for names USD cannot hold.
fn asset(name: &str) -> std::io::Result<String> {
    if name.contains('@') || name.chars().any(char::is_control) {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{name:?}: a USD asset path cannot hold '@' or control characters"),
        ));
    }
    Ok(format!("@./{name}@"))
}

/// The USD text of `stage`.
pub fn stage_layer(stage: &Stage) -> std::io::Result<String> {
    let (start, end) = stage.time_codes;
    // Six significant digits: a rate computed from an f32 time step (20 x 4e-4 s) is 125,
    // not 124.99999406.
    let tps = format!("{:.5e}", stage.time_codes_per_second)
        .parse::<f64>()
        .unwrap_or(stage.time_codes_per_second);
    let mut out = String::new();
    push_header(
        &mut out,
        &stage.doc,
        &[
            format!("endTimeCode = {end}"),
            format!("framesPerSecond = {tps}"),
            format!("startTimeCode = {start}"),
            format!("timeCodesPerSecond = {tps}"),
        ],
    );
    let _ = write!(out, "def Xform \"{ROOT_PRIM}\"\n{{\n");
    for (k, set) in stage.prims.iter().enumerate() {
        if k > 0 {
            out.push('\n');
        }
        let name = set.kind.name();
        let _ = write!(
            out,
            "    def {} \"{name}\" (\n        clips = {{\n            dictionary default = {{\n",
            set.kind.type_name()
        );
        let field = "                ";
        let _ = writeln!(
            out,
            "{field}asset manifestAssetPath = {}",
            asset(&set.manifest)?
        );
        let _ = writeln!(out, "{field}string primPath = \"/{ROOT_PRIM}/{name}\"");
        match &set.clips {
            Clips::Template {
                pattern,
                start,
                end,
            } => {
                asset(pattern)?;
                let _ = writeln!(out, "{field}string templateAssetPath = \"./{pattern}\"");
                let _ = writeln!(out, "{field}double templateEndTime = {end}");
                let _ = writeln!(out, "{field}double templateStartTime = {start}");
                let _ = writeln!(out, "{field}double templateStride = 1");
            }
            Clips::List(entries) => {
                let mut paths = Vec::with_capacity(entries.len());
                for (_, file) in entries {
                    paths.push(asset(file)?);
                }
                let pairs = |second: &dyn Fn(usize, f64) -> f64| {
                    let items: Vec<String> = entries
                        .iter()
                        .enumerate()
                        .map(|(i, (t, _))| format!("({t}, {})", second(i, *t)))
                        .collect();
                    items.join(", ")
                };
                let _ = writeln!(
                    out,
                    "{field}double2[] active = [{}]",
                    pairs(&|i, _| i as f64)
                );
                let _ = writeln!(out, "{field}asset[] assetPaths = [{}]", paths.join(", "));
                let _ = writeln!(out, "{field}double2[] times = [{}]", pairs(&|_, t| t));
            }
        }
        out.push_str("            }\n        }\n    )\n    {\n");
        if set.kind == PrimKind::Surface {
            let _ = writeln!(out, "        {MESH_UNIFORM}");
        }
        // The declarations the composed prim needs beyond its schema (metadata and custom
        // attributes); the values come from the clips.
        for Declaration(kind, attr, metadata) in set.kind.varying() {
            if !metadata.is_empty() {
                let _ = writeln!(
                    out,
                    "        {kind} {attr} (\n            {metadata}\n        )"
                );
            } else if kind.starts_with("custom") {
                let _ = writeln!(out, "        {kind} {attr}");
            }
        }
        out.push_str("    }\n");
    }
    out.push_str("}\n");
    Ok(out)
}

/// Writes `stage` atomically to `path`.
pub fn save_stage(path: &Path, stage: &Stage) -> std::io::Result<()> {
    let text = stage_layer(stage)?;
    write_atomically(path, |w| w.write_all(text.as_bytes()))
}

/// The USD text of the clip manifest of `kind`: the attributes its clips provide.
pub fn manifest_layer(kind: PrimKind) -> String {
    let mut out = format!(
        "#usda 1.0\n\nover \"{ROOT_PRIM}\"\n{{\n    over \"{}\"\n    {{\n",
        kind.name()
    );
    for Declaration(decl, name, _) in kind.varying() {
        let _ = writeln!(out, "        {decl} {name}");
    }
    out.push_str("    }\n}\n");
    out
}

/// Writes the clip manifest of `kind` atomically to `path`.
pub fn save_manifest(path: &Path, kind: PrimKind) -> std::io::Result<()> {
    let text = manifest_layer(kind);
    write_atomically(path, |w| w.write_all(text.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(n: usize) -> Frame {
        Frame {
            step: 120,
            time: 0.4,
            positions: (0..n).map(|i| [i as f32 * 0.1, 0.3, -1e-7]).collect(),
            velocities: (0..n).map(|i| [0.0, -(i as f32), 2.5]).collect(),
            densities: (0..n).map(|i| 1000.0 + i as f32 / 3.0).collect(),
            pressures: (0..n).map(|i| 12.5 * i as f32).collect(),
        }
    }

    /// The line of `text` that starts (after indentation) with `start`.
    fn line<'a>(text: &'a str, start: &str) -> &'a str {
        text.lines()
            .find(|l| l.trim_start().starts_with(start))
            .unwrap_or_else(|| panic!("no line starting {start:?} in\n{text}"))
    }

    /// The numbers of a `[...]` value on a line (after the `=` if there is one).
    fn numbers(line: &str) -> Vec<f32> {
        let value = line.find('=').map_or(0, |k| k + 1);
        let start = value + line[value..].find('[').unwrap();
        line[start..]
            .split(|c: char| "[](), ".contains(c))
            .filter(|w| !w.is_empty())
            .map(|w| w.parse().unwrap())
            .collect()
    }

    #[test]
    fn usd_points_layer_holds_every_attribute_once_per_particle() {
        let frame = frame(4);
        let text = points_layer(&frame, 0.02, Timing::Static);
        assert!(text.starts_with("#usda 1.0\n"));
        assert!(text.contains("defaultPrim = \"Fluid\""));
        assert!(text.contains("upAxis = \"Y\""));
        assert!(text.contains("def Xform \"Fluid\"\n{\n    def Points \"Particles\""));
        let points = numbers(line(&text, "point3f[] points ="));
        let expected: Vec<f32> = frame.positions.iter().flatten().copied().collect();
        assert_eq!(points, expected, "positions read back exactly");
        let v = numbers(line(&text, "vector3f[] velocities ="));
        assert_eq!(
            v,
            frame
                .velocities
                .iter()
                .flatten()
                .copied()
                .collect::<Vec<_>>()
        );
        assert_eq!(numbers(line(&text, "float[] widths =")), [0.02; 4]);
        assert_eq!(
            numbers(line(&text, "float[] primvars:density =")),
            frame.densities
        );
        assert_eq!(
            numbers(line(&text, "float[] primvars:pressure =")),
            frame.pressures
        );
        assert_eq!(
            numbers(line(&text, "float3[] extent =")),
            [0.0, 0.3, -1e-7, 0.3, 0.3, -1e-7]
        );
        assert_eq!(text.matches("interpolation = \"vertex\"").count(), 3);
        assert!(text.contains("custom double droplet:time = 0.4\n"));
        assert!(text.contains("custom int64 droplet:step = 120\n"));
        assert!(!text.contains("timeSamples"));
    }

    #[test]
    fn usd_clip_layer_holds_one_time_sample_per_attribute() {
        let text = points_layer(&frame(3), 0.02, Timing::Sample(12.0));
        assert_eq!(
            text.matches(".timeSamples = {\n            12: ").count(),
            8
        );
        assert!(text.contains("startTimeCode = 12\n") && text.contains("endTimeCode = 12\n"));
        let points = text
            .split("point3f[] points.timeSamples = {\n")
            .nth(1)
            .unwrap();
        let points = points.lines().next().unwrap();
        assert!(
            points
                .trim_start()
                .starts_with("12: [(0, 0.3, -0.0000001), "),
            "{points}"
        );
        assert_eq!(numbers(points).len(), 9);
        // The interpolation is declared beside the samples.
        assert!(text.contains(
            "float[] primvars:density (\n            interpolation = \"vertex\"\n        )\n"
        ));
    }

    #[test]
    fn usd_floats_are_spelled_as_usd_reads_them() {
        let mut s = String::new();
        for v in [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1.0e30,
            0.1,
            -0.0,
        ] {
            push_float(&mut s, v);
            s.push(' ');
        }
        assert_eq!(s, "nan inf -inf 1000000000000000000000000000000 0.1 -0 ");
        let mut frame = frame(2);
        frame.positions[1] = [f32::NAN; 3];
        let text = points_layer(&frame, 0.02, Timing::Static);
        assert!(
            line(&text, "float3[] extent =")
                .contains("[(0, 0.3, -0.0000001), (0, 0.3, -0.0000001)]")
        );
    }

    #[test]
    fn usd_mesh_layer_lists_triangles() {
        let vertices = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let normals = [[0.0, 0.0, 1.0]; 4];
        let triangles = [[0, 1, 2], [0, 3, 1]];
        let mesh = MeshData {
            vertices: &vertices,
            normals: &normals,
            triangles: &triangles,
        };
        let text = mesh_layer(&mesh, Timing::Sample(3.0));
        assert!(text.contains("def Mesh \"Surface\""));
        assert!(text.contains("uniform token subdivisionScheme = \"none\""));
        assert_eq!(numbers(line(&text, "3: [3")), [3.0, 3.0]);
        assert_eq!(
            numbers(line(&text, "3: [0, 1, 2")),
            [0.0, 1.0, 2.0, 0.0, 3.0, 1.0]
        );
        let empty = mesh_layer(
            &MeshData {
                vertices: &[],
                normals: &[],
                triangles: &[],
            },
            Timing::Static,
        );
        assert!(empty.contains("point3f[] points = []\n"));
        assert!(empty.contains("int[] faceVertexIndices = []\n"));
    }

    fn run_stage(end: u64) -> Stage {
        Stage {
            doc: "droplet run".into(),
            time_codes_per_second: 30.0,
            time_codes: (0.0, end as f64),
            prims: vec![ClipSet {
                kind: PrimKind::Particles,
                clips: Clips::Template {
                    pattern: "frame.######.usda".into(),
                    start: 0,
                    end,
                },
                manifest: "frames.manifest.usda".into(),
            }],
        }
    }

    #[test]
    fn usd_run_stage_is_the_same_size_however_long_the_run() {
        let short = stage_layer(&run_stage(9)).unwrap();
        let long = stage_layer(&run_stage(999_999)).unwrap();
        assert_eq!(
            long.len() - short.len(),
            2 * 5,
            "two numbers grew by five digits"
        );
        assert!(short.contains("string templateAssetPath = \"./frame.######.usda\"\n"));
        assert!(short.contains("double templateEndTime = 9\n"));
        assert!(short.contains("asset manifestAssetPath = @./frames.manifest.usda@\n"));
        assert!(short.contains("string primPath = \"/Fluid/Particles\"\n"));
        assert!(short.contains("timeCodesPerSecond = 30\n") && short.contains("endTimeCode = 9\n"));
        let mut stage = run_stage(9);
        stage.time_codes_per_second = 1.0 / (20.0 * f64::from(4e-4f32));
        assert!(
            stage_layer(&stage)
                .unwrap()
                .contains("timeCodesPerSecond = 125\n")
        );
        assert!(short.contains("float[] widths (\n"));
        assert!(short.contains("custom double droplet:time\n"));
    }

    #[test]
    fn usd_listed_clips_map_each_time_to_its_layer() {
        let mut stage = run_stage(0);
        stage.prims[0].kind = PrimKind::Surface;
        stage.prims[0].clips = Clips::List(vec![
            (3.0, "mesh.000003.usda".into()),
            (5.0, "mesh.000005.usda".into()),
        ]);
        let text = stage_layer(&stage).unwrap();
        assert!(text.contains("double2[] active = [(3, 0), (5, 1)]\n"));
        assert!(
            text.contains("asset[] assetPaths = [@./mesh.000003.usda@, @./mesh.000005.usda@]\n")
        );
        assert!(text.contains("double2[] times = [(3, 3), (5, 5)]\n"));
        assert!(text.contains("def Mesh \"Surface\""));
        stage.prims[0].clips = Clips::List(vec![(0.0, "a@b.usda".into())]);
        assert!(
            stage_layer(&stage).is_err(),
            "'@' cannot be in an asset path"
        );
    }

    #[test]
    fn usd_manifest_declares_what_the_clips_provide() {
        let text = manifest_layer(PrimKind::Particles);
        assert!(text.contains("over \"Fluid\"\n{\n    over \"Particles\""));
        assert_eq!(
            text.lines().filter(|l| l.starts_with("        ")).count(),
            8
        );
        assert!(!text.contains('='), "no values");
    }

    #[test]
    fn usd_saves_are_atomic() {
        let dir = tempfile::tempdir().unwrap();
        let frame_path = dir.path().join("frame.000000.usda");
        save_points(&frame_path, &frame(2), 0.02, Timing::Sample(0.0)).unwrap();
        save_stage(&dir.path().join("frames.usda"), &run_stage(0)).unwrap();
        save_manifest(
            &dir.path().join("frames.manifest.usda"),
            PrimKind::Particles,
        )
        .unwrap();
        let mut names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(
            names,
            ["frame.000000.usda", "frames.manifest.usda", "frames.usda"]
        );
    }
}
