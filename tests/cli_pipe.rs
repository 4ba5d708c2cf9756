//! The command-line tool ends quietly when its reader goes away (`riskcone ... | head`),
//! instead of panicking on the closed pipe.

#[cfg(unix)]
#[test]
fn a_closed_stdout_ends_the_tool_without_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_riskcone"))
        .args(["plan", "--method", "scenario", "--inspect"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end before the tool has built its model, so its first print hits a
    // pipe without a reader.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{:?}", out.status);
}
