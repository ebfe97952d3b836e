//! The frame readers behind `droplet mesh` fuzzed: `io::ply::parse_positions` and
//! `io::vtk::parse_positions` on random bytes and on valid frames with bytes flipped,
//! inserted or cut and header counts replaced. Neither may panic; a valid frame reads
//! back exactly; whatever a damaged file yields holds no more points than its bytes can.
//! `DROPLET_FUZZ_CASES` sets the cases per property (default 2,000).

use droplet::Frame;
use droplet::io::{ply, vtk};
use proptest::prelude::*;

fn frame(n: usize) -> Frame {
    let f = |i: usize, k: usize| ((i * 7 + k * 3) % 11) as f32 * 0.01 - 0.05;
    Frame {
        step: 3,
        time: 0.25,
        positions: (0..n).map(|i| [f(i, 0), f(i, 1), f(i, 2)]).collect(),
        velocities: (0..n).map(|i| [f(i, 2), 0.0, f(i, 1)]).collect(),
        densities: (0..n).map(|i| 1000.0 + i as f32).collect(),
        pressures: (0..n).map(|i| i as f32).collect(),
    }
}

fn ply_bytes(frame: &Frame) -> Vec<u8> {
    let mut out = Vec::new();
    ply::write_frame(&mut out, frame).unwrap();
    out
}

fn vtp_bytes(frame: &Frame) -> Vec<u8> {
    let mut out = Vec::new();
    vtk::frame_to_vtk(frame).write_xml(&mut out).unwrap();
    out
}

/// A damage done to a file.
#[derive(Clone, Debug)]
enum Damage {
    /// Set the byte at (index modulo length) to a value.
    Set(usize, u8),
    /// Insert a byte.
    Insert(usize, u8),
    /// Remove a byte.
    Remove(usize),
    /// Cut the file at (index modulo length).
    Truncate(usize),
    /// Replace the first decimal number in the file at or after (index modulo length) by
    /// another (huge, zero, negative or a little off).
    Number(usize, &'static str),
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        3 => (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Damage::Set(i, b)),
        1 => (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Damage::Insert(i, b)),
        1 => any::<usize>().prop_map(Damage::Remove),
        1 => any::<usize>().prop_map(Damage::Truncate),
        2 => (
            any::<usize>(),
            prop::sample::select(vec![
                "0",
                "1",
                "-1",
                "99",
                "4294967296",
                "18446744073709551615",
                "99999999999999999999999",
                "4611686018427387904",
            ])
        )
            .prop_map(|(i, n)| Damage::Number(i, n)),
    ]
}

fn apply(bytes: &mut Vec<u8>, d: &Damage) {
    if bytes.is_empty() {
        return;
    }
    let len = bytes.len();
    match *d {
        Damage::Set(i, b) => bytes[i % len] = b,
        Damage::Insert(i, b) => bytes.insert(i % (len + 1), b),
        Damage::Remove(i) => {
            bytes.remove(i % len);
        }
        Damage::Truncate(i) => bytes.truncate(i % len),
        Damage::Number(i, n) => {
            let start = i % len;
            if let Some(a) = (start..len).find(|&k| bytes[k].is_ascii_digit()) {
                let b = (a..len)
                    .find(|&k| !bytes[k].is_ascii_digit())
                    .unwrap_or(len);
                bytes.splice(a..b, n.bytes());
            }
        }
    }
}

fn config() -> ProptestConfig {
    let cases = std::env::var("DROPLET_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2000);
    ProptestConfig {
        cases,
        fork: false,
        timeout: 0,
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::Direct(
                "tests/fuzz_readers.proptest-regressions",
            ),
        )),
        ..ProptestConfig::default()
    }
}

/// What a damaged file yields is bounded by its size: 12 bytes per point at least in PLY,
/// more in the base64 of VTK.
fn check_bounded(points: &[[f32; 3]], bytes: &[u8]) {
    assert!(
        points.len() * 12 <= bytes.len(),
        "{} points from {} bytes",
        points.len(),
        bytes.len()
    );
}

/// Prints the outcome counts; both outcomes must occur, or the damage misses the parser.
fn report(what: &str, read: u32, refused: u32) {
    eprintln!(
        "{what}: {} damaged frames: {read} read (bounded), {refused} refused",
        read + refused
    );
    assert!(
        read > 0 && refused > 0,
        "{what}: read {read}, refused {refused}"
    );
}

#[test]
fn valid_frames_read_back_exactly() {
    for n in [0, 1, 5, 100] {
        let f = frame(n);
        assert_eq!(ply::parse_positions(&ply_bytes(&f)).unwrap(), f.positions);
        assert_eq!(vtk::parse_positions(&vtp_bytes(&f)).unwrap(), f.positions);
    }
}

/// A frame reader: positions, or what is wrong.
type Parser = fn(&[u8]) -> Result<Vec<[f32; 3]>, droplet::io::FormatError>;

/// Damages `valid` in 1 to 3 ways per case and parses it: no panic, a bounded result or
/// an error message, and both outcomes seen.
fn fuzz_damaged(what: &str, valid: &[u8], parse: Parser) {
    let (read, refused) = (std::cell::Cell::new(0u32), std::cell::Cell::new(0u32));
    proptest!(config(), |(damages in prop::collection::vec(damage(), 1..4))| {
        let mut bytes = valid.to_vec();
        for d in &damages {
            apply(&mut bytes, d);
        }
        match parse(&bytes) {
            Ok(points) => {
                check_bounded(&points, &bytes);
                read.set(read.get() + 1);
            }
            Err(message) => {
                assert!(!message.0.is_empty());
                refused.set(refused.get() + 1);
            }
        }
    });
    report(what, read.get(), refused.get());
}

#[test]
fn damaged_ply_frames_never_panic() {
    fuzz_damaged("ply", &ply_bytes(&frame(40)), ply::parse_positions);
}

#[test]
fn damaged_vtk_frames_never_panic() {
    fuzz_damaged("vtk", &vtp_bytes(&frame(40)), vtk::parse_positions);
}

#[test]
fn random_bytes_never_panic_either_reader() {
    proptest!(config(), |(bytes in prop::collection::vec(any::<u8>(), 0..400), header in any::<bool>())| {
        // Half the inputs start like a PLY or VTK file, so the parsers get past the magic.
        let mut ply_input = if header {
            b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec()
        } else {
            Vec::new()
        };
        ply_input.extend(&bytes);
        let _ = ply::parse_positions(&ply_input);
        let mut vtk_input = if header {
            b"<?xml version=\"1.0\"?><VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\"><PolyData><Piece NumberOfPoints=\"3\"><Points><DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"binary\">".to_vec()
        } else {
            Vec::new()
        };
        vtk_input.extend(&bytes);
        let _ = vtk::parse_positions(&vtk_input);
    });
}
