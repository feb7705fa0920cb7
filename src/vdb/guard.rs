//! Reading untrusted files where a crash cannot take the renderer down. OpenVDB trusts the
//! sizes a file declares: a leaf buffer whose stored chunk size is patched to a negative
//! number makes it copy past its buffers and corrupt its heap (glibc aborts, SIGSEGV), which
//! no exception mapping can catch, and a damaged topology can make it allocate without end.
//! So a program that sets a checker ([`check_files_with`]: the `nulltrack` command sets
//! itself) first reads every file in a child process of that checker, whose address space is
//! capped at three quarters of the machine's memory; if the child dies of a signal, the file
//! is refused by name and the renderer lives on; if it fails with an ordinary error (running
//! out of its memory is one), that error is the file's. If the child read it, the file is read
//! again here.
//!
//! Such a child is a whole program's start (loading and initialising OpenVDB's libraries: 31
//! ms of a 1 s render on the shipped smoke). So `nulltrack` forks a *zygote* first thing,
//! before it starts a thread and before OpenVDB, TBB or USD runs ([`fork_checker`]), and each
//! check is a worker the zygote forks: it inherits the loaded libraries and starts TBB
//! afresh, where a fork of the renderer itself could not (TBB's state does not survive a
//! fork: the child can spin for ever). The zygote and its workers die with the renderer
//! (`PR_SET_PDEATHSIG`), Ctrl-C ends the worker (the renderer hears the signal) but not the
//! zygote, and the renderer's requests cannot kill it with SIGPIPE. Where the zygote is gone
//! (or for the Python module, which cannot fork before its interpreter's threads), the check
//! runs as a child program. The zygote serves one check at a time.

use anyhow::{Result, bail};
use std::ffi::OsStr;
use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, RawFd};
use std::os::unix::ffi::OsStrExt;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Mutex, OnceLock};

/// The program that checks a file, and the arguments it takes first: run as `PROGRAM
/// [ARGS]... check-vdb FILE [--grid NAME]...`, it reads the file (the grids named, or all)
/// and exits 0, or 1 on an ordinary error, its message on stderr's last line after `error: `.
static CHECKER: OnceLock<(PathBuf, Vec<String>)> = OnceLock::new();

/// From now on, every `VdbFile::open` first reads the file in a process of its own: the
/// zygote's worker where there is one, else a child process of `program` (`nulltrack`
/// itself; the Python module's interpreter, with `-m nulltrack._check`).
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

/// How a check ended, in the zygote's worker or a child program.
enum Outcome {
    Read,
    /// An ordinary error: the checker's message, if it gave one.
    Failed(Option<String>, String),
    Signal(i32),
}

/// Fails if reading `path` (its `grids`, or all) crashes OpenVDB or fails (where a checker is
/// set): the checker's `check` command (`check-vdb`; `check-usd` reads a USD stage, whose
/// reader aborts on some damaged files).
pub(crate) fn check_in_child(check: &str, path: &Path, grids: Option<&[String]>) -> Result<()> {
    let grids = grids.unwrap_or(&[]);
    let outcome = match ask_zygote(check, path, grids) {
        Some(o) => o,
        None => {
            let Some((program, args)) = CHECKER.get() else {
                return Ok(());
            };
            run_program(program, args, check, path, grids)?
        }
    };
    match outcome {
        Outcome::Read => Ok(()),
        Outcome::Signal(sig @ (libc::SIGINT | libc::SIGTERM)) => bail!(
            "{}: reading it was interrupted (signal {sig})",
            path.display()
        ),
        Outcome::Signal(sig) => bail!(
            "{}: the file is corrupted: reading it made OpenVDB fail with {} (signal {sig}); \
             it was read in a separate process, so nothing else is affected",
            path.display(),
            signal_name(sig)
        ),
        Outcome::Failed(Some(message), _) => bail!("{message}"),
        Outcome::Failed(None, status) => {
            bail!("{}: the file could not be read ({status})", path.display())
        }
    }
}

/// The check as a child program: `PROGRAM [ARGS]... CHECK FILE [--grid NAME]...`.
fn run_program(
    program: &Path,
    args: &[String],
    check: &str,
    path: &Path,
    grids: &[String],
) -> Result<Outcome> {
    use std::os::unix::process::CommandExt;
    let mut command = Command::new(program);
    command.args(args).arg(check).arg(path);
    for g in grids {
        command.arg("--grid").arg(g);
    }
    command
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    if let Some(cap) = memory_cap() {
        // SAFETY: setrlimit is async-signal-safe and touches only the child's own limits.
        unsafe {
            command.pre_exec(move || {
                cap_memory(cap);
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
    if let Some(sig) = out.status.signal() {
        return Ok(Outcome::Signal(sig));
    }
    if out.status.success() {
        return Ok(Outcome::Read);
    }
    Ok(Outcome::Failed(
        error_line(&String::from_utf8_lossy(&out.stderr)),
        out.status.to_string(),
    ))
}

/// The checker's own message (it names the file) from what it wrote: its last line, after
/// `error: `. glibc's words after a crash are not passed on, an ordinary error is.
fn error_line(written: &str) -> Option<String> {
    let line = written.lines().rev().find(|l| !l.trim().is_empty())?;
    line.strip_prefix("error: ")
        .filter(|m| !m.trim().is_empty())
        .map(str::to_string)
}

fn cap_memory(cap: u64) {
    let limit = libc::rlimit {
        rlim_cur: cap,
        rlim_max: cap,
    };
    // SAFETY: setrlimit reads the struct only.
    unsafe {
        libc::setrlimit(libc::RLIMIT_AS, &limit);
    }
}

/// What a zygote's worker runs: `check` (as the `nulltrack` command names it) on `path`'s
/// `grids` (empty: all).
pub type Check = fn(&str, &Path, &[String]) -> Result<()>;

/// The zygote as the renderer holds it: its pid and the renderer's end of their socket.
struct Zygote {
    pid: libc::pid_t,
    socket: File,
}

static ZYGOTE: Mutex<Option<Zygote>> = Mutex::new(None);

/// A pipe whose ends close on exec (no program started later inherits them).
fn pipe() -> Option<(File, File)> {
    let mut fds = [0; 2];
    // SAFETY: pipe2 writes two descriptors, which the Files then own.
    unsafe {
        (libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) == 0)
            .then(|| (File::from_raw_fd(fds[0]), File::from_raw_fd(fds[1])))
    }
}

/// Forks the zygote that runs `check` in a worker per file (see the module's notes); without
/// it (a failed fork), checks run as child programs. Call it before [`check_files_with`]:
/// the zygote, a copy of the process before it, never checks in a child of its own.
///
/// # Safety
/// Call it before OpenVDB, TBB or USD has run and before the program starts a thread of its
/// own: the zygote is a copy of the calling thread only. (Threads that linked libraries start
/// as they load are not copied: log4cplus, under OpenVDB, starts a pool of four. The zygote
/// and its workers end by `_exit`, never by `exit`, whose handlers would wait for them.)
pub unsafe fn fork_checker(check: Check) {
    let mut fds = [0; 2];
    // SAFETY: socketpair writes two descriptors, which the Files then own.
    let (mine, theirs) = unsafe {
        if libc::socketpair(
            libc::AF_UNIX,
            libc::SOCK_STREAM | libc::SOCK_CLOEXEC,
            0,
            fds.as_mut_ptr(),
        ) != 0
        {
            return;
        }
        (File::from_raw_fd(fds[0]), File::from_raw_fd(fds[1]))
    };
    // SAFETY: getpid and fork have no preconditions; the caller's promise covers the child.
    let parent = unsafe { libc::getpid() };
    match unsafe { libc::fork() } {
        -1 => {}
        0 => {
            drop(mine);
            // SAFETY: the zygote's own descriptors and signals.
            let socket = unsafe { become_zygote(parent, theirs.as_raw_fd()) };
            std::mem::forget(theirs);
            serve(socket, check)
        }
        pid => {
            *ZYGOTE.lock().unwrap_or_else(|e| e.into_inner()) = Some(Zygote { pid, socket: mine })
        }
    }
}

/// The zygote's set-up: it dies with the renderer; it ignores Ctrl-C and SIGTERM (its
/// worker's end is what the renderer hears of them); it holds no descriptor but its socket
/// (which it returns, as descriptor 3): its standard streams are /dev/null (glibc's words
/// after a worker's crash go nowhere, as a child program's dropped stderr did), and no pipe a
/// caller waits on stays open.
///
/// # Safety
/// Only in the zygote, `socket` its end of the socket.
unsafe fn become_zygote(parent: libc::pid_t, socket: RawFd) -> File {
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong);
        if libc::getppid() != parent {
            libc::_exit(0);
        }
        libc::signal(libc::SIGINT, libc::SIG_IGN);
        libc::signal(libc::SIGTERM, libc::SIG_IGN);
        let s = libc::fcntl(socket, libc::F_DUPFD, 3);
        let null = libc::open(c"/dev/null".as_ptr(), libc::O_RDWR);
        if s < 0 || null < 0 {
            libc::_exit(0);
        }
        for fd in 0..3 {
            libc::dup2(null, fd);
        }
        if s != 3 {
            libc::dup2(s, 3);
        }
        libc::close_range(4, u32::MAX, 0);
        File::from_raw_fd(3)
    }
}

/// A frame: its length (u32, little-endian) and its bytes.
fn frame(bytes: &[u8]) -> Vec<u8> {
    let mut f = (bytes.len() as u32).to_le_bytes().to_vec();
    f.extend_from_slice(bytes);
    f
}

fn read_frame(r: &mut File) -> std::io::Result<Vec<u8>> {
    let mut n = [0; 4];
    r.read_exact(&mut n)?;
    let mut bytes = vec![0; u32::from_le_bytes(n) as usize];
    r.read_exact(&mut bytes)?;
    Ok(bytes)
}

/// Sends all of `bytes` on a socket, failing (not dying of SIGPIPE) where its peer is gone.
fn send_all(socket: &File, mut bytes: &[u8]) -> std::io::Result<()> {
    while !bytes.is_empty() {
        // SAFETY: sends from a live buffer on a descriptor the File owns.
        let n = unsafe {
            libc::send(
                socket.as_raw_fd(),
                bytes.as_ptr().cast(),
                bytes.len(),
                libc::MSG_NOSIGNAL,
            )
        };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() != std::io::ErrorKind::Interrupted {
                return Err(e);
            }
        } else {
            bytes = &bytes[n as usize..];
        }
    }
    Ok(())
}

/// The zygote: a request (check, file and grids, NUL-separated) at a time, answered with a
/// worker's outcome; it ends when the renderer's end of the socket closes.
fn serve(mut socket: File, check: Check) -> ! {
    while let Ok(req) = read_frame(&mut socket) {
        let mut fields = req.split(|b| *b == 0);
        let name = String::from_utf8_lossy(fields.next().unwrap_or_default()).into_owned();
        let path = PathBuf::from(OsStr::from_bytes(fields.next().unwrap_or_default()));
        let grids: Vec<String> = fields
            .map(|g| String::from_utf8_lossy(g).into_owned())
            .collect();
        let reply = work(check, &name, &path, &grids);
        if send_all(&socket, &frame(&reply)).is_err() {
            break;
        }
    }
    // SAFETY: ends the zygote without running exit handlers (see `fork_checker`).
    unsafe { libc::_exit(0) }
}

/// Forks a worker that runs the check and reports its error, and waits for it. The reply: a
/// kind byte (0 read, 1 failed with the message that follows, 2 a signal, 3 a failed fork or
/// another exit) and a little-endian i32 (the signal or status), then the message.
fn work(check: Check, name: &str, path: &Path, grids: &[String]) -> Vec<u8> {
    let reply = |kind: u8, code: i32, message: &[u8]| {
        let mut r = vec![kind];
        r.extend_from_slice(&code.to_le_bytes());
        r.extend_from_slice(message);
        r
    };
    let Some((mut msg_r, mut msg_w)) = pipe() else {
        return reply(3, -1, b"");
    };
    // SAFETY: the zygote runs one thread; the worker ends by `_exit`.
    let pid = unsafe { libc::fork() };
    if pid == 0 {
        drop(msg_r);
        // SAFETY: the worker's own signals, limits and descriptors. It dies with the zygote,
        // Ctrl-C and SIGTERM end it, and it does not hold the zygote's socket.
        unsafe {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong);
            libc::signal(libc::SIGINT, libc::SIG_DFL);
            libc::signal(libc::SIGTERM, libc::SIG_DFL);
            libc::close(3);
        }
        if let Some(cap) = memory_cap() {
            cap_memory(cap);
        }
        let checked = std::panic::catch_unwind(|| check(name, path, grids));
        let code = match checked {
            Ok(Ok(())) => 0,
            Ok(Err(e)) => {
                let _ = msg_w.write_all(format!("{e:#}").as_bytes());
                1
            }
            Err(_) => 2,
        };
        // SAFETY: ends the worker without running exit handlers (see `fork_checker`).
        unsafe { libc::_exit(code) }
    }
    drop(msg_w);
    if pid < 0 {
        return reply(3, -1, b"");
    }
    let mut message = Vec::new();
    let _ = msg_r.read_to_end(&mut message);
    let mut status = 0;
    // SAFETY: waits for the worker just forked.
    while unsafe { libc::waitpid(pid, &mut status, 0) } < 0 {
        if std::io::Error::last_os_error().kind() != std::io::ErrorKind::Interrupted {
            return reply(3, -1, b"");
        }
    }
    if libc::WIFSIGNALED(status) {
        reply(2, libc::WTERMSIG(status), b"")
    } else if libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0 {
        reply(0, 0, b"")
    } else {
        reply(1, libc::WEXITSTATUS(status), &message)
    }
}

/// The check by the zygote's worker: `None` where there is no zygote, or it is gone (reaped;
/// the check then runs as a child program).
fn ask_zygote(check: &str, path: &Path, grids: &[String]) -> Option<Outcome> {
    if grids.iter().any(|g| g.contains('\0')) {
        // Not a request's field: the child program refuses it.
        return None;
    }
    let mut zygote = ZYGOTE.lock().unwrap_or_else(|e| e.into_inner());
    let z = zygote.as_mut()?;
    let mut req = check.as_bytes().to_vec();
    req.push(0);
    req.extend_from_slice(path.as_os_str().as_bytes());
    for g in grids {
        req.push(0);
        req.extend_from_slice(g.as_bytes());
    }
    let reply = send_all(&z.socket, &frame(&req)).and_then(|()| read_frame(&mut z.socket));
    let reply = match reply {
        Ok(r) if r.len() >= 5 && r[0] != 3 => r,
        _ => {
            // Closing the socket ends a zygote still waiting for a request (after a failed
            // fork of its own); then it is reaped, dead either way.
            let pid = z.pid;
            *zygote = None;
            let mut status = 0;
            // SAFETY: waits for this process's own child.
            unsafe { libc::waitpid(pid, &mut status, 0) };
            return None;
        }
    };
    let code = i32::from_le_bytes(reply[1..5].try_into().ok()?);
    Some(match reply[0] {
        0 => Outcome::Read,
        1 => Outcome::Failed(
            error_line(&format!("error: {}", String::from_utf8_lossy(&reply[5..]))),
            format!("exit status: {code}"),
        ),
        _ => Outcome::Signal(code),
    })
}
