//! Helpers shared by the CLI tests: run the real `mad` binary and make scratch space.
#![allow(dead_code)] // each test binary uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

/// Run `mad` with `args`.
pub fn mad(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mad"))
        .args(args)
        .output()
        .expect("the mad binary runs")
}

/// Run `mad`, require success, return its stdout.
pub fn ok(args: &[&str]) -> String {
    let out = mad(args);
    assert!(
        out.status.success(),
        "mad {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Run `mad`, require failure, return its stderr.
pub fn fails(args: &[&str]) -> String {
    let out = mad(args);
    assert!(!out.status.success(), "mad {args:?} should fail");
    String::from_utf8(out.stderr).unwrap()
}

/// A fresh, empty directory for one test (per process and name).
pub fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir()
        .join(format!("mad-cli-test-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A path as `&str` for an argument list.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Poll `ready` every 10 ms until it holds; fail the test, naming `what`, after 60 s.
pub fn wait_until(what: &str, mut ready: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ready() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "waited 60 s for {what}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Send `child` SIGINT, as Ctrl-C in its terminal would.
pub fn interrupt(child: &Child) {
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(sent.success(), "kill -INT {} failed", child.id());
}

/// `mad embed train` then `mad dynamics train`, both with the `quick` preset, on `data`:
/// φ into `phi` for `phi_steps` steps, ρ into `rho` for `rho_steps`.
pub fn train_quick_phi_rho(data: &Path, phi: &Path, rho: &Path, phi_steps: &str, rho_steps: &str) {
    ok(&[
        "embed",
        "train",
        "--data",
        s(data),
        "--out",
        s(phi),
        "--preset",
        "quick",
        "--steps",
        phi_steps,
    ]);
    ok(&[
        "dynamics",
        "train",
        "--data",
        s(data),
        "--embedding",
        s(phi),
        "--out",
        s(rho),
        "--preset",
        "quick",
        "--steps",
        rho_steps,
    ]);
}
