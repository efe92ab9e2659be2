//! Live SocketCAN source (ICD §6): a receive thread reads frames from the
//! bus and a [`CounterAssembler`] turns them into samples.
//!
//! # Timestamps
//!
//! The socket is opened with `SO_TIMESTAMPNS` and frames are read with
//! `recvmsg` (through the `socketcan` crate's
//! [`read_frame_with_timestamps`](socketcan::Socket::read_frame_with_timestamps)),
//! so each frame carries the kernel's software receive timestamp, taken
//! when the frame entered the network stack. The kernel takes it from
//! `CLOCK_REALTIME`; `t_s` is therefore seconds since the UNIX epoch, the
//! same time base as `candump -l` logs. If the kernel does not accept
//! `SO_TIMESTAMPNS`, or a frame arrives without the control message, the
//! receive thread stamps the frame with `CLOCK_REALTIME` when `recvmsg`
//! returns instead (same time base, plus the scheduling latency of the
//! thread); [`SocketCanSource::kernel_timestamps`] tells which is in use.
//! Being wall-clock time, both follow steps of the system clock.

use std::io;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use ::socketcan::{
    CanAnyFrame, CanFdSocket, CanSocket, CanTimestamps, EmbeddedFrame, Frame, Socket, SocketOptions,
};
use crossbeam_channel::{Receiver, RecvError, Sender, TrySendError};
use rlg_types::RawSample;
use rlg_wire::{FrameLayout, CAN_EFF_FLAG};

use crate::{AssemblerConfig, CounterAssembler, SampleSource, SourceError, SourceStats};

/// Capacity of the frame channel between the receive thread and the
/// assembler. When it is full, frames are dropped and counted in
/// [`SourceStats::dropped_frames`].
pub const CHANNEL_CAPACITY: usize = 8192;

/// Read timeout of the socket: how often the receive thread checks
/// whether it has to stop.
const READ_TIMEOUT: Duration = Duration::from_millis(100);

/// What the receive thread read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RxKind {
    /// Classic or FD data frame.
    Data,
    /// Remote or error frame, or a read of an unexpected length.
    Other,
}

/// One received frame, passed by value (no allocation per frame).
#[derive(Debug, Clone, Copy)]
struct RxFrame {
    kind: RxKind,
    t_s: f64,
    /// CAN id, [`CAN_EFF_FLAG`] set for extended ids (the layout's convention).
    id: u32,
    len: u8,
    data: [u8; 64],
}

impl RxFrame {
    fn other(t_s: f64) -> Self {
        Self {
            kind: RxKind::Other,
            t_s,
            id: 0,
            len: 0,
            data: [0; 64],
        }
    }

    fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len).min(64)]
    }
}

/// Converts a received frame; `t_s` is its receive time.
fn rx_frame(frame: &CanAnyFrame, t_s: f64) -> RxFrame {
    let (id, payload) = match frame {
        CanAnyFrame::Normal(f) => (frame_id(f), f.data()),
        CanAnyFrame::Fd(f) => (frame_id(f), f.data()),
        CanAnyFrame::Remote(_) | CanAnyFrame::Error(_) => return RxFrame::other(t_s),
    };
    let len = payload.len().min(64);
    let mut data = [0u8; 64];
    data[..len].copy_from_slice(&payload[..len]);
    RxFrame {
        kind: RxKind::Data,
        t_s,
        id,
        len: len as u8,
        data,
    }
}

fn frame_id<F: Frame>(f: &F) -> u32 {
    if f.is_extended() {
        f.raw_id() | CAN_EFF_FLAG
    } else {
        f.raw_id()
    }
}

fn system_time_s(t: SystemTime) -> f64 {
    match t.duration_since(UNIX_EPOCH) {
        Ok(d) => d.as_secs_f64(),
        Err(e) => -e.duration().as_secs_f64(),
    }
}

/// The socket owned by the receive thread: classic CAN for layouts of at
/// most 8 bytes per message, CAN FD (classic frames included) otherwise.
enum Sock {
    Classic(CanSocket),
    Fd(CanFdSocket),
}

impl Sock {
    fn open(iface: &str, fd: bool) -> io::Result<Self> {
        if fd {
            CanFdSocket::open(iface).map(Sock::Fd)
        } else {
            CanSocket::open(iface).map(Sock::Classic)
        }
    }

    fn set_read_timeout(&self, t: Duration) -> io::Result<()> {
        match self {
            Sock::Classic(s) => s.set_read_timeout(t),
            Sock::Fd(s) => s.set_read_timeout(t),
        }
    }

    fn set_recv_timestamp(&self, on: bool) -> io::Result<()> {
        match self {
            Sock::Classic(s) => s.set_recv_timestamp(on),
            Sock::Fd(s) => s.set_recv_timestamp(on),
        }
    }

    fn read(&self) -> io::Result<(CanAnyFrame, CanTimestamps)> {
        match self {
            Sock::Classic(s) => s
                .read_frame_with_timestamps()
                .map(|(f, ts)| (CanAnyFrame::from(f), ts)),
            Sock::Fd(s) => s.read_frame_with_timestamps(),
        }
    }
}

/// State shared between the source and its receive thread.
#[derive(Debug, Default)]
struct Shared {
    stop: AtomicBool,
    dropped: AtomicU64,
    /// Fatal receive error, reported once by `next_sample`.
    error: Mutex<Option<String>>,
}

fn receive_loop(sock: Sock, kernel_ts: bool, tx: Sender<RxFrame>, shared: Arc<Shared>) {
    while !shared.stop.load(Ordering::Relaxed) {
        let rx = match sock.read() {
            Ok((frame, ts)) => {
                let t = match ts.socket {
                    Some(t) if kernel_ts => t,
                    _ => SystemTime::now(),
                };
                rx_frame(&frame, system_time_s(t))
            }
            Err(e) => match e.kind() {
                io::ErrorKind::WouldBlock
                | io::ErrorKind::TimedOut
                | io::ErrorKind::Interrupted => continue,
                // A read of an unexpected length (or a truncated control
                // message): skip the frame, keep reading.
                io::ErrorKind::InvalidData => RxFrame::other(system_time_s(SystemTime::now())),
                _ => {
                    if let Ok(mut err) = shared.error.lock() {
                        *err = Some(format!("receive failed: {e}"));
                    }
                    return;
                }
            },
        };
        match tx.try_send(rx) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
            // The source is gone.
            Err(TrySendError::Disconnected(_)) => return,
        }
    }
}

/// Live SocketCAN source: `RLG_COUNTERS` / `VF_COUNTERS` frames (ICD §6)
/// from a CAN interface, assembled into [`RawSample`]s.
///
/// A receive thread owns the socket (read timeout 100 ms so it notices a
/// stop request) and hands each frame with its receive timestamp (see the
/// [module docs](self)) to [`next_sample`](SampleSource::next_sample)
/// through a bounded channel of [`CHANNEL_CAPACITY`] frames; when the
/// consumer falls behind, frames are dropped (never blocking the receive
/// side) and counted in [`SourceStats::dropped_frames`]. Because counters
/// are latched, a dropped frame costs time resolution (a `span > 1`
/// sample), not pulses.
///
/// `next_sample` blocks (without spinning) until a sample is assembled;
/// it returns `None` once the receive thread has stopped (after a fatal
/// receive error, reported once as [`SourceError::Can`]). Stats are
/// updated by `next_sample`. Dropping the source stops and joins the
/// receive thread (within about 100 ms).
pub struct SocketCanSource {
    iface: String,
    asm: CounterAssembler,
    rx: Receiver<RxFrame>,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    kernel_ts: bool,
    finished: bool,
}

impl SocketCanSource {
    /// Opens CAN interface `iface` (e.g. `can0`, `vcan0`) and starts the
    /// receive thread. A layout with messages longer than 8 bytes opens a
    /// CAN FD socket. Errors name the interface.
    pub fn open(
        iface: &str,
        layout: FrameLayout,
        cfg: AssemblerConfig,
    ) -> Result<Self, SourceError> {
        let can_err = |reason: String| SourceError::Can {
            iface: iface.to_string(),
            reason,
        };
        let fd = layout.rlg.len > 8 || layout.vf.len > 8;
        let sock = Sock::open(iface, fd).map_err(|e| can_err(format!("cannot open: {e}")))?;
        sock.set_read_timeout(READ_TIMEOUT)
            .map_err(|e| can_err(format!("cannot set read timeout: {e}")))?;
        let kernel_ts = sock.set_recv_timestamp(true).is_ok();
        let (tx, rx) = crossbeam_channel::bounded(CHANNEL_CAPACITY);
        let shared = Arc::new(Shared::default());
        let thread_shared = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name(format!("can-rx-{iface}"))
            .spawn(move || receive_loop(sock, kernel_ts, tx, thread_shared))
            .map_err(|e| can_err(format!("cannot start receive thread: {e}")))?;
        Ok(Self {
            iface: iface.to_string(),
            asm: CounterAssembler::new(layout, cfg),
            rx,
            shared,
            thread: Some(thread),
            kernel_ts,
            finished: false,
        })
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// Whether frames carry kernel receive timestamps (`SO_TIMESTAMPNS`
    /// accepted); otherwise they are stamped on receipt by the thread.
    pub fn kernel_timestamps(&self) -> bool {
        self.kernel_ts
    }

    /// The assembler (configuration, layout).
    pub fn assembler(&self) -> &CounterAssembler {
        &self.asm
    }

    fn push(&mut self, f: &RxFrame) {
        match f.kind {
            RxKind::Data => self.asm.push_can(f.t_s, f.id, f.data()),
            RxKind::Other => {
                let st = self.asm.stats_mut();
                st.frames += 1;
                st.other_frames += 1;
            }
        }
    }

    fn sync_stats(&mut self) {
        self.asm.stats_mut().dropped_frames = self.shared.dropped.load(Ordering::Relaxed);
    }

    fn stop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            // A panicked receive thread has nothing left to clean up.
            let _ = t.join();
        }
    }
}

impl SampleSource for SocketCanSource {
    fn next_sample(&mut self) -> Option<Result<RawSample, SourceError>> {
        loop {
            if let Some(s) = self.asm.pop() {
                self.sync_stats();
                return Some(Ok(s));
            }
            if self.finished {
                self.sync_stats();
                let err = self.shared.error.lock().ok().and_then(|mut e| e.take());
                return err.map(|reason| {
                    Err(SourceError::Can {
                        iface: self.iface.clone(),
                        reason,
                    })
                });
            }
            match self.rx.recv() {
                Ok(f) => {
                    self.push(&f);
                    // Take what is already queued without blocking again.
                    while self.asm.pending() == 0 {
                        match self.rx.try_recv() {
                            Ok(f) => self.push(&f),
                            Err(_) => break,
                        }
                    }
                }
                Err(RecvError) => {
                    // The receive thread ended: flush pending samples.
                    self.stop();
                    self.asm.finish();
                    self.finished = true;
                }
            }
        }
    }

    fn stats(&self) -> &SourceStats {
        self.asm.stats()
    }
}

impl Drop for SocketCanSource {
    fn drop(&mut self) {
        self.stop();
    }
}

impl std::fmt::Debug for SocketCanSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SocketCanSource")
            .field("iface", &self.iface)
            .field("kernel_timestamps", &self.kernel_ts)
            .field("finished", &self.finished)
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ::socketcan::{CanDataFrame, CanFdFrame, CanFrame, CanRemoteFrame, ExtendedId, StandardId};

    #[test]
    fn converts_standard_extended_fd_and_remote_frames() {
        let f =
            CanFrame::Data(CanDataFrame::new(StandardId::new(0x100).unwrap(), &[1, 2, 3]).unwrap());
        let rx = rx_frame(&CanAnyFrame::from(f), 1.5);
        assert_eq!(
            (rx.kind, rx.id, rx.data(), rx.t_s),
            (RxKind::Data, 0x100, &[1u8, 2, 3][..], 1.5)
        );

        let f = CanDataFrame::new(ExtendedId::new(0x100).unwrap(), &[9; 8]).unwrap();
        let rx = rx_frame(&CanAnyFrame::Normal(f), 2.0);
        assert_eq!((rx.id, rx.data()), (0x100 | CAN_EFF_FLAG, &[9u8; 8][..]));

        let f = CanFdFrame::new(StandardId::new(0x101).unwrap(), &[7; 64]).unwrap();
        let rx = rx_frame(&CanAnyFrame::Fd(f), 3.0);
        assert_eq!((rx.id, rx.data()), (0x101, &[7u8; 64][..]));

        let f = CanRemoteFrame::new_remote(StandardId::new(0x100).unwrap(), 8).unwrap();
        assert_eq!(rx_frame(&CanAnyFrame::Remote(f), 4.0).kind, RxKind::Other);
    }

    #[test]
    fn epoch_seconds() {
        assert_eq!(system_time_s(UNIX_EPOCH + Duration::from_millis(1500)), 1.5);
    }
}
