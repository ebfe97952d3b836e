//! Frame writers: binary PLY and VTK XML PolyData, each written atomically.
//! [`save_frame`] writes any [`OutputFormat`]; [`OutputFormat::from_extension`] picks
//! one from a file name, so front ends that choose by extension (the Python module's
//! `write`) take up a new format without a change of their own.
pub mod ply;
pub mod vtk;

use crate::report::Frame;
use crate::scene::OutputFormat;
use std::io::Write;
use std::path::Path;

impl OutputFormat {
    /// Every format, in the order messages list them.
    pub const ALL: [Self; 2] = [Self::Ply, Self::Vtk];

    /// The file extension of a frame in this format, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Self::Ply => "ply",
            Self::Vtk => "vtp",
        }
    }

    /// The format whose [`OutputFormat::extension`] is `extension` (without the dot,
    /// any case), if any.
    pub fn from_extension(extension: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|f| f.extension().eq_ignore_ascii_case(extension))
    }

    /// The format of a frame file named `path` by its extension; the error says which
    /// extensions are valid.
    pub fn from_path(path: &Path) -> Result<Self, FormatError> {
        let extension = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        Self::from_extension(extension).ok_or_else(|| {
            let valid: Vec<String> = Self::ALL
                .iter()
                .map(|f| format!(".{}", f.extension()))
                .collect();
            let given = if extension.is_empty() {
                "no extension".to_string()
            } else {
                format!("extension .{extension}")
            };
            FormatError(format!(
                "{}: {given} is not a frame format (valid: {})",
                path.display(),
                valid.join(", ")
            ))
        })
    }
}

/// Writes `frame` to `path` in `format`, atomically.
pub fn save_frame(path: &Path, frame: &Frame, format: OutputFormat) -> std::io::Result<()> {
    match format {
        OutputFormat::Ply => ply::save_frame(path, frame),
        OutputFormat::Vtk => vtk::save_frame(path, frame),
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

    /// Each format is found from its own extension, in any case, and written files read
    /// back with the positions of the frame.
    #[test]
    fn formats_round_trip_through_their_extensions() {
        let dir = tempfile::tempdir().unwrap();
        let frame = Frame {
            positions: vec![[0.1, 0.2, 0.3], [-1.0, 0.5, 2.0]],
            velocities: vec![[0.0; 3]; 2],
            densities: vec![1000.0; 2],
            pressures: vec![0.0; 2],
            ..Frame::default()
        };
        for format in OutputFormat::ALL {
            let ext = format.extension();
            assert_eq!(OutputFormat::from_extension(ext), Some(format));
            assert_eq!(
                OutputFormat::from_extension(&ext.to_uppercase()),
                Some(format)
            );
            let path = dir.path().join(format!("f.{ext}"));
            assert_eq!(OutputFormat::from_path(&path).unwrap(), format);
            save_frame(&path, &frame, format).unwrap();
            let back = match format {
                OutputFormat::Ply => ply::read_positions(&path),
                OutputFormat::Vtk => vtk::read_positions(&path),
            };
            assert_eq!(back.unwrap(), frame.positions, "{format:?}");
        }
    }

    #[test]
    fn an_unknown_extension_lists_the_valid_ones() {
        let e = OutputFormat::from_path(Path::new("out/frame.xyz")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "out/frame.xyz: extension .xyz is not a frame format (valid: .ply, .vtp)"
        );
        let e = OutputFormat::from_path(Path::new("frame")).unwrap_err();
        assert!(e.to_string().contains("no extension"), "{e}");
    }
}
