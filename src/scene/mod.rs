//! The scene file (TOML), parsed in one place: [`SceneFile`] and the spec type of each of its
//! tables, whose doc comments and named defaults are the one description of every key
//! (`nulltrack schema` writes them as docs/reference.md and docs/scene.schema.json:
//! [`reference`](mod@reference)). Paths inside it are relative to the file.

mod for_vdb;
mod frames;
pub mod reference;
mod render_spec;
pub mod usd;

pub use for_vdb::{Up, scene_for_vdb, single_vdb_graph};
pub use frames::frame_path;
pub use render_spec::{MAX_SPP, RenderSpec};

pub use crate::camera::CameraSpec;
use crate::field::spec::GraphSpec;
pub use crate::film::layers::FilmSpec;
pub use crate::light::{EnvironmentSpec, SunSpec};
pub use crate::majorant::spec::MajorantSpec;
pub use crate::medium::MediumSpec;
pub use crate::medium::emission::EmissionSpec;
pub use crate::medium::motion::MotionSpec;
use anyhow::{Context, Result, anyhow, bail};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A scene as written in its file: TOML, its paths relative to the file. Every value can be
/// overridden on the command line with `--set key.path=value`.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// The camera and its shutter.
    pub camera: CameraSpec,
    /// A sun: a directional light.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sun: Option<SunSpec>,
    /// Light from every direction: constant or an HDR map.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub environment: Option<EnvironmentSpec>,
    /// What the density graph's value means: extinction, albedo, phase function.
    pub medium: MediumSpec,
    /// Emission (fire): temperature as blackbody light, and emission strength and colour.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub emission: Option<EmissionSpec>,
    /// Motion blur by a velocity field over the camera's shutter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<MotionSpec>,
    /// What the EXR holds beside the beauty: alpha on a transparent film, light layers,
    /// albedo, depth.
    #[serde(default, skip_serializing_if = "FilmSpec::is_default")]
    pub film: FilmSpec,
    /// Samples, estimators, the majorant and the output.
    #[serde(default)]
    pub render: RenderSpec,
    /// The density graph: named nodes and the one whose value is the density.
    pub density: GraphSpec,
}

impl SceneFile {
    /// Every check that needs no file: run when a scene is parsed, before anything is
    /// loaded or built.
    pub fn validate(&self) -> Result<()> {
        crate::camera::Camera::new(&self.camera)?;
        if let Some(sun) = &self.sun {
            crate::light::Sun::new(sun)?;
        }
        if let Some(env) = &self.environment {
            env.validate()?;
        }
        self.medium.validate()?;
        if let Some(e) = &self.emission {
            e.validate()?;
        }
        if let Some(m) = &self.motion {
            m.validate()?;
        }
        self.film.validate()?;
        self.render.validate()?;
        self.density.validate(&self.graph_outputs())
    }

    /// The density graph's outputs beyond the density: the medium's inputs (albedo nodes),
    /// then the emission's, then the motion's.
    fn graph_outputs(&self) -> Vec<(&'static str, &str)> {
        let mut outputs = self.medium.outputs();
        outputs.extend(self.emission.iter().flat_map(EmissionSpec::outputs));
        outputs.extend(self.motion.iter().flat_map(MotionSpec::outputs));
        outputs
    }
}

/// How a bare `.vdb` input is framed: `render FILE.vdb`'s `--grid`, `--up` and
/// `--motion-blur` (see [`scene_for_vdb`]).
#[derive(Clone, Debug, Default)]
pub struct Framing {
    pub grid: Option<String>,
    pub up: Option<Up>,
    pub motion_blur: bool,
}

/// A render's typed edits of its scene (the command line's `--spp`, `--pass-spp`, `--seed`,
/// `--max-depth`, `--res`; the Python module's keywords): `None` keeps the scene's value.
#[derive(Clone, Debug, Default)]
pub struct Edits {
    pub spp: Option<u32>,
    pub pass_spp: Option<u32>,
    pub seed: Option<u64>,
    pub max_depth: Option<u32>,
    pub resolution: Option<[u32; 2]>,
}

/// A parsed scene and where it came from.
#[derive(Clone, Debug)]
pub struct Scene {
    pub file: SceneFile,
    pub path: PathBuf,
    /// The directory relative paths start from.
    pub base: PathBuf,
}

/// A deserialization error with its place: a density node, or a scene key. A table that
/// checks its own keys (`render.majorant`) says "key 'name' ..." of one of them: the key
/// named is the table's.
fn describe(path: &serde_path_to_error::Path, message: &str) -> String {
    let mut parts: Vec<String> = path.iter().map(|s| s.to_string()).collect();
    let mut message = message;
    if let Some((key, rest)) = message
        .strip_prefix("key '")
        .and_then(|m| m.split_once('\''))
    {
        parts.push(key.to_string());
        message = rest.trim_start_matches(':').trim_start();
    }
    match parts.as_slice() {
        [] => message.to_string(),
        [density, nodes, node, ..] if density == "density" && nodes == "nodes" => {
            format!("density node '{node}': {message}")
        }
        _ => format!("scene key '{}': {message}", parts.join(".")),
    }
}

/// Sets `key.path = value` in a TOML document; the value is read as TOML (a number, an
/// array, a boolean), or as a string if it is not valid TOML.
fn apply_override(doc: &mut toml::Table, assignment: &str) -> Result<()> {
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| anyhow!("--set {assignment}: expected key.path=value"))?;
    let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|t| t.get("v").cloned())
        .unwrap_or_else(|| toml::Value::String(value.trim().to_string()));
    let parts: Vec<&str> = key.trim().split('.').collect();
    if parts.iter().any(|p| p.trim().is_empty()) {
        bail!(
            "--set {assignment}: '{key}' is not a key path (names joined by dots, e.g. camera.fov)"
        );
    }
    let mut table = doc;
    for part in &parts[..parts.len() - 1] {
        let entry = table
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = entry
            .as_table_mut()
            .ok_or_else(|| anyhow!("--set {assignment}: '{part}' is not a table"))?;
    }
    table.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

impl Scene {
    /// Parses a scene's text, with `--set` overrides applied first, and checks every value
    /// that can be checked without loading anything.
    pub fn parse(text: &str, path: &Path, overrides: &[String]) -> Result<Scene> {
        let where_ = path.display();
        let mut doc: toml::Table = text.parse().map_err(|e| anyhow!("{where_}: {e}"))?;
        for o in overrides {
            apply_override(&mut doc, o)?;
        }
        let file = if overrides.is_empty() {
            // Parsed from the text itself so that errors carry line numbers.
            let de = toml::Deserializer::parse(text).map_err(|e| anyhow!("{where_}: {e}"))?;
            serde_path_to_error::deserialize::<_, SceneFile>(de)
                .map_err(|e| anyhow!("{where_}: {}", describe(e.path(), &e.inner().to_string())))?
        } else {
            serde_path_to_error::deserialize::<_, SceneFile>(toml::Value::Table(doc)).map_err(
                |e| {
                    anyhow!(
                        "{where_} (with overrides): {}",
                        describe(e.path(), e.inner().message())
                    )
                },
            )?
        };
        file.validate().with_context(|| format!("scene {where_}"))?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(Scene {
            file,
            path: path.to_path_buf(),
            base,
        })
    }

    pub fn load(path: &Path) -> Result<Scene> {
        Scene::load_with(path, &[])
    }

    pub fn load_with(path: &Path, overrides: &[String]) -> Result<Scene> {
        if path.exists() && !path.is_file() {
            bail!(
                "cannot read scene {}: not a regular file (a directory, pipe or device)",
                path.display()
            );
        }
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read scene {}", path.display()))?;
        Scene::parse(&text, path, overrides)
    }

    /// The compiled density graph, with the outputs the emission reads, its grids held at
    /// the render's precision; fails unless the medium is bounded.
    pub fn field(&self) -> Result<crate::field::Field> {
        self.field_at(self.file.render.precision)
    }

    /// The same with its grids held at `precision` (a bake reads them at full precision:
    /// its grid is a reference, and is held as the render asks when it is read back).
    pub fn field_at(&self, precision: crate::vdb::Precision) -> Result<crate::field::Field> {
        let outputs = self.file.graph_outputs();
        let field = crate::field::Field::compile_with(
            &self.file.density,
            &self.base,
            &outputs,
            precision,
            self.file.render.spp,
        )
        .and_then(|f| f.check_bounded().map(|_| f))
        .with_context(|| format!("scene {}", self.path.display()))?;
        Ok(field)
    }

    /// The medium: the compiled graph, the medium's keys, the emission and the motion.
    pub fn medium(&self) -> Result<crate::medium::Medium> {
        let in_scene = || format!("scene {}", self.path.display());
        let mut next = 1 + self.file.medium.outputs().len();
        let emission = self
            .file
            .emission
            .as_ref()
            .map(|e| crate::medium::emission::Emission::new(e, &mut next))
            .transpose()?;
        let field = self.field()?;
        let motion = self
            .file
            .motion
            .as_ref()
            .map(|m| {
                let shutter = self.file.camera.shutter();
                crate::medium::motion::Motion::new(m, &field, &mut next, &shutter, &field.support())
            })
            .transpose()
            .with_context(in_scene)?;
        crate::medium::Medium::new(&self.file.medium, field, emission, motion)
            .with_context(in_scene)
    }

    /// The baked twin: the density graph baked at its default voxel size into `dir`, and this
    /// scene with that grid as its density (the albedo, emission and motion read the graph as
    /// before).
    pub fn baked_twin(&self, dir: &Path) -> Result<(Scene, crate::field::bake::BakeReport)> {
        let field = self.field_at(crate::vdb::Precision::Full)?;
        let h = field.bake_voxel();
        self.bake_twin(dir, &field, h)
    }

    /// The same at voxel size `h` (into `dir/baked_{h}.vdb`).
    pub fn baked_twin_at(
        &self,
        dir: &Path,
        h: f32,
    ) -> Result<(Scene, crate::field::bake::BakeReport)> {
        self.bake_twin(dir, &self.field_at(crate::vdb::Precision::Full)?, h)
    }

    /// The twin of `field` (this scene's, read at full precision) baked at `h`.
    fn bake_twin(
        &self,
        dir: &Path,
        field: &crate::field::Field,
        h: f32,
    ) -> Result<(Scene, crate::field::bake::BakeReport)> {
        let path = dir.join(format!("baked_{h}.vdb"));
        let report = crate::field::bake::bake(field, h, &path, crate::vdb::Storage::Float)?;
        let mut twin = self.clone();
        let baked = single_vdb_graph(&path, "density")?;
        if twin.file.graph_outputs().is_empty() {
            twin.file.density = baked;
        } else {
            // The albedo, the emission and the motion still read the graph's other outputs (a
            // colour, a temperature, a velocity grid): the bake becomes the density beside
            // them.
            let graph = &mut twin.file.density;
            let name = (0..)
                .map(|i| format!("baked_density{i}"))
                .find(|n| !graph.nodes.contains_key(n))
                .expect("a free name");
            graph
                .nodes
                .insert(name.clone(), baked.nodes["density"].clone());
            graph.output = name;
        }
        Ok((twin, report))
    }

    /// A scene made for a bare `.vdb` file (see [`scene_for_vdb`]), named after the file, so
    /// that its image goes beside it; `overrides` as for a scene file. With what it chose.
    pub fn for_vdb(
        path: &Path,
        grid: Option<&str>,
        up: Option<Up>,
        motion_blur: bool,
        overrides: &[String],
    ) -> Result<(Scene, String)> {
        let (file, chose) = scene_for_vdb(path, grid, up, motion_blur)?;
        Ok((
            Scene::parse(&toml::to_string(&file)?, path, overrides)?,
            chose,
        ))
    }

    /// The scene `input` names: a scene file, a bare `.vdb` file framed as `framing` asks, or
    /// a USD stage's volume (`usd`; then also what was chosen for it, in a sentence);
    /// `overrides` as for a scene file.
    pub fn open(
        input: &Path,
        framing: &Framing,
        overrides: &[String],
    ) -> Result<(Scene, Option<String>)> {
        if usd::is_usd(input) {
            if framing.motion_blur || framing.grid.is_some() || framing.up.is_some() {
                bail!(
                    "{}: a USD stage names its grids, its up axis and its transforms itself: \
                     --grid, --up and --motion-blur are for a .vdb input",
                    input.display()
                );
            }
            let (file, chose) = usd::scene_for_usd(input)?;
            let scene = Scene::parse(&toml::to_string(&file)?, input, overrides)?;
            return Ok((scene, Some(chose)));
        }
        if input.extension().is_some_and(|e| e == "vdb") {
            let Framing {
                grid,
                up,
                motion_blur,
            } = framing;
            let (scene, chose) =
                Scene::for_vdb(input, grid.as_deref(), *up, *motion_blur, overrides)?;
            return Ok((scene, Some(chose)));
        }
        if framing.motion_blur {
            bail!(
                "--motion-blur (motion_blur in Python) is for a .vdb input; {} is not one: \
                 blur a scene file with a [motion] table (docs/motion-blur.md)",
                input.display()
            );
        }
        Ok((Scene::load_with(input, overrides)?, None))
    }

    /// The scene at frame `frame` of a sequence: every vdb node's `file` with its frame
    /// pattern (a run of `#`, `{frame}` or `{frame:0N}`) replaced by the number. Fails if no
    /// node names a sequence.
    pub fn at_frame(&self, frame: u32) -> Result<Scene> {
        let mut s = self.clone();
        let mut any = false;
        for (name, node) in s.file.density.nodes.iter_mut() {
            if let crate::field::spec::NodeSpec::Vdb(v) = node
                && let Some(p) = frame_path(&v.file, frame)
                    .with_context(|| format!("density node '{name}', key 'file'"))?
            {
                (v.file, any) = (p, true);
            }
        }
        if !any {
            bail!(
                "scene {}: --frames, but no vdb node's file names a sequence (write its frame \
                 number as #### or {{frame:04}}, e.g. cache/smoke_####.vdb)",
                self.path.display()
            );
        }
        Ok(s)
    }

    /// The files the scene reads, each with what it is: the scene file, every vdb node's
    /// file (a sequence's pattern as written), the environment map, the majorant it loads.
    /// An output must be none of them.
    pub fn inputs(&self) -> Vec<(PathBuf, String)> {
        let mut inputs = vec![(self.path.clone(), "the scene file".to_string())];
        for (name, node) in &self.file.density.nodes {
            if let crate::field::spec::NodeSpec::Vdb(v) = node {
                inputs.push((
                    self.base.join(&v.file),
                    format!("density node '{name}''s file"),
                ));
            }
        }
        if let Some(map) = self.file.environment.as_ref().and_then(|e| e.map.as_ref()) {
            inputs.push((self.base.join(map), "environment.map".into()));
        }
        if let Some(m) = &self.file.render.majorant.load {
            inputs.push((
                self.base.join(m),
                "render.majorant.load (--majorant)".into(),
            ));
        }
        inputs
    }

    /// Applies `edits`, then checks the scene again.
    pub fn edit(&mut self, edits: &Edits) -> Result<()> {
        let r = &mut self.file.render;
        r.spp = edits.spp.unwrap_or(r.spp);
        r.pass_spp = edits.pass_spp.unwrap_or(r.pass_spp);
        r.seed = edits.seed.unwrap_or(r.seed);
        r.max_depth = edits.max_depth.unwrap_or(r.max_depth);
        let camera = &mut self.file.camera;
        camera.resolution = edits.resolution.unwrap_or(camera.resolution);
        self.validate()
    }

    /// Checks the scene again after typed edits (the command line's flags).
    pub fn validate(&self) -> Result<()> {
        self.file
            .validate()
            .with_context(|| format!("scene {}", self.path.display()))
    }

    /// Where the render's image goes: `render.output`, or the scene's name with `.exr`.
    pub fn output_path(&self) -> PathBuf {
        match &self.file.render.output {
            Some(o) => self.base.join(o),
            None => self.path.with_extension("exr"),
        }
    }

    /// A stable hash of everything but `[render]` (how many samples, where the image goes,
    /// the majorant's files may differ between renders of one scene): what partial renders
    /// and cached references key on.
    pub fn content_key(&self) -> Result<String> {
        let mut rest = self.file.clone();
        rest.render = Default::default();
        Ok(format!(
            "{:016x}",
            crate::files::stable_hash(&toml::to_string(&rest)?)
        ))
    }

    /// The scene as TOML (for `--scene-out`).
    pub fn to_toml(&self) -> Result<String> {
        Ok(toml::to_string(&self.file)?)
    }
}
