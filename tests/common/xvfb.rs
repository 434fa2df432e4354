//! An X server of our own for the window tests, and running a command under a time limit.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// An X server of our own for the test, killed when dropped.
pub struct Xvfb {
    child: Child,
    pub display: String,
}

impl Xvfb {
    pub fn start() -> Xvfb {
        // Xvfb picks a free display itself and writes its number to the pipe: tests that
        // start servers at the same time cannot pick the same one.
        let mut child = Command::new("Xvfb")
            .args([
                "-displayfd",
                "1",
                "-screen",
                "0",
                "1400x900x24",
                "-nolisten",
                "tcp",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb runs (Debian package xvfb; .ci/run installs it)");
        let mut line = String::new();
        let out = child.stdout.take().expect("piped");
        std::io::BufRead::read_line(&mut std::io::BufReader::new(out), &mut line)
            .expect("Xvfb writes its display number");
        let n: u32 = line
            .trim()
            .parse()
            .expect("Xvfb started (a display number)");
        wait_for_socket(&PathBuf::from(format!("/tmp/.X11-unix/X{n}")), "Xvfb");
        Xvfb {
            child,
            display: format!(":{n}"),
        }
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Waits (up to 20 s) for a display server's socket to appear.
fn wait_for_socket(socket: &std::path::Path, server: &str) {
    let start = Instant::now();
    while !socket.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "{server} did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A headless Weston compositor of our own (Wayland), killed when dropped.
pub struct Weston {
    child: Child,
    /// `WAYLAND_DISPLAY` for clients.
    pub socket: String,
    /// The `XDG_RUNTIME_DIR` its socket lives in.
    pub runtime_dir: PathBuf,
}

impl Weston {
    pub fn start() -> Weston {
        let runtime_dir = runtime_dir();
        let socket = format!("facemirror-test-{}", std::process::id());
        let child = Command::new("weston")
            .args(["--backend=headless-backend.so", "--idle-time=0"])
            .args(["--width=1400", "--height=900"])
            .arg(format!("--socket={socket}"))
            .env("XDG_RUNTIME_DIR", &runtime_dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("weston runs (Debian package weston; .ci/run installs it)");
        wait_for_socket(&runtime_dir.join(&socket), "weston");
        Weston {
            child,
            socket,
            runtime_dir,
        }
    }
}

impl Drop for Weston {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Runs `cmd` to its end or kills it after `limit`; the exit status and both outputs.
pub fn run_with_limit(mut cmd: Command, limit: Duration) -> (Option<i32>, String, String) {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("facemirror starts");
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break Some(s);
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let out = child.wait_with_output().expect("outputs");
    (
        status.and_then(|s| s.code()),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A private runtime directory: Mesa's software Vulkan wants one even under Xvfb.
pub fn runtime_dir() -> PathBuf {
    let xdg = std::env::temp_dir().join("facemirror-test-xdg");
    std::fs::create_dir_all(&xdg).expect("a runtime directory in the temp dir");
    xdg
}

/// Resident memory of process `pid` in KiB (`VmRSS`), `None` once it has exited.
pub fn resident_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}
