//! Atomic output under Ctrl-C. In a test binary of its own: the cleanup removes every write
//! in progress in the process, which would pull files from under tests running beside it.

#[test]
fn a_write_cut_short_by_ctrl_c_leaves_no_temporary_file() {
    // Ctrl-C before the first pass exits the process from the signal handler, which first
    // removes the temporary files of writes in progress (a bake's VDB): here the handler's
    // cleanup runs inside the writer, as it would mid-write.
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("baked.vdb");
    let written = nulltrack::files::atomic::write_atomic(&target, |tmp| {
        std::fs::write(tmp, b"half a file")?;
        nulltrack::files::atomic::remove_unfinished();
        assert!(!tmp.exists(), "the temporary file is removed");
        Ok(())
    });
    assert!(written.is_err(), "the rename of a removed file fails");
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
    // A finished write is no longer tracked: the cleanup leaves it alone.
    nulltrack::files::atomic::write_atomic(&target, |tmp| Ok(std::fs::write(tmp, b"done")?))
        .unwrap();
    nulltrack::files::atomic::remove_unfinished();
    assert_eq!(std::fs::read(&target).unwrap(), b"done");
}
