//! Mesh writers: binary little-endian PLY, Wavefront OBJ, VTK XML PolyData (`.vtp`) and
//! USD text (`.usda`, a `UsdGeomMesh`; `droplet::io::usd`). [`save`] writes any of them
//! atomically (temporary file, then rename); [`save_usd_sample`] writes a USD value clip.

use crate::{Mesh, MeshError};
use std::io::Write;
use std::path::Path;
use vtkio::model::{
    Attribute, Attributes, ByteOrder, DataArray, DataSet, ElementType, IOBuffer, PolyDataPiece,
    Version, VertexNumbers, Vtk,
};

/// A mesh file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MeshFormat {
    /// Binary little-endian PLY: vertex `x y z nx ny nz` (float), face
    /// `vertex_indices` (uchar count, uint indices). Blender, MeshLab, ParaView.
    Ply,
    /// Wavefront OBJ (text): `v`, `vn`, `f a//a b//b c//c`. Any 3D tool.
    Obj,
    /// VTK XML PolyData (`.vtp`), point data `normals`. ParaView, with a `.pvd` series.
    Vtk,
    /// USD text (`.usda`): `/Fluid/Surface`, a Mesh with vertex normals. usdview, Blender,
    /// Houdini Solaris, with a stage of value clips for a series.
    Usd,
}

impl MeshFormat {
    /// File extension without the dot: `ply`, `obj`, `vtp`.
    pub fn extension(self) -> &'static str {
        match self {
            MeshFormat::Ply => "ply",
            MeshFormat::Obj => "obj",
            MeshFormat::Vtk => "vtp",
            MeshFormat::Usd => "usda",
        }
    }
}

/// Writes `mesh` as binary little-endian PLY with normals.
pub fn write_ply(out: &mut dyn Write, mesh: &Mesh) -> std::io::Result<()> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment droplet-mesh surface\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         element face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.triangles.len()
    );
    out.write_all(header.as_bytes())?;
    let mut buf = Vec::with_capacity(mesh.vertices.len() * 24);
    for (i, v) in mesh.vertices.iter().enumerate() {
        let n = mesh.normals.get(i).copied().unwrap_or([0.0; 3]);
        for x in v.iter().chain(n.iter()) {
            buf.extend_from_slice(&x.to_le_bytes());
        }
    }
    out.write_all(&buf)?;
    buf.clear();
    buf.reserve(mesh.triangles.len() * 13);
    for t in &mesh.triangles {
        buf.push(3u8);
        for i in t {
            buf.extend_from_slice(&i.to_le_bytes());
        }
    }
    out.write_all(&buf)
}

/// Writes `mesh` as Wavefront OBJ with vertex normals (1-based indices).
pub fn write_obj(out: &mut dyn Write, mesh: &Mesh) -> std::io::Result<()> {
    writeln!(
        out,
        "# droplet-mesh surface: {} vertices, {} triangles",
        mesh.vertices.len(),
        mesh.triangles.len()
    )?;
    for v in &mesh.vertices {
        writeln!(out, "v {} {} {}", v[0], v[1], v[2])?;
    }
    for (i, _) in mesh.vertices.iter().enumerate() {
        let n = mesh.normals.get(i).copied().unwrap_or([0.0; 3]);
        writeln!(out, "vn {} {} {}", n[0], n[1], n[2])?;
    }
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| i + 1);
        writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}")?;
    }
    Ok(())
}

/// The VTK PolyData model of `mesh` (triangles as polys, point data `normals`).
pub fn to_vtk(mesh: &Mesh) -> Vtk {
    let points: Vec<f32> = mesh.vertices.iter().flatten().copied().collect();
    let normals: Vec<f32> = (0..mesh.vertices.len())
        .flat_map(|i| mesh.normals.get(i).copied().unwrap_or([0.0; 3]))
        .collect();
    let connectivity: Vec<u64> = mesh
        .triangles
        .iter()
        .flatten()
        .map(|&i| u64::from(i))
        .collect();
    let offsets: Vec<u64> = (1..=mesh.triangles.len() as u64).map(|k| 3 * k).collect();
    let piece = PolyDataPiece {
        points: IOBuffer::F32(points),
        verts: None,
        lines: None,
        polys: Some(VertexNumbers::XML {
            connectivity,
            offsets,
        }),
        strips: None,
        data: Attributes {
            point: vec![Attribute::DataArray(DataArray {
                name: "normals".into(),
                elem: ElementType::Normals,
                data: IOBuffer::F32(normals),
            })],
            cell: vec![],
        },
    };
    Vtk {
        version: Version::new_xml(1, 0),
        title: "droplet-mesh surface".into(),
        byte_order: ByteOrder::LittleEndian,
        file_path: None,
        data: DataSet::inline(piece),
    }
}

/// Writes `mesh` as VTK XML PolyData (`.vtp`).
pub fn write_vtk(out: &mut dyn Write, mesh: &Mesh) -> std::io::Result<()> {
    to_vtk(mesh).write_xml(out).map_err(std::io::Error::other)
}

/// The USD writer's view of `mesh`.
fn usd_data(mesh: &Mesh) -> droplet::io::usd::MeshData<'_> {
    droplet::io::usd::MeshData {
        vertices: &mesh.vertices,
        normals: &mesh.normals,
        triangles: &mesh.triangles,
    }
}

/// Writes `mesh` as a USD text layer with default values (a file read on its own).
pub fn write_usd(out: &mut dyn Write, mesh: &Mesh) -> std::io::Result<()> {
    let text = droplet::io::usd::mesh_layer(&usd_data(mesh), droplet::io::usd::Timing::Static);
    out.write_all(text.as_bytes())
}

/// Writes `mesh` to `path` atomically as a USD value clip: its values are time samples
/// at `time_code` (see `droplet::io::usd` for the stage that plays such clips).
pub fn save_usd_sample(mesh: &Mesh, path: &Path, time_code: f64) -> Result<(), MeshError> {
    let timing = droplet::io::usd::Timing::Sample(time_code);
    droplet::io::usd::save_mesh(path, &usd_data(mesh), timing)?;
    Ok(())
}

/// Writes `mesh` to `path` in `format`, atomically (temporary file in the same
/// directory, synced, renamed over `path`).
pub fn save(mesh: &Mesh, path: &Path, format: MeshFormat) -> Result<(), MeshError> {
    droplet::io::write_atomically(path, |w| match format {
        MeshFormat::Ply => write_ply(w, mesh),
        MeshFormat::Obj => write_obj(w, mesh),
        MeshFormat::Vtk => write_vtk(w, mesh),
        MeshFormat::Usd => write_usd(w, mesh),
    })?;
    Ok(())
}
