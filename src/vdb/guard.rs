//! Reading untrusted files where a crash cannot take the renderer down. OpenVDB trusts the
//! sizes a file declares: a leaf buffer whose stored chunk size is patched to a negative
//! number makes it copy past its buffers and corrupt its heap (glibc aborts, SIGSEGV), which
//! no exception mapping can catch. So a program that sets a checker ([`check_files_with`]:
//! the `nulltrack` command sets itself) first reads every file in a child process of that
//! checker; if the child dies of a signal, the file is refused by name and the renderer lives
//! on. If the child read it (or failed with an ordinary error, which the real read then
//! reports), the file is read again here. (A forked child would be cheaper, but TBB's state
//! does not survive a fork: the child can spin for ever.)

use anyhow::{Result, bail};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;

/// The program that checks a file: run as `PROGRAM check-vdb FILE`, it reads the file and
/// exits 0, or 1 on an ordinary error.
static CHECKER: OnceLock<PathBuf> = OnceLock::new();

/// From now on, every `VdbFile::open` first reads the file in a child process of `program`.
pub fn check_files_with(program: PathBuf) {
    let _ = CHECKER.set(program);
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGSEGV => "a segmentation fault",
        libc::SIGABRT => "an abort (memory corruption detected)",
        libc::SIGBUS => "a bus error",
        libc::SIGFPE => "an arithmetic fault",
        libc::SIGILL => "an illegal instruction",
        _ => "a signal",
    }
}

/// Fails if reading `path` crashes OpenVDB (where a checker is set).
pub(super) fn check_in_child(path: &Path) -> Result<()> {
    let Some(program) = CHECKER.get() else {
        return Ok(());
    };
    let status = Command::new(program)
        .arg("check-vdb")
        .arg(path)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        // glibc's report of the corruption is ours to put in words.
        .stderr(Stdio::null())
        .status();
    let status = match status {
        Ok(s) => s,
        Err(e) => bail!(
            "{}: cannot start {} to check it: {e}",
            path.display(),
            program.display()
        ),
    };
    if let Some(sig) = status.signal() {
        bail!(
            "{}: the file is corrupted: reading it made OpenVDB fail with {} (signal {sig}); \
             it was read in a separate process, so nothing else is affected",
            path.display(),
            signal_name(sig)
        );
    }
    Ok(())
}
