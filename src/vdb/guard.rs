//! Reading untrusted files where a crash cannot take the renderer down. OpenVDB trusts the
//! sizes a file declares: a leaf buffer whose stored chunk size is patched to a negative
//! number makes it copy past its buffers and corrupt its heap (glibc aborts, SIGSEGV), which
//! no exception mapping can catch, and a damaged topology can make it allocate without end.
//! So a program that sets a checker ([`check_files_with`]: the `nulltrack` command sets
//! itself) first reads every file in a child process of that checker, whose address space is
//! capped at three quarters of the machine's memory; if the child dies of a signal, the file
//! is refused by name and the renderer lives on; if it fails with an ordinary error (running
//! out of its memory is one), that error is the file's. If the child read it, the file is read
//! again here. (A forked child would be cheaper, but TBB's state does not survive a fork: the
//! child can spin for ever.)

use anyhow::{Result, bail};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;

/// The program that checks a file, and the arguments it takes first: run as `PROGRAM
/// [ARGS]... check-vdb FILE [--grid NAME]...`, it reads the file (the grids named, or all)
/// and exits 0, or 1 on an ordinary error, its message on stderr's last line after `error: `.
static CHECKER: OnceLock<(PathBuf, Vec<String>)> = OnceLock::new();

/// From now on, every `VdbFile::open` first reads the file in a child process of `program`
/// (`nulltrack` itself; the Python module's interpreter, with `-m nulltrack._check`).
pub fn check_files_with(program: PathBuf, args: Vec<String>) {
    let _ = CHECKER.set((program, args));
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGSEGV => "a segmentation fault",
        libc::SIGABRT => "an abort (memory corrupted or exhausted)",
        libc::SIGBUS => "a bus error",
        libc::SIGFPE => "an arithmetic fault",
        libc::SIGILL => "an illegal instruction",
        _ => "a signal",
    }
}

/// The child's address-space limit: three quarters of physical memory (none if unknown).
fn memory_cap() -> Option<u64> {
    // SAFETY: sysconf has no preconditions.
    let (pages, size) = unsafe {
        (
            libc::sysconf(libc::_SC_PHYS_PAGES),
            libc::sysconf(libc::_SC_PAGESIZE),
        )
    };
    (pages > 0 && size > 0).then(|| pages as u64 * size as u64 / 4 * 3)
}

/// Fails if reading `path` (its `grids`, or all) crashes OpenVDB or fails (where a checker is
/// set): the checker's `check` command (`check-vdb`; `check-usd` reads a USD stage, whose
/// reader aborts on some damaged files).
pub(crate) fn check_in_child(check: &str, path: &Path, grids: Option<&[String]>) -> Result<()> {
    use std::os::unix::process::CommandExt;
    let Some((program, args)) = CHECKER.get() else {
        return Ok(());
    };
    let mut command = Command::new(program);
    command.args(args).arg(check).arg(path);
    for g in grids.unwrap_or(&[]) {
        command.arg("--grid").arg(g);
    }
    command
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    if let Some(cap) = memory_cap() {
        let limit = libc::rlimit {
            rlim_cur: cap,
            rlim_max: cap,
        };
        // SAFETY: setrlimit is async-signal-safe and touches only the child's own limits.
        unsafe {
            command.pre_exec(move || {
                libc::setrlimit(libc::RLIMIT_AS, &limit);
                Ok(())
            });
        }
    }
    let out = match command.output() {
        Ok(out) => out,
        Err(e) => bail!(
            "{}: cannot start {} to check it: {e}",
            path.display(),
            program.display()
        ),
    };
    if let Some(sig @ (libc::SIGINT | libc::SIGTERM)) = out.status.signal() {
        bail!(
            "{}: reading it was interrupted (signal {sig})",
            path.display()
        );
    }
    if let Some(sig) = out.status.signal() {
        bail!(
            "{}: the file is corrupted: reading it made OpenVDB fail with {} (signal {sig}); \
             it was read in a separate process, so nothing else is affected",
            path.display(),
            signal_name(sig)
        );
    }
    if !out.status.success() {
        // The child's own message (it names the file): glibc's words after a crash are not
        // passed on, an ordinary error is.
        let err = String::from_utf8_lossy(&out.stderr);
        let line = err
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("");
        match line.strip_prefix("error: ") {
            Some(message) => bail!("{message}"),
            None => bail!(
                "{}: the file could not be read ({})",
                path.display(),
                out.status
            ),
        }
    }
    Ok(())
}
