//! Scene files: TOML, SI units, with a `version` key. The full reference of every key,
//! with unit and default, is `docs/scene-format.md`.
//!
//! Parsing is two-phase: serde turns the text into [`SceneFile`] (unknown keys and wrong
//! types are rejected there), then [`Scene::validate`] checks values (positive where they
//! must be, fluid inside the box, particle count). Every error is a [`SceneError`] that
//! names the file, the line, the key and what would be valid; a span-aware pass over the
//! TOML document maps a key path back to its line.
//!
//! Files: `model.rs` is the file model (serde), `validate.rs` the value checks, `build.rs`
//! turns a checked scene into a [`crate::Simulation`] (and its parts), `lookup.rs` maps
//! serde's errors and key paths back to lines of the TOML text.

mod build;
mod lookup;
mod model;
mod validate;

pub use model::*;

use crate::Real;
use std::path::Path;

/// The scene-file format version this build reads.
pub const SCENE_VERSION: u32 = 1;

/// The built-in default scene (`scenes/default.toml`): the seed's water in a cube box.
pub const DEFAULT_SCENE_TOML: &str = include_str!("../../../../scenes/default.toml");

/// Largest particle count a scene may ask for unless it raises `simulation.max_particles`.
pub const DEFAULT_MAX_PARTICLES: u64 = 20_000_000;

/// Largest support radius, in particle spacings, a scene may ask for (about 4,000
/// neighbours; SPH uses 2 to 2.5).
pub const MAX_SUPPORT_RATIO: Real = 10.0;

/// A scene file error: file, line, key and what would be valid.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {key}: {message}")]
pub struct SceneError {
    /// The file (or label) the text came from.
    pub file: String,
    /// 1-based line of the offending key (0 if the file could not be read).
    pub line: usize,
    /// Dotted key path, such as `material.stiffness` or `fluid[1].radius`.
    pub key: String,
    /// What is wrong and what would be valid.
    pub message: String,
}
/// A parsed and validated scene, ready to [`Scene::build`].
#[derive(Clone, Debug)]
pub struct Scene {
    /// The file's content.
    pub file: SceneFile,
    /// Where it came from (for messages).
    pub origin: String,
    text: String,
    /// Directory that relative paths in the file (obstacle meshes) are resolved against.
    base_dir: std::path::PathBuf,
}

impl Scene {
    /// Reads and validates a scene file.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SceneError {
            file: origin.clone(),
            line: 0,
            key: "(file)".into(),
            message: format!("cannot read the scene file: {e}"),
        })?;
        let base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::parse_in(&text, &origin, &base_dir)
    }

    /// The built-in default scene.
    pub fn default_scene() -> Self {
        Self::from_toml_str(DEFAULT_SCENE_TOML, "(built-in default scene)")
            .expect("the default scene is valid")
    }

    /// Parses and validates scene text; `origin` names it in error messages.
    /// Relative paths in it are resolved against the working directory.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, SceneError> {
        Self::parse_in(text, origin, Path::new(""))
    }

    /// Parses and validates scene text whose relative paths (obstacle meshes) are resolved
    /// against `base_dir`; `origin` names it in error messages.
    pub fn parse_in(text: &str, origin: &str, base_dir: &Path) -> Result<Self, SceneError> {
        let file: SceneFile =
            toml::from_str(text).map_err(|e| lookup::serde_error(text, origin, &e))?;
        let scene = Self {
            file,
            origin: origin.into(),
            text: text.into(),
            base_dir: base_dir.to_path_buf(),
        };
        scene.validate()?;
        Ok(scene)
    }

    /// The scene's TOML text as it was parsed.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// An error at `key` (a dotted path such as `fluid[1].radius`), on the key's line.
    fn error(&self, key: &str, message: impl Into<String>) -> SceneError {
        SceneError {
            file: self.origin.clone(),
            line: lookup::line_of_key(&self.text, key),
            key: key.into(),
            message: message.into(),
        }
    }

    /// The support radius in effect (m).
    pub fn support_radius(&self) -> Real {
        let s = &self.file.simulation;
        s.support_radius.unwrap_or(2.0 * s.particle_spacing)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) const MINIMAL: &str = "version = 1\n[[fluid]]\nshape = \"box\"\nmin = [-0.1, -0.5, -0.1]\nmax = [0.1, -0.3, 0.1]\n";

    /// The error of scene text that `test.toml` would hold.
    pub(super) fn err(text: &str) -> SceneError {
        Scene::from_toml_str(text, "test.toml").unwrap_err()
    }

    #[test]
    fn a_minimal_scene_parses_with_defaults() {
        let s = Scene::from_toml_str(MINIMAL, "m.toml").unwrap();
        assert_eq!(s.support_radius(), 0.04);
        let (x, _) = s.sample_particles();
        assert_eq!(x.len(), 10 * 10 * 10);
    }
}
