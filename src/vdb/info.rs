//! `nulltrack info`: a file's grid inventory, as a readable table or as JSON for scripts.

use crate::vdb::{FileInfo, GridInfo, MetaEntry};
use serde_json::{Value, json};
use std::fmt::Write;

fn fmt_g(v: f64) -> String {
    if v == 0.0 || (1e-3..1e5).contains(&v.abs()) {
        format!("{}", (v * 1e6).round() / 1e6)
    } else {
        format!("{v:.4e}")
    }
}

fn index_box(g: &GridInfo) -> String {
    if g.empty {
        return "empty".into();
    }
    let (a, b) = (g.index_min, g.index_max);
    format!("[{},{},{}]->[{},{},{}]", a.x, a.y, a.z, b.x, b.y, b.z)
}

fn range(g: &GridInfo) -> String {
    if g.has_range {
        format!("{} .. {}", fmt_g(g.range.min), fmt_g(g.range.max))
    } else {
        "-".into()
    }
}

fn voxel_size(g: &GridInfo) -> String {
    let v = g.voxel_size;
    if (v.x - v.y).abs() <= 1e-6 * v.x.abs() && (v.x - v.z).abs() <= 1e-6 * v.x.abs() {
        fmt_g(v.x)
    } else {
        format!("{} {} {}", fmt_g(v.x), fmt_g(v.y), fmt_g(v.z))
    }
}

fn meta_lines(out: &mut String, indent: &str, meta: &[MetaEntry]) {
    for m in meta {
        let _ = writeln!(out, "{indent}{}: {} ({})", m.key, m.value, m.type_name);
    }
}

/// A table with one row per grid, then each grid's transform and metadata.
pub fn table(info: &FileInfo) -> String {
    let header = [
        "name",
        "type",
        "class",
        "active voxels",
        "voxel size",
        "index box",
        "value range",
    ];
    let rows: Vec<[String; 7]> = info
        .grids
        .iter()
        .map(|g| {
            [
                g.name.clone(),
                g.type_label(),
                g.grid_class.clone(),
                g.active_voxels.to_string(),
                voxel_size(g),
                index_box(g),
                range(g),
            ]
        })
        .collect();
    let mut widths = header.map(str::len);
    for row in &rows {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.len());
        }
    }
    let mut out = format!(
        "{} (VDB {}), {} grids\n",
        info.path,
        info.version,
        info.grids.len()
    );
    let line = |out: &mut String, cells: &[String]| {
        let parts: Vec<String> = cells
            .iter()
            .zip(widths)
            .map(|(c, w)| format!("{c:<w$}"))
            .collect();
        let _ = writeln!(out, "  {}", parts.join("  ").trim_end());
    };
    line(&mut out, &header.map(String::from));
    for row in &rows {
        line(&mut out, row);
    }
    for g in &info.grids {
        let _ = writeln!(out, "\n{}:", g.name);
        if !g.empty {
            let (a, b) = (g.world_min, g.world_max);
            let _ = writeln!(
                out,
                "  world box: ({}, {}, {}) -> ({}, {}, {})",
                fmt_g(a.x),
                fmt_g(a.y),
                fmt_g(a.z),
                fmt_g(b.x),
                fmt_g(b.y),
                fmt_g(b.z)
            );
        }
        let kind = if g.linear {
            "affine"
        } else {
            "non-linear (affine part shown)"
        };
        let _ = writeln!(out, "  index to world ({kind}, row vectors):");
        for r in g.index_to_world.chunks(4) {
            let cells: Vec<String> = r.iter().map(|v| fmt_g(*v)).collect();
            let _ = writeln!(out, "    [{}]", cells.join(", "));
        }
        meta_lines(&mut out, "  ", &g.metadata);
    }
    if !info.metadata.is_empty() {
        out.push_str("\nfile metadata:\n");
        meta_lines(&mut out, "  ", &info.metadata);
    }
    out
}

fn meta_json(meta: &[MetaEntry]) -> Value {
    meta.iter()
        .map(|m| {
            (
                m.key.clone(),
                json!({"type": m.type_name, "value": m.value}),
            )
        })
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// The same inventory as JSON.
pub fn json(info: &FileInfo) -> Value {
    let grids: Vec<Value> = info
        .grids
        .iter()
        .map(|g| {
            let v3 = |v: crate::vdb::Coord3| json!([v.x, v.y, v.z]);
            json!({
                "name": g.name,
                "value_type": g.value_type,
                "stored_as_half": g.stored_as_half,
                "class": g.grid_class,
                "active_voxels": g.active_voxels,
                "empty": g.empty,
                "voxel_size": [g.voxel_size.x, g.voxel_size.y, g.voxel_size.z],
                "index_to_world": g.index_to_world,
                "linear": g.linear,
                "index_bbox": if g.empty { Value::Null } else { json!([v3(g.index_min), v3(g.index_max)]) },
                "world_bbox": if g.empty { Value::Null } else {
                    json!([[g.world_min.x, g.world_min.y, g.world_min.z],
                           [g.world_max.x, g.world_max.y, g.world_max.z]]) },
                "min": if g.has_range { json!(g.range.min) } else { Value::Null },
                "max": if g.has_range { json!(g.range.max) } else { Value::Null },
                "metadata": meta_json(&g.metadata),
            })
        })
        .collect();
    json!({
        "path": info.path,
        "version": info.version,
        "grids": grids,
        "metadata": meta_json(&info.metadata),
    })
}
