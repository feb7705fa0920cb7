//! The scene file (TOML), parsed in one place. Paths inside it are relative to the file.

use crate::field::spec::{GraphSpec, NodeSpec};
use anyhow::{Context, Result, anyhow};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A scene as written in its file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub density: GraphSpec,
}

/// A parsed scene and the directory its relative paths start from.
#[derive(Clone, Debug)]
pub struct Scene {
    pub file: SceneFile,
    pub path: PathBuf,
    pub base: PathBuf,
}

/// Finds the density node a parse error belongs to, to name it in the message.
fn failing_node(text: &str) -> Option<String> {
    let doc: toml::Table = toml::from_str(text).ok()?;
    let nodes = doc.get("density")?.get("nodes")?.as_table()?;
    nodes.iter().find_map(|(name, v)| {
        NodeSpec::deserialize(v.clone())
            .err()
            .map(|e| format!("density node '{name}': {}", e.message()))
    })
}

impl Scene {
    pub fn parse(text: &str, path: &Path) -> Result<Scene> {
        let file: SceneFile = toml::from_str(text).map_err(|e| {
            let node = failing_node(text)
                .map(|n| format!("{n}\n"))
                .unwrap_or_default();
            anyhow!("{}: {node}{e}", path.display())
        })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(Scene {
            file,
            path: path.to_path_buf(),
            base,
        })
    }

    pub fn load(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read scene {}", path.display()))?;
        Scene::parse(&text, path)
    }

    pub fn field(&self) -> Result<crate::field::Field> {
        let field = crate::field::Field::compile(&self.file.density, &self.base)
            .and_then(|f| f.check_bounded().map(|_| f))
            .with_context(|| format!("scene {}", self.path.display()))?;
        Ok(field)
    }
}
