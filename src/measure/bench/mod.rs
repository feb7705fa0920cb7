//! `nulltrack bench`: timings printed as ratios against a baseline run in the same process,
//! one benchmark per file.

pub mod accuracy;
pub mod graph;
pub mod ladder;
pub mod load;
pub mod lookups;
pub mod majorants;
pub mod scaling;
pub mod transmittance;

/// The process's peak resident memory (Linux `VmHWM`), 0 where unknown.
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
            line.split_whitespace().nth(1)?.parse::<u64>().ok()
        })
        .map_or(0, |kb| kb * 1024)
}

/// Resets the process's peak resident memory (Linux `clear_refs`), so that [`peak_rss_bytes`]
/// reads the peak from here on.
pub fn reset_peak_rss() {
    // Freed memory first handed back to the system (glibc keeps it otherwise): what was
    // resident for an earlier step (a bake) is not counted in the next.
    // SAFETY: malloc_trim only releases free heap memory.
    unsafe { libc::malloc_trim(0) };
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// A flag never set: benchmarks run to the end.
pub fn never() -> std::sync::atomic::AtomicBool {
    std::sync::atomic::AtomicBool::new(false)
}
