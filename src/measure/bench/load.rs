//! `bench load`: what opening a file costs, in this process: the checking child's work (the
//! grids' structure and every leaf record's sizes), nulltrack's read (float grids held at
//! full precision, at half and at fp8) and OpenVDB's own read of the same grids, each with
//! its peak memory.

use super::{peak_rss_bytes, reset_peak_rss};
use crate::measure::report::Report;
use crate::vdb::{Precision, Reader, VdbFile};
use anyhow::Result;
use std::path::Path;
use std::time::Instant;

/// Medians of `runs` runs of each step over `grids` of `file` (all grids if none named).
pub fn run(file: &Path, grids: &[String], runs: usize) -> Result<Report> {
    if runs == 0 {
        anyhow::bail!("the load benchmark needs at least one run");
    }
    let grids = (!grids.is_empty()).then_some(grids);
    let size = std::fs::metadata(file)
        .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?
        .len();
    let mut report = Report::default();
    report.text(format!(
        "{} ({:.1} MiB), {}; medians of {runs} runs, {} threads",
        file.display(),
        size as f64 / (1 << 20) as f64,
        grids.map_or("every grid".into(), |g| format!("grids {}", g.join(", "))),
        rayon::current_num_threads()
    ));
    report.header(&["step", "seconds", "peak MiB"]);
    type Step<'a> = (&'a str, Box<dyn Fn() -> Result<()> + 'a>);
    let ours = |p| move || VdbFile::open_unchecked(file, grids, Reader::Nulltrack(p)).map(drop);
    let steps: [Step; 5] = [
        (
            "check (the child's: structure, record sizes)",
            Box::new(|| VdbFile::check(file, grids)),
        ),
        (
            "nulltrack's read (walk, parallel decode)",
            Box::new(ours(Precision::Full)),
        ),
        (
            "nulltrack's read at half precision",
            Box::new(ours(Precision::Half)),
        ),
        (
            "nulltrack's read at fp8 precision",
            Box::new(ours(Precision::Fp8)),
        ),
        (
            "OpenVDB's read",
            Box::new(|| VdbFile::open_unchecked(file, grids, Reader::OpenVdb).map(drop)),
        ),
    ];
    let mut seconds = [0.0; 5];
    for (i, (label, step)) in steps.iter().enumerate() {
        let (mut times, mut peaks) = (Vec::new(), Vec::new());
        for _ in 0..runs {
            reset_peak_rss();
            let t = Instant::now();
            step()?;
            times.push(t.elapsed().as_secs_f64());
            peaks.push(peak_rss_bytes());
        }
        times.sort_by(f64::total_cmp);
        peaks.sort_unstable();
        seconds[i] = times[runs / 2];
        report.row(&[
            label.to_string(),
            format!("{:.3}", seconds[i]),
            format!("{:.0}", peaks[runs / 2] as f64 / (1 << 20) as f64),
        ]);
    }
    report.end_table();
    report.text(format!(
        "Opening as the renderer does (check + read): {:.2}x OpenVDB's read.",
        (seconds[0] + seconds[1]) / seconds[4]
    ));
    Ok(report)
}
