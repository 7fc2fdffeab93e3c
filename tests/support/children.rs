//! Child processes the tests wait for with a limit, and the live view's independent viewer
//! (`tests/support/live_client.py`). Shared by the top-level tests and `flight/tests` (which
//! include this file by its path: test helpers of two packages, one copy).

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The output of a finished process, stdout then stderr, asserting it succeeded.
pub fn ok(o: Output) -> String {
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{text}");
    text
}

/// Waits for a child at most `limit`; kills it (and fails) if it hangs. Whether it succeeded, and
/// its stdout and stderr.
pub fn wait(mut c: Child, limit: Duration, what: &str) -> (bool, String) {
    let start = Instant::now();
    loop {
        if let Some(status) = c.try_wait().unwrap() {
            let o = c.wait_with_output().unwrap();
            let text = format!(
                "{}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
            return (status.success(), text);
        }
        if start.elapsed() > limit {
            let _ = c.kill();
            let o = c.wait_with_output().unwrap();
            panic!(
                "{what} hung for {limit:?}: {}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The live viewer (the venv's `python` running the repository's `tests/support/live_client.py`),
/// connecting to `port` (retrying until the server is up) for at most `seconds`; `slow` reads
/// too slowly to keep up.
pub fn viewer(python: &Path, root: &Path, port: u16, seconds: u32, slow: bool) -> Child {
    let mut c = Command::new(python);
    c.arg(root.join("tests/support/live_client.py"))
        .arg(format!("ws://127.0.0.1:{port}"))
        .arg(seconds.to_string());
    if slow {
        c.arg("--slow");
    }
    c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
}

/// What the viewer saw (its one JSON line), once it has ended.
pub fn seen(c: Child) -> serde_json::Value {
    let (good, text) = wait(c, Duration::from_secs(90), "live viewer");
    assert!(good, "{text}");
    let line = text
        .lines()
        .find(|l| l.starts_with('{'))
        .unwrap_or_else(|| panic!("{text}"));
    serde_json::from_str(line).unwrap()
}
