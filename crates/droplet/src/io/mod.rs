//! Frame writers: binary PLY and VTK XML PolyData, each written atomically.
pub mod ply;
pub mod vtk;

use std::io::Write;
use std::path::Path;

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
