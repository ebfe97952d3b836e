//! Obstacle meshes from files: OBJ and PLY (ASCII or binary) read into a [`MeshSolid`].

use super::MeshSolid;
use crate::Real;
use glam::Vec3A;
use std::path::Path;

/// Mesh file formats [`MeshSolid::load`] reads.
#[derive(Clone, Copy)]
enum MeshFormat {
    Obj,
    Ply,
}

impl MeshSolid {
    /// Loads an OBJ or PLY (ASCII or binary) triangle mesh (polygons are fan-triangulated),
    /// applies `x' = scale * x + translate`, and checks it is closed (every edge shared by
    /// exactly two triangles) and consistently oriented (flip the whole mesh if it is
    /// inside-out, i.e. negative signed volume). Errors are `String`s naming the file and
    /// the problem, e.g. "obstacle mesh scenes/x.obj: not closed: 12 edges belong to only
    /// one triangle; obstacles must be watertight", "…: cannot read: No such file…",
    /// "…: no triangles", "…: unsupported extension .stl (use .obj or .ply)".
    ///
    /// `scale` is dimensionless (file units to metres), `translate` is in metres. A negative
    /// `scale` mirrors the mesh (its orientation is then fixed by the flip). OBJ materials,
    /// normals and texture coordinates are ignored; in PLY files the `vertex` element's
    /// `x`, `y`, `z` and the `face` element's `vertex_indices` (or `vertex_index`) are read.
    pub fn load(path: &Path, scale: Real, translate: Vec3A) -> Result<Self, String> {
        let name = path.display().to_string();
        let fail = |problem: String| format!("obstacle mesh {name}: {problem}");
        if !scale.is_finite() || scale == 0.0 || !translate.is_finite() {
            return Err(fail(format!(
                "scale {scale} must be finite and non-zero and translate {translate} finite"
            )));
        }
        let format = match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("obj") => MeshFormat::Obj,
            Some(e) if e.eq_ignore_ascii_case("ply") => MeshFormat::Ply,
            Some(e) => {
                return Err(fail(format!(
                    "unsupported extension .{e} (use .obj or .ply)"
                )));
            }
            None => return Err(fail("no file extension (use .obj or .ply)".to_string())),
        };
        let bytes = std::fs::read(path).map_err(|e| fail(format!("cannot read: {e}")))?;
        let (vertices, triangles) = match format {
            MeshFormat::Obj => parse_obj(&bytes),
            MeshFormat::Ply => parse_ply(&bytes),
        }
        .map_err(fail)?;
        let vertices = vertices
            .into_iter()
            .map(|v| scale * v + translate)
            .collect();
        Self::from_triangles(&name, vertices, triangles)
    }
}

/// Vertices and fan-triangulated faces of an OBJ file (all objects and groups together).
fn parse_obj(bytes: &[u8]) -> Result<(Vec<Vec3A>, Vec<[u32; 3]>), String> {
    // Triangulated (fans), points and lines dropped, faces indexing the positions directly
    // (a single index would split vertices by normal or texture coordinate).
    let options = tobj::LoadOptions {
        single_index: false,
        ..tobj::GPU_LOAD_OPTIONS
    };
    // Material libraries are not needed: report them missing.
    let (models, _materials) =
        tobj::load_obj_buf(&mut std::io::Cursor::new(bytes), &options, |_| {
            Err(tobj::LoadError::OpenFileFailed)
        })
        .map_err(|e| format!("cannot parse as OBJ: {e}"))?;
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for model in &models {
        let offset = vertices.len() as u32;
        vertices.extend(
            model
                .mesh
                .positions
                .chunks_exact(3)
                .map(|p| Vec3A::new(p[0], p[1], p[2])),
        );
        triangles.extend(
            model
                .mesh
                .indices
                .chunks_exact(3)
                .map(|t| [t[0] + offset, t[1] + offset, t[2] + offset]),
        );
    }
    Ok((vertices, triangles))
}

/// Vertices and fan-triangulated faces of an ASCII or binary PLY file.
fn parse_ply(bytes: &[u8]) -> Result<(Vec<Vec3A>, Vec<[u32; 3]>), String> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::DefaultElement;
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut std::io::Cursor::new(bytes))
        .map_err(|e| format!("cannot parse as PLY: {e}"))?;
    let empty = Vec::new();
    let vertex_elements = ply.payload.get("vertex").unwrap_or(&empty);
    let mut vertices = Vec::with_capacity(vertex_elements.len());
    for (i, element) in vertex_elements.iter().enumerate() {
        let coordinate = |key: &str| {
            element
                .get(key)
                .and_then(|p| p.to_f32_lossy())
                .ok_or_else(|| format!("vertex {i} has no numeric property {key}"))
        };
        vertices.push(Vec3A::new(
            coordinate("x")?,
            coordinate("y")?,
            coordinate("z")?,
        ));
    }
    let mut triangles = Vec::new();
    for (f, element) in ply.payload.get("face").unwrap_or(&empty).iter().enumerate() {
        let indices = element
            .get("vertex_indices")
            .or_else(|| element.get("vertex_index"))
            .and_then(|p| p.to_u32_list())
            .ok_or_else(|| {
                format!("face {f} has no integer list property vertex_indices (or vertex_index)")
            })?;
        if indices.len() < 3 {
            return Err(format!("face {f} has fewer than 3 vertices"));
        }
        triangles.extend(indices.windows(2).skip(1).map(|w| [indices[0], w[0], w[1]]));
    }
    Ok((vertices, triangles))
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;
    use std::io::Write;

    /// Writes `contents` to `dir/name` and returns the path.
    fn write_file(dir: &tempfile::TempDir, name: &str, contents: &[u8]) -> std::path::PathBuf {
        let path = dir.path().join(name);
        std::fs::File::create(&path)
            .unwrap()
            .write_all(contents)
            .unwrap();
        path
    }

    /// OBJ text of quads with per-face normals (`f v//n`), as exporters write them.
    fn obj_text(vertices: &[Vec3A], quads: &[[u32; 4]]) -> String {
        let mut s = String::from("# test cube\nmtllib missing.mtl\no cube\n");
        for v in vertices {
            s += &format!("v {} {} {}\n", v.x, v.y, v.z);
        }
        for q in quads {
            let [a, b, c] = [q[0], q[1], q[2]].map(|k| vertices[k as usize]);
            let n = (b - a).cross(c - a).normalize();
            s += &format!("vn {} {} {}\n", n.x, n.y, n.z);
        }
        for (i, q) in quads.iter().enumerate() {
            let n = i + 1;
            s += &format!(
                "f {}//{n} {}//{n} {}//{n} {}//{n}\n",
                q[0] + 1,
                q[1] + 1,
                q[2] + 1,
                q[3] + 1
            );
        }
        s
    }

    /// ASCII PLY of quads (uchar count, int indices).
    fn ply_ascii(vertices: &[Vec3A], quads: &[[u32; 4]]) -> String {
        let mut s = format!(
            "ply\nformat ascii 1.0\ncomment test cube\nelement vertex {}\nproperty float x\n\
             property float y\nproperty float z\nelement face {}\n\
             property list uchar int vertex_indices\nend_header\n",
            vertices.len(),
            quads.len()
        );
        for v in vertices {
            s += &format!("{} {} {}\n", v.x, v.y, v.z);
        }
        for q in quads {
            s += &format!("4 {} {} {} {}\n", q[0], q[1], q[2], q[3]);
        }
        s
    }

    /// Binary little-endian PLY of triangles (double coordinates, uchar count, uint indices).
    fn ply_binary(vertices: &[Vec3A], triangles: &[[u32; 3]]) -> Vec<u8> {
        let mut bytes = format!(
            "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty double x\n\
             property double y\nproperty double z\nelement face {}\n\
             property list uchar uint vertex_indices\nend_header\n",
            vertices.len(),
            triangles.len()
        )
        .into_bytes();
        for v in vertices {
            for c in [v.x, v.y, v.z] {
                bytes.extend_from_slice(&f64::from(c).to_le_bytes());
            }
        }
        for t in triangles {
            bytes.push(3);
            for k in t {
                bytes.extend_from_slice(&k.to_le_bytes());
            }
        }
        bytes
    }

    #[test]
    fn cube_meshes_load_from_obj_and_ply_and_match_the_box() {
        let (unit_vertices, quads) = voxel_quads(&[[0, 0, 0]], 2.0, Vec3A::splat(-1.0));
        assert_eq!((unit_vertices.len(), quads.len()), (8, 6));
        let (scale, translate) = (0.3, Vec3A::new(0.1, -0.05, 0.2));
        let dir = tempfile::tempdir().unwrap();
        let files = [
            write_file(
                &dir,
                "cube.obj",
                obj_text(&unit_vertices, &quads).as_bytes(),
            ),
            write_file(
                &dir,
                "cube.PLY",
                ply_ascii(&unit_vertices, &quads).as_bytes(),
            ),
            write_file(
                &dir,
                "cube_binary.ply",
                &ply_binary(&unit_vertices, &fan(&quads)),
            ),
        ];
        for path in &files {
            let mesh = MeshSolid::load(path, scale, translate)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert_eq!(mesh.vertices().len(), 8, "{}", path.display());
            assert_eq!(mesh.triangles().len(), 12, "{}", path.display());
            assert_eq!(mesh.name(), path.display().to_string());
            assert_matches_box(&mesh, translate, scale, &path.display().to_string());
        }
    }

    #[test]
    fn mesh_errors_name_the_file_and_the_problem() {
        let (vertices, quads) = voxel_quads(&[[0, 0, 0]], 2.0, Vec3A::splat(-1.0));
        let dir = tempfile::tempdir().unwrap();
        let open = write_file(
            &dir,
            "open.obj",
            obj_text(&vertices, &quads[1..]).as_bytes(),
        );
        let e = MeshSolid::load(&open, 1.0, Vec3A::ZERO).unwrap_err();
        assert!(e.contains(&open.display().to_string()), "{e}");
        assert!(
            e.contains(
                "not closed: 4 edges belong to only one triangle; obstacles must be watertight"
            ),
            "{e}"
        );

        let missing = dir.path().join("missing.obj");
        let e = MeshSolid::load(&missing, 1.0, Vec3A::ZERO).unwrap_err();
        assert!(
            e.starts_with(&format!(
                "obstacle mesh {}: cannot read: ",
                missing.display()
            )),
            "{e}"
        );

        let stl = write_file(&dir, "x.stl", b"solid x\nendsolid x\n");
        let e = MeshSolid::load(&stl, 1.0, Vec3A::ZERO).unwrap_err();
        assert_eq!(
            e,
            format!(
                "obstacle mesh {}: unsupported extension .stl (use .obj or .ply)",
                stl.display()
            )
        );

        let points = write_file(&dir, "points.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n");
        let e = MeshSolid::load(&points, 1.0, Vec3A::ZERO).unwrap_err();
        assert_eq!(
            e,
            format!("obstacle mesh {}: no triangles", points.display())
        );

        let garbage = write_file(&dir, "garbage.ply", b"not a ply file\n");
        let e = MeshSolid::load(&garbage, 1.0, Vec3A::ZERO).unwrap_err();
        assert!(
            e.contains(&garbage.display().to_string()) && e.contains("PLY"),
            "{e}"
        );

        let e = MeshSolid::load(&open, 0.0, Vec3A::ZERO).unwrap_err();
        assert!(e.contains("scale"), "{e}");
    }
}
