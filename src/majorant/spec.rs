//! The majorant as written in a scene (`[render.majorant]`): a kind, and for a grid a source,
//! each with only the keys that apply to it (any other key is refused, naming it), their
//! defaults, and the checks that need nothing but the values (run when the scene is parsed).
//! The table parses itself (the kind and the source choose the keys), so its JSON Schema is
//! written here too ([`MajorantSpec`]'s `JsonSchema`), from the variants' own.
//!
//! ```toml
//! [render.majorant]
//! kind = "grid"
//! source = "progressive"
//! ```

use crate::check::check;
use anyhow::Result;
use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::path::PathBuf;

/// The majorant: its kind (and source), and what every kind shares.
#[derive(Clone, Debug, Default)]
pub struct MajorantSpec {
    pub kind: Kind,
    pub reference: Reference,
    pub load: Option<PathBuf>,
    pub save: Option<PathBuf>,
}

/// `kind`: one value, or a grid of cells.
#[derive(Clone, Debug)]
pub enum Kind {
    Global(GlobalSpec),
    Grid(GridSpec),
}

impl Default for Kind {
    fn default() -> Self {
        Kind::Global(GlobalSpec::default())
    }
}

/// `kind = "global"`: one majorant for the whole medium.
#[derive(Clone, Debug, Default, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GlobalSpec {
    /// A fixed majorant of sigma_t. Default: the graph's bound over the medium (exact for a
    /// pure VDB medium: the tree's own maximum).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f32>,
}

#[derive(Clone, Debug, Default)]
pub struct GridSpec {
    pub resolution: Option<ResolutionSpec>,
    pub source: Source,
}

/// A grid's `source`, each with its own keys.
#[derive(Clone, Debug, Default)]
pub enum Source {
    #[default]
    Bound,
    Bake(BakeSpec),
    Progressive(LearnSpec),
    Fixed(FixedSpec),
}

/// `source = "bake"`: per-cell maxima of the density baked at a voxel size, widened by one
/// voxel (the baked-grid exact majorant).
#[derive(Clone, Debug, Default, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BakeSpec {
    /// The bake's voxel size, in world units. Default: the field's default bake voxel
    /// (`Field::bake_voxel`: a pure VDB medium's own voxels).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub voxel_size: Option<f32>,
}

/// `source = "progressive"`: learned while rendering (see `learn`): a pilot's start, raised
/// between passes where lookups exceed it.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LearnSpec {
    /// The start of a cell where the pilot finds nothing, and the least value of any learned
    /// cell below its cap (> 0: a cell at 0 is never sampled and never learns; cells still at
    /// it are probed until they settle).
    #[serde(default = "default::INITIAL")]
    pub initial: f32,
    /// Density lookups per cell at random points before the first pass (at most 4096),
    /// whose maximum, raised by the rule and capped, is the cell's start; 0: every cell starts
    /// at `initial`, as in the paper. Default: a pure VDB medium starts from its tree's range
    /// (exact); a graph with an axis-aligned VDB input from its maxima at that grid's voxel
    /// lattice and the cells' faces, if that takes at most about 4M lookups in all; otherwise
    /// 64 random lookups per cell, fewer within that budget, at least 4.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pilot: Option<u32>,
    /// How a cell is raised above what a lookup observed.
    #[serde(default)]
    pub rule: RuleKind,
    /// The `relative` rule's factor: a cell goes to `observed * (1 + eps)`.
    #[serde(default = "default::EPS")]
    pub eps: f32,
    /// The `margin` rule's margin: a cell goes to `observed + margin` (sigma_t).
    #[serde(default = "default::MARGIN")]
    pub margin: f32,
    /// The probability, in [0, 1], of a learning lookup per traversed cell still at its
    /// initial guess (until it settles).
    #[serde(default = "default::LEARN_RATE")]
    pub learn_rate: f32,
    /// Raised cells raise their neighbours.
    #[serde(default)]
    pub grow: bool,
    /// Learning never exceeds the cell's bound.
    #[serde(default = "default::CAP")]
    pub cap: bool,
    /// A raised value within this factor of the cap goes to the cap, in (0, 1] (1: never).
    /// Default: 0.25 for a pure VDB medium, whose bound is tight; 1 otherwise, where a loose
    /// bound would cost null collisions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub snap: Option<f32>,
}

/// `source = "fixed"`: every cell at `initial`, never learned (the clamped baseline).
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FixedSpec {
    /// Every cell's value (positive), sigma_t.
    #[serde(default = "default::INITIAL")]
    pub initial: f32,
    /// No cell above its bound.
    #[serde(default = "default::CAP")]
    pub cap: bool,
}

/// How a learned cell is raised above what a lookup observed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum RuleKind {
    /// `observed * (1 + eps)`.
    #[default]
    Relative,
    /// `observed + margin`, the paper's prototype's rule.
    Margin,
}

/// The majorant the per-pass statistics compare with ("bounding": the fraction of visited
/// cells at or above it).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Reference {
    /// `lattice` for a pure VDB medium whose majorant can fall short of it, else `none` (a
    /// majorant that starts at its bound, as a pure VDB's default does, bounds every cell by
    /// construction).
    #[default]
    Auto,
    /// Per cell, the maximum of sigma_t at the finest axis-aligned VDB input's voxel lattice
    /// and the cell's faces: the supremum of a trilinear grid, a lower bound of it for a
    /// graph. (Its former name `exact` is still read; the schema flags it.)
    #[serde(alias = "exact")]
    Lattice,
    /// The interval bound per cell.
    Bound,
    /// No reference, no statistic.
    None,
}

/// A grid resolution: cells along the longest axis, or per axis.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum ResolutionSpec {
    /// Cubic cells, this many along the longest axis.
    Longest(u32),
    /// Cells per axis, `[x, y, z]`.
    Axes([u32; 3]),
}

/// The largest `resolution` a scene may ask for, in cells per axis.
pub const MAX_RESOLUTION: u32 = 1024;

defaults! {
    INITIAL: f32 = 0.01;
    EPS: f32 = 0.1;
    MARGIN: f32 = 0.2;
    LEARN_RATE: f32 = 0.25;
    CAP: bool = true;
}

impl Default for LearnSpec {
    fn default() -> Self {
        toml::from_str("").expect("every key has a default")
    }
}

impl Default for FixedSpec {
    fn default() -> Self {
        toml::from_str("").expect("every key has a default")
    }
}

/// The keys every kind takes.
#[derive(Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
struct Shared {
    /// The majorant the per-pass statistics compare with.
    #[serde(default)]
    reference: Reference,
    /// A majorant grid to start from (`nulltrack learn` or `save` wrote it; the same
    /// resolution and bounds), relative to the scene file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    load: Option<PathBuf>,
    /// Where to write the majorant grid after the render, relative to the scene file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    save: Option<PathBuf>,
}

const SHARED_KEYS: [&str; 3] = ["reference", "load", "save"];
/// The keys a grid takes beside its source's.
const GRID_KEYS: &[&str] = &["resolution"];

/// Moves `keys` (those present) out of `table` into a table of their own.
fn take(table: &mut toml::Table, keys: &[&str]) -> toml::Table {
    keys.iter()
        .filter_map(|k| table.remove(*k).map(|v| (k.to_string(), v)))
        .collect()
}

/// A string key (`kind`, `source`), or its default where absent.
fn tag(table: &mut toml::Table, key: &str, default: &str) -> Result<String, String> {
    match table.remove(key) {
        None => Ok(default.to_string()),
        Some(toml::Value::String(s)) => Ok(s),
        Some(v) => Err(format!("key '{key}' must be a string, got {v}")),
    }
}

/// `rest` as `T`, whose fields are the only keys `what` takes beside the shared ones; an
/// error names the key.
fn variant<T: serde::de::DeserializeOwned>(
    rest: toml::Table,
    what: &str,
    also: &[&str],
) -> Result<T, String> {
    serde_path_to_error::deserialize(toml::Value::Table(rest)).map_err(|e| {
        let message = e.inner().message().trim_end().to_string();
        let shared = [also, &SHARED_KEYS[..]].concat().join(", ");
        match message
            .strip_prefix("unknown field `")
            .and_then(|m| m.split_once('`'))
        {
            Some((key, takes)) => {
                let takes = match takes.trim_start_matches(", ") {
                    "there are no fields" => String::new(),
                    t => {
                        let t = t
                            .trim_start_matches("expected ")
                            .trim_start_matches("one of ");
                        format!("{}, ", t.replace('`', ""))
                    }
                };
                format!("key '{key}' does not apply to {what}, which takes {takes}{shared}")
            }
            None => format!("key '{}': {message}", e.path()),
        }
    })
}

/// A grid source without keys of its own.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NoKeys {}

impl MajorantSpec {
    fn from_table(mut t: toml::Table) -> Result<MajorantSpec, String> {
        let shared: Shared = Shared::deserialize(toml::Value::Table(take(&mut t, &SHARED_KEYS)))
            .map_err(|e| e.message().to_string())?;
        let kind = match tag(&mut t, "kind", "global")?.as_str() {
            "global" => Kind::Global(variant(t, "kind = \"global\"", &[])?),
            "grid" => {
                let resolution = match t.remove("resolution") {
                    Some(v) => Some(
                        ResolutionSpec::deserialize(v)
                            .map_err(|_| "key 'resolution' must be a number or [x, y, z]")?,
                    ),
                    None => None,
                };
                let source = tag(&mut t, "source", "bound")?;
                let what = format!("kind = \"grid\", source = \"{source}\"");
                let source = match source.as_str() {
                    "bound" => variant::<NoKeys>(t, &what, GRID_KEYS).map(|_| Source::Bound)?,
                    "bake" => Source::Bake(variant(t, &what, GRID_KEYS)?),
                    "progressive" => Source::Progressive(variant(t, &what, GRID_KEYS)?),
                    "fixed" => Source::Fixed(variant(t, &what, GRID_KEYS)?),
                    s => {
                        return Err(format!(
                            "key 'source' is \"{s}\": expected \"bound\", \"bake\", \
                             \"progressive\" or \"fixed\""
                        ));
                    }
                };
                Kind::Grid(GridSpec { resolution, source })
            }
            k => {
                return Err(format!(
                    "key 'kind' is \"{k}\": expected \"global\" or \"grid\""
                ));
            }
        };
        Ok(MajorantSpec {
            kind,
            reference: shared.reference,
            load: shared.load,
            save: shared.save,
        })
    }

    fn to_table(&self) -> Result<toml::Table, toml::ser::Error> {
        let shared = Shared {
            reference: self.reference,
            load: self.load.clone(),
            save: self.save.clone(),
        };
        let mut t = toml::Table::new();
        let mut put = |k: &str, v: &str| t.insert(k.into(), toml::Value::String(v.into()));
        let own = match &self.kind {
            Kind::Global(g) => {
                put("kind", "global");
                own_keys(g)?
            }
            Kind::Grid(g) => {
                put("kind", "grid");
                let own = match &g.source {
                    Source::Bound => {
                        put("source", "bound");
                        toml::Table::new()
                    }
                    Source::Bake(b) => {
                        put("source", "bake");
                        own_keys(b)?
                    }
                    Source::Progressive(l) => {
                        put("source", "progressive");
                        own_keys(l)?
                    }
                    Source::Fixed(f) => {
                        put("source", "fixed");
                        own_keys(f)?
                    }
                };
                if let Some(r) = g.resolution {
                    t.insert("resolution".into(), toml::Value::try_from(r)?);
                }
                own
            }
        };
        t.extend(own);
        t.extend(toml::Table::try_from(shared)?);
        Ok(t)
    }
}

/// The keys of `spec` whose values are not the defaults: a scene written out names only what
/// it chose, so that `--set` can change its source without meeting keys it never wrote.
fn own_keys<T: Serialize + Default>(spec: &T) -> Result<toml::Table, toml::ser::Error> {
    let defaults = toml::Table::try_from(T::default())?;
    let mut t = toml::Table::try_from(spec)?;
    t.retain(|k, v| defaults.get(k) != Some(v));
    Ok(t)
}

impl JsonSchema for MajorantSpec {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "MajorantSpec".into()
    }

    /// One object per kind and source: the tags that choose it, its own keys and the shared
    /// ones, as `from_table` reads them.
    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let shared = Shared::json_schema(generator);
        // `resolution` is a grid's own key, parsed by hand with the tags: its doc is here,
        // from the constants of the rule.
        use super::grid::{DEFAULT_CELLS, VOXELS_PER_CELL};
        let mut resolution = generator.subschema_for::<Option<ResolutionSpec>>();
        let doc = format!(
            "Cells along the longest axis (cubic cells), or per axis `[x, y, z]`, at most \
             {MAX_RESOLUTION} an axis and {} in all. Default: cells of {VOXELS_PER_CELL} voxels \
             of the finest VDB input, at most {DEFAULT_CELLS} along an axis; {DEFAULT_CELLS} \
             along the longest axis without VDB inputs (`grid::default_resolution`).",
            super::build::MAX_CELLS
        );
        resolution.insert("description".into(), doc.into());
        let grid = json_schema!({ "properties": { "resolution": resolution } });
        let bound = json_schema!({
            "description": "`source = \"bound\"`: an interval bound of sigma_t per cell (interval \
                arithmetic over the density graph, down to the VDB trees' maxima)."
        });
        let global = ("kind", "global", true);
        let tags = |source: &'static str| {
            [
                ("kind", "grid", false),
                ("source", source, source == "bound"),
            ]
        };
        json_schema!({
            "description": "The majorant: one value (`kind = \"global\"`) or a grid of cells \
                walked by DDA (`kind = \"grid\"`), whose values come from a `source`. Under \
                motion blur `bound` and `bake` bound the blurred medium.",
            "oneOf": [
                variant_schema(&[global], &[GlobalSpec::json_schema(generator), shared.clone()]),
                variant_schema(&tags("bound"), &[bound, grid.clone(), shared.clone()]),
                variant_schema(&tags("bake"), &[BakeSpec::json_schema(generator), grid.clone(), shared.clone()]),
                variant_schema(&tags("progressive"), &[LearnSpec::json_schema(generator), grid.clone(), shared.clone()]),
                variant_schema(&tags("fixed"), &[FixedSpec::json_schema(generator), grid, shared]),
            ]
        })
    }
}

/// An object of `tags` (key, value, whether it is the key's default) and the properties of
/// `parts`, the first one's description its own; no other key.
fn variant_schema(tags: &[(&str, &str, bool)], parts: &[Schema]) -> Schema {
    let mut properties = serde_json::Map::new();
    let mut required = Vec::new();
    for &(key, value, default) in tags {
        let mut tag = json_schema!({ "type": "string", "const": value });
        if default {
            tag.insert("default".into(), value.into());
        } else {
            required.push(serde_json::Value::from(key));
        }
        properties.insert(key.into(), tag.into());
    }
    for part in parts {
        if let Some(p) = part.get("properties").and_then(|p| p.as_object()) {
            properties.extend(p.clone());
        }
        if let Some(r) = part.get("required").and_then(|r| r.as_array()) {
            required.extend(r.iter().cloned());
        }
    }
    let mut v = json_schema!({
        "type": "object",
        "properties": properties,
        "additionalProperties": false,
    });
    if let Some(d) = parts.first().and_then(|p| p.get("description")) {
        v.insert("description".into(), d.clone());
    }
    if !required.is_empty() {
        v.insert("required".into(), required.into());
    }
    v
}

impl<'de> Deserialize<'de> for MajorantSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        MajorantSpec::from_table(toml::Table::deserialize(d)?).map_err(D::Error::custom)
    }
}

impl Serialize for MajorantSpec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.to_table()
            .map_err(serde::ser::Error::custom)?
            .serialize(s)
    }
}

impl MajorantSpec {
    /// A grid majorant from `source`, every other key at its default.
    pub fn grid(source: Source) -> MajorantSpec {
        MajorantSpec {
            kind: Kind::Grid(GridSpec {
                resolution: None,
                source,
            }),
            ..Default::default()
        }
    }

    /// The grid's spec, if the majorant is a grid.
    pub fn grid_spec(&self) -> Option<&GridSpec> {
        match &self.kind {
            Kind::Grid(g) => Some(g),
            Kind::Global(_) => None,
        }
    }

    /// The learning grid's spec, if the majorant learns.
    pub fn learn_spec(&self) -> Option<&LearnSpec> {
        match self.grid_spec().map(|g| &g.source) {
            Some(Source::Progressive(l)) => Some(l),
            _ => None,
        }
    }

    /// Checks every key's value on its own (what depends on the medium is checked when the
    /// majorant is built).
    pub fn validate(&self) -> Result<()> {
        const K: &str = "render.majorant";
        let positive_initial = |v: f32| {
            check(
                v > 0.0 && v.is_finite(),
                &format!("{K}.initial"),
                "positive (a cell at 0 is never sampled and never learns)",
                v,
            )
        };
        let grid = match &self.kind {
            Kind::Global(g) => {
                if let Some(v) = g.value {
                    check(
                        v.is_finite() && v >= 0.0,
                        &format!("{K}.value"),
                        "finite and non-negative",
                        v,
                    )?;
                }
                return Ok(());
            }
            Kind::Grid(g) => g,
        };
        if let Some(r) = grid.resolution {
            let axes = match r {
                ResolutionSpec::Longest(n) => [n; 3],
                ResolutionSpec::Axes(a) => a,
            };
            check(
                axes.iter().all(|n| (1..=MAX_RESOLUTION).contains(n)),
                &format!("{K}.resolution"),
                "between 1 and 1024 cells per axis",
                r,
            )?;
        }
        match &grid.source {
            Source::Bound => Ok(()),
            Source::Bake(b) => match b.voxel_size {
                Some(h) => check(
                    h > 0.0 && h.is_finite(),
                    &format!("{K}.voxel_size"),
                    "positive",
                    h,
                ),
                None => Ok(()),
            },
            Source::Fixed(f) => positive_initial(f.initial),
            Source::Progressive(l) => {
                positive_initial(l.initial)?;
                if let Some(p) = l.pilot {
                    check(
                        p <= 4096,
                        &format!("{K}.pilot"),
                        "at most 4096 lookups per cell",
                        p,
                    )?;
                }
                for (key, v) in [("eps", l.eps), ("margin", l.margin)] {
                    check(
                        v >= 0.0 && v.is_finite(),
                        &format!("{K}.{key}"),
                        "finite and non-negative",
                        v,
                    )?;
                }
                check(
                    (0.0..=1.0).contains(&l.learn_rate),
                    &format!("{K}.learn_rate"),
                    "within [0, 1]",
                    l.learn_rate,
                )?;
                if let Some(s) = l.snap {
                    check(
                        s > 0.0 && s <= 1.0,
                        &format!("{K}.snap"),
                        "within (0, 1]",
                        s,
                    )?;
                }
                Ok(())
            }
        }
    }
}
