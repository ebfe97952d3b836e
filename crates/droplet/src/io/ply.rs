//! Binary little-endian PLY particle frames.
//!
//! One `vertex` element with float properties `x y z vx vy vz density pressure`, in
//! particle-id order. Written by hand (a header and one byte dump): the format is a few
//! lines, and a generic PLY library spends most of its time on per-property dispatch.

use super::write_atomically;
use crate::simulation::Frame;
use std::io::Write;
use std::path::Path;

/// Property names, in file order.
pub const PROPERTIES: [&str; 8] = ["x", "y", "z", "vx", "vy", "vz", "density", "pressure"];

/// Writes `frame` to `out` as binary little-endian PLY.
pub fn write_frame(out: &mut dyn Write, frame: &Frame) -> std::io::Result<()> {
    let n = frame.positions.len();
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment droplet step {} time {}\nelement vertex {n}\n",
        frame.step, frame.time
    );
    for p in PROPERTIES {
        header.push_str(&format!("property float {p}\n"));
    }
    header.push_str("end_header\n");
    out.write_all(header.as_bytes())?;
    let mut record = Vec::with_capacity(n * 32);
    for i in 0..n {
        let values = [
            frame.positions[i][0],
            frame.positions[i][1],
            frame.positions[i][2],
            frame.velocities[i][0],
            frame.velocities[i][1],
            frame.velocities[i][2],
            frame.densities[i],
            frame.pressures[i],
        ];
        for v in values {
            record.extend_from_slice(&v.to_le_bytes());
        }
    }
    out.write_all(&record)
}

/// Writes `frame` atomically to `path`.
pub fn save_frame(path: &Path, frame: &Frame) -> std::io::Result<()> {
    write_atomically(path, |w| write_frame(w, frame))
}

/// Reads the positions of a binary little-endian PLY written by [`write_frame`] or any
/// file whose vertex element has float properties `x y z` (other float properties are
/// skipped). See [`parse_positions`].
pub fn read_positions(path: &Path) -> std::io::Result<Vec<[f32; 3]>> {
    super::read_and_parse(path, parse_positions)
}

/// The positions in the bytes of a binary little-endian PLY, or what is wrong with it.
/// Never panics, whatever the bytes (fuzzed in `tests/fuzz_readers.rs`).
pub fn parse_positions(bytes: &[u8]) -> Result<Vec<[f32; 3]>, super::FormatError> {
    let bad = super::FormatError::from;
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .ok_or_else(|| bad("no end_header"))?;
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| bad("header is not text"))?;
    if !header.contains("format binary_little_endian 1.0") {
        return Err(bad("only binary_little_endian PLY is read"));
    }
    let mut count = None;
    let mut props = Vec::new();
    let mut in_vertex = false;
    for line in header.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["element", "vertex", n] => {
                count = n.parse::<usize>().ok();
                in_vertex = true;
            }
            ["element", ..] => in_vertex = false,
            ["property", "float", name] if in_vertex => props.push(name.to_string()),
            ["property", ..] if in_vertex => {
                return Err(bad("only float vertex properties are read"));
            }
            _ => {}
        }
    }
    let n = count.ok_or_else(|| bad("no vertex element"))?;
    let index = |name: &str| {
        props
            .iter()
            .position(|p| p == name)
            .ok_or_else(|| bad("missing x, y or z"))
    };
    let (ix, iy, iz) = (index("x")?, index("y")?, index("z")?);
    let body = &bytes[end + 11..];
    let stride = 4 * props.len();
    // `n` comes from the file: a huge count must not overflow the length check.
    if n.checked_mul(stride).is_none_or(|len| body.len() < len) {
        return Err(bad("file is shorter than its header says"));
    }
    let f = |rec: &[u8], k: usize| f32::from_le_bytes(rec[4 * k..4 * k + 4].try_into().unwrap());
    Ok(body
        .chunks_exact(stride)
        .take(n)
        .map(|rec| [f(rec, ix), f(rec, iy), f(rec, iz)])
        .collect())
}
