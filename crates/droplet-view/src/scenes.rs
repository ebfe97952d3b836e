//! The scene picker: the `.toml` files of the repository's `scenes/` directory, plus the
//! scene given on the command line.

use crate::protocol::{SceneListEntry, ScenesMessage, ScenesType};
use droplet::Scene;
use std::path::{Path, PathBuf};

/// Where a listed scene comes from.
#[derive(Clone, Debug)]
enum Source {
    File(PathBuf),
    BuiltIn,
}

/// The scenes a client may pick by name.
#[derive(Clone, Debug, Default)]
pub(crate) struct SceneList {
    entries: Vec<(SceneListEntry, Source)>,
}

/// The repository's `scenes/` directory (next to the workspace root).
pub(crate) fn default_scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes")
}

/// The scene's name for the picker: its file stem.
pub(crate) fn scene_name(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into())
}

impl SceneList {
    /// Lists the valid `.toml` scenes of `dir` (invalid ones are logged and skipped) and
    /// the built-in default scene when the directory has no `default.toml`.
    pub fn scan(dir: &Path) -> Self {
        let mut list = Self::default();
        let mut paths: Vec<PathBuf> = match std::fs::read_dir(dir) {
            Ok(entries) => entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "toml"))
                .collect(),
            Err(e) => {
                crate::log(&format!(
                    "no scene list: cannot read {}: {e}",
                    dir.display()
                ));
                Vec::new()
            }
        };
        paths.sort();
        for path in paths {
            match Scene::load(&path) {
                Ok(scene) => list.push(&path, &scene),
                Err(e) => crate::log(&format!("scene list: skipping {e}")),
            }
        }
        if list.find("default").is_none() {
            let scene = Scene::default_scene();
            list.entries.push((
                SceneListEntry {
                    name: "default".into(),
                    title: scene.file.name.clone().unwrap_or_else(|| "default".into()),
                },
                Source::BuiltIn,
            ));
        }
        list
    }

    /// Adds a scene file (replacing an entry of the same name).
    pub fn push(&mut self, path: &Path, scene: &Scene) {
        let name = scene_name(path);
        self.entries.retain(|(e, _)| e.name != name);
        self.entries.push((
            SceneListEntry {
                title: scene.file.name.clone().unwrap_or_else(|| name.clone()),
                name,
            },
            Source::File(path.to_path_buf()),
        ));
    }

    fn find(&self, name: &str) -> Option<&Source> {
        self.entries
            .iter()
            .find(|(e, _)| e.name == name)
            .map(|(_, s)| s)
    }

    /// Loads a listed scene by name (the file is read again, so edits are picked up).
    pub fn load(&self, name: &str) -> Result<Scene, String> {
        match self.find(name) {
            Some(Source::File(path)) => Scene::load(path).map_err(|e| e.to_string()),
            Some(Source::BuiltIn) => Ok(Scene::default_scene()),
            None => Err(format!(
                "unknown scene {name:?}; known scenes: {}",
                self.entries
                    .iter()
                    .map(|(e, _)| e.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
        }
    }

    /// The `{"type":"scenes"}` message.
    pub fn message(&self) -> ScenesMessage {
        ScenesMessage {
            kind: ScenesType::Scenes,
            scenes: self.entries.iter().map(|(e, _)| e.clone()).collect(),
        }
    }
}
