//! From the TOML text back to lines and keys: serde's errors (byte offsets) and the value
//! checks' key paths (`fluid[1].radius`) become the line and dotted key of a
//! [`SceneError`].

use super::{
    FluidBlock, FluidBox, FluidSphere, ObstacleBlock, ObstacleBox, ObstacleCylinder, ObstacleMesh,
    ObstacleSphere, SceneError,
};
use serde::Deserialize;
use serde::de::IntoDeserializer;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// The [`SceneError`] of a serde error on `text`: its line, the deepest key at its offset
/// (or, for a missing field, the table it is missing from) and its message with a hint.
pub(super) fn serde_error(text: &str, origin: &str, e: &toml::de::Error) -> SceneError {
    let in_block = error_in_tagged_block(text, e);
    let e = in_block.as_ref().map_or(e, |b| &b.error);
    let offset = e.span().map(|s| s.start).unwrap_or(0);
    let missing = missing_field(e.message());
    let key = match (&in_block, missing) {
        // The block is known (and key_of_table_at cannot place an inline one).
        (Some(b), Some(field)) => format!("{}.{field}", b.block),
        (_, Some(_)) => key_of_table_at(text, offset, e.message()),
        (_, None) => key_at_offset(text, offset)
            .unwrap_or_else(|| key_of_table_at(text, offset, e.message())),
    };
    let shape = in_block.as_ref().map(|b| b.shape.as_str());
    SceneError {
        file: origin.into(),
        line: line_of_offset(text, offset),
        key,
        message: e.message().trim().to_string() + &hint_for(e.message(), shape),
    }
}

/// The field a serde "missing field `x`" message names.
fn missing_field(message: &str) -> Option<&str> {
    message
        .split_once("missing field `")
        .and_then(|(_, rest)| rest.split_once('`'))
        .map(|(field, _)| field)
}

/// Extra advice for common serde messages; `shape` is the tag of the `[[fluid]]` or
/// `[[obstacle]]` block the error is in, if it is in one.
fn hint_for(message: &str, shape: Option<&str>) -> String {
    match shape {
        Some(shape) if message.contains("unknown field") => {
            format!(" (for shape = \"{shape}\"; see docs/scene-format.md for every key)")
        }
        Some(shape) if message.contains("missing field") => {
            format!(" (shape = \"{shape}\" needs it; see docs/scene-format.md)")
        }
        _ if message.contains("unknown field") => {
            " (see docs/scene-format.md for every key)".into()
        }
        _ if message.contains("missing field `version`") => {
            " (add `version = 1` at the top of the file)".into()
        }
        _ => String::new(),
    }
}

/// A block of the scene file that serde reads as an internally tagged enum (tag `shape`),
/// whose variants hold a struct of the shape's keys.
trait TaggedBlock {
    /// The array of tables the blocks are in (`fluid` for `[[fluid]]`).
    const ARRAY: &'static str;

    /// Reads `keys` (a block less its `shape`) as the keys of the variant that `shape`
    /// names; `None` if it names none.
    fn read_keys(
        shape: &str,
        keys: toml::de::Deserializer<'_>,
    ) -> Option<Result<(), toml::de::Error>>;
}

impl TaggedBlock for FluidBlock {
    const ARRAY: &'static str = "fluid";

    fn read_keys(
        shape: &str,
        keys: toml::de::Deserializer<'_>,
    ) -> Option<Result<(), toml::de::Error>> {
        Some(match shape {
            "box" => FluidBox::deserialize(keys).map(drop),
            "sphere" => FluidSphere::deserialize(keys).map(drop),
            _ => return None,
        })
    }
}

impl TaggedBlock for ObstacleBlock {
    const ARRAY: &'static str = "obstacle";

    fn read_keys(
        shape: &str,
        keys: toml::de::Deserializer<'_>,
    ) -> Option<Result<(), toml::de::Error>> {
        Some(match shape {
            "box" => ObstacleBox::deserialize(keys).map(drop),
            "sphere" => ObstacleSphere::deserialize(keys).map(drop),
            "cylinder" => ObstacleCylinder::deserialize(keys).map(drop),
            "mesh" => ObstacleMesh::deserialize(keys).map(drop),
            _ => return None,
        })
    }
}

/// serde reads an internally tagged enum through a buffer that drops the spans of its
/// keys, so an error in the keys of a `[[fluid]]` or `[[obstacle]]` block points at the
/// whole block (or, in an inline array, at the array). If `e` is such an error, this reads
/// the blocks' keys again, on their own from the spanned document, and returns the first
/// error they give (at the key, or for a missing key at the block, as for any table) with
/// the block's `shape`.
fn error_in_tagged_block(text: &str, e: &toml::de::Error) -> Option<BlockError> {
    let at = e.span()?.start;
    let root = DeTable::parse(text).ok()?;
    keys_error_at::<FluidBlock>(root.get_ref(), at)
        .or_else(|| keys_error_at::<ObstacleBlock>(root.get_ref(), at))
}

/// An error in the keys of a block tagged by `shape`.
struct BlockError {
    /// The error, at the key (or at the block, for a missing key).
    error: toml::de::Error,
    /// The block's key, such as `fluid[1]`.
    block: String,
    /// The block's `shape`.
    shape: String,
}

/// The first error of the keys of the `B` blocks if the array of them, or one of them,
/// starts at byte `at`. Blocks are read in order, as serde does, up to the first that
/// fails in any way.
fn keys_error_at<B: TaggedBlock>(root: &DeTable<'_>, at: usize) -> Option<BlockError> {
    let array = root.get(B::ARRAY)?;
    let DeValue::Array(blocks) = array.get_ref() else {
        return None;
    };
    if array.span().start != at && blocks.iter().all(|b| b.span().start != at) {
        return None;
    }
    for (i, block) in blocks.iter().enumerate() {
        let DeValue::Table(keys) = block.get_ref() else {
            return None;
        };
        let mut keys = keys.clone();
        let shape = keys.remove("shape")?;
        let DeValue::String(shape) = shape.get_ref() else {
            return None;
        };
        let keys = Spanned::new(block.span(), keys).into_deserializer();
        if let Err(error) = B::read_keys(shape, keys)? {
            return Some(BlockError {
                error,
                block: format!("{}[{i}]", B::ARRAY),
                shape: shape.to_string(),
            });
        }
    }
    None
}

/// 1-based line of a byte offset.
fn line_of_offset(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

/// Line of a dotted key path such as `material.stiffness` or `fluid[1].radius`; falls
/// back to the deepest existing parent, then to line 1.
pub(super) fn line_of_key(text: &str, path: &str) -> usize {
    let Ok(root) = DeTable::parse(text) else {
        return 1;
    };
    let mut best = 1;
    let mut table: Option<&DeTable> = Some(root.get_ref());
    for part in path.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, rest)) => (n, rest.trim_end_matches(']').parse::<usize>().ok()),
            None => (part, None),
        };
        let Some(t) = table else { break };
        let Some((k, v)) = t.iter().find(|(k, _)| k.get_ref().as_ref() == name) else {
            break;
        };
        best = line_of_offset(text, k.span().start);
        let mut value = v;
        if let (Some(idx), DeValue::Array(items)) = (index, v.get_ref()) {
            match items.get(idx) {
                Some(item) => {
                    value = item;
                    best = line_of_offset(text, item.span().start);
                }
                None => break,
            }
        }
        table = match value.get_ref() {
            DeValue::Table(t) => Some(t),
            _ => None,
        };
    }
    best
}

/// The keys [`super::SceneFile`] requires (no serde default).
const TOP_LEVEL_REQUIRED: [&str; 2] = ["version", "fluid"];

/// The key of the table whose header is the last one at or before byte `offset`
/// (`fluid[1]`, `material`, or the top level), with the field a "missing field `x`"
/// message names appended: serde reports a missing field at its table, which
/// [`key_at_offset`] cannot place when the table is one of an array of tables.
fn key_of_table_at(text: &str, offset: usize, message: &str) -> String {
    let before = &text[..offset.min(text.len())];
    let line_end = text[before.len()..]
        .find('\n')
        .map_or(text.len(), |n| before.len() + n);
    let mut table = String::new();
    let mut counts = std::collections::HashMap::<String, usize>::new();
    for line in text[..line_end].lines() {
        let line = line.trim();
        if let Some(name) = line.strip_prefix("[[").and_then(|l| l.split("]]").next()) {
            let name = name.trim().to_string();
            let n = counts.entry(name.clone()).or_insert(0);
            table = format!("{name}[{n}]");
            *n += 1;
        } else if let Some(name) = line.strip_prefix('[').and_then(|l| l.split(']').next()) {
            table = name.trim().to_string();
        }
    }
    let field = missing_field(message);
    // The top level's required keys: serde reports them missing at offset 0, which may be
    // the first table's header.
    if let Some(f) = field.filter(|f| TOP_LEVEL_REQUIRED.contains(f)) {
        return f.to_string();
    }
    match (table.is_empty(), field) {
        (true, Some(f)) => f.to_string(),
        (true, None) => "(document)".into(),
        (false, Some(f)) => format!("{table}.{f}"),
        (false, None) => table,
    }
}

/// The dotted key whose value contains byte `offset` (the deepest one).
fn key_at_offset(text: &str, offset: usize) -> Option<String> {
    fn walk(t: &DeTable, prefix: &str, offset: usize) -> Option<String> {
        for (k, v) in t.iter() {
            let name = if prefix.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{prefix}.{}", k.get_ref())
            };
            let in_key = k.span().contains(&offset);
            let in_value = v.span().contains(&offset);
            match v.get_ref() {
                DeValue::Table(inner) => {
                    if let Some(found) = walk(inner, &name, offset) {
                        return Some(found);
                    }
                }
                DeValue::Array(items) => {
                    for (i, item) in items.iter().enumerate() {
                        if let DeValue::Table(inner) = item.get_ref()
                            && let Some(found) = walk(inner, &format!("{name}[{i}]"), offset)
                        {
                            return Some(found);
                        }
                    }
                }
                _ => {}
            }
            if in_key || in_value {
                return Some(name);
            }
        }
        None
    }
    let root = DeTable::parse(text).ok()?;
    walk(root.get_ref(), "", offset)
}

#[cfg(test)]
mod tests {
    use super::super::tests::{MINIMAL, err};

    /// A scene with `block` (TOML, starting with its header) after a fluid block.
    fn with_block(block: &str) -> String {
        format!("{MINIMAL}{block}")
    }

    #[test]
    fn a_misspelt_key_is_rejected_with_file_line_and_key() {
        let e = err(
            "version = 1\n[material]\nstifness = 3.0\n[[fluid]]\nshape = \"box\"\nmin = [0,0,0]\nmax = [0.1,0.1,0.1]\n",
        );
        assert_eq!(e.file, "test.toml");
        assert_eq!(e.line, 3);
        assert!(e.message.contains("unknown field `stifness`"), "{e}");
        assert!(e.message.contains("stiffness"), "lists valid keys: {e}");
    }

    #[test]
    fn a_wrong_type_names_the_key() {
        let e = err(
            "version = 1\n[material]\nviscosity = \"thick\"\n[[fluid]]\nshape = \"box\"\nmin = [0,0,0]\nmax = [0.1,0.1,0.1]\n",
        );
        assert_eq!(e.line, 3);
        assert_eq!(e.key, "material.viscosity");
    }

    #[test]
    fn a_missing_field_in_an_array_of_tables_names_the_block() {
        let e = err(&format!("{MINIMAL}[[obstacle]]\nradius = 0.1\n"));
        assert_eq!(e.key, "obstacle[0].shape", "{e}");
        assert_eq!(e.line, 6, "{e}");
        let e = err("version = 1\n[[fluid]]\nmin = [0,0,0]\nmax = [0.1,0.1,0.1]\n");
        assert_eq!(e.key, "fluid[0].shape", "{e}");
        // A missing top-level key is named as such, not inside the last table.
        let e = err("version = 1\n[material]\nviscosity = 1.0\n");
        assert_eq!(e.key, "fluid", "{e}");
        let e = err(
            "[material]\nviscosity = 1.0\n[[fluid]]\nshape = \"box\"\nmin = [0, 0, 0]\nmax = [1, 1, 1]\n",
        );
        assert_eq!(e.key, "version", "{e}");
    }

    #[test]
    fn a_missing_key_of_a_shape_names_the_block_and_the_key() {
        let e = err(&with_block(
            "[[obstacle]]\nshape = \"cylinder\"\ncenter = [0, 0, 0]\nradius = 0.1\n",
        ));
        assert_eq!((e.key.as_str(), e.line), ("obstacle[0].height", 6), "{e}");
        assert!(e.message.starts_with("missing field `height`"), "{e}");
        assert!(e.message.contains("shape = \"cylinder\" needs it"), "{e}");
        let e = err("version = 1\n[[fluid]]\nshape = \"box\"\nmax = [0.1, 0.1, 0.1]\n");
        assert_eq!((e.key.as_str(), e.line), ("fluid[0].min", 2), "{e}");
        // In an inline table too (no header to find it by).
        let e = err("version = 1\nfluid = [{ shape = \"sphere\", radius = 0.1 }]\n");
        assert_eq!((e.key.as_str(), e.line), ("fluid[0].center", 2), "{e}");
    }

    #[test]
    fn a_key_that_the_shape_does_not_take_is_refused_at_its_line() {
        let e = err(&with_block(
            "[[obstacle]]\nshape = \"box\"\nmin = [0, 0, 0]\nmax = [0.1, 0.1, 0.1]\nradius = 0.1\n",
        ));
        assert_eq!((e.key.as_str(), e.line), ("obstacle[0].radius", 10), "{e}");
        assert!(
            e.message
                .contains("unknown field `radius`, expected `min` or `max`"),
            "{e}"
        );
        assert!(e.message.contains("for shape = \"box\""), "{e}");
    }

    #[test]
    fn a_wrong_type_in_a_tagged_block_names_the_key() {
        // Every shape of both blocks (the variants' key sets are read again by name).
        let cases = [
            (
                "[[fluid]]\nshape = \"box\"\nmin = [0, 0, 0]\nmax = [0.1, 0.1, 0.1]\nvelocity = 1\n",
                "fluid[1].velocity",
                10,
            ),
            (
                "[[fluid]]\nshape = \"sphere\"\ncenter = [0, 0, 0]\nradius = \"r\"\n",
                "fluid[1].radius",
                9,
            ),
            (
                "[[obstacle]]\nshape = \"box\"\nmin = [0, 0, 0]\nmax = \"up\"\n",
                "obstacle[0].max",
                9,
            ),
            (
                "[[obstacle]]\nshape = \"sphere\"\ncenter = [0, 0]\nradius = 0.1\n",
                "obstacle[0].center",
                8,
            ),
            (
                "[[obstacle]]\nshape = \"cylinder\"\ncenter = [0, 0, 0]\nradius = 0.1\nheight = 0.1\naxis = true\n",
                "obstacle[0].axis",
                11,
            ),
            (
                "[[obstacle]]\nshape = \"mesh\"\npath = 3\n",
                "obstacle[0].path",
                8,
            ),
        ];
        for (block, key, line) in cases {
            let e = err(&with_block(block));
            assert_eq!((e.key.as_str(), e.line), (key, line), "{e}");
            assert!(e.message.starts_with("invalid"), "{e}");
        }
        // In the second block of an inline array.
        let e = err(
            "version = 1\nfluid = [\n  { shape = \"sphere\", center = [0, 0, 0], radius = 0.1 },\n  { shape = \"sphere\", center = [0, 0, 0], radius = \"x\" },\n]\n",
        );
        assert_eq!((e.key.as_str(), e.line), ("fluid[1].radius", 4), "{e}");
    }
}
