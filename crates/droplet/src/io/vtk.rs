//! VTK XML PolyData (`.vtp`) particle frames for ParaView, and the `.pvd` collection
//! that makes a time series of them. Uses `vtkio`; one vertex cell per particle, point
//! data arrays `velocity` (3 components), `density`, `pressure`.

use super::write_atomically;
use crate::simulation::Frame;
use std::path::Path;
use vtkio::model::{
    Attribute, Attributes, ByteOrder, DataArray, DataSet, ElementType, IOBuffer, PolyDataPiece,
    Version, VertexNumbers, Vtk,
};

/// The VTK model of a frame.
pub fn frame_to_vtk(frame: &Frame) -> Vtk {
    let n = frame.positions.len();
    let points: Vec<f32> = frame.positions.iter().flatten().copied().collect();
    let velocity: Vec<f32> = frame.velocities.iter().flatten().copied().collect();
    let piece = PolyDataPiece {
        points: IOBuffer::F32(points),
        verts: Some(VertexNumbers::XML {
            connectivity: (0..n as u64).collect(),
            offsets: (1..=n as u64).collect(),
        }),
        lines: None,
        polys: None,
        strips: None,
        data: Attributes {
            point: vec![
                Attribute::DataArray(DataArray {
                    name: "velocity".into(),
                    elem: ElementType::Vectors,
                    data: IOBuffer::F32(velocity),
                }),
                Attribute::DataArray(
                    DataArray::scalars("density", 1).with_data(frame.densities.clone()),
                ),
                Attribute::DataArray(
                    DataArray::scalars("pressure", 1).with_data(frame.pressures.clone()),
                ),
            ],
            cell: vec![],
        },
    };
    Vtk {
        version: Version::new_xml(1, 0),
        title: format!("droplet step {}", frame.step),
        byte_order: ByteOrder::LittleEndian,
        file_path: None,
        data: DataSet::inline(piece),
    }
}

/// Writes `frame` atomically to `path` (a `.vtp` file).
pub fn save_frame(path: &Path, frame: &Frame) -> std::io::Result<()> {
    let vtk = frame_to_vtk(frame);
    write_atomically(path, |w| vtk.write_xml(w).map_err(std::io::Error::other))
}

/// Writes a ParaView `.pvd` collection listing `(time, file name)` pairs (file names
/// relative to the `.pvd`'s directory), atomically.
pub fn save_collection(path: &Path, entries: &[(f64, String)]) -> std::io::Result<()> {
    let mut xml = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
    );
    for (time, file) in entries {
        xml.push_str(&format!(
            "    <DataSet timestep=\"{time}\" group=\"\" part=\"0\" file=\"{file}\"/>\n"
        ));
    }
    xml.push_str("  </Collection>\n</VTKFile>\n");
    write_atomically(path, |w| w.write_all(xml.as_bytes()))
}

/// Reads the point positions of a VTK XML PolyData file (`.vtp`, as [`save_frame`] writes
/// it, or any PolyData with inline float or double points). See [`parse_positions`].
pub fn read_positions(path: &Path) -> std::io::Result<Vec<[f32; 3]>> {
    super::read_and_parse(path, parse_positions)
}

/// The point positions in the bytes of a `.vtp` file, or what is wrong with it. Never
/// panics, whatever the bytes (fuzzed in `tests/fuzz_readers.rs`): a panic inside the
/// XML parser is caught and reported as an error.
pub fn parse_positions(bytes: &[u8]) -> Result<Vec<[f32; 3]>, super::FormatError> {
    let parsed = std::panic::catch_unwind(|| {
        Vtk::parse_xml(std::io::BufReader::new(bytes)).map_err(|e| e.to_string())
    })
    .map_err(|_| "malformed VTK file (the reader gave up)".to_string())??;
    // (String errors of the parser become FormatError through `?`.)
    let pieces = match parsed.data {
        DataSet::PolyData { pieces, .. } => pieces,
        _ => return Err("not a PolyData file".into()),
    };
    let mut out = Vec::new();
    for piece in pieces {
        let vtkio::model::Piece::Inline(piece) = piece else {
            return Err("only inline pieces are read".into());
        };
        let points: Vec<f32> = match piece.points {
            IOBuffer::F32(v) => v,
            IOBuffer::F64(v) => v.into_iter().map(|x| x as f32).collect(),
            _ => return Err("points must be float or double".into()),
        };
        if !points.len().is_multiple_of(3) {
            return Err(
                format!("{} point coordinates is not a multiple of 3", points.len()).into(),
            );
        }
        out.extend(points.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
    }
    Ok(out)
}
