//! The library a navigation process links to read rlgd's stripped rates: the
//! ICD §7 [`StrippedRate`] messages on the iceoryx2 service `rlg/rate`. A
//! [`RateClient`] only *opens* the service (the daemon creates it; a client
//! never does, so "daemon not running" is the clear [`ClientError::NoDaemon`]
//! rather than a silent, empty service), subscribes with a buffer of up to
//! 256 samples and sleeps on the paired event service until a message
//! arrives, without busy polling. [`SeqTracker`] finds the messages a slow
//! consumer lost (gaps in `seq`: its buffer overflowed) and sums `dtheta_rad`
//! into the integrated case angle; [`all_valid`], [`axis_valid`] and
//! [`has_flag`] ([`RateFlags`]) read the validity mask and the flags. The client opens the
//! service through rlg-ipc (one open path for daemon, monitor and client):
//! [`RateClient::builder`] builds the [`rlg_ipc::IpcContext`] from
//! `RLGD_IOX2_CONFIG` and `RLGD_IOX2_PREFIX` exactly as the daemon does
//! ([`RateClientBuilder::prefix`] overrides the latter). It must run as the
//! daemon's user ([`ClientError::PermissionDenied`] otherwise, see
//! `deploy/README.md`). This crate does not depend on the daemon itself.
//!
//! ```no_run
//! use std::time::Duration;
//! use rlg_client::{all_valid, RateClient, SeqEvent, SeqTracker};
//!
//! let mut client = RateClient::builder("my-nav").buffer(256).open()?;
//! let mut seq = SeqTracker::new();
//! while let Some(msg) = client.recv_timeout(Duration::from_millis(100))? {
//!     if let SeqEvent::Gap { missing } = seq.observe(&msg) {
//!         eprintln!("lost {missing} sample periods (consumer too slow)");
//!     }
//!     if all_valid(&msg) {
//!         let _increment = msg.dtheta_rad; // feed the strapdown integration
//!     }
//! }
//! println!("integrated angle {:?} rad", seq.angle_rad());
//! # Ok::<(), rlg_client::ClientError>(())
//! ```
//!
//! The ports are iceoryx2 `ipc::Service` ports, which are `!Send`: open the
//! client on the thread that reads it.
#![warn(missing_docs)]

use std::fmt::Debug;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use iceoryx2::node::NodeWaitFailure;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{ipc, Node, SignalHandlingMode};
use rlg_ipc::{
    AccessDenied, ContextError, Discovery, Inbox, IpcContext, NodeError, OpenError, ReceiveError,
    WaitError, Wake, RATE,
};

pub use rlg_ipc::{RateFlags, StrippedRate};

/// `rlg/rate` (ICD §7).
pub const RATE_SERVICE: &str = RATE.name();

/// The payload type name both sides register (`#[type_name("StrippedRate")]`, ICD §7).
pub const TYPE_NAME: &str = rlg_ipc::msg::STRIPPED_RATE_TYPE_NAME;

/// Largest subscriber buffer the service admits (ICD §7), in samples.
pub const MAX_BUFFER: usize = RATE.qos().max_buffer;

/// Subscriber buffer used unless [`RateClientBuilder::buffer`] asks for less.
pub const DEFAULT_BUFFER: usize = MAX_BUFFER;

/// [`StrippedRate::valid`] bit of the x axis.
pub const VALID_X: u16 = rlg_ipc::valid_bits::X;
/// [`StrippedRate::valid`] bit of the y axis.
pub const VALID_Y: u16 = rlg_ipc::valid_bits::Y;
/// [`StrippedRate::valid`] bit of the z axis.
pub const VALID_Z: u16 = rlg_ipc::valid_bits::Z;
/// All three axes valid.
pub const VALID_ALL: u16 = rlg_ipc::valid_bits::ALL;

/// True if all three axes are converged and healthy.
#[inline]
pub const fn all_valid(msg: &StrippedRate) -> bool {
    msg.valid & VALID_ALL == VALID_ALL
}

/// True if axis `axis` (0 = x, 1 = y, 2 = z) is converged and healthy; false
/// for any other index.
#[inline]
pub const fn axis_valid(msg: &StrippedRate, axis: usize) -> bool {
    axis < 3 && msg.valid & (1 << axis) != 0
}

/// True if every bit of `flag` is set in the message
/// (`msg.rate_flags().contains(flag)`).
#[inline]
pub const fn has_flag(msg: &StrippedRate, flag: RateFlags) -> bool {
    msg.rate_flags().contains(flag)
}

/// Errors of the client; rlg-ipc's error, where there is one, is the source.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ClientError {
    /// No daemon is publishing: the service does not exist, is being torn
    /// down, or exists without a publisher.
    #[error(
        "no rlgd publishing on `{service}` ({detail}): is the daemon running, \
         and with the same RLGD_IOX2_PREFIX as this process?"
    )]
    NoDaemon {
        /// Service name.
        service: &'static str,
        /// What was found.
        detail: &'static str,
    },
    /// The requested subscriber buffer is outside `1..=MAX_BUFFER`.
    #[error("subscriber buffer of {requested} samples: must be 1..={max}")]
    InvalidBuffer {
        /// Requested buffer.
        requested: usize,
        /// Largest admitted.
        max: usize,
    },
    /// This process may not read the running daemon's shared memory:
    /// iceoryx2 0.10 files are owner-only, so a subscriber must run as the
    /// daemon's service account (`deploy/README.md`, "Access model").
    #[error(transparent)]
    PermissionDenied(#[from] AccessDenied),
    /// The prefix given to [`RateClientBuilder::prefix`] is not a valid
    /// iceoryx2 prefix (a file name: no `/`, not empty, at most 255 bytes).
    #[error(transparent)]
    InvalidPrefix(ContextError),
    /// The iceoryx2 config (`RLGD_IOX2_CONFIG`, `/etc/rlgd/iceoryx2.toml`,
    /// `RLGD_IOX2_PREFIX`) could not be used.
    #[error(transparent)]
    Config(ContextError),
    /// The node could not be created (bad name, iceoryx2 failed).
    #[error(transparent)]
    Node(NodeError),
    /// The service exists but does not match ICD §7 (payload type, size,
    /// alignment, messaging pattern or settings): another daemon version?
    #[error(
        "rlgd's service does not match this client (ICD §7 `StrippedRate`, 72 bytes, align 8)"
    )]
    Incompatible(#[source] OpenError),
    /// Opening the service or creating a port failed for another reason.
    #[error(transparent)]
    Open(OpenError),
    /// Receiving failed (a publisher could not be connected).
    #[error(transparent)]
    Receive(#[from] ReceiveError),
    /// Waiting on the event service failed.
    #[error(transparent)]
    Wait(#[from] WaitError),
}

impl From<NodeError> for ClientError {
    fn from(e: NodeError) -> Self {
        match e {
            NodeError::Access(denied) => Self::PermissionDenied(denied),
            e => Self::Node(e),
        }
    }
}

impl From<OpenError> for ClientError {
    fn from(e: OpenError) -> Self {
        match e {
            OpenError::Absent { service, detail } => Self::NoDaemon { service, detail },
            e if e.is_incompatible() => Self::Incompatible(e),
            e => Self::Open(e),
        }
    }
}

/// Options of a [`RateClient`]; from [`RateClient::builder`].
#[derive(Debug, Clone)]
pub struct RateClientBuilder {
    name: String,
    buffer: usize,
    handle_signals: bool,
    prefix: Option<String>,
}

impl RateClientBuilder {
    /// Subscriber buffer in samples, `1..=`[`MAX_BUFFER`] (default
    /// [`DEFAULT_BUFFER`]). At 2 kHz, 256 samples ride out 128 ms of
    /// consumer stall; beyond that the oldest samples are dropped for this
    /// client only (the daemon is never blocked) and [`SeqTracker`] reports
    /// the gap.
    pub fn buffer(mut self, samples: usize) -> Self {
        self.buffer = samples;
        self
    }

    /// Let iceoryx2 catch SIGINT and SIGTERM (default: off, a library does
    /// not take the process's signals unless asked). When on, Ctrl-C no
    /// longer kills the process: it cuts a [`RateClient::recv_timeout`]
    /// short and makes [`RateClient::termination_requested`] true.
    pub fn handle_signals(mut self, on: bool) -> Self {
        self.handle_signals = on;
        self
    }

    /// iceoryx2 `global.prefix` of the daemon to read (default: the
    /// `RLGD_IOX2_PREFIX` environment variable if set, else the config
    /// file's, else iceoryx2's `iox2_`). Set it to read a separate instance
    /// (tests, a second gyro) without touching the environment.
    pub fn prefix(mut self, prefix: &str) -> Self {
        self.prefix = Some(prefix.to_string());
        self
    }

    /// The context this process's environment describes (the consumer's
    /// edge: `RLGD_IOX2_CONFIG`, `RLGD_IOX2_PREFIX` unless
    /// [`RateClientBuilder::prefix`] was given, `HOME`).
    fn context(&self) -> Result<IpcContext, ClientError> {
        let d = Discovery {
            config_file: std::env::var_os(rlg_ipc::CONFIG_ENV).map(PathBuf::from),
            prefix: self
                .prefix
                .clone()
                .or_else(|| std::env::var(rlg_ipc::PREFIX_ENV).ok()),
            home: std::env::var_os("HOME").map(PathBuf::from),
        };
        IpcContext::discover(&d).map_err(|e| match e {
            e @ ContextError::Prefix { .. } if self.prefix.is_some() => {
                ClientError::InvalidPrefix(e)
            }
            e => ClientError::Config(e),
        })
    }

    /// Creates the node and opens `rlg/rate` (never creates it).
    pub fn open(self) -> Result<RateClient, ClientError> {
        if self.buffer == 0 || self.buffer > MAX_BUFFER {
            return Err(ClientError::InvalidBuffer {
                requested: self.buffer,
                max: MAX_BUFFER,
            });
        }
        let ctx = self.context()?;
        let mode = if self.handle_signals {
            SignalHandlingMode::HandleTerminationRequests
        } else {
            SignalHandlingMode::Disabled
        };
        let node = ctx.node_with(&self.name, mode)?;
        if self.handle_signals {
            // iceoryx2 installs its SIGINT/SIGTERM handlers on the first
            // query: do it now, not at the first Ctrl-C.
            let _ = node.wait(Duration::ZERO);
        }
        let inbox = Inbox::open_existing(&node, &RATE, self.buffer)?;
        Ok(RateClient {
            inbox,
            node,
            handle_signals: self.handle_signals,
        })
    }
}

/// A subscriber of `rlg/rate` plus the listener of its event service.
///
/// Not `Send` (iceoryx2 `ipc::Service` ports): use it on the thread that
/// opened it.
pub struct RateClient {
    // before the node: ports go first
    inbox: Inbox<StrippedRate>,
    node: Node<ipc::Service>,
    handle_signals: bool,
}

impl Debug for RateClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RateClient")
            .field("node", &self.node.name().as_str())
            .field("service", &RATE_SERVICE)
            .field("buffer", &self.buffer_size())
            .field("handle_signals", &self.handle_signals)
            .finish()
    }
}

impl RateClient {
    /// Opens `rlg/rate` as node `name` with the default buffer
    /// ([`DEFAULT_BUFFER`]) and signal handling off. Fails with
    /// [`ClientError::NoDaemon`] if the daemon is not running.
    pub fn open(name: &str) -> Result<Self, ClientError> {
        Self::builder(name).open()
    }

    /// A builder for node `name`, to set the buffer, prefix or signal handling.
    pub fn builder(name: &str) -> RateClientBuilder {
        RateClientBuilder {
            name: name.to_string(),
            buffer: DEFAULT_BUFFER,
            handle_signals: false,
            prefix: None,
        }
    }

    /// The next pending message, if any, without waiting (copied out of
    /// shared memory, 72 bytes).
    #[inline]
    pub fn try_recv(&mut self) -> Result<Option<StrippedRate>, ClientError> {
        Ok(self.inbox.receive()?)
    }

    /// Returns a pending message at once; otherwise sleeps on the event
    /// service (no polling) until a message arrives or `timeout` has passed
    /// (`Ok(None)`). A signal caught by the process (e.g. Ctrl-C with
    /// [`RateClientBuilder::handle_signals`]) also ends the wait early with
    /// `Ok(None)`: check [`RateClient::termination_requested`].
    pub fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<StrippedRate>, ClientError> {
        if let Some(msg) = self.try_recv()? {
            return Ok(Some(msg));
        }
        let deadline = Instant::now().checked_add(timeout);
        loop {
            // A notification may be stale (its message was already taken
            // by try_recv): then at most one more round, never a spin.
            let wake = match deadline {
                Some(d) => {
                    let now = Instant::now();
                    if now >= d {
                        return Ok(None);
                    }
                    self.inbox.wait(d - now)?
                }
                None => self.inbox.wait_blocking()?,
            };
            if wake == Wake::Interrupted {
                return self.try_recv();
            }
            if let Some(msg) = self.try_recv()? {
                return Ok(Some(msg));
            }
        }
    }

    /// The subscriber buffer in samples.
    pub fn buffer_size(&self) -> usize {
        self.inbox.subscription().buffer_size()
    }

    /// Publishers currently registered on `rlg/rate` (0: the daemon is gone;
    /// a killed daemon is removed when any process next cleans up dead nodes).
    /// A restarted daemon reconnects to this client by itself.
    pub fn publisher_count(&self) -> usize {
        self.inbox.subscription().publishers()
    }

    /// True once SIGINT or SIGTERM was caught; always false unless opened
    /// with [`RateClientBuilder::handle_signals`]. Costs a system call: ask
    /// every few tens of milliseconds, not for every message.
    pub fn termination_requested(&self) -> bool {
        self.handle_signals
            && matches!(
                self.node.wait(Duration::ZERO),
                Err(NodeWaitFailure::TerminationRequest)
            )
    }

    /// The listener of the event service, to attach to an iceoryx2 WaitSet
    /// (a WaitSet callback must consume its events with `try_wait`).
    pub fn listener(&self) -> &Listener<ipc::Service> {
        self.inbox.listener()
    }

    /// The client's node.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }
}

/// What [`SeqTracker::observe`] found about one message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqEvent {
    /// The first message seen.
    First,
    /// Follows the previous message without a gap (`seq - span == previous seq`).
    InOrder,
    /// Messages were lost before this one (this consumer's buffer
    /// overflowed): `missing` sample periods are covered by no received
    /// message, and their angle is missing from [`SeqTracker::angle_rad`].
    Gap {
        /// Sample periods lost.
        missing: u64,
    },
    /// `seq` did not advance and the message says why (flag `GAP`: the
    /// source restarted): the tracker continues from this message and sums it.
    Reset {
        /// Previous `seq`.
        from: u64,
        /// This message's `seq`.
        to: u64,
    },
    /// `seq` did not advance without a reason, or the message is flagged
    /// `REPEAT`: a sample seen before, sent again (a restarted fusion
    /// republishes its predecessor's last samples). Not summed; the tracker
    /// stays where it was.
    Duplicate {
        /// This message's `seq`.
        seq: u64,
    },
}

/// Follows `seq` across messages and integrates `dtheta_rad`.
///
/// A message covers the sample periods `(seq - span, seq]`; `span > 1` means
/// the daemon lost input samples but its increment still covers them (no
/// pulse is lost, ICD §7). A gap is a message whose interval does not start
/// where the previous one ended: messages lost by this consumer. Summation
/// is compensated (Neumaier), so hours at 2 kHz lose no precision.
#[derive(Debug, Clone, Default)]
pub struct SeqTracker {
    last_seq: Option<u64>,
    messages: u64,
    duplicates: u64,
    gaps: u64,
    missing_periods: u64,
    resets: u64,
    periods: u64,
    flags_seen: RateFlags,
    sum: [f64; 3],
    comp: [f64; 3],
}

impl SeqTracker {
    /// An empty tracker.
    pub fn new() -> Self {
        Self::default()
    }

    /// Accounts for one message; returns what it found.
    pub fn observe(&mut self, msg: &StrippedRate) -> SeqEvent {
        let span = u64::from(msg.span.max(1));
        let event = match self.last_seq {
            None => SeqEvent::First,
            Some(last)
                if msg.seq <= last
                    && (msg.rate_flags().contains(RateFlags::REPEAT)
                        || !msg.rate_flags().contains(RateFlags::GAP)) =>
            {
                self.duplicates += 1;
                return SeqEvent::Duplicate { seq: msg.seq };
            }
            Some(last) if msg.seq <= last => {
                self.resets += 1;
                SeqEvent::Reset {
                    from: last,
                    to: msg.seq,
                }
            }
            Some(last) => {
                let start = msg.seq.saturating_sub(span);
                if start > last {
                    let missing = start - last;
                    self.gaps += 1;
                    self.missing_periods += missing;
                    SeqEvent::Gap { missing }
                } else {
                    SeqEvent::InOrder
                }
            }
        };
        self.last_seq = Some(msg.seq);
        self.messages += 1;
        self.periods += span;
        self.flags_seen |= msg.rate_flags();
        for i in 0..3 {
            let (s, x) = (self.sum[i], msg.dtheta_rad[i]);
            let t = s + x;
            self.comp[i] += if s.abs() >= x.abs() {
                (s - t) + x
            } else {
                (x - t) + s
            };
            self.sum[i] = t;
        }
        event
    }

    /// Messages observed (duplicates not counted).
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Repeated messages skipped.
    pub fn duplicates(&self) -> u64 {
        self.duplicates
    }

    /// Gaps found (each one or more lost messages).
    pub fn gaps(&self) -> u64 {
        self.gaps
    }

    /// Sample periods lost in gaps, summed.
    pub fn missing_periods(&self) -> u64 {
        self.missing_periods
    }

    /// Times `seq` did not advance.
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// Sample periods covered by the observed messages (sum of `span`).
    pub fn periods(&self) -> u64 {
        self.periods
    }

    /// `seq` of the last message observed.
    pub fn last_seq(&self) -> Option<u64> {
        self.last_seq
    }

    /// Union of the `flags` of all messages observed.
    pub fn flags_seen(&self) -> RateFlags {
        self.flags_seen
    }

    /// Sum of `dtheta_rad` over the observed messages, rad: the case rotation
    /// angle per axis, complete if [`SeqTracker::gaps`] is 0.
    pub fn angle_rad(&self) -> [f64; 3] {
        [
            self.sum[0] + self.comp[0],
            self.sum[1] + self.comp[1],
            self.sum[2] + self.comp[2],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(seq: u64, span: u32, d: f64) -> StrippedRate {
        StrippedRate {
            seq,
            span,
            dtheta_rad: [d, -d, 2.0 * d],
            ..Default::default()
        }
    }

    #[test]
    fn tracker_reports_gaps_resets_and_spans() {
        let mut t = SeqTracker::new();
        assert_eq!(t.observe(&msg(10, 1, 1.0)), SeqEvent::First);
        assert_eq!(t.observe(&msg(11, 1, 1.0)), SeqEvent::InOrder);
        // Upstream loss covered by span: not a gap for this consumer.
        assert_eq!(t.observe(&msg(14, 3, 1.0)), SeqEvent::InOrder);
        // Consumer loss: messages 15 and 16 never seen.
        assert_eq!(t.observe(&msg(17, 1, 1.0)), SeqEvent::Gap { missing: 2 });
        // a repeat (no reason given): skipped, not summed
        assert_eq!(t.observe(&msg(17, 1, 1.0)), SeqEvent::Duplicate { seq: 17 });
        // republished by a restarted fusion, GAP and all: still a repeat
        let again = StrippedRate {
            flags: (RateFlags::GAP | RateFlags::REPEAT).bits(),
            ..msg(16, 1, 1.0)
        };
        assert_eq!(t.observe(&again), SeqEvent::Duplicate { seq: 16 });
        let restart = StrippedRate {
            flags: RateFlags::GAP.bits(),
            ..msg(3, 1, 1.0)
        };
        assert_eq!(t.observe(&restart), SeqEvent::Reset { from: 17, to: 3 });
        assert_eq!(
            t.observe(&msg(4, 0, 1.0)),
            SeqEvent::InOrder,
            "span 0 is read as 1"
        );
        assert_eq!(
            (t.messages(), t.gaps(), t.missing_periods(), t.resets()),
            (6, 1, 2, 1)
        );
        assert_eq!(t.duplicates(), 2);
        assert_eq!(t.periods(), 1 + 1 + 3 + 1 + 1 + 1);
        assert_eq!(t.last_seq(), Some(4));
        assert_eq!(t.angle_rad(), [6.0, -6.0, 12.0]);
    }

    #[test]
    fn tracker_sum_is_compensated() {
        let mut t = SeqTracker::new();
        t.observe(&msg(0, 1, 1.0e8));
        for k in 1..=1_000_000u64 {
            t.observe(&msg(k, 1, 1.0e-8));
        }
        let a = t.angle_rad()[0];
        assert!((a - (1.0e8 + 1.0e-2)).abs() < 1e-8, "{a}");
    }

    #[test]
    fn validity_and_flags() {
        let mut m = StrippedRate {
            valid: VALID_X | VALID_Z,
            flags: RateFlags::GAP.bits(),
            ..Default::default()
        };
        assert!(!all_valid(&m));
        assert!(axis_valid(&m, 0) && !axis_valid(&m, 1) && axis_valid(&m, 2));
        assert!(!axis_valid(&m, 3) && !axis_valid(&m, usize::MAX));
        m.valid = VALID_ALL | 0x8000;
        assert!(all_valid(&m));
        assert!(has_flag(&m, RateFlags::GAP) && !has_flag(&m, RateFlags::RESTARTED));
    }

    #[test]
    fn an_invalid_prefix_is_refused() {
        match RateClient::builder("rlgc-prefix").prefix("a/b").open() {
            Err(e @ ClientError::InvalidPrefix(_)) => {
                assert!(e.to_string().contains("`a/b`"), "{e}");
                assert!(
                    std::error::Error::source(&e).is_some(),
                    "iceoryx2's error kept"
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn buffer_is_checked_before_touching_iceoryx2() {
        for b in [0, MAX_BUFFER + 1] {
            match RateClient::builder("rlgc-buf").buffer(b).open() {
                Err(ClientError::InvalidBuffer { requested, max }) => {
                    assert_eq!((requested, max), (b, MAX_BUFFER))
                }
                other => panic!("{other:?}"),
            }
        }
    }
}
