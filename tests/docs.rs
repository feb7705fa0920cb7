//! The documentation against the code: the generated scene reference and JSON Schema are what
//! the spec types make, every TOML block in the docs (README.md, docs/, and the code's own doc
//! comments) is a scene or tables of one, with only real keys and values of their types, every
//! relative link reaches its file and anchor, and the layers `src/lib.rs` declares hold.

use nulltrack::scene::{Scene, SceneFile, reference};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// README.md and every page under docs/.
fn doc_pages() -> Vec<PathBuf> {
    let mut pages = vec![root().join("README.md")];
    files(&root().join("docs"), "md", &mut pages);
    pages
}

#[test]
fn the_committed_reference_and_schema_are_what_the_spec_types_make() {
    let docs = root().join("docs");
    let stale = reference::stale(&docs);
    assert!(
        stale.is_empty(),
        "{stale:?} are stale: run `cargo run --release -- schema` and commit docs/"
    );
}

#[test]
fn the_reference_lists_every_key_of_every_scene_table() {
    // Every key the schema knows appears in the page as a row, every table as a section.
    let page = reference::markdown();
    let schema = reference::json_schema();
    fn keys(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(o) => {
                if let Some(p) = o.get("properties").and_then(|p| p.as_object()) {
                    out.extend(p.keys().cloned());
                }
                o.values().for_each(|x| keys(x, out));
            }
            serde_json::Value::Array(a) => a.iter().for_each(|x| keys(x, out)),
            _ => {}
        }
    }
    // The scene's own keys are its tables, each a section; every other key a row.
    let tables: Vec<String> = schema["properties"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    for t in &tables {
        assert!(
            page.contains(&format!("## `[{t}]`")),
            "no section for [{t}]"
        );
    }
    let mut all = Vec::new();
    keys(&schema["properties"], &mut all);
    keys(&schema["$defs"], &mut all);
    all.retain(|k| !tables.contains(k));
    for key in [
        "spp",
        "transmittance",
        "precision",
        "extinction",
        "voxel_size",
        "velocity_unit",
    ] {
        assert!(all.iter().any(|k| k == key), "the schema lacks {key}");
    }
    for key in &all {
        assert!(
            page.contains(&format!("| `{key}` |")),
            "no row for key {key}"
        );
    }
    for table in [
        "[camera]",
        "[render.majorant]",
        "[density.nodes.NAME]",
        "[camera.close]",
    ] {
        assert!(
            page.contains(&format!("`{table}")),
            "no section for {table}"
        );
    }
}

#[test]
fn no_module_imports_one_declared_after_it_in_lib_rs() {
    // The layers of docs/architecture.md: lib.rs declares the modules from the ground up.
    let root = root();
    let lib = std::fs::read_to_string(root.join("src/lib.rs")).unwrap();
    let order: Vec<&str> = lib
        .lines()
        .filter_map(|l| l.strip_prefix("pub mod ").or(l.strip_prefix("mod ")))
        .map(|l| l.trim_end_matches(';'))
        .collect();
    assert!(order.len() > 10, "lib.rs declares {order:?}");
    let mut sources = Vec::new();
    files(&root.join("src"), "rs", &mut sources);
    let mut back = Vec::new();
    for path in sources {
        let rel = path.strip_prefix(root.join("src")).unwrap();
        let module = rel
            .iter()
            .next()
            .unwrap()
            .to_string_lossy()
            .trim_end_matches(".rs")
            .to_owned();
        let Some(level) = order.iter().position(|m| *m == module) else {
            continue;
        };
        let text = std::fs::read_to_string(&path).unwrap();
        for line in text.lines().filter(|l| !l.trim_start().starts_with("//")) {
            for (i, _) in line.match_indices("crate::") {
                // `crate::a::...`, or each of `crate::{a::..., b}`.
                let rest = &line[i + 7..];
                let names: Vec<&str> = match rest.strip_prefix('{') {
                    Some(group) => group.split([',', '}']).map(str::trim).collect(),
                    None => vec![rest],
                };
                for name in names {
                    let name: String = name
                        .chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_')
                        .collect();
                    if order
                        .iter()
                        .position(|m| *m == name)
                        .is_some_and(|l| l > level)
                    {
                        back.push(format!("{} uses crate::{name}", rel.display()));
                    }
                }
            }
        }
    }
    assert!(back.is_empty(), "imports that run back up: {back:?}");
}

/// A heading's anchor as GitHub makes it: lower case, punctuation dropped, spaces as dashes.
fn slug(heading: &str) -> String {
    heading
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == '-' || *c == '_' || *c == ' ')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

#[test]
fn every_relative_link_in_the_docs_reaches_its_file_and_anchor() {
    let pages = doc_pages();
    let mut broken = Vec::new();
    for page in &pages {
        let text = std::fs::read_to_string(page).unwrap();
        for (i, _) in text.match_indices("](") {
            let target: String = text[i + 2..]
                .chars()
                .take_while(|c| *c != ')' && !c.is_whitespace())
                .collect();
            if target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let (path, anchor) = target.split_once('#').unwrap_or((&target, ""));
            let file = match path {
                "" => page.clone(),
                p => page.parent().unwrap().join(p),
            };
            if !file.exists() {
                broken.push(format!("{}: {target}", page.display()));
                continue;
            }
            if anchor.is_empty() || file.extension().is_none_or(|e| e != "md") {
                continue;
            }
            let linked = std::fs::read_to_string(&file).unwrap();
            let found = linked.contains(&format!("<a id=\"{anchor}\">"))
                || linked
                    .lines()
                    .filter_map(|l| {
                        l.trim_start_matches('#')
                            .strip_prefix(' ')
                            .filter(|_| l.starts_with('#'))
                    })
                    .any(|h| slug(h) == anchor);
            if !found {
                broken.push(format!("{}: {target} (no such anchor)", page.display()));
            }
        }
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

/// The TOML blocks of a markdown text (```toml fences), or of a Rust file's doc comments.
fn toml_blocks(text: &str, rust: bool) -> Vec<(usize, String)> {
    let mut blocks = Vec::new();
    let mut current: Option<(usize, String)> = None;
    for (n, line) in text.lines().enumerate() {
        let line = match rust {
            true => match line
                .trim_start()
                .strip_prefix("//!")
                .or_else(|| line.trim_start().strip_prefix("///"))
            {
                Some(l) => l.strip_prefix(' ').unwrap_or(l),
                None => continue,
            },
            false => line,
        };
        match &mut current {
            None if line.trim() == "```toml" => current = Some((n + 1, String::new())),
            Some(_) if line.trim() == "```" => blocks.extend(current.take()),
            Some((_, b)) => {
                b.push_str(line);
                b.push('\n');
            }
            None => {}
        }
    }
    assert!(current.is_none(), "an unclosed ```toml block");
    blocks
}

fn files(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            files(&p, ext, out);
        } else if p.extension().is_some_and(|x| x == ext) {
            out.push(p);
        }
    }
}

/// `over` laid over `base`, table by table.
fn overlay(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => overlay(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

#[test]
fn every_toml_block_in_the_docs_is_a_scene_or_tables_of_one() {
    let root = root();
    let sources = doc_pages();
    let mut rust = Vec::new();
    files(&root.join("src"), "rs", &mut rust);
    let base: toml::Table = r#"
        [camera]
        eye = [0.0, -4.0, 0.0]
        target = [0.0, 0.0, 0.0]
        [medium]
        density_scale = 1.0
        [density]
        output = "d"
        [density.nodes.d]
        kind = "constant"
        value = 1.0
    "#
    .parse()
    .unwrap();
    let mut whole_scenes = 0;
    let mut failures = Vec::new();
    for (path, is_rust) in sources
        .iter()
        .map(|p| (p, false))
        .chain(rust.iter().map(|p| (p, true)))
    {
        let text = std::fs::read_to_string(path).unwrap();
        for (line, block) in toml_blocks(&text, is_rust) {
            let at = format!("{}:{line}", path.strip_prefix(&root).unwrap().display());
            let table: toml::Table = match block.parse() {
                Ok(t) => t,
                Err(e) => {
                    failures.push(format!("{at}: not TOML: {e}"));
                    continue;
                }
            };
            let whole = ["camera", "medium", "density"]
                .iter()
                .all(|k| table.contains_key(*k));
            whole_scenes += whole as u32;
            let result = if whole {
                // A whole scene: parsed and checked as `render` would, before any file opens.
                Scene::parse(&block, &root.join("scenes/doc.toml"), &[]).map(|_| ())
            } else {
                let mut scene = base.clone();
                overlay(&mut scene, table);
                serde_path_to_error::deserialize::<_, SceneFile>(toml::Value::Table(scene))
                    .map(|_| ())
                    .map_err(|e| anyhow::anyhow!("key {}: {}", e.path(), e.inner()))
            };
            if let Err(e) = result {
                failures.push(format!("{at}: {e:#}"));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "TOML blocks that are not scenes:\n{}",
        failures.join("\n")
    );
    // The scene format's guide opens with a whole scene: a search that found none would
    // prove nothing.
    assert!(
        whole_scenes >= 1,
        "no whole scene among the docs' TOML blocks"
    );
}
