//! The daemon: its stages, each its own process (ARCHITECTURE.md, ICD §7):
//!
//! ```text
//!  sim | csv | candump ──▶ driver ──rlg/raw──▶ estimator x ──rlg/axis/x──▶ fusion ──rlg/rate──▶ subscribers
//!                                     ├──────▶ estimator y ──rlg/axis/y──▶   │
//!                                     └──────▶ estimator z ──rlg/axis/z──▶   │
//! ```
//!
//! Every arrow is an iceoryx2 publish-subscribe service with an event service
//! of the same name; every stage sleeps in a WaitSet until data arrives. The
//! supervisor (`rlgd run`, [`supervisor`]) starts, restarts and stops them by
//! the rules of [`lifecycle`]; [`systemd`] reports to systemd; [`realtime`]
//! holds the clocks, the WaitSet loop and the real-time settings.

pub mod lifecycle;
pub mod realtime;
pub mod stages;
pub mod supervisor;
pub mod systemd;
