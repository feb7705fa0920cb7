//! The majorant as written in a scene (`[render.majorant]`): a kind, and for a grid a source,
//! each with only the keys that apply to it (any other key is refused, naming it), their
//! defaults, and the checks that need nothing but the values (run when the scene is parsed).
//!
//! ```toml
//! [render.majorant]
//! kind = "grid"               # "global" | "grid" ["global"]
//! source = "progressive"      # grid only: "bound" | "bake" | "progressive" | "fixed" ["bound"]
//! ```
//! Keys (defaults in brackets):
//! - every kind: `reference`, the majorant the statistics compare with: `lattice` (per cell,
//!   the maximum of sigma_t at the finest axis-aligned VDB input's voxel lattice and the
//!   cell's faces: the supremum of a trilinear grid, a lower bound of it for a graph),
//!   `bound`, `none`, or `auto` (`lattice` for a pure VDB medium whose majorant can fall
//!   short of it, else `none`: a majorant that starts at its bound, as the default one of a
//!   pure VDB does, bounds every cell by construction) [`auto`]; `load`, `save`: a grid to
//!   start from / to write after the render;
//! - `kind = "global"`: one value; `value`, a fixed majorant of sigma_t [the graph's bound:
//!   exact for VDBs];
//! - `kind = "grid"`: cells over the medium's bounds; `resolution`, cells along the longest
//!   axis or [x, y, z] [4 voxels of the finest VDB input per cell, at most 64 along an axis;
//!   64 along the longest without VDB inputs]; and a `source`:
//!   - `bound`: an interval bound per cell;
//!   - `bake`: per-cell maxima of the density baked at `voxel_size` [the field's default bake
//!     voxel size, `Field::bake_voxel`], widened by one voxel;
//!   - `progressive`: learned. `initial`: the start of a cell where the pilot finds nothing,
//!     and the least value of any learned cell below its cap (> 0: a cell at 0 is never
//!     sampled and never learns; cells still at it are probed until they settle, see
//!     `learn`) [0.01]; `pilot`: density lookups
//!     per cell at random points before the first pass, whose maximum, raised by the rule
//!     and capped, is the cell's start; 0: every cell starts at `initial`, as in the paper [a
//!     pure VDB medium starts from its tree's range (exact); a graph with an axis-aligned VDB
//!     input from its maxima at that grid's voxel lattice and the cells' faces, if that takes
//!     at most about 4M lookups in all; otherwise 64 random lookups per cell, fewer within
//!     that budget, at least 4]; `rule`: `relative` (`observed * (1 + eps)`) or `margin`
//!     (`observed + margin`) [`relative`], `eps` [0.1], `margin` [0.2]; `learn_rate`: the
//!     probability of a learning lookup per traversed cell still at its initial guess
//!     (until it settles) [0.25]; `grow`: raised cells raise their neighbours [false];
//!     `cap`: learning never exceeds the bound [true]; `snap`: a raised value within this
//!     factor of the cap goes to the cap (1: never) [0.25 for a pure VDB medium, whose bound
//!     is tight; 1 otherwise, where a loose bound would cost null collisions];
//!   - `fixed`: every cell at `initial` [0.01], never learned (the clamped baseline), no
//!     higher than the bound where `cap` [true].

use crate::check::check;
use anyhow::Result;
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

#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GlobalSpec {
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

#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BakeSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub voxel_size: Option<f32>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LearnSpec {
    #[serde(default = "initial")]
    pub initial: f32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pilot: Option<u32>,
    #[serde(default)]
    pub rule: RuleKind,
    #[serde(default = "eps")]
    pub eps: f32,
    #[serde(default = "margin")]
    pub margin: f32,
    #[serde(default = "learn_rate")]
    pub learn_rate: f32,
    #[serde(default)]
    pub grow: bool,
    #[serde(default = "yes")]
    pub cap: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub snap: Option<f32>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FixedSpec {
    #[serde(default = "initial")]
    pub initial: f32,
    #[serde(default = "yes")]
    pub cap: bool,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RuleKind {
    #[default]
    Relative,
    Margin,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Reference {
    #[default]
    Auto,
    /// Called `exact` before it was named for what it is.
    #[serde(alias = "exact")]
    Lattice,
    Bound,
    None,
}

/// A grid resolution: cells along the longest axis, or per axis.
#[derive(Clone, Copy, Debug, Deserialize, Serialize)]
#[serde(untagged)]
pub enum ResolutionSpec {
    Longest(u32),
    Axes([u32; 3]),
}

/// Cells per axis are refused past this.
pub const MAX_CELLS_PER_AXIS: u32 = 1024;

fn initial() -> f32 {
    0.01
}
fn eps() -> f32 {
    0.1
}
fn margin() -> f32 {
    0.2
}
fn learn_rate() -> f32 {
    0.25
}
fn yes() -> bool {
    true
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

/// The keys every kind takes, and the grid's own.
#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct Shared {
    #[serde(default)]
    reference: Reference,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    load: Option<PathBuf>,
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
                axes.iter().all(|n| (1..=MAX_CELLS_PER_AXIS).contains(n)),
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
