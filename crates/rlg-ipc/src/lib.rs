//! rlgd over iceoryx2: the navigation output of ICD §7 ([`StrippedRate`] on
//! `rlg/rate`) and the internal stage messages ([`RawMsg`] on `rlg/raw`,
//! [`AxisMsg`] on `rlg/axis/{x,y,z}`), each publish-subscribe service paired
//! with an event service of the same name so that every stage sleeps in a
//! WaitSet.
//!
//! [`Outbox`] = publisher + notifier; [`Inbox`] = subscriber + listener; both
//! open the service with the one set of QoS settings in [`Qos`], so that any
//! stage may create it and all of them agree.
//!
//! Navigation processes use `rlg-client`, which only *opens* `rlg/rate`
//! (ICD §7); [`Inbox::open`] opens or creates and is for rlgd's own stages.
//! Monitors use [`Subscription::open_existing`], which never creates a
//! service (a monitor that did would leave services behind and mistake its
//! own empty service for a running daemon).
//!
//! ```no_run
//! use rlg_ipc::{node, Outbox, StrippedRate, RATE_SERVICE, Qos};
//! let node = node("rlgd-fusion")?;
//! let rate = Outbox::<StrippedRate>::open(&node, RATE_SERVICE, Qos::RATE)?;
//! rate.send(StrippedRate::default())?; // publish, then notify
//! # Ok::<(), rlg_ipc::IpcError>(())
//! ```
#![warn(missing_docs)]

use std::fmt::Debug;

use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

/// ICD §7 navigation output: one message per INS sample on `rlg/rate`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("StrippedRate")]
#[repr(C)]
pub struct StrippedRate {
    /// Sample index at the end of the interval.
    pub seq: u64,
    /// Latch time of that sample, CLOCK_MONOTONIC ns.
    pub t_ns: u64,
    /// Stripped angle increment since the previous message, rad.
    pub dtheta_rad: [f64; 3],
    /// `dtheta_rad` / interval length, rad/s.
    pub rate_rad_s: [f64; 3],
    /// Sample periods covered (1; more after lost samples).
    pub span: u32,
    /// Bit i: axis i converged and healthy.
    pub valid: u16,
    /// [`rate_flags`] bits.
    pub flags: u16,
}

/// Bits of [`StrippedRate::flags`] (bit 0 from ICD §7, the rest rlgd's, see README).
pub mod rate_flags {
    /// An axis estimator (re)started.
    pub const RESTARTED: u16 = 1 << 0;
    /// An axis was stripped by fusion with frozen parameters (its worker was late or dead).
    pub const STAND_IN: u16 = 1 << 1;
    /// Pulses of earlier samples are missing (a CSV gap or a resync).
    pub const GAP: u16 = 1 << 2;
    /// A counter increment was ambiguous (CAN gap too long).
    pub const AMBIGUOUS: u16 = 1 << 3;
    /// Republished by a restarted fusion: this `seq` was published before,
    /// with the same increments (the predecessor's last
    /// [`REPUBLISH`](crate::REPUBLISH) samples, which a subscriber that had
    /// not read them lost with the dead publisher's memory). Sum it only if
    /// this `seq` was never received; never a reset.
    pub const REPEAT: u16 = 1 << 4;
}

/// Samples a restarted fusion publishes again before its predecessor's last
/// one (flag [`rate_flags::REPEAT`]): a killed publisher's samples that a
/// subscriber had not read yet vanish from its buffer with the publisher's
/// shared memory. 64 (32 ms at 2 kHz) covers a subscriber that lags the
/// supervisor by up to that much, and leaves room in a 256-sample buffer for
/// the backlog published with them (the periods while no fusion ran, ~100
/// samples): all 256 again would overflow that buffer and lose what they
/// were to save.
pub const REPUBLISH: u64 = 64;

/// A raw sample from the driver (internal, `rlg/raw`).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdRaw")]
#[repr(C)]
pub struct RawMsg {
    /// Unwrapped sample index.
    pub seq: u64,
    /// Latch time, CLOCK_MONOTONIC ns.
    pub t_ns: u64,
    /// Source time, s (recordings: their `t_s`).
    pub t_s: f64,
    /// Periods covered.
    pub span: u32,
    /// Periods missing before (pulses lost).
    pub missing: u32,
    /// RLG increments.
    pub rlg: [i32; 3],
    /// V/F increments.
    pub vf: [i32; 3],
    /// `rlg_types::SampleFlags` bits.
    pub flags: u16,
    /// Padding (zero).
    pub pad: [u8; 6],
}

impl RawMsg {
    /// From a source sample and its monotonic latch time.
    pub fn from_sample(s: &rlg_types::RawSample, t_ns: u64) -> Self {
        Self {
            seq: s.seq,
            t_ns,
            t_s: s.t_s,
            span: s.span,
            missing: s.missing,
            rlg: s.rlg,
            vf: s.vf,
            flags: s.flags.bits(),
            pad: [0; 6],
        }
    }

    /// Back to a source sample.
    pub fn sample(&self) -> rlg_types::RawSample {
        rlg_types::RawSample {
            seq: self.seq,
            t_s: self.t_s,
            span: self.span,
            missing: self.missing,
            rlg: self.rlg,
            vf: self.vf,
            flags: rlg_types::SampleFlags::from_bits_retain(self.flags),
        }
    }
}

/// One axis' stripped sample and estimator state (internal, `rlg/axis/{x,y,z}`).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdAxis")]
#[repr(C)]
pub struct AxisMsg {
    /// Sample index.
    pub seq: u64,
    /// Latch time, CLOCK_MONOTONIC ns.
    pub t_ns: u64,
    /// Stripped increment, rad.
    pub dtheta_rad: f64,
    /// Gain K, RLG counts per V/F count.
    pub k_gain: f64,
    /// V/F bias, counts per period.
    pub bias_counts: f64,
    /// Tracked dither frequency, Hz.
    pub freq_hz: f64,
    /// V/F phase lag, rad.
    pub phase_rad: f64,
    /// V/F fit residual RMS, counts.
    pub residual_counts: f64,
    /// V/F dither amplitude, counts.
    pub amp_vf_counts: f64,
    /// RLG dither amplitude, counts.
    pub amp_rlg_counts: f64,
    /// Periods covered.
    pub span: u32,
    /// Axis 0, 1, 2.
    pub axis: u8,
    /// 0 warming, 1 converged, 2 degraded.
    pub state: u8,
    /// Reason code (`rlg_estimator::Reason` order).
    pub reason: u8,
    /// Converged and healthy.
    pub valid: u8,
    /// First sample after a (re)start.
    pub restarted: u8,
    /// Padding (zero).
    pub pad: [u8; 7],
}

/// One axis in a [`HealthMsg`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdAxisHealth")]
#[repr(C)]
pub struct AxisHealth {
    /// Gain K, RLG counts per V/F count.
    pub k_gain: f64,
    /// V/F bias, counts per period.
    pub bias_counts: f64,
    /// Tracked dither frequency, Hz.
    pub freq_hz: f64,
    /// V/F phase lag, rad.
    pub phase_rad: f64,
    /// V/F fit residual RMS, counts.
    pub residual_counts: f64,
    /// V/F dither amplitude, counts per sample.
    pub amp_vf_counts: f64,
    /// RLG dither amplitude, counts per sample.
    pub amp_rlg_counts: f64,
    /// Sample index of the axis' last message.
    pub last_seq: u64,
    /// 0 warming, 1 converged, 2 degraded.
    pub state: u8,
    /// Reason code (`rlg_estimator::Reason` order: ok, window-filling,
    /// settling, dither-lost, vf-lost, gain-out-of-range, frequency-at-limit,
    /// ill-conditioned, gap).
    pub reason: u8,
    /// Converged and healthy.
    pub valid: u8,
    /// Fusion strips this axis itself now (worker late or dead).
    pub stand_in: u8,
    /// `|integrity_pulses|` is above [`INTEGRITY_ALARM_PULSES`].
    pub integrity_alarm: u8,
    /// Padding (zero).
    pub pad: [u8; 3],
    /// Samples of this axis fusion stripped with frozen parameters, since it started.
    pub stand_in_samples: u64,
    /// Stripped minus trapped integrated angle at whole dither cycles, smoothed
    /// over 1 s, since its reference (NaN before), RLG pulses.
    pub integrity_pulses: f64,
    /// Largest `|integrity_pulses|` since the reference, RLG pulses.
    pub integrity_worst_pulses: f64,
    /// Dither cycles the integrity check has seen (stalls when dither or V/F stops).
    pub dither_cycles: u64,
}

/// `|stripped - trapped|` (RLG pulses) above which an axis' integrity alarm is raised.
pub const INTEGRITY_ALARM_PULSES: f64 = 3.0;

impl From<&AxisMsg> for AxisHealth {
    /// The health view of an axis' last message.
    fn from(m: &AxisMsg) -> Self {
        Self {
            k_gain: m.k_gain,
            bias_counts: m.bias_counts,
            freq_hz: m.freq_hz,
            phase_rad: m.phase_rad,
            residual_counts: m.residual_counts,
            amp_vf_counts: m.amp_vf_counts,
            amp_rlg_counts: m.amp_rlg_counts,
            last_seq: m.seq,
            state: m.state,
            reason: m.reason,
            valid: m.valid,
            ..Default::default()
        }
    }
}

/// The pipeline's health, published by fusion at ~10 Hz on `rlg/health`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdHealth")]
#[repr(C)]
pub struct HealthMsg {
    /// When it was made, CLOCK_MONOTONIC ns.
    pub t_ns: u64,
    /// Last sample index published on `rlg/rate`.
    pub seq: u64,
    /// Messages published on `rlg/rate` since fusion started.
    pub published: u64,
    /// Of those, with an axis stood in for (late or dead worker).
    pub stand_ins: u64,
    /// Axis (re)starts seen.
    pub restarts: u64,
    /// Published message rate over the last period, Hz.
    pub rate_hz: f64,
    /// Latch-to-publish latency over the last period: p50, p99, max, us.
    pub latency_us: [f64; 3],
    /// Per axis x, y, z.
    pub axes: [AxisHealth; 3],
    /// The driver's source counters (its latest [`SourceHealth`]).
    pub source: SourceHealth,
    /// Raw samples fusion lost itself (its input buffer overflowed): their
    /// pulses are missing from `rlg/rate`.
    pub fusion_dropped: u64,
    /// Samples published with pulses missing before them (`GAP`).
    pub gap_samples: u64,
}

/// The driver's source counters (cumulative since the driver started),
/// published at ~10 Hz on `rlg/source` and carried in [`HealthMsg`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdSourceHealth")]
#[repr(C)]
pub struct SourceHealth {
    /// When it was made, CLOCK_MONOTONIC ns (0: no driver seen).
    pub t_ns: u64,
    /// The counters.
    pub stats: rlg_types::SourceStats,
}

/// One stage process in a [`StagesMsg`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdStageHealth")]
#[repr(C)]
pub struct StageHealth {
    /// CPU over the last period, % of one core.
    pub cpu_pct: f64,
    /// Resident memory, KiB.
    pub rss_kib: u64,
    /// Times the supervisor restarted it.
    pub restarts: u32,
    /// Process id (0: not running).
    pub pid: u32,
    /// Running now.
    pub up: u8,
    /// Padding (zero).
    pub pad: [u8; 7],
}

/// The supervisor's view of its stage processes, ~1 Hz on `rlg/stages`, in
/// the order of [`STAGE_NAMES`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("RlgdStages")]
#[repr(C)]
pub struct StagesMsg {
    /// When it was made, CLOCK_MONOTONIC ns.
    pub t_ns: u64,
    /// The supervisor's own CPU over the last period, % of one core.
    pub supervisor_cpu_pct: f64,
    /// Per stage.
    pub stages: [StageHealth; 5],
}

/// Stage names of [`StagesMsg::stages`], in order.
pub const STAGE_NAMES: [&str; 5] = [
    "fusion",
    "estimator-x",
    "estimator-y",
    "estimator-z",
    "driver",
];

/// `rlg/stages` (the supervisor's [`StagesMsg`]).
pub const STAGES_SERVICE: &str = "rlg/stages";

/// `rlg/health`.
pub const HEALTH_SERVICE: &str = "rlg/health";
/// `rlg/raw`.
pub const RAW_SERVICE: &str = "rlg/raw";
/// `rlg/source` (the driver's [`SourceHealth`]).
pub const SOURCE_SERVICE: &str = "rlg/source";
/// `rlg/rate` (ICD §7).
pub const RATE_SERVICE: &str = "rlg/rate";
/// `rlg/axis/{x,y,z}`.
pub const AXIS_SERVICES: [&str; 3] = ["rlg/axis/x", "rlg/axis/y", "rlg/axis/z"];

/// Service settings (the same for every opener).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Largest subscriber buffer (samples).
    pub max_buffer: usize,
    /// Subscribers admitted.
    pub max_subscribers: usize,
    /// Publishers admitted (2: a restarted stage may overlap its predecessor).
    pub max_publishers: usize,
    /// Nodes admitted.
    pub max_nodes: usize,
    /// Samples a publisher keeps for subscribers that connect later (a
    /// restarted stage resumes from them).
    pub history: usize,
}

impl Qos {
    /// Internal services: 2 s of buffer at 2 kHz rides out VM freezes; 1 s
    /// of history lets a restarted fusion (or worker) pick up the samples
    /// published while it was down.
    pub const INTERNAL: Qos = Qos {
        max_buffer: 4096,
        max_subscribers: 8,
        max_publishers: 2,
        max_nodes: 32,
        history: 2048,
    };
    /// `rlg/health`, `rlg/source`, `rlg/stages`: a few seconds of buffer for
    /// monitors; the newest few for late joiners (a restarted worker's warm
    /// start, a monitor's first screen).
    pub const HEALTH: Qos = Qos {
        max_buffer: 64,
        max_subscribers: 16,
        max_publishers: 2,
        max_nodes: 32,
        history: 4,
    };
    /// `rlg/rate`: >= 8 subscribers with up to 256 samples each (ICD §7); no
    /// history (a navigation process starts with the present).
    pub const RATE: Qos = Qos {
        max_buffer: 256,
        max_subscribers: 16,
        max_publishers: 2,
        max_nodes: 32,
        history: 0,
    };
}

/// Errors of the IPC layer (iceoryx2's, with the service named).
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// Creating the node failed.
    #[error("iceoryx2 node `{name}`: {reason}")]
    Node {
        /// Node name.
        name: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// The iceoryx2 config file could not be read.
    #[error("iceoryx2 config {file}: {reason}")]
    Config {
        /// The file.
        file: String,
        /// Why.
        reason: String,
    },
    /// This process may not use the iceoryx2 files of the running rlgd.
    #[error(transparent)]
    AccessDenied(#[from] AccessDenied),
    /// Opening or creating a service or port failed.
    #[error("iceoryx2 service `{service}`: {reason}")]
    Service {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// An open-only constructor found no service to open, or one without a
    /// publisher: no daemon runs with this `RLGD_IOX2_PREFIX`, or it is
    /// going away.
    #[error("iceoryx2 service `{service}`: {detail}")]
    Absent {
        /// Service name.
        service: String,
        /// What was found.
        detail: &'static str,
    },
}

fn absent(service: &str, detail: &'static str) -> IpcError {
    IpcError::Absent {
        service: service.to_string(),
        detail,
    }
}

fn svc_err(service: &str, e: impl Debug) -> IpcError {
    IpcError::Service {
        service: service.to_string(),
        reason: format!("{e:?}"),
    }
}

/// CLOCK_MONOTONIC now, ns: the clock of every `t_ns` in these messages
/// (comparable between processes of one machine).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec we pass; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The iceoryx2 config file of an installed rlgd (`deploy/install.sh`):
/// its own root path (`/run/rlgd/iceoryx2/`) and prefix, so that rlgd
/// neither shares `/tmp/iceoryx2/` with other users' iceoryx2 programs nor
/// changes their configuration.
pub const INSTALLED_CONFIG: &str = "/etc/rlgd/iceoryx2.toml";

/// Environment variable naming the iceoryx2 config file (overrides
/// [`INSTALLED_CONFIG`]).
pub const CONFIG_ENV: &str = "RLGD_IOX2_CONFIG";

/// Environment variable setting iceoryx2's `global.prefix` (isolated
/// instances, tests).
pub const PREFIX_ENV: &str = "RLGD_IOX2_PREFIX";

/// The iceoryx2 config every rlgd process and `rlg-client` uses: the file
/// named by `RLGD_IOX2_CONFIG`, else [`INSTALLED_CONFIG`] if it exists, else
/// iceoryx2's own lookup (`./config/iceoryx2.toml`,
/// `~/.config/iceoryx2/iceoryx2.toml`, `/etc/iceoryx2/iceoryx2.toml`) or its
/// defaults; then `global.prefix` from `RLGD_IOX2_PREFIX` if set.
pub fn iox2_config() -> Result<iceoryx2::config::Config, IpcError> {
    let file = match std::env::var_os(CONFIG_ENV) {
        Some(f) => Some(std::path::PathBuf::from(f)),
        None => Some(std::path::PathBuf::from(INSTALLED_CONFIG)).filter(|p| p.exists()),
    };
    let mut c = match file {
        Some(f) => {
            let cfg_err = |reason: String| IpcError::Config {
                file: f.display().to_string(),
                reason,
            };
            let path = iceoryx2::prelude::FilePath::new(f.as_os_str().as_encoded_bytes())
                .map_err(|e| cfg_err(format!("not a valid path: {e:?}")))?;
            iceoryx2::config::Config::from_file(&path).map_err(|e| cfg_err(format!("{e:?}")))?
        }
        None => {
            // iceoryx2 warns in every process when none of its files exists;
            // the defaults are what rlgd wants then, without the warning
            let home = std::env::var("HOME").unwrap_or_default();
            let installed = [
                "config/iceoryx2.toml".to_string(),
                format!("{home}/.config/iceoryx2/iceoryx2.toml"),
                "/etc/iceoryx2/iceoryx2.toml".to_string(),
            ]
            .iter()
            .any(|p| std::path::Path::new(p).exists());
            if installed {
                iceoryx2::config::Config::global_config().clone()
            } else {
                iceoryx2::config::Config::default()
            }
        }
    };
    if let Ok(p) = std::env::var(PREFIX_ENV) {
        c.global.prefix =
            iceoryx2::prelude::FileName::new(p.as_bytes()).map_err(|e| IpcError::Node {
                name: "-".into(),
                reason: format!("{PREFIX_ENV} `{p}` is not a valid iceoryx2 prefix: {e:?}"),
            })?;
    }
    Ok(c)
}

/// Why this process may not use rlgd's iceoryx2 files (see [`check_access`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "permission denied on rlgd's iceoryx2 files in {root}: they belong to {owner} and iceoryx2 0.10 \
     creates them owner-only, but this process runs as {user}; run it as {owner} (systemd: \
     User={owner_name}; members of the subscriber group: runuser -u {owner_name} -- COMMAND), \
     or give a separate instance its own root-path (RLGD_IOX2_CONFIG); see deploy/README.md"
)]
pub struct AccessDenied {
    /// The iceoryx2 root path.
    pub root: String,
    /// Its owner, `name (uid N)`.
    pub owner: String,
    /// Its owner's name (or uid).
    pub owner_name: String,
    /// This process's effective user, `name (uid N)`.
    pub user: String,
}

/// The name of user `uid` from the system's user database (`getpwuid_r`:
/// `/etc/passwd` and whatever NSS adds), the uid when not found.
pub fn user_name(uid: u32) -> String {
    let mut buf = [0 as libc::c_char; 1024];
    // SAFETY: all-zero is a valid `passwd` (null pointers, zero ids);
    // getpwuid_r fills it and points its strings into `buf`.
    let mut pw: libc::passwd = unsafe { std::mem::zeroed() };
    let mut found: *mut libc::passwd = std::ptr::null_mut();
    // SAFETY: every pointer is to a live local of the given size.
    let rc = unsafe { libc::getpwuid_r(uid, &mut pw, buf.as_mut_ptr(), buf.len(), &mut found) };
    if rc != 0 || found.is_null() || pw.pw_name.is_null() {
        return uid.to_string();
    }
    // SAFETY: on success pw_name is a NUL-terminated string inside `buf`.
    unsafe { std::ffi::CStr::from_ptr(pw.pw_name) }
        .to_string_lossy()
        .into_owned()
}

/// Checks before touching iceoryx2 that this process can use the files
/// under `config`'s root path: iceoryx2 0.10 creates every file there and
/// every shared-memory segment owner-only (0600, static configs 0400), so
/// only their owner (or root) can open a service someone else created.
/// Ok when the root path does not exist yet (this process will create it)
/// or belongs to the effective user.
pub fn check_access(config: &iceoryx2::config::Config) -> Result<(), AccessDenied> {
    use std::os::unix::fs::MetadataExt;
    let root = config.global.root_path().to_string();
    // SAFETY: geteuid has no preconditions and cannot fail.
    let euid = unsafe { libc::geteuid() };
    let who = |uid: u32| format!("`{}` (uid {uid})", user_name(uid));
    match std::fs::metadata(&root) {
        Ok(m) if m.uid() == euid || euid == 0 => Ok(()),
        Ok(m) => Err(AccessDenied {
            root,
            owner: who(m.uid()),
            owner_name: user_name(m.uid()),
            user: who(euid),
        }),
        Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => {
            // not even visible: name the owner of the nearest visible parent
            let owner = std::path::Path::new(&root)
                .ancestors()
                .skip(1)
                .find_map(|p| std::fs::metadata(p).ok().filter(|m| m.uid() != 0))
                .map(|m| m.uid());
            Err(AccessDenied {
                root,
                owner: owner
                    .map(who)
                    .unwrap_or_else(|| "rlgd's service account".into()),
                owner_name: owner.map(user_name).unwrap_or_else(|| "rlgd".into()),
                user: who(euid),
            })
        }
        Err(_) => Ok(()),
    }
}

/// A node named `name` with [`iox2_config`]; signals are left to the caller.
pub fn node(name: &str) -> Result<Node<ipc::Service>, IpcError> {
    let err = |e: &dyn Debug| IpcError::Node {
        name: name.to_string(),
        reason: format!("{e:?}"),
    };
    let n = NodeName::new(name).map_err(|e| err(&e))?;
    let config = iox2_config()?;
    check_access(&config)?;
    NodeBuilder::new()
        .name(&n)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| err(&e))
}

/// How a constructor gets its service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Access {
    /// Open it, or create it if it does not exist (rlgd's stages).
    OpenOrCreate,
    /// Open it only if it exists (monitors).
    OpenExisting,
}

fn pubsub<T: Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    service: &str,
    q: Qos,
    access: Access,
) -> Result<PubSubFactory<ipc::Service, T, ()>, IpcError> {
    use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError as E;
    let name = ServiceName::new(service).map_err(|e| svc_err(service, e))?;
    // on open, these settings are requirements the existing service must meet
    let builder = node
        .service_builder(&name)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(q.max_buffer)
        .history_size(q.history)
        .max_subscribers(q.max_subscribers)
        .max_publishers(q.max_publishers)
        .max_nodes(q.max_nodes)
        .enable_safe_overflow(true);
    match access {
        Access::OpenOrCreate => builder.open_or_create().map_err(|e| svc_err(service, e)),
        Access::OpenExisting => builder.open().map_err(|e| match e {
            E::DoesNotExist => absent(service, "service does not exist"),
            E::IsMarkedForDestruction => absent(service, "service is being removed"),
            other => svc_err(service, other),
        }),
    }
}

fn event(
    node: &Node<ipc::Service>,
    service: &str,
    q: Qos,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
    let name = ServiceName::new(service).map_err(|e| svc_err(service, e))?;
    node.service_builder(&name)
        .event()
        .max_notifiers(q.max_publishers + 2)
        .max_listeners(q.max_subscribers + 2)
        .max_nodes(q.max_nodes)
        .open_or_create()
        .map_err(|e| svc_err(service, e))
}

fn publishers<T: Debug + ZeroCopySend + 'static>(
    svc: &PubSubFactory<ipc::Service, T, ()>,
) -> usize {
    use iceoryx2::service::port_factory::PortFactory as _;
    svc.dynamic_config().number_of_publishers()
}

/// A handle on a publish-subscribe service that only looks at it (who is
/// connected), for the supervisor's start-up barrier.
pub struct ServiceWatch<T: Debug + ZeroCopySend + 'static> {
    svc: PubSubFactory<ipc::Service, T, ()>,
}

impl<T: Debug + ZeroCopySend + 'static> ServiceWatch<T> {
    /// Opens (or creates) `service`.
    pub fn open(node: &Node<ipc::Service>, service: &str, q: Qos) -> Result<Self, IpcError> {
        Ok(Self {
            svc: pubsub::<T>(node, service, q, Access::OpenOrCreate)?,
        })
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory as _;
        self.svc.dynamic_config().number_of_subscribers()
    }
}

/// Publisher + notifier of one service. `send` never blocks (safe overflow).
pub struct Outbox<T: Debug + ZeroCopySend + 'static> {
    name: &'static str,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    _svc: PubSubFactory<ipc::Service, T, ()>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Outbox<T> {
    /// Opens (or creates) `service` for publishing.
    pub fn open(
        node: &Node<ipc::Service>,
        service: &'static str,
        q: Qos,
    ) -> Result<Self, IpcError> {
        let svc = pubsub::<T>(node, service, q, Access::OpenOrCreate)?;
        let publisher = svc
            .publisher_builder()
            .create()
            .map_err(|e| svc_err(service, e))?;
        let ev = event(node, service, q)?;
        let notifier = ev
            .notifier_builder()
            .create()
            .map_err(|e| svc_err(service, e))?;
        Ok(Self {
            name: service,
            publisher,
            notifier,
            _svc: svc,
        })
    }

    /// Publishes one message (zero-copy loan, no allocation); does not notify.
    #[inline]
    pub fn publish(&self, msg: T) -> Result<(), IpcError> {
        let s = self
            .publisher
            .loan_uninit()
            .map_err(|e| svc_err(self.name, e))?;
        s.write_payload(msg)
            .send()
            .map_err(|e| svc_err(self.name, e))?;
        Ok(())
    }

    /// The publisher (for probes and tests).
    #[doc(hidden)]
    pub fn publisher(&self) -> &iceoryx2::port::publisher::Publisher<ipc::Service, T, ()> {
        &self.publisher
    }

    /// Wakes the listeners (once per batch is enough).
    #[inline]
    pub fn notify(&self) -> Result<(), IpcError> {
        self.notifier.notify().map_err(|e| svc_err(self.name, e))?;
        Ok(())
    }

    /// Publishes and notifies.
    #[inline]
    pub fn send(&self, msg: T) -> Result<(), IpcError> {
        self.publish(msg)?;
        self.notify()
    }
}

/// A subscriber without a listener: for a stream that is drained whenever
/// the process wakes for another one (no wake-ups of its own, and the
/// publisher's `notify` has no extra listener to signal).
pub struct Subscription<T: Debug + ZeroCopySend + 'static> {
    name: &'static str,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    svc: PubSubFactory<ipc::Service, T, ()>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Subscription<T> {
    /// Opens (or creates) `service` with a buffer of `buffer` samples (at
    /// most the service's `max_buffer`; larger requests get that).
    pub fn open(
        node: &Node<ipc::Service>,
        service: &'static str,
        q: Qos,
        buffer: usize,
    ) -> Result<Self, IpcError> {
        let svc = pubsub::<T>(node, service, q, Access::OpenOrCreate)?;
        Self::subscribe(svc, service, q, buffer)
    }

    /// Opens `service` only if it exists and has a publisher, never creating
    /// it ([`IpcError::Absent`] otherwise), with the settings of `q` as
    /// requirements and a buffer of `buffer` samples (at most `q.max_buffer`).
    pub fn open_existing(
        node: &Node<ipc::Service>,
        service: &'static str,
        q: Qos,
        buffer: usize,
    ) -> Result<Self, IpcError> {
        let svc = pubsub::<T>(node, service, q, Access::OpenExisting)?;
        if publishers(&svc) == 0 {
            return Err(absent(service, "service has no publisher"));
        }
        Self::subscribe(svc, service, q, buffer)
    }

    fn subscribe(
        svc: PubSubFactory<ipc::Service, T, ()>,
        service: &'static str,
        q: Qos,
        buffer: usize,
    ) -> Result<Self, IpcError> {
        let subscriber = svc
            .subscriber_builder()
            .buffer_size(buffer.min(q.max_buffer))
            .create()
            .map_err(|e| svc_err(service, e))?;
        Ok(Self {
            name: service,
            subscriber,
            svc,
        })
    }

    /// Publishers registered on the service now (0: its publisher is gone;
    /// a killed one is removed when some process next cleans up dead nodes).
    pub fn publishers(&self) -> usize {
        publishers(&self.svc)
    }

    /// The next message, if any (copied out of shared memory).
    #[inline]
    pub fn receive(&self) -> Result<Option<T>, IpcError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(|e| svc_err(self.name, e))?
            .map(|s| *s))
    }
}

/// Subscriber + listener of one service.
pub struct Inbox<T: Debug + ZeroCopySend + 'static> {
    sub: Subscription<T>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Inbox<T> {
    /// Opens (or creates) `service` for subscribing with a buffer of `buffer`
    /// samples (at most the service's `max_buffer`; larger requests get that).
    pub fn open(
        node: &Node<ipc::Service>,
        service: &'static str,
        q: Qos,
        buffer: usize,
    ) -> Result<Self, IpcError> {
        let sub = Subscription::open(node, service, q, buffer)?;
        let ev = event(node, service, q)?;
        let listener = ev
            .listener_builder()
            .create()
            .map_err(|e| svc_err(service, e))?;
        Ok(Self { sub, listener })
    }

    /// The next message, if any (copied out of shared memory).
    #[inline]
    pub fn receive(&self) -> Result<Option<T>, IpcError> {
        self.sub.receive()
    }

    /// Consumes pending event notifications (a WaitSet callback must, or it spins).
    #[inline]
    pub fn consume_events(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    /// Sleeps until an event arrives or `timeout` passes (consumes the events).
    pub fn wait(&self, timeout: std::time::Duration) {
        let _ = self.listener.timed_wait(|_| {}, timeout);
    }

    /// The listener, to attach to a WaitSet.
    pub fn listener(&self) -> &iceoryx2::port::listener::Listener<ipc::Service> {
        &self.listener
    }

    /// The subscriber side.
    pub fn subscription(&self) -> &Subscription<T> {
        &self.sub
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn user_names_come_from_the_user_database() {
        assert_eq!(user_name(0), "root");
        assert_eq!(user_name(4_000_000_000), "4000000000", "unknown: the uid");
    }
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    fn stripped_rate_layout_is_the_icd_one() {
        assert_eq!(size_of::<StrippedRate>(), 72);
        assert_eq!(align_of::<StrippedRate>(), 8);
        assert_eq!(offset_of!(StrippedRate, seq), 0);
        assert_eq!(offset_of!(StrippedRate, t_ns), 8);
        assert_eq!(offset_of!(StrippedRate, dtheta_rad), 16);
        assert_eq!(offset_of!(StrippedRate, rate_rad_s), 40);
        assert_eq!(offset_of!(StrippedRate, span), 64);
        assert_eq!(offset_of!(StrippedRate, valid), 68);
        assert_eq!(offset_of!(StrippedRate, flags), 70);
    }

    #[test]
    fn stripped_rate_type_name_is_explicit() {
        use iceoryx2::prelude::ZeroCopySend;
        assert_eq!(
            unsafe { <StrippedRate as ZeroCopySend>::type_name() },
            "StrippedRate"
        );
    }
}
