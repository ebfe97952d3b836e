//! From the TOML text back to lines and keys: serde's errors (byte offsets) and the value
//! checks' key paths (`fluid[1].radius`) become the line and dotted key of a
//! [`SceneError`].

use super::SceneError;

/// The [`SceneError`] of a serde error on `text`: its line, the deepest key at its offset
/// (or, for a missing field, the table it is missing from) and its message with a hint.
pub(super) fn serde_error(text: &str, origin: &str, e: &toml::de::Error) -> SceneError {
    let offset = e.span().map(|s| s.start).unwrap_or(0);
    SceneError {
        file: origin.into(),
        line: line_of_offset(text, offset),
        key: if e.message().contains("missing field") {
            key_of_table_at(text, offset, e.message())
        } else {
            key_at_offset(text, offset)
                .unwrap_or_else(|| key_of_table_at(text, offset, e.message()))
        },
        message: e.message().trim().to_string() + &hint_for(e.message()),
    }
}

/// Extra advice for common serde messages.
fn hint_for(message: &str) -> String {
    if message.contains("unknown field") {
        " (see docs/scene-format.md for every key)".into()
    } else if message.contains("missing field `version`") {
        " (add `version = 1` at the top of the file)".into()
    } else {
        String::new()
    }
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
    use toml::de::{DeTable, DeValue};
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
    let field = message
        .split_once("missing field `")
        .and_then(|(_, rest)| rest.split_once('`'))
        .map(|(f, _)| f);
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
    use toml::de::{DeTable, DeValue};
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
        let e = err("[material]\nviscosity = 1.0\n[[fluid]]\nshape = \"box\"\n");
        assert_eq!(e.key, "version", "{e}");
    }
}
