//! The sending thread: a latest-value slot in, UDP datagrams out, and what went wrong
//! kept for the caller to show.

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use super::{FaceFrame, OscEncoder, OscFormat};
use crate::slot::{Slot, Taken};

/// Where datagrams go: `HOST:PORT`, or a bare `PORT` on the loopback address.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SendTarget {
    pub host: String,
    pub port: u16,
}

impl SendTarget {
    /// Parses `[HOST:]PORT` (`39539`, `localhost:39539`, `192.168.1.20:39539`,
    /// `[::1]:39539`). Whether the host exists is found out when sending, off the
    /// tracker's thread.
    ///
    /// ```
    /// use facemirror::send::SendTarget;
    /// let t = SendTarget::parse("9000").unwrap();
    /// assert_eq!((t.host.as_str(), t.port), ("127.0.0.1", 9000));
    /// assert_eq!(SendTarget::parse("[::1]:7").unwrap().host, "::1");
    /// assert!(SendTarget::parse("host:99999").is_err());
    /// assert!(SendTarget::parse("[::1]").unwrap_err().contains("a port is needed"));
    /// ```
    pub fn parse(s: &str) -> Result<SendTarget, String> {
        let s = s.trim();
        let (host, port) = if let Some(rest) = s.strip_prefix('[') {
            let Some((host, after)) = rest.split_once(']') else {
                return Err(format!("`{s}`: the `]` after the IPv6 address is missing"));
            };
            match after.strip_prefix(':') {
                Some(port) => (host, port),
                None if after.is_empty() => {
                    return Err(format!(
                        "`{s}`: a port is needed after the address, e.g. {s}:39539"
                    ))
                }
                None => return Err(format!("`{s}`: expected `:PORT` after `]`, not `{after}`")),
            }
        } else if s.matches(':').count() > 1 {
            return Err(format!(
                "`{s}`: an IPv6 address goes in brackets, then the port: [{s}]:39539"
            ));
        } else {
            s.split_once(':').unwrap_or(("127.0.0.1", s))
        };
        if host.is_empty() {
            return Err(format!("`{s}`: the host is empty (expected [HOST:]PORT)"));
        }
        if port.is_empty() {
            return Err(format!("`{s}`: the port is missing after the `:`"));
        }
        let port: u16 = port.parse().map_err(|_| {
            format!("`{s}`: `{port}` is not a port number from 1 to 65535 (expected [HOST:]PORT)")
        })?;
        if port == 0 {
            return Err(format!(
                "`{s}`: port 0 is no destination; use a port from 1 to 65535"
            ));
        }
        Ok(SendTarget {
            host: host.to_string(),
            port,
        })
    }
}

impl std::fmt::Display for SendTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.host.contains(':') {
            write!(f, "[{}]:{}", self.host, self.port)
        } else {
            write!(f, "{}:{}", self.host, self.port)
        }
    }
}

/// What keeps a sender from sending, or slows it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SendProblem {
    #[error("{format} to {target}: cannot resolve the host: {message}; not sending")]
    Unresolved {
        format: &'static str,
        target: String,
        message: String,
    },
    #[error("{format} to {target}: port 0 is no destination; not sending")]
    PortZero {
        format: &'static str,
        target: String,
    },
    #[error("{format} to {target}: cannot open a UDP socket: {message}; not sending")]
    Socket {
        format: &'static str,
        target: String,
        message: String,
    },
    /// The receiver's host says no one listens on the port (yet): sending goes on.
    #[error("{format} to {target}: nothing listens there (yet); sending on")]
    Refused {
        format: &'static str,
        target: String,
    },
    #[error("{format} to {target}: cannot send: {message}; sending on")]
    Send {
        format: &'static str,
        target: String,
        message: String,
    },
}

impl SendProblem {
    /// Format and target, e.g. `VMC to 127.0.0.1:39539`.
    pub fn destination(&self) -> String {
        let (format, target) = match self {
            SendProblem::Unresolved { format, target, .. }
            | SendProblem::PortZero { format, target }
            | SendProblem::Socket { format, target, .. }
            | SendProblem::Refused { format, target }
            | SendProblem::Send { format, target, .. } => (format, target),
        };
        format!("{format} to {target}")
    }

    /// The sender has stopped: nothing more will be sent.
    pub fn stopped(&self) -> bool {
        matches!(
            self,
            SendProblem::Unresolved { .. }
                | SendProblem::PortZero { .. }
                | SendProblem::Socket { .. }
        )
    }
}

/// Why a sender could not start.
#[derive(Debug, thiserror::Error)]
#[error("cannot start the {format} sender thread: {source}")]
pub struct SendError {
    format: &'static str,
    #[source]
    source: std::io::Error,
}

/// How a sender stands.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SendStats {
    /// Bundles handed to the network.
    pub sent: u64,
    /// The latest problem; a passing one ([`SendProblem::Refused`]) clears once sends
    /// go through again.
    pub problem: Option<SendProblem>,
}

/// Sends successes in a row after which a refusal counts as over (a refusal is reported
/// by the send after the one the receiver's host refused).
const CLEAR_AFTER: u32 = 10;

/// One OSC target and the thread that sends to it.
pub struct OscSender {
    pub format: OscFormat,
    pub target: SendTarget,
    frames: Arc<Slot<FaceFrame>>,
    stats: Arc<Mutex<SendStats>>,
    enabled: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl OscSender {
    /// Starts the thread; `enabled` says whether offered frames are sent from the start.
    pub fn start(
        format: OscFormat,
        encoder: OscEncoder,
        target: SendTarget,
        enabled: bool,
    ) -> Result<OscSender, SendError> {
        let frames = Arc::new(Slot::new());
        let stats = Arc::new(Mutex::new(SendStats::default()));
        let thread = {
            let (frames, stats, target) = (frames.clone(), stats.clone(), target.clone());
            std::thread::Builder::new()
                .name(format!("{} sender", format.name()))
                .spawn(move || send_loop(format.name(), &encoder, &target, &frames, &stats))
                .map_err(|source| SendError {
                    format: format.name(),
                    source,
                })?
        };
        Ok(OscSender {
            format,
            target,
            frames,
            stats,
            enabled: Arc::new(AtomicBool::new(enabled)),
            thread: Some(thread),
        })
    }

    /// Hands a frame to the thread (replacing one it has not sent yet); nothing while
    /// disabled.
    pub fn offer(&self, frame: FaceFrame) {
        if self.is_enabled() {
            self.frames.put(frame);
        }
    }

    pub fn set_enabled(&self, enabled: bool) {
        self.enabled.store(enabled, Ordering::Relaxed);
    }

    pub fn is_enabled(&self) -> bool {
        self.enabled.load(Ordering::Relaxed)
    }

    pub fn stats(&self) -> SendStats {
        self.stats.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// Sends the frame still waiting, stops the thread and says how it went.
    pub fn finish(mut self) -> SendStats {
        self.stop();
        self.stats()
    }

    fn stop(&mut self) {
        self.frames.close();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for OscSender {
    fn drop(&mut self) {
        self.stop();
    }
}

fn set_problem(stats: &Mutex<SendStats>, problem: Option<SendProblem>) {
    stats.lock().unwrap_or_else(|e| e.into_inner()).problem = problem;
}

fn open_socket(
    format: &'static str,
    target: &SendTarget,
) -> Result<(UdpSocket, SocketAddr), SendProblem> {
    let shown = target.to_string();
    if target.port == 0 {
        return Err(SendProblem::PortZero {
            format,
            target: shown,
        });
    }
    let addr = (target.host.as_str(), target.port)
        .to_socket_addrs()
        .map_err(|e| e.to_string())
        .and_then(|mut a| a.next().ok_or_else(|| "no address".to_string()))
        .map_err(|message| SendProblem::Unresolved {
            format,
            target: shown.clone(),
            message,
        })?;
    let local: SocketAddr = if addr.is_ipv4() {
        ([0, 0, 0, 0], 0).into()
    } else {
        (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
    };
    // Connected, so that the host's "port unreachable" comes back as an error.
    UdpSocket::bind(local)
        .and_then(|s| s.connect(addr).map(|()| s))
        .map(|s| (s, addr))
        .map_err(|e| SendProblem::Socket {
            format,
            target: shown,
            message: e.to_string(),
        })
}

fn send_loop(
    format: &'static str,
    encoder: &OscEncoder,
    target: &SendTarget,
    frames: &Slot<FaceFrame>,
    stats: &Mutex<SendStats>,
) {
    let mut socket = None;
    let mut buf = Vec::with_capacity(4096);
    let mut clean_sends = 0u32;
    loop {
        let frame = match frames.wait_take(Duration::from_secs(1)) {
            Taken::Value(f) => f,
            Taken::TimedOut => continue,
            Taken::Closed => return,
        };
        // Resolved on the first frame, here rather than on the tracker's thread: a name
        // lookup can take seconds.
        let s = match &socket {
            Some(s) => s,
            None => match open_socket(format, target) {
                Ok((s, _)) => socket.insert(s),
                Err(p) => {
                    set_problem(stats, Some(p));
                    frames.close();
                    return;
                }
            },
        };
        buf.clear();
        if let Err(e) = rosc::encoder::encode_into(&encoder.bundle(&frame), &mut buf) {
            set_problem(
                stats,
                Some(SendProblem::Send {
                    format,
                    target: target.to_string(),
                    message: format!("cannot encode: {e}"),
                }),
            );
            continue;
        }
        match s.send(&buf) {
            Ok(_) => {
                let mut g = stats.lock().unwrap_or_else(|e| e.into_inner());
                g.sent += 1;
                clean_sends += 1;
                if clean_sends >= CLEAR_AFTER && g.problem.as_ref().is_some_and(|p| !p.stopped()) {
                    g.problem = None;
                }
            }
            Err(e) => {
                clean_sends = 0;
                let problem = if e.kind() == std::io::ErrorKind::ConnectionRefused {
                    SendProblem::Refused {
                        format,
                        target: target.to_string(),
                    }
                } else {
                    SendProblem::Send {
                        format,
                        target: target.to_string(),
                        message: e.to_string(),
                    }
                };
                set_problem(stats, Some(problem));
            }
        }
    }
}

/// The senders of one tracking run, each offered every result.
#[derive(Default)]
pub struct Senders {
    pub senders: Vec<OscSender>,
    /// The last problem of each sender that was shown, so each is shown once.
    shown: Mutex<Vec<Option<SendProblem>>>,
}

impl Senders {
    pub fn new(senders: Vec<OscSender>) -> Self {
        let shown = Mutex::new(vec![None; senders.len()]);
        Senders { senders, shown }
    }

    pub fn is_empty(&self) -> bool {
        self.senders.is_empty()
    }

    pub fn offer(&self, frame: &FaceFrame) {
        for s in &self.senders {
            s.offer(frame.clone());
        }
    }

    /// Problems that appeared since the last call.
    pub fn new_problems(&self) -> Vec<SendProblem> {
        let mut out = Vec::new();
        let mut shown = self.shown.lock().unwrap_or_else(|e| e.into_inner());
        for (s, shown) in self.senders.iter().zip(shown.iter_mut()) {
            let now = s.stats().problem;
            if now.is_some() && now != *shown {
                out.extend(now.clone());
            }
            if now.is_some() {
                *shown = now;
            }
        }
        out
    }

    /// Stops every sender; their stats in order.
    pub fn finish(self) -> Vec<SendStats> {
        self.senders.into_iter().map(OscSender::finish).collect()
    }
}
