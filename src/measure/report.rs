//! A benchmark's output: lines of text and markdown tables, printed as they come and, with
//! `nulltrack bench ... --report FILE`, written as a markdown file that says what made it
//! (the command, the commit, the machine, the date), so that a re-run regenerates the table a
//! page links to instead of someone rewriting its digits.

use anyhow::{Context, Result};
use std::fmt::Write as _;
use std::path::Path;

/// What a benchmark printed, kept to be written.
#[derive(Default)]
pub struct Report {
    markdown: String,
}

impl Report {
    /// A paragraph: printed, and kept.
    pub fn text(&mut self, line: impl AsRef<str>) {
        let line = line.as_ref();
        println!("{line}");
        let _ = writeln!(self.markdown, "{line}\n");
    }

    /// A table's header: printed, and kept; rows follow with [`Report::row`].
    pub fn header(&mut self, columns: &[&str]) {
        self.emit(&format!("| {} |", columns.join(" | ")));
        self.emit(&format!("|{}", "---|".repeat(columns.len())));
    }

    /// A row of the table last begun.
    pub fn row(&mut self, cells: &[String]) {
        self.emit(&format!("| {} |", cells.join(" | ")));
    }

    /// Ends a table (a blank line before what follows).
    pub fn end_table(&mut self) {
        println!();
        self.markdown.push('\n');
    }

    fn emit(&mut self, line: &str) {
        println!("{line}");
        self.markdown.push_str(line);
        self.markdown.push('\n');
    }

    /// Writes the report to `path` (markdown) under a heading `title` and a line of where it
    /// comes from.
    pub fn write(&self, path: &Path, title: &str) -> Result<()> {
        let command: Vec<String> = std::env::args()
            .enumerate()
            .map(|(i, a)| if i == 0 { "nulltrack".into() } else { a })
            .collect();
        let text = format!(
            "# {title}\n\n<!-- Written by `{}`: run it again to regenerate this file. -->\n\n\
             Commit {}, {}, {} (UTC).\n\n{}",
            command.join(" "),
            commit(),
            machine(),
            today(),
            self.markdown.trim_end()
        ) + "\n";
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        crate::files::atomic::write_atomic(path, |tmp| Ok(std::fs::write(tmp, &text)?))
            .with_context(|| format!("cannot write the report {}", path.display()))?;
        println!("wrote {}", path.display());
        Ok(())
    }
}

/// The checkout's commit (`-dirty` with uncommitted changes), or "unknown" outside one.
fn commit() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
    };
    match git(&["rev-parse", "--short=10", "HEAD"]) {
        Some(c) => match git(&["status", "--porcelain", "--untracked-files=no"]) {
            Some(s) if !s.is_empty() => format!("{c}-dirty"),
            _ => c,
        },
        None => "unknown".into(),
    }
}

/// The CPU's model, its threads and the memory.
fn machine() -> String {
    let read = |p| std::fs::read_to_string(p).unwrap_or_default();
    let cpuinfo = read("/proc/cpuinfo");
    let cpu = cpuinfo
        .lines()
        .find_map(|l| {
            l.strip_prefix("model name")?
                .split_once(':')
                .map(|(_, m)| m.trim())
        })
        .unwrap_or("an unknown CPU");
    let threads = std::thread::available_parallelism().map_or(0, |n| n.get());
    let meminfo = read("/proc/meminfo");
    let kib: u64 = meminfo
        .lines()
        .find_map(|l| {
            l.strip_prefix("MemTotal:")?
                .trim()
                .split(' ')
                .next()?
                .parse()
                .ok()
        })
        .unwrap_or(0);
    format!(
        "{cpu}, {threads} threads, {:.0} GiB",
        kib as f64 / (1u64 << 20) as f64
    )
}

/// Today's date, `YYYY-MM-DD` (UTC).
fn today() -> String {
    date_of(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
    )
}

/// The date of a Unix time, by the civil-from-days algorithm (Hinnant).
fn date_of(secs: u64) -> String {
    let z = (secs / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + (month <= 2) as i64;
    format!("{year:04}-{month:02}-{day:02}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_keeps_its_text_and_tables_as_markdown() {
        let mut r = Report::default();
        r.text("two rows");
        r.header(&["a", "b"]);
        r.row(&["1".into(), "2".into()]);
        r.end_table();
        assert_eq!(
            r.markdown,
            "two rows\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n"
        );
    }

    #[test]
    fn unix_times_are_the_calendar_dates_of_their_day() {
        // Leap days of a century divisible by 400 and the day after one that is not.
        for (secs, date) in [
            (0, "1970-01-01"),
            (951_782_400, "2000-02-29"),
            (1_798_156_800 + 86_399, "2026-12-25"),
            (4_107_542_400, "2100-03-01"),
        ] {
            assert_eq!(date_of(secs), date, "{secs}");
        }
    }
}
