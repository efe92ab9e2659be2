//! The C ABI of `rlg-client`: what a C or C++ navigation process links
//! (`librlg_client_c.a` or `librlg_client_c.so`) to read rlgd's stripped
//! rates, ICD §7 `StrippedRate` on the iceoryx2 service `rlg/rate`.
//! `include/rlg_client.h` is generated from this file by cbindgen
//! (`tests/header.rs` checks that the committed header is what cbindgen
//! makes of it; `RLG_BLESS=1` rewrites it); `include/rlg_rate.h` has the
//! struct itself and `include/rlg_client.hpp` a C++ RAII wrapper.
//!
//! The contract, for every function:
//!
//! * Every call returns an [`RlgStatus`]: `RLG_STATUS_OK` (0) on success,
//!   `RLG_STATUS_TIMEOUT` (1) when a receive found no message in time, a
//!   negative code on failure. [`rlg_status_str`] names a code;
//!   [`rlg_client_last_error`] (or the open's error buffer) says what
//!   happened, in a sentence that names the cause and the remedy.
//! * No Rust panic crosses the boundary: a panic (a bug) is caught and
//!   returned as `RLG_STATUS_PANIC`. NULL pointers are refused with
//!   `RLG_STATUS_INVALID_ARGUMENT`, never dereferenced.
//! * A client is used by the thread that opened it (iceoryx2 ports are not
//!   thread-safe): a call from another thread returns
//!   `RLG_STATUS_WRONG_THREAD` and does nothing. Two threads that both
//!   read open a client each.
//! * Receiving allocates nothing: the message is copied (72 bytes) from
//!   shared memory into the caller's `StrippedRate`, and the tracker's
//!   verdict into the caller's [`RlgVerdict`]. Only opening, closing and
//!   the error path allocate.
//! * A client only opens `rlg/rate` (rlgd creates it): no daemon is
//!   `RLG_STATUS_NO_DAEMON`, another user's daemon `RLG_STATUS_ACCESS_DENIED`
//!   (iceoryx2 0.10 files are owner-only: run as the daemon's user).
#![warn(missing_docs)]

use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Duration;

use rlg_client::{ClientError, RateClient, SeqEvent, SeqTracker, StrippedRate};

/// Version of this ABI: bumped when a function or struct changes
/// incompatibly (additions keep it).
pub const RLG_CLIENT_ABI_VERSION: u32 = 1;

/// Largest subscriber buffer, samples (ICD §7); also the default (`buffer` 0).
pub const RLG_CLIENT_MAX_BUFFER: u32 = 256;

/// What a call did. Negative values are failures.
#[repr(i32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RlgStatus {
    /// Success (a receive wrote a message).
    Ok = 0,
    /// A receive found no message within its timeout (nothing written).
    Timeout = 1,
    /// No rlgd publishes `rlg/rate` under this prefix: it is not running,
    /// runs with another prefix, or is shutting down. Retry later.
    NoDaemon = -1,
    /// This process may not read the running daemon's iceoryx2 files (they
    /// belong to another user and iceoryx2 0.10 makes them owner-only): run
    /// it as the daemon's user, or give a separate instance its own
    /// root path (`RLGD_IOX2_CONFIG`).
    AccessDenied = -2,
    /// A NULL pointer, a buffer above 256, a node name or prefix that
    /// iceoryx2 does not accept, or a string that is not UTF-8.
    InvalidArgument = -3,
    /// `rlg/rate` exists but does not match ICD §7 (payload type, size,
    /// settings): another rlgd version.
    Incompatible = -4,
    /// The iceoryx2 config file (`RLGD_IOX2_CONFIG`,
    /// `/etc/rlgd/iceoryx2.toml`) could not be read.
    Config = -5,
    /// Another iceoryx2 failure (node, port, receive or wait).
    Ipc = -6,
    /// The client was opened by another thread.
    WrongThread = -7,
    /// A bug in this library, caught at the boundary (the client may be
    /// closed; please report the message).
    Panic = -8,
}

/// What the sequence tracker found about a received message.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RlgSeqKind {
    /// The first message this client received.
    First = 0,
    /// Follows the previous message without a gap.
    InOrder = 1,
    /// Messages were lost before this one (this client's buffer
    /// overflowed: it read too slowly): `missing` sample periods are covered
    /// by no message received, and their angle is missing from
    /// [`rlg_client_angle`]. The message itself is counted.
    Gap = 2,
    /// `seq` went back and the message says why (flag `GAP`: the source
    /// restarted): tracking continues from this message, which is counted.
    Reset = 3,
    /// A message seen before, sent again (a restarted fusion republishes
    /// its predecessor's last samples, flag `RLG_RATE_FLAG_REPEAT`): not
    /// counted in the angle. Skip it.
    Duplicate = 4,
}

/// The tracker's verdict on one received message.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RlgVerdict {
    /// What was found.
    pub kind: RlgSeqKind,
    /// Padding (zero).
    pub reserved: u32,
    /// `RLG_SEQ_KIND_GAP`: sample periods lost before this message; else 0.
    pub missing: u64,
    /// `seq` of the previous counted message (this message's own for
    /// `RLG_SEQ_KIND_FIRST`).
    pub previous_seq: u64,
}

/// The tracker's counters since the client was opened.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RlgStats {
    /// Messages counted (duplicates not included).
    pub messages: u64,
    /// Gaps found (each one or more lost messages).
    pub gaps: u64,
    /// Sample periods lost in gaps, summed.
    pub missing_periods: u64,
    /// Repeated messages skipped.
    pub duplicates: u64,
    /// Times `seq` went back with flag `GAP` (source restarts).
    pub resets: u64,
    /// Sample periods covered by the counted messages (sum of `span`).
    pub periods: u64,
    /// `seq` of the last counted message (valid if `has_last_seq`).
    pub last_seq: u64,
    /// 1 once a message was counted, else 0.
    pub has_last_seq: u16,
    /// Union of the `flags` of all counted messages (`RLG_RATE_FLAG_*`).
    pub flags_seen: u16,
    /// Padding (zero).
    pub reserved: u32,
}

/// An open subscriber of `rlg/rate` with its sequence tracker. Opaque:
/// from [`rlg_client_open`], freed by [`rlg_client_close`].
pub struct RlgClient {
    client: RateClient,
    tracker: SeqTracker,
    owner: libc::pthread_t,
    /// The last failure's message ("" before any).
    error: CString,
}

fn status_of(e: &ClientError) -> RlgStatus {
    match e {
        ClientError::NoDaemon { .. } => RlgStatus::NoDaemon,
        ClientError::PermissionDenied(_) => RlgStatus::AccessDenied,
        ClientError::InvalidBuffer { .. } | ClientError::InvalidPrefix { .. } => {
            RlgStatus::InvalidArgument
        }
        ClientError::Incompatible { .. } => RlgStatus::Incompatible,
        ClientError::Config(_) => RlgStatus::Config,
        _ => RlgStatus::Ipc,
    }
}

/// `msg` as a C string (interior NULs, which no message has, become spaces).
fn c_message(msg: &str) -> CString {
    CString::new(msg.replace('\0', " ")).unwrap_or_default()
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    let what = p
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    format!("rlg_client: internal error (a bug, please report): {what}")
}

/// Copies `msg` into `buf` (`len` bytes, NUL-terminated, cut at a UTF-8
/// character boundary if it does not fit); nothing if `buf` is NULL or `len` 0.
///
/// # Safety
/// `buf` is NULL or points to `len` writable bytes.
unsafe fn write_message(buf: *mut c_char, len: usize, msg: &str) {
    if buf.is_null() || len == 0 {
        return;
    }
    let mut n = msg.len().min(len - 1);
    while !msg.is_char_boundary(n) {
        n -= 1;
    }
    // SAFETY: n < len bytes to a buffer of len bytes, from a live &str.
    unsafe {
        std::ptr::copy_nonoverlapping(msg.as_ptr(), buf.cast::<u8>(), n);
        *buf.add(n) = 0;
    }
}

/// A C string argument: `None` for NULL, an error for non-UTF-8.
///
/// # Safety
/// `p` is NULL or a NUL-terminated string.
unsafe fn str_arg<'a>(p: *const c_char, what: &str) -> Result<Option<&'a str>, String> {
    if p.is_null() {
        return Ok(None);
    }
    // SAFETY: the caller promises a NUL-terminated string.
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map(Some)
        .map_err(|_| format!("rlg_client_open: {what} is not UTF-8"))
}

/// Opens `rlg/rate` of the rlgd running under iceoryx2 prefix `prefix` and
/// writes the new client to `*out`.
///
/// * `prefix`: iceoryx2 `global.prefix` of the daemon; NULL: the
///   `RLGD_IOX2_PREFIX` environment variable if set, else the iceoryx2
///   config file's (`RLGD_IOX2_CONFIG`, `/etc/rlgd/iceoryx2.toml`, iceoryx2's
///   own lookup), else `iox2_`, exactly as rlgd itself resolves it.
/// * `node_name`: the iceoryx2 node name of this process (shown by `iox2
///   node list`); NULL: `rlg-client-c`.
/// * `buffer`: subscriber buffer, samples, 1..=256 (0: 256). At 2 kHz 256
///   samples ride out 128 ms without reading; past that this client loses
///   its oldest samples (never the daemon's problem) and the verdict says
///   `RLG_SEQ_KIND_GAP`.
/// * `err`, `err_len`: optional buffer (NULL, 0 for none) that receives
///   the error message on failure, NUL-terminated and cut to fit.
///
/// Returns `RLG_STATUS_OK` with `*out` set, or a failure with `*out` set
/// to NULL: `RLG_STATUS_NO_DAEMON`, `RLG_STATUS_ACCESS_DENIED`,
/// `RLG_STATUS_INVALID_ARGUMENT`, `RLG_STATUS_INCOMPATIBLE`,
/// `RLG_STATUS_CONFIG`, `RLG_STATUS_IPC`. iceoryx2's signal handling is
/// left off: SIGINT and SIGTERM stay the program's.
///
/// # Safety
/// `prefix` and `node_name` are NULL or NUL-terminated strings; `out` points
/// to a writable `RlgClient *`; `err` is NULL or points to `err_len`
/// writable bytes.
#[no_mangle]
pub unsafe extern "C" fn rlg_client_open(
    prefix: *const c_char,
    node_name: *const c_char,
    buffer: u32,
    out: *mut *mut RlgClient,
    err: *mut c_char,
    err_len: usize,
) -> RlgStatus {
    let result = catch_unwind(AssertUnwindSafe(
        || -> Result<RlgClient, (RlgStatus, String)> {
            let invalid = |m: String| (RlgStatus::InvalidArgument, m);
            // SAFETY: the caller's promise on both strings.
            let prefix = unsafe { str_arg(prefix, "prefix") }.map_err(invalid)?;
            // SAFETY: as above.
            let name = unsafe { str_arg(node_name, "node_name") }.map_err(invalid)?;
            let buffer = match buffer {
                0 => rlg_client::DEFAULT_BUFFER,
                b => usize::try_from(b).unwrap_or(usize::MAX),
            };
            let mut b = RateClient::builder(name.unwrap_or("rlg-client-c")).buffer(buffer);
            if let Some(p) = prefix {
                b = b.prefix(p);
            }
            let client = b.open().map_err(|e| (status_of(&e), chain(&e)))?;
            Ok(RlgClient {
                client,
                tracker: SeqTracker::new(),
                // SAFETY: pthread_self has no preconditions.
                owner: unsafe { libc::pthread_self() },
                error: CString::default(),
            })
        },
    ));
    let (status, client) = match result {
        Ok(Ok(c)) => (RlgStatus::Ok, Box::into_raw(Box::new(c))),
        Ok(Err((s, m))) => {
            // SAFETY: the caller's promise on err.
            unsafe { write_message(err, err_len, &m) };
            (s, std::ptr::null_mut())
        }
        Err(p) => {
            // SAFETY: as above.
            unsafe { write_message(err, err_len, &panic_message(p.as_ref())) };
            (RlgStatus::Panic, std::ptr::null_mut())
        }
    };
    if out.is_null() {
        if !client.is_null() {
            // SAFETY: just made by Box::into_raw on this thread.
            drop(unsafe { Box::from_raw(client) });
        }
        // SAFETY: the caller's promise on err.
        unsafe { write_message(err, err_len, "rlg_client_open: `out` is NULL") };
        return RlgStatus::InvalidArgument;
    }
    // SAFETY: out is non-NULL and the caller promises it is writable.
    unsafe { *out = client };
    status
}

/// The client behind `c` if it may be used from this thread.
///
/// # Safety
/// `c` is NULL or a live pointer from [`rlg_client_open`].
unsafe fn client_ref<'a>(c: *const RlgClient) -> Result<&'a RlgClient, RlgStatus> {
    if c.is_null() {
        return Err(RlgStatus::InvalidArgument);
    }
    // SAFETY: non-NULL and live by the caller's promise.
    let c = unsafe { &*c };
    // SAFETY: pthread_self/pthread_equal have no preconditions.
    if unsafe { libc::pthread_equal(libc::pthread_self(), c.owner) } == 0 {
        return Err(RlgStatus::WrongThread);
    }
    Ok(c)
}

/// [`client_ref`], for changing it.
///
/// # Safety
/// `c` is NULL or a live pointer from [`rlg_client_open`], used by one thread.
unsafe fn client_mut<'a>(c: *mut RlgClient) -> Result<&'a mut RlgClient, RlgStatus> {
    // SAFETY: the caller's promise.
    unsafe { client_ref(c) }?;
    // SAFETY: checked above: non-NULL, live, this thread's.
    Ok(unsafe { &mut *c })
}

fn timeout_of(us: i64) -> Duration {
    u64::try_from(us).map_or(Duration::MAX, Duration::from_micros)
}

fn verdict_of(event: SeqEvent, previous: Option<u64>, seq: u64) -> RlgVerdict {
    let (kind, missing) = match event {
        SeqEvent::First => (RlgSeqKind::First, 0),
        SeqEvent::InOrder => (RlgSeqKind::InOrder, 0),
        SeqEvent::Gap { missing } => (RlgSeqKind::Gap, missing),
        SeqEvent::Reset { .. } => (RlgSeqKind::Reset, 0),
        SeqEvent::Duplicate { .. } => (RlgSeqKind::Duplicate, 0),
    };
    RlgVerdict {
        kind,
        reserved: 0,
        missing,
        previous_seq: previous.unwrap_or(seq),
    }
}

impl RlgClient {
    /// One receive: `Ok(None)` on timeout; the message and its verdict.
    fn recv(&mut self, timeout: Duration) -> Result<Option<(StrippedRate, RlgVerdict)>, RlgStatus> {
        match self.client.recv_timeout(timeout) {
            Ok(Some(m)) => {
                let previous = self.tracker.last_seq();
                let event = self.tracker.observe(&m);
                Ok(Some((m, verdict_of(event, previous, m.seq))))
            }
            Ok(None) => Ok(None),
            Err(e) => {
                self.error = c_message(&chain(&e));
                Err(status_of(&e))
            }
        }
    }
}

/// Runs `f` on the client for reading, catching a panic.
///
/// # Safety
/// `c` is NULL or a live pointer from [`rlg_client_open`].
unsafe fn with_client_ref(
    c: *const RlgClient,
    f: impl FnOnce(&RlgClient) -> RlgStatus,
) -> RlgStatus {
    // SAFETY: the caller's promise.
    let client = match unsafe { client_ref(c) } {
        Ok(c) => c,
        Err(s) => return s,
    };
    catch_unwind(AssertUnwindSafe(|| f(client))).unwrap_or(RlgStatus::Panic)
}

/// Runs `f` on the client, catching a panic (recorded as its last error).
///
/// # Safety
/// `c` is NULL or a live pointer from [`rlg_client_open`].
unsafe fn with_client(c: *mut RlgClient, f: impl FnOnce(&mut RlgClient) -> RlgStatus) -> RlgStatus {
    // SAFETY: the caller's promise.
    let client = match unsafe { client_mut(c) } {
        Ok(c) => c,
        Err(s) => return s,
    };
    match catch_unwind(AssertUnwindSafe(|| f(&mut *client))) {
        Ok(s) => s,
        Err(p) => {
            // the panic left `client` untouched or mid-call: record and report
            let m = panic_message(p.as_ref());
            if let Ok(c) = catch_unwind(AssertUnwindSafe(|| c_message(&m))) {
                client.error = c;
            }
            RlgStatus::Panic
        }
    }
}

/// Receives the next message into `*out`: at once if one is pending,
/// otherwise sleeping on `rlg/rate`'s event service (no polling) for up to
/// `timeout_us` microseconds (0: do not wait; negative: until a message
/// arrives). Writes the tracker's verdict on it to `*verdict` (NULL: not
/// wanted) and adds it to the integrated angle unless it is a duplicate.
///
/// Returns `RLG_STATUS_OK` (message and verdict written),
/// `RLG_STATUS_TIMEOUT` (nothing written), or a failure
/// (`RLG_STATUS_INVALID_ARGUMENT` for a NULL `c` or `out`,
/// `RLG_STATUS_WRONG_THREAD`, `RLG_STATUS_IPC`). Allocates nothing.
///
/// # Safety
/// `c` is NULL or a live client; `out` is NULL or points to a writable
/// `StrippedRate`; `verdict` is NULL or points to a writable `RlgVerdict`.
#[no_mangle]
pub unsafe extern "C" fn rlg_client_recv(
    c: *mut RlgClient,
    timeout_us: i64,
    out: *mut StrippedRate,
    verdict: *mut RlgVerdict,
) -> RlgStatus {
    if out.is_null() {
        return RlgStatus::InvalidArgument;
    }
    // SAFETY: the caller's promise on c.
    unsafe {
        with_client(c, |c| match c.recv(timeout_of(timeout_us)) {
            Ok(Some((m, v))) => {
                // SAFETY: out is non-NULL and writable; verdict NULL or writable.
                *out = m;
                if !verdict.is_null() {
                    *verdict = v;
                }
                RlgStatus::Ok
            }
            Ok(None) => RlgStatus::Timeout,
            Err(s) => s,
        })
    }
}

/// Receives up to `capacity` messages into `out[0..]`: waits as
/// [`rlg_client_recv`] does (up to `timeout_us`) for the first, then takes
/// those already pending without waiting. Writes how many to `*received`
/// and each one's verdict to `verdicts[i]` (NULL: not wanted).
///
/// Returns `RLG_STATUS_OK` (`*received` >= 1), `RLG_STATUS_TIMEOUT`
/// (`*received` = 0), or a failure (`*received` says how many were written
/// before it). Allocates nothing.
///
/// # Safety
/// `c` is NULL or a live client; `out` points to `capacity` writable
/// `StrippedRate`s; `verdicts` is NULL or points to `capacity` writable
/// `RlgVerdict`s; `received` points to a writable `size_t`.
#[no_mangle]
pub unsafe extern "C" fn rlg_client_recv_batch(
    c: *mut RlgClient,
    timeout_us: i64,
    out: *mut StrippedRate,
    verdicts: *mut RlgVerdict,
    capacity: usize,
    received: *mut usize,
) -> RlgStatus {
    if out.is_null() || received.is_null() || capacity == 0 {
        return RlgStatus::InvalidArgument;
    }
    // SAFETY: received is non-NULL and writable.
    unsafe { *received = 0 };
    // SAFETY: the caller's promise on c.
    unsafe {
        with_client(c, |c| {
            let mut n = 0;
            let mut timeout = timeout_of(timeout_us);
            while n < capacity {
                match c.recv(timeout) {
                    Ok(Some((m, v))) => {
                        // SAFETY: n < capacity elements of out / verdicts.
                        *out.add(n) = m;
                        if !verdicts.is_null() {
                            *verdicts.add(n) = v;
                        }
                        n += 1;
                        *received = n;
                        timeout = Duration::ZERO;
                    }
                    Ok(None) => break,
                    Err(s) => return s,
                }
            }
            if n == 0 {
                RlgStatus::Timeout
            } else {
                RlgStatus::Ok
            }
        })
    }
}

/// Writes the integrated case angle, rad, x y z, to `out_rad[0..3]`: the
/// sum of `dtheta_rad` over every message counted since the open
/// (compensated summation; complete while `RlgStats.gaps` is 0).
///
/// # Safety
/// `c` is NULL or a live client; `out_rad` is NULL or points to 3
/// writable doubles.
#[no_mangle]
pub unsafe extern "C" fn rlg_client_angle(c: *const RlgClient, out_rad: *mut f64) -> RlgStatus {
    if out_rad.is_null() {
        return RlgStatus::InvalidArgument;
    }
    // SAFETY: the caller's promise on c.
    unsafe {
        with_client_ref(c, |c| {
            let a = c.tracker.angle_rad();
            // SAFETY: out_rad points to 3 writable doubles.
            std::ptr::copy_nonoverlapping(a.as_ptr(), out_rad, 3);
            RlgStatus::Ok
        })
    }
}

/// Writes the tracker's counters to `*out`.
///
/// # Safety
/// `c` is NULL or a live client; `out` is NULL or points to a writable
/// `RlgStats`.
#[no_mangle]
pub unsafe extern "C" fn rlg_client_stats(c: *const RlgClient, out: *mut RlgStats) -> RlgStatus {
    if out.is_null() {
        return RlgStatus::InvalidArgument;
    }
    // SAFETY: the caller's promise on c.
    unsafe {
        with_client_ref(c, |c| {
            let t = &c.tracker;
            // SAFETY: out is non-NULL and writable.
            *out = RlgStats {
                messages: t.messages(),
                gaps: t.gaps(),
                missing_periods: t.missing_periods(),
                duplicates: t.duplicates(),
                resets: t.resets(),
                periods: t.periods(),
                last_seq: t.last_seq().unwrap_or(0),
                has_last_seq: u16::from(t.last_seq().is_some()),
                flags_seen: t.flags_seen().bits(),
                reserved: 0,
            };
            RlgStatus::Ok
        })
    }
}

/// Writes the number of publishers on `rlg/rate` now to `*out` (0: the
/// daemon is gone; a restarted daemon reconnects to this client by itself).
///
/// # Safety
/// `c` is NULL or a live client; `out` is NULL or points to a writable
/// `uint32_t`.
#[no_mangle]
pub unsafe extern "C" fn rlg_client_publishers(c: *const RlgClient, out: *mut u32) -> RlgStatus {
    if out.is_null() {
        return RlgStatus::InvalidArgument;
    }
    // SAFETY: the caller's promise on c.
    unsafe {
        with_client_ref(c, |c| {
            // SAFETY: out is non-NULL and writable.
            *out = u32::try_from(c.client.publisher_count()).unwrap_or(u32::MAX);
            RlgStatus::Ok
        })
    }
}

/// The message of the client's last failure ("" if none), valid until the
/// next call on the client or its close; a fixed message for a NULL `c`.
/// Never NULL.
///
/// # Safety
/// `c` is NULL or a live client.
#[no_mangle]
pub unsafe extern "C" fn rlg_client_last_error(c: *const RlgClient) -> *const c_char {
    if c.is_null() {
        return c"rlg_client: the client is NULL".as_ptr();
    }
    // SAFETY: live by the caller's promise; only read.
    unsafe { &*c }.error.as_ptr()
}

/// Closes the client: unsubscribes, removes its iceoryx2 node and frees it.
/// NULL is accepted (nothing to do). Returns `RLG_STATUS_WRONG_THREAD`
/// without closing when called from another thread than the opener's
/// (iceoryx2 ports must be dropped where they were made).
///
/// # Safety
/// `c` is NULL or a live client, not used after this call (unless it
/// returned `RLG_STATUS_WRONG_THREAD`).
#[no_mangle]
pub unsafe extern "C" fn rlg_client_close(c: *mut RlgClient) -> RlgStatus {
    if c.is_null() {
        return RlgStatus::Ok;
    }
    // SAFETY: the caller's promise.
    if let Err(s) = unsafe { client_mut(c) } {
        return s;
    }
    // SAFETY: made by Box::into_raw in rlg_client_open, closed once.
    let boxed = unsafe { Box::from_raw(c) };
    match catch_unwind(AssertUnwindSafe(move || drop(boxed))) {
        Ok(()) => RlgStatus::Ok,
        Err(_) => RlgStatus::Panic,
    }
}

/// The name and meaning of a status code, e.g. `"RLG_STATUS_NO_DAEMON: no
/// rlgd publishes rlg/rate under this prefix"`; static, never NULL.
#[no_mangle]
pub extern "C" fn rlg_status_str(status: i32) -> *const c_char {
    let s: &CStr = match status {
        0 => c"RLG_STATUS_OK: success",
        1 => c"RLG_STATUS_TIMEOUT: no message within the timeout",
        -1 => c"RLG_STATUS_NO_DAEMON: no rlgd publishes rlg/rate under this prefix",
        -2 => c"RLG_STATUS_ACCESS_DENIED: the daemon's iceoryx2 files belong to another user",
        -3 => c"RLG_STATUS_INVALID_ARGUMENT: a NULL pointer or an invalid value",
        -4 => c"RLG_STATUS_INCOMPATIBLE: rlg/rate does not match ICD 7 (another rlgd version?)",
        -5 => c"RLG_STATUS_CONFIG: the iceoryx2 config file could not be read",
        -6 => c"RLG_STATUS_IPC: an iceoryx2 failure",
        -7 => c"RLG_STATUS_WRONG_THREAD: the client belongs to another thread",
        -8 => c"RLG_STATUS_PANIC: internal error (a bug)",
        _ => c"unknown rlg_client status",
    };
    s.as_ptr()
}

/// An error and its sources, each said once: `top: cause: cause` (the
/// wrappers of rlg-client and rlg-ipc do not repeat their source's text).
fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ptr::{null, null_mut};

    fn open(prefix: &CStr, buffer: u32) -> (RlgStatus, *mut RlgClient, String) {
        let mut out = std::ptr::dangling_mut::<RlgClient>(); // must be overwritten
        let mut err = [0 as c_char; 512];
        // SAFETY: valid strings, out and err buffers.
        let s = unsafe {
            rlg_client_open(
                prefix.as_ptr(),
                null(),
                buffer,
                &mut out,
                err.as_mut_ptr(),
                err.len(),
            )
        };
        // SAFETY: write_message NUL-terminates.
        let msg = unsafe { CStr::from_ptr(err.as_ptr()) }
            .to_string_lossy()
            .into_owned();
        (s, out, msg)
    }

    #[test]
    fn no_daemon_is_a_clear_error() {
        let (s, out, msg) = open(c"rlgcnone_", 0);
        assert_eq!(s, RlgStatus::NoDaemon, "{msg}");
        assert!(out.is_null());
        assert!(msg.contains("no rlgd publishing on `rlg/rate`"), "{msg}");
    }

    #[test]
    fn invalid_arguments_are_refused() {
        let (s, out, msg) = open(c"rlgcnone_", 257);
        assert_eq!(s, RlgStatus::InvalidArgument, "{msg}");
        assert!(out.is_null() && msg.contains("1..=256"), "{msg}");
        let (s, _, msg) = open(c"a/b", 0);
        assert_eq!(s, RlgStatus::InvalidArgument, "{msg}");
        assert!(msg.contains("prefix"), "{msg}");
        // SAFETY: NULL everything is what is being tested.
        unsafe {
            assert_eq!(
                rlg_client_open(null(), null(), 0, null_mut(), null_mut(), 0),
                RlgStatus::InvalidArgument
            );
            let mut m = StrippedRate::default();
            assert_eq!(
                rlg_client_recv(null_mut(), 0, &mut m, null_mut()),
                RlgStatus::InvalidArgument
            );
            let mut a = [0.0; 3];
            assert_eq!(
                rlg_client_angle(null_mut(), a.as_mut_ptr()),
                RlgStatus::InvalidArgument
            );
            assert_eq!(rlg_client_close(null_mut()), RlgStatus::Ok);
            let e = CStr::from_ptr(rlg_client_last_error(null()));
            assert!(e.to_bytes().starts_with(b"rlg_client"));
        }
    }

    #[test]
    fn messages_are_cut_to_the_buffer_at_a_char_boundary() {
        let mut buf = [0x55 as c_char; 5];
        // SAFETY: a 5-byte buffer.
        unsafe { write_message(buf.as_mut_ptr(), buf.len(), "ab\u{e9}cd") };
        // "ab" + 2-byte 'é' fits 4 bytes, then NUL
        // SAFETY: NUL-terminated above.
        let s = unsafe { CStr::from_ptr(buf.as_ptr()) };
        assert_eq!(s.to_str(), Ok("ab\u{e9}"));
        let mut buf = [0x55 as c_char; 4];
        // SAFETY: a 4-byte buffer.
        unsafe { write_message(buf.as_mut_ptr(), buf.len(), "ab\u{e9}cd") };
        // SAFETY: NUL-terminated above.
        let s = unsafe { CStr::from_ptr(buf.as_ptr()) };
        assert_eq!(s.to_str(), Ok("ab"), "the 2-byte char does not fit in 3");
    }

    #[test]
    fn max_buffer_is_the_clients() {
        assert_eq!(RLG_CLIENT_MAX_BUFFER as usize, rlg_client::MAX_BUFFER);
    }

    #[test]
    fn every_status_has_a_name() {
        for s in -8..=1 {
            // SAFETY: static strings.
            let n = unsafe { CStr::from_ptr(rlg_status_str(s)) }.to_string_lossy();
            assert!(n.starts_with("RLG_STATUS_"), "{s}: {n}");
        }
    }

    #[test]
    fn verdicts_follow_the_tracker() {
        let mut t = SeqTracker::new();
        let m = |seq, flags| StrippedRate {
            seq,
            span: 1,
            flags,
            ..Default::default()
        };
        let mut v = |msg: StrippedRate| {
            let prev = t.last_seq();
            let e = t.observe(&msg);
            verdict_of(e, prev, msg.seq)
        };
        assert_eq!(v(m(5, 0)).kind, RlgSeqKind::First);
        assert_eq!(v(m(6, 0)).kind, RlgSeqKind::InOrder);
        let g = v(m(9, 0));
        assert_eq!((g.kind, g.missing, g.previous_seq), (RlgSeqKind::Gap, 2, 6));
        assert_eq!(v(m(9, 0)).kind, RlgSeqKind::Duplicate);
        let r = v(m(1, rlg_client::RateFlags::GAP.bits()));
        assert_eq!((r.kind, r.previous_seq), (RlgSeqKind::Reset, 9));
    }
}
