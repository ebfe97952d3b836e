//! The binary frame format of the viewer stream, version 1 (`docs/stream-format.md`).
//!
//! One binary WebSocket message carries one frame: a fixed 96-byte little-endian header,
//! then the positions (`f32 x 3`, or `u16 x 3` quantised to the box's bounding box when
//! [`FLAG_POSITIONS_U16`] is set), then zero padding to a multiple of 4 bytes, then an
//! optional per-particle attribute (`f32`, or `u8` quantised to the attribute's range
//! when [`FLAG_ATTRIBUTE_U8`] is set).
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | `[u8; 4]` | magic `DRPL` |
//! | 4 | `u16` | version (1) |
//! | 6 | `u16` | header size in bytes (96); the body starts there |
//! | 8 | `u16` | flags |
//! | 10 | `u8` | attribute kind: 0 none, 1 speed (m/s), 2 density (kg/m^3), 3 surface flag (0 or 1) |
//! | 11 | `u8` | reserved (0) |
//! | 12 | `u32` | particle count `n` |
//! | 16 | `u64` | frame number (the simulation step) |
//! | 24 | `f64` | simulated time (s) |
//! | 32 | `f32 x 3` | box centre (m) |
//! | 44 | `f32` | box half edge length (m) |
//! | 48 | `f32 x 4` | box orientation quaternion `x, y, z, w` (box to world) |
//! | 64 | `f32 x 3` | lower corner of the position bounds (m) |
//! | 76 | `f32 x 3` | upper corner of the position bounds (m) |
//! | 88 | `f32` | attribute minimum |
//! | 92 | `f32` | attribute maximum |

use glam::Vec3A;

/// First four bytes of every frame.
pub const MAGIC: [u8; 4] = *b"DRPL";
/// The format version written by this build.
pub const VERSION: u16 = 1;
/// Size of the version-1 header in bytes.
pub const HEADER_BYTES: usize = 96;
/// Flag: positions are `u16 x 3`, quantised to the position bounds.
pub const FLAG_POSITIONS_U16: u16 = 1;
/// Flag: the attribute is `u8`, quantised to `[attribute min, attribute max]`.
pub const FLAG_ATTRIBUTE_U8: u16 = 2;

/// What the per-particle attribute holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum AttributeKind {
    /// No attribute.
    None = 0,
    /// Speed (m/s).
    Speed = 1,
    /// Density (kg/m^3).
    Density = 2,
    /// Surface flag: 1 for particles that got a surface force in the last step, else 0
    /// (added in version 1 without a version bump: it is only sent to a client that asked
    /// for `color: surface`, which only pages that know kind 3 can do).
    Surface = 3,
}

impl AttributeKind {
    /// The kind of a header byte, if known.
    pub fn from_u8(value: u8) -> Option<Self> {
        match value {
            0 => Some(Self::None),
            1 => Some(Self::Speed),
            2 => Some(Self::Density),
            3 => Some(Self::Surface),
            _ => None,
        }
    }
}

/// Per-frame values of the header.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameInfo {
    /// Simulation step of the frame.
    pub step: u64,
    /// Simulated time (s).
    pub time: f64,
    /// Box centre (m).
    pub box_center: [f32; 3],
    /// Half edge length of the box (m).
    pub box_half_size: f32,
    /// Box orientation quaternion `[x, y, z, w]`.
    pub box_orientation: [f32; 4],
}

impl FrameInfo {
    /// The world-space axis-aligned bounds of the (rotated) box: every particle lies in
    /// them, so they serve as the quantisation range of the positions.
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        // Scalar f64 arithmetic, so the bytes are the same on every platform.
        let [x, y, z, w] = self.box_orientation.map(f64::from);
        let len = (x * x + y * y + z * z + w * w).sqrt();
        let (x, y, z, w) = if len.is_finite() && len > 0.0 {
            (x / len, y / len, z / len, w / len)
        } else {
            (0.0, 0.0, 0.0, 1.0)
        };
        // Rows of the rotation matrix of (x, y, z, w).
        let r = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        let h = f64::from(self.box_half_size).abs();
        let mut lo = [0.0f32; 3];
        let mut hi = [0.0f32; 3];
        for k in 0..3 {
            // Extent along world axis k: h * sum_j |R_kj|.
            let extent = h * r[k].iter().map(|v| v.abs()).sum::<f64>();
            let c = f64::from(self.box_center[k]);
            lo[k] = (c - extent) as f32;
            hi[k] = (c + extent) as f32;
        }
        (lo, hi)
    }
}

/// How positions and the attribute are stored.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Encoding {
    /// Positions as `u16 x 3` relative to the bounds (6 bytes instead of 12).
    pub quantize_positions: bool,
    /// The attribute as `u8` relative to its range (1 byte instead of 4).
    pub attribute_u8: bool,
}

impl Encoding {
    /// Full precision: `f32` positions and attribute.
    pub const FULL: Self = Self {
        quantize_positions: false,
        attribute_u8: false,
    };
    /// Compact: `u16` positions and `u8` attribute.
    pub const COMPACT: Self = Self {
        quantize_positions: true,
        attribute_u8: true,
    };
}

/// Size in bytes of an encoded frame.
pub fn encoded_len(n: usize, encoding: Encoding, with_attribute: bool) -> usize {
    let positions = if encoding.quantize_positions { 6 } else { 12 } * n;
    let mut len = HEADER_BYTES + positions;
    if with_attribute {
        len = len.next_multiple_of(4);
        len += if encoding.attribute_u8 { 1 } else { 4 } * n;
    }
    len
}

/// Appends one encoded frame to `out` (which is cleared first). `positions` are
/// `Vec3A`s or `[f32; 3]`s (a backend's [`droplet::Frame`]). `attribute`, if given, must
/// have one value per position; a length mismatch writes no attribute.
pub fn encode_frame<P: Copy + Into<Vec3A>>(
    info: &FrameInfo,
    positions: &[P],
    attribute: Option<(AttributeKind, &[f32])>,
    encoding: Encoding,
    out: &mut Vec<u8>,
) {
    let n = positions.len();
    let attribute =
        attribute.filter(|(kind, values)| *kind != AttributeKind::None && values.len() == n);
    out.clear();
    out.reserve(encoded_len(n, encoding, attribute.is_some()));

    let mut flags = 0u16;
    if encoding.quantize_positions {
        flags |= FLAG_POSITIONS_U16;
    }
    if attribute.is_some() && encoding.attribute_u8 {
        flags |= FLAG_ATTRIBUTE_U8;
    }
    let (lo, hi) = info.bounds();
    let (attr_min, attr_max) = match attribute {
        Some((_, values)) => finite_range(values),
        None => (0.0, 0.0),
    };

    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(HEADER_BYTES as u16).to_le_bytes());
    out.extend_from_slice(&flags.to_le_bytes());
    out.push(attribute.map_or(AttributeKind::None, |(k, _)| k) as u8);
    out.push(0);
    out.extend_from_slice(&(n as u32).to_le_bytes());
    out.extend_from_slice(&info.step.to_le_bytes());
    out.extend_from_slice(&info.time.to_le_bytes());
    put_f32s(out, &info.box_center);
    put_f32s(out, &[info.box_half_size]);
    put_f32s(out, &info.box_orientation);
    put_f32s(out, &lo);
    put_f32s(out, &hi);
    put_f32s(out, &[attr_min, attr_max]);
    debug_assert_eq!(out.len(), HEADER_BYTES);

    // The body is written in place: one resize, then fixed-size chunks (no per-value
    // capacity checks).
    let body = out.len();
    let total = encoded_len(n, encoding, attribute.is_some());
    out.resize(total, 0);
    let (positions_out, rest) =
        out[body..].split_at_mut(n * if encoding.quantize_positions { 6 } else { 12 });
    if encoding.quantize_positions {
        let lo = Vec3A::from(lo);
        let extent = Vec3A::from(hi) - lo;
        let scale = Vec3A::select(extent.cmpgt(Vec3A::ZERO), 65535.0 / extent, Vec3A::ZERO);
        for (chunk, &p) in positions_out.chunks_exact_mut(6).zip(positions) {
            let p: Vec3A = p.into();
            // Round to nearest as `trunc(x + 0.5)` (x >= 0 after the clamp); NaN clamps to
            // NaN and `as u16` turns it into 0.
            let q = ((p - lo) * scale + 0.5).clamp(Vec3A::ZERO, Vec3A::splat(65535.0));
            chunk[0..2].copy_from_slice(&(q.x as u16).to_le_bytes());
            chunk[2..4].copy_from_slice(&(q.y as u16).to_le_bytes());
            chunk[4..6].copy_from_slice(&(q.z as u16).to_le_bytes());
        }
    } else {
        for (chunk, &p) in positions_out.chunks_exact_mut(12).zip(positions) {
            let p: Vec3A = p.into();
            chunk[0..4].copy_from_slice(&p.x.to_le_bytes());
            chunk[4..8].copy_from_slice(&p.y.to_le_bytes());
            chunk[8..12].copy_from_slice(&p.z.to_le_bytes());
        }
    }

    if let Some((_, values)) = attribute {
        // Zero padding to a multiple of 4, then the values.
        let start = rest.len() - n * if encoding.attribute_u8 { 1 } else { 4 };
        let values_out = &mut rest[start..];
        if encoding.attribute_u8 {
            let span = attr_max - attr_min;
            let scale = if span > 0.0 { 255.0 / span } else { 0.0 };
            for (byte, &v) in values_out.iter_mut().zip(values) {
                *byte = ((v - attr_min) * scale + 0.5).clamp(0.0, 255.0) as u8;
            }
        } else {
            for (chunk, &v) in values_out.chunks_exact_mut(4).zip(values) {
                chunk.copy_from_slice(&v.to_le_bytes());
            }
        }
    }
}

fn put_f32s(out: &mut Vec<u8>, values: &[f32]) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// Smallest and largest finite value (0, 0 if there is none).
fn finite_range(values: &[f32]) -> (f32, f32) {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if lo <= hi { (lo, hi) } else { (0.0, 0.0) }
}

/// A decoded frame (for tests, tools and the benchmark).
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedFrame {
    /// Header values.
    pub info: FrameInfo,
    /// Header flags.
    pub flags: u16,
    /// Lower corner of the position bounds.
    pub bounds_min: [f32; 3],
    /// Upper corner of the position bounds.
    pub bounds_max: [f32; 3],
    /// Positions (dequantised if they were quantised).
    pub positions: Vec<[f32; 3]>,
    /// Attribute kind and values (dequantised if they were quantised).
    pub attribute: Option<(AttributeKind, Vec<f32>)>,
    /// Attribute range from the header.
    pub attribute_range: (f32, f32),
}

/// Why a frame could not be decoded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DecodeError(pub String);

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "invalid droplet frame: {}", self.0)
    }
}

impl std::error::Error for DecodeError {}

/// Little-endian reader over a byte slice; every read is bounds checked.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let end = self.at + N;
        let slice = self
            .bytes
            .get(self.at..end)
            .ok_or_else(|| DecodeError(format!("truncated at byte {}", self.at)))?;
        self.at = end;
        Ok(slice.try_into().expect("length checked"))
    }
    fn u16(&mut self) -> Result<u16, DecodeError> {
        self.take().map(u16::from_le_bytes)
    }
    fn u32(&mut self) -> Result<u32, DecodeError> {
        self.take().map(u32::from_le_bytes)
    }
    fn u64(&mut self) -> Result<u64, DecodeError> {
        self.take().map(u64::from_le_bytes)
    }
    fn f64(&mut self) -> Result<f64, DecodeError> {
        self.take().map(f64::from_le_bytes)
    }
    fn f32(&mut self) -> Result<f32, DecodeError> {
        self.take().map(f32::from_le_bytes)
    }
    fn f32s<const N: usize>(&mut self) -> Result<[f32; N], DecodeError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f32()?;
        }
        Ok(out)
    }
}

/// Decodes one frame written by [`encode_frame`] (or any version-1 writer).
pub fn decode_frame(bytes: &[u8]) -> Result<DecodedFrame, DecodeError> {
    let mut r = Reader { bytes, at: 0 };
    if r.take::<4>()? != MAGIC {
        return Err(DecodeError("bad magic (expected DRPL)".into()));
    }
    let version = r.u16()?;
    if version != VERSION {
        return Err(DecodeError(format!(
            "version {version} is not supported (this reader knows {VERSION})"
        )));
    }
    let header = r.u16()? as usize;
    if header < HEADER_BYTES {
        return Err(DecodeError(format!(
            "header size {header} < {HEADER_BYTES}"
        )));
    }
    let flags = r.u16()?;
    let [kind, _reserved] = r.take::<2>()?;
    let kind = AttributeKind::from_u8(kind)
        .ok_or_else(|| DecodeError(format!("unknown attribute kind {kind}")))?;
    let n = r.u32()? as usize;
    let step = r.u64()?;
    let time = r.f64()?;
    let box_center = r.f32s::<3>()?;
    let [box_half_size] = r.f32s::<1>()?;
    let box_orientation = r.f32s::<4>()?;
    let bounds_min = r.f32s::<3>()?;
    let bounds_max = r.f32s::<3>()?;
    let [attr_min, attr_max] = r.f32s::<2>()?;
    let quantized = flags & FLAG_POSITIONS_U16 != 0;
    let attr_u8 = flags & FLAG_ATTRIBUTE_U8 != 0;
    let expected = header - HEADER_BYTES
        + encoded_len(
            n,
            Encoding {
                quantize_positions: quantized,
                attribute_u8: attr_u8,
            },
            kind != AttributeKind::None,
        );
    if bytes.len() < expected {
        return Err(DecodeError(format!(
            "{} bytes, expected {expected} for {n} particles",
            bytes.len()
        )));
    }
    r.at = header;
    let mut positions = Vec::with_capacity(n);
    if quantized {
        let step_size: [f32; 3] =
            std::array::from_fn(|k| (bounds_max[k] - bounds_min[k]) / 65535.0);
        for _ in 0..n {
            let q = [r.u16()?, r.u16()?, r.u16()?];
            positions.push(std::array::from_fn(|k| {
                bounds_min[k] + q[k] as f32 * step_size[k]
            }));
        }
    } else {
        for _ in 0..n {
            positions.push(r.f32s::<3>()?);
        }
    }
    let attribute = if kind == AttributeKind::None {
        None
    } else {
        r.at = r.at.next_multiple_of(4);
        let mut values = Vec::with_capacity(n);
        if attr_u8 {
            let span = attr_max - attr_min;
            for _ in 0..n {
                let [q] = r.take::<1>()?;
                values.push(attr_min + q as f32 / 255.0 * span);
            }
        } else {
            for _ in 0..n {
                values.push(r.f32()?);
            }
        }
        Some((kind, values))
    };
    Ok(DecodedFrame {
        info: FrameInfo {
            step,
            time,
            box_center,
            box_half_size,
            box_orientation,
        },
        flags,
        bounds_min,
        bounds_max,
        positions,
        attribute,
        attribute_range: (attr_min, attr_max),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    /// The fixed frame of the golden files (also hard-coded in
    /// `viewer/test/stream.test.ts`).
    fn golden_input() -> (FrameInfo, Vec<Vec3A>, Vec<f32>) {
        let info = FrameInfo {
            step: 1234,
            time: 0.5,
            box_center: [0.0, 0.25, 0.0],
            box_half_size: 0.5,
            // 90 degrees about z: the bounds stay the box's own.
            box_orientation: [
                0.0,
                0.0,
                std::f32::consts::FRAC_1_SQRT_2,
                std::f32::consts::FRAC_1_SQRT_2,
            ],
        };
        let positions = vec![
            Vec3A::new(0.0, 0.25, 0.0),
            Vec3A::new(-0.5, -0.25, 0.5),
            Vec3A::new(0.25, 0.5, -0.125),
        ];
        let speeds = vec![0.0, 1.5, 3.0];
        (info, positions, speeds)
    }

    fn golden_path(name: &str) -> std::path::PathBuf {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../viewer/test/golden")
            .join(name)
    }

    /// Compares with the committed golden file; `DROPLET_BLESS_GOLDEN=1` rewrites it.
    fn check_golden(name: &str, bytes: &[u8]) {
        let path = golden_path(name);
        if std::env::var_os("DROPLET_BLESS_GOLDEN").is_some() {
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, bytes).unwrap();
        }
        let golden = std::fs::read(&path).unwrap_or_else(|e| {
            panic!(
                "cannot read {}: {e}; regenerate with DROPLET_BLESS_GOLDEN=1 cargo test -p droplet-view",
                path.display()
            )
        });
        assert_eq!(
            bytes,
            &golden[..],
            "the writer no longer reproduces {} byte for byte",
            path.display()
        );
    }

    #[test]
    fn the_writer_reproduces_the_full_precision_golden_file() {
        let (info, x, speed) = golden_input();
        let mut out = Vec::new();
        encode_frame(
            &info,
            &x,
            Some((AttributeKind::Speed, &speed)),
            Encoding::FULL,
            &mut out,
        );
        assert_eq!(out.len(), 96 + 36 + 12);
        assert_eq!(&out[..4], b"DRPL");
        check_golden("frame_v1.bin", &out);
    }

    #[test]
    fn the_writer_reproduces_the_compact_golden_file() {
        let (info, x, speed) = golden_input();
        let mut out = Vec::new();
        encode_frame(
            &info,
            &x,
            Some((AttributeKind::Speed, &speed)),
            Encoding::COMPACT,
            &mut out,
        );
        // 18 bytes of positions, padded to 20, then 3 bytes of attribute.
        assert_eq!(out.len(), 96 + 20 + 3);
        check_golden("frame_v1_compact.bin", &out);
    }

    #[test]
    fn the_writer_reproduces_the_surface_flag_golden_file() {
        let (info, x, _) = golden_input();
        let flags = vec![1.0, 0.0, 1.0];
        let mut out = Vec::new();
        encode_frame(
            &info,
            &x,
            Some((AttributeKind::Surface, &flags)),
            Encoding::COMPACT,
            &mut out,
        );
        check_golden("frame_v1_surface.bin", &out);
        let d = decode_frame(&out).unwrap();
        assert_eq!(d.attribute, Some((AttributeKind::Surface, flags)));
    }

    #[test]
    fn full_precision_round_trips_exactly() {
        let (info, x, speed) = golden_input();
        let mut out = Vec::new();
        encode_frame(
            &info,
            &x,
            Some((AttributeKind::Speed, &speed)),
            Encoding::FULL,
            &mut out,
        );
        let d = decode_frame(&out).unwrap();
        assert_eq!(d.info, info);
        assert_eq!(
            d.positions,
            x.iter().map(|p| p.to_array()).collect::<Vec<_>>()
        );
        assert_eq!(d.attribute, Some((AttributeKind::Speed, speed)));
        assert_eq!(d.attribute_range, (0.0, 3.0));
    }

    #[test]
    fn compact_round_trips_within_the_quantisation_step() {
        let (info, x, speed) = golden_input();
        let mut out = Vec::new();
        encode_frame(
            &info,
            &x,
            Some((AttributeKind::Speed, &speed)),
            Encoding::COMPACT,
            &mut out,
        );
        let d = decode_frame(&out).unwrap();
        for (a, b) in d.positions.iter().zip(&x) {
            assert!(
                (Vec3A::from(*a) - *b).abs().max_element() < 1.0 / 65535.0,
                "{a:?} vs {b}"
            );
        }
        let (_, values) = d.attribute.unwrap();
        for (a, b) in values.iter().zip(&speed) {
            assert!((a - b).abs() <= 3.0 / 255.0, "{a} vs {b}");
        }
    }

    #[test]
    fn a_rotated_box_widens_the_bounds() {
        let info = FrameInfo {
            step: 0,
            time: 0.0,
            box_center: [1.0, 0.0, 0.0],
            box_half_size: 1.0,
            box_orientation: Quat::from_rotation_z(std::f32::consts::FRAC_PI_4).to_array(),
        };
        let (lo, hi) = info.bounds();
        let s = std::f32::consts::SQRT_2;
        assert!((hi[0] - (1.0 + s)).abs() < 1e-5 && (lo[1] + s).abs() < 1e-5);
        assert!((hi[2] - 1.0).abs() < 1e-5);
    }

    #[test]
    fn no_attribute_and_empty_frames_are_valid() {
        let info = golden_input().0;
        let mut out = Vec::new();
        encode_frame::<Vec3A>(&info, &[], None, Encoding::COMPACT, &mut out);
        assert_eq!(out.len(), HEADER_BYTES);
        let d = decode_frame(&out).unwrap();
        assert!(d.positions.is_empty() && d.attribute.is_none());
    }

    #[test]
    fn non_finite_input_does_not_panic() {
        let mut info = golden_input().0;
        info.box_orientation = [0.0; 4];
        let x = [Vec3A::splat(f32::NAN), Vec3A::splat(f32::INFINITY)];
        let mut out = Vec::new();
        encode_frame(
            &info,
            &x,
            Some((AttributeKind::Density, &[f32::NAN, 1.0])),
            Encoding::COMPACT,
            &mut out,
        );
        assert!(decode_frame(&out).is_ok());
    }

    #[test]
    fn bad_bytes_are_rejected_not_panicked_on() {
        let (info, x, speed) = golden_input();
        let mut out = Vec::new();
        encode_frame(
            &info,
            &x,
            Some((AttributeKind::Speed, &speed)),
            Encoding::FULL,
            &mut out,
        );
        for cut in 0..out.len() {
            assert!(decode_frame(&out[..cut]).is_err(), "cut at {cut}");
        }
        let mut bad = out.clone();
        bad[0] = b'X';
        assert!(decode_frame(&bad).unwrap_err().0.contains("magic"));
        let mut bad = out.clone();
        bad[4] = 9;
        assert!(decode_frame(&bad).unwrap_err().0.contains("version"));
    }
}
