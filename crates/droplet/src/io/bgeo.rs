//! Houdini's classic binary geometry (`.bgeo`, version 5), gzip-compressed (`.bgeo.gz`):
//! the layout that partio writes and Houdini, partio, splashsurf and most particle tools
//! read.
//!
//! Every number is big-endian. The file is
//!
//! ```text
//! "Bgeo" 'V' i32 version (5)
//! i32 points, primitives (0), point groups (0), primitive groups (0),
//!     point attributes (4), vertex attributes (0), primitive attributes (0), detail attributes (0)
//! per point attribute: u16 name length, name, u16 components, i32 type, components x i32 default
//! per point: f32 x y z w (w = 1), then each attribute's components
//! 0x00 0xff (no extra sections)
//! ```
//!
//! Attribute types are 0 float, 1 int, 5 vector (a float triple that Houdini transforms
//! with the geometry). The point attributes are `v` (vector, m/s: Houdini's name for
//! velocity), `density` (float, kg/m^3), `pressure` (float, Pa) and `id` (int, the particle
//! id, equal to the point number since frames are in id order). Points and no primitives:
//! Houdini shows them as a point cloud, and a Particle Fluid Surface or POP node takes
//! them as they are.

use super::write_atomically;
use crate::simulation::Frame;
use flate2::Compression;
use flate2::write::GzEncoder;
use std::io::Write;
use std::path::Path;

/// The classic format's magic bytes.
pub const MAGIC: &[u8; 4] = b"Bgeo";
/// The version the header carries (the only classic version partio reads).
pub const VERSION: i32 = 5;

/// Houdini's attribute type codes in the classic format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(i32)]
pub enum AttributeType {
    /// 32-bit floats.
    Float = 0,
    /// 32-bit signed integers.
    Int = 1,
    /// A float triple transformed with the geometry (velocities, normals).
    Vector = 5,
}

/// The point attributes after the position, in file order: name, type, components.
pub const POINT_ATTRIBUTES: [(&str, AttributeType, u16); 4] = [
    ("v", AttributeType::Vector, 3),
    ("density", AttributeType::Float, 1),
    ("pressure", AttributeType::Float, 1),
    ("id", AttributeType::Int, 1),
];

/// Bytes of one point record: position and w, then every attribute (4 bytes a component).
const RECORD_BYTES: usize = 4 * (4 + 3 + 1 + 1 + 1);

/// Writes `frame` as uncompressed classic BGEO (what [`write_frame`] gzips).
pub fn write_uncompressed(out: &mut dyn Write, frame: &Frame) -> std::io::Result<()> {
    let n = frame.positions.len();
    let points = i32::try_from(n).map_err(|_| {
        std::io::Error::other(format!("{n} points is more than BGEO's i32 count holds"))
    })?;
    let mut head = Vec::with_capacity(128);
    head.extend_from_slice(MAGIC);
    head.push(b'V');
    let counts = [
        VERSION,
        points,
        0,
        0,
        0,
        POINT_ATTRIBUTES.len() as i32,
        0,
        0,
        0,
    ];
    for c in counts {
        head.extend_from_slice(&c.to_be_bytes());
    }
    for (name, kind, components) in POINT_ATTRIBUTES {
        head.extend_from_slice(&(name.len() as u16).to_be_bytes());
        head.extend_from_slice(name.as_bytes());
        head.extend_from_slice(&components.to_be_bytes());
        head.extend_from_slice(&(kind as i32).to_be_bytes());
        for _ in 0..components {
            head.extend_from_slice(&0i32.to_be_bytes());
        }
    }
    out.write_all(&head)?;
    let mut body = Vec::with_capacity(n * RECORD_BYTES + 2);
    for i in 0..n {
        let [x, y, z] = frame.positions[i];
        let [vx, vy, vz] = frame.velocities[i];
        for value in [
            x,
            y,
            z,
            1.0,
            vx,
            vy,
            vz,
            frame.densities[i],
            frame.pressures[i],
        ] {
            body.extend_from_slice(&value.to_be_bytes());
        }
        body.extend_from_slice(&(i as i32).to_be_bytes());
    }
    // End of the sections: no extra data.
    body.extend_from_slice(&[0x00, 0xff]);
    out.write_all(&body)
}

/// Writes `frame` as gzip-compressed classic BGEO (`.bgeo.gz`).
pub fn write_frame(out: &mut dyn Write, frame: &Frame) -> std::io::Result<()> {
    let mut gz = GzEncoder::new(out, Compression::default());
    write_uncompressed(&mut gz, frame)?;
    gz.finish()?;
    Ok(())
}

/// Writes `frame` atomically to `path` (a `.bgeo.gz` file).
pub fn save_frame(path: &Path, frame: &Frame) -> std::io::Result<()> {
    write_atomically(path, |w| write_frame(w, frame))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    fn frame(n: usize) -> Frame {
        let f = |i: usize, k: usize| (i * 10 + k) as f32 * 0.25 - 3.0;
        Frame {
            step: 7,
            time: 0.125,
            positions: (0..n).map(|i| [f(i, 0), f(i, 1), f(i, 2)]).collect(),
            velocities: (0..n).map(|i| [f(i, 3), f(i, 4), f(i, 5)]).collect(),
            densities: (0..n).map(|i| 1000.0 + i as f32).collect(),
            pressures: (0..n).map(|i| -50.5 * i as f32).collect(),
        }
    }

    /// A little reader of what the writer wrote: big-endian words from a cursor.
    struct Cursor<'a>(&'a [u8]);
    impl Cursor<'_> {
        fn take(&mut self, n: usize) -> &[u8] {
            let (head, rest) = self.0.split_at(n);
            self.0 = rest;
            head
        }
        fn i32(&mut self) -> i32 {
            i32::from_be_bytes(self.take(4).try_into().unwrap())
        }
        fn f32(&mut self) -> f32 {
            f32::from_be_bytes(self.take(4).try_into().unwrap())
        }
        fn u16(&mut self) -> u16 {
            u16::from_be_bytes(self.take(2).try_into().unwrap())
        }
    }

    fn gunzip(bytes: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        flate2::read::GzDecoder::new(bytes)
            .read_to_end(&mut out)
            .unwrap();
        out
    }

    #[test]
    fn bgeo_header_attributes_and_points_are_laid_out_as_partio_reads_them() {
        let frame = frame(5);
        let mut gz = Vec::new();
        write_frame(&mut gz, &frame).unwrap();
        assert_eq!(&gz[..2], &[0x1f, 0x8b], "gzip magic");
        let bytes = gunzip(&gz);
        let mut c = Cursor(&bytes);
        assert_eq!(c.take(4), b"Bgeo");
        assert_eq!(c.take(1), b"V");
        let counts: Vec<i32> = (0..9).map(|_| c.i32()).collect();
        assert_eq!(counts, [5, 5, 0, 0, 0, 4, 0, 0, 0]);
        let mut names = Vec::new();
        for _ in 0..4 {
            let len = c.u16() as usize;
            let name = String::from_utf8(c.take(len).to_vec()).unwrap();
            let size = c.u16();
            let kind = c.i32();
            for _ in 0..size {
                assert_eq!(c.i32(), 0, "default of {name}");
            }
            names.push((name, kind, size));
        }
        let expected: Vec<(String, i32, u16)> = POINT_ATTRIBUTES
            .iter()
            .map(|(n, k, s)| (n.to_string(), *k as i32, *s))
            .collect();
        assert_eq!(names, expected);
        assert_eq!(
            [names[0].1, names[1].1, names[3].1],
            [5, 0, 1],
            "v is a vector, density a float, id an int"
        );
        assert_eq!(c.0.len(), 5 * RECORD_BYTES + 2);
        for i in 0..5 {
            let p = [c.f32(), c.f32(), c.f32()];
            assert_eq!(p, frame.positions[i]);
            assert_eq!(c.f32(), 1.0, "w");
            assert_eq!([c.f32(), c.f32(), c.f32()], frame.velocities[i]);
            assert_eq!(c.f32(), frame.densities[i]);
            assert_eq!(c.f32(), frame.pressures[i]);
            assert_eq!(c.i32(), i as i32);
        }
        assert_eq!(c.0, &[0x00, 0xff]);
    }

    #[test]
    fn bgeo_of_an_empty_frame_is_a_header_and_the_end_bytes() {
        let mut gz = Vec::new();
        write_frame(&mut gz, &frame(0)).unwrap();
        let bytes = gunzip(&gz);
        assert_eq!(&bytes[9..13], &0i32.to_be_bytes(), "no points");
        assert_eq!(&bytes[bytes.len() - 2..], &[0x00, 0xff]);
    }

    #[test]
    fn bgeo_save_is_atomic_and_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frame_000003.bgeo.gz");
        std::fs::write(&path, b"an older, torn file").unwrap();
        save_frame(&path, &frame(3)).unwrap();
        let bytes = gunzip(&std::fs::read(&path).unwrap());
        assert_eq!(&bytes[..4], b"Bgeo");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names, ["frame_000003.bgeo.gz"]);
    }
}
