//! Frame writers, each written atomically: binary PLY ([`ply`]), VTK XML PolyData
//! ([`vtk`]), USD text layers and stages ([`usd`]) and Houdini's classic BGEO ([`bgeo`]).
//! [`save_frame`] writes one frame in the format its file name asks for; sequences (the
//! `.pvd` collection, the USD stage of value clips) are written by the front end that
//! writes the frames (`droplet run`).
pub mod bgeo;
pub mod ply;
pub mod usd;
pub mod vtk;

use crate::Real;
use crate::scene::{OutputFormat, UnknownFormat};
use crate::simulation::{Frame, Params};
use std::io::Write;
use std::path::Path;

/// What a frame file records beyond the [`Frame`] itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameMeta {
    /// Distance between particles (m): the points' `widths` in USD.
    pub particle_spacing: Real,
}

impl FrameMeta {
    /// The meta data of a simulation with these parameters.
    pub fn of(params: &Params) -> Self {
        Self {
            particle_spacing: params.particle_spacing,
        }
    }
}

/// Why [`save_frame`] wrote nothing.
#[derive(Debug, thiserror::Error)]
pub enum SaveError {
    /// The file name names no format.
    #[error(transparent)]
    UnknownFormat(#[from] UnknownFormat),
    /// Writing failed (the file is left as it was).
    #[error("writing {path}: {source}")]
    Io {
        /// The path as given.
        path: String,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
}

/// Writes one frame to `path` atomically, in the format its extension names
/// ([`OutputFormat::from_path`]: `.ply`, `.vtp`, `.usda`, `.bgeo.gz`), and returns that
/// format. A `.usda` frame holds default values (no time samples), a `.vtp` no `.pvd`.
pub fn save_frame(path: &Path, frame: &Frame, meta: &FrameMeta) -> Result<OutputFormat, SaveError> {
    let format = OutputFormat::from_path(path)?;
    save_frame_as(path, frame, format, meta).map_err(|source| SaveError::Io {
        path: path.display().to_string(),
        source,
    })?;
    Ok(format)
}

/// Writes one frame to `path` atomically in `format`, whatever the path's extension.
pub fn save_frame_as(
    path: &Path,
    frame: &Frame,
    format: OutputFormat,
    meta: &FrameMeta,
) -> std::io::Result<()> {
    match format {
        OutputFormat::Ply => ply::save_frame(path, frame),
        OutputFormat::Vtk => vtk::save_frame(path, frame),
        OutputFormat::Usd => {
            usd::save_points(path, frame, meta.particle_spacing, usd::Timing::Static)
        }
        OutputFormat::Bgeo => bgeo::save_frame(path, frame),
    }
}

/// A frame file that is not what a reader expects (the reason, without the path).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct FormatError(pub String);

impl From<&str> for FormatError {
    fn from(m: &str) -> Self {
        Self(m.to_string())
    }
}

impl From<String> for FormatError {
    fn from(m: String) -> Self {
        Self(m)
    }
}

/// Reads the file at `path` and parses it with `parse`; a parse error becomes an
/// `InvalidData` error naming the file.
pub(crate) fn read_and_parse<T>(
    path: &Path,
    parse: impl FnOnce(&[u8]) -> Result<T, FormatError>,
) -> std::io::Result<T> {
    let bytes = std::fs::read(path)?;
    parse(&bytes).map_err(|m| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{}: {m}", path.display()),
        )
    })
}

/// Writes a file atomically: the bytes go to a temporary file in the same directory,
/// which is flushed, synced and renamed over `path`, so a crash never leaves a torn file.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other("path has no file name"))?;
    let tmp = dir.join(format!(".{}.tmp", name.to_string_lossy()));
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut buffered = std::io::BufWriter::with_capacity(1 << 20, file);
        write(&mut buffered)?;
        let file = buffered.into_inner().map_err(|e| e.into_error())?;
        file.sync_data()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn save_frame_picks_the_writer_from_the_extension() {
        let dir = tempfile::tempdir().unwrap();
        let frame = Frame {
            step: 1,
            time: 0.5,
            positions: vec![[0.0, 1.0, 2.0]; 3],
            velocities: vec![[0.5; 3]; 3],
            densities: vec![1000.0; 3],
            pressures: vec![3.0; 3],
        };
        let meta = FrameMeta {
            particle_spacing: 0.02,
        };
        for (name, format, start) in [
            ("a.ply", OutputFormat::Ply, &b"ply\n"[..]),
            ("a.vtp", OutputFormat::Vtk, b"<VTKFile"),
            ("a.usda", OutputFormat::Usd, b"#usda 1.0\n"),
            ("a.bgeo.gz", OutputFormat::Bgeo, &[0x1f, 0x8b]),
        ] {
            let path = dir.path().join(name);
            assert_eq!(save_frame(&path, &frame, &meta).unwrap(), format);
            let bytes = std::fs::read(&path).unwrap();
            assert!(bytes.starts_with(start), "{name}");
        }
        let bad = dir.path().join("a.csv");
        let err = save_frame(&bad, &frame, &meta).unwrap_err();
        assert!(matches!(err, SaveError::UnknownFormat(_)), "{err}");
        assert!(err.to_string().contains(".bgeo.gz"), "{err}");
        assert!(!bad.exists());
        let missing = dir.path().join("no/such/dir/a.ply");
        let err = save_frame(&missing, &frame, &meta).unwrap_err();
        assert!(err.to_string().starts_with("writing "), "{err}");
    }
}
