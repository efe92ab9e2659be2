//! `rlgd fusion`: the stage around [`rlg_fusion::Fusion`]. Subscribes to
//! `rlg/raw` beside the workers' `rlg/axis/{x,y,z}` (increments in RLG
//! counts, made rad here once) and the driver's `rlg/source`, publishes one
//! [`StrippedRate`](rlg_ipc::StrippedRate) per raw sample on `rlg/rate` (ICD §7), notifying its
//! event service after every publish, and every [`rlg_fusion::HEALTH_MS`] a
//! [`HealthMsg`](rlg_ipc::HealthMsg) on `rlg/health`.

use std::time::Duration;

use anyhow::Result;
use rlg_config::Config;
use rlg_fusion::{Fusion, HealthState, Pacer, RunClock};
use rlg_ipc::{
    AxisMsg, IpcContext, Outbox, Qos, SourceHealth, Subscription, AXIS, HEALTH, RATE, RAW, SOURCE,
};

use super::event_loop::{self, Wake};
use crate::daemon::realtime::monotonic_ns;

/// Runs fusion until SIGINT/SIGTERM in the [`super::event_loop`]:
/// in a WaitSet woken by the workers' output and a tick of 50 ms (at most
/// half the deadline, so that the deadline's [`RunClock`] runs with the
/// wall clock), or busy-polling with `[realtime.fusion] spin = true`.
///
/// `resume_after`: the last sample a predecessor published (the supervisor
/// restarting fusion passes it); publishing continues with the next one,
/// taken from the internal services' history.
pub fn run(ipc: &IpcContext, cfg: &Config, resume_after: Option<u64>) -> Result<()> {
    let rt = &cfg.realtime[rlg_config::StageKind::Fusion as usize];
    crate::daemon::realtime::apply_realtime("fusion", rt);
    let node = ipc.node("rlgd-fusion")?;
    let rate = Outbox::open(&node, &RATE)?;
    let health_out = Outbox::open(&node, &HEALTH)?;
    let mut health = Box::new(HealthState::new(monotonic_ns()));
    // raw samples do not wake fusion (a wake-up per sample more): any live
    // worker's output does, and the tick notices deadlines when none is
    let raw_in = Subscription::open(&node, &RAW, RAW.qos().max_buffer)?;
    let source_in = Subscription::open(&node, &SOURCE, 4)?;
    let mut source = SourceHealth::default();
    let mut fusion = Box::new(Fusion::new(
        &cfg.estimators,
        Qos::INTERNAL.max_buffer,
        cfg.fusion_late_ms,
    ));
    if let Some(seq) = resume_after {
        tracing::info!(stage = "fusion", after = seq, "resuming");
        fusion.resume_after(seq);
    }
    let mut pacer = Pacer::new(cfg.rate_hz, monotonic_ns());
    // the deadline's clock: a pause of this stage longer than half the
    // deadline counts as half of it (no worker is late for it)
    let tick_ns = (fusion.late_ns() / 2).min(50_000_000);
    let mut clock = RunClock::new(monotonic_ns(), tick_ns);
    // one pass: raw first (an axis message never arrives before its raw
    // sample), the axes, the source counters; publish what is complete or
    // late (ICD §7: notify after every publish), health every HEALTH_MS;
    // true if anything arrived
    let step = |axes: [&Subscription<AxisMsg>; 3]| -> Result<bool, rlg_ipc::IpcError> {
        let mut any = false;
        let arrived = clock.now(monotonic_ns());
        while let Some(m) = raw_in.receive()? {
            fusion.push_raw(m, arrived);
            any = true;
        }
        for sub in axes {
            while let Some(m) = sub.receive()? {
                health.axis(&m);
                fusion.push(m);
                any = true;
            }
        }
        while let Some(s) = source_in.receive()? {
            source = s;
        }
        let now = monotonic_ns();
        let run_now = clock.now(now);
        while pacer.ready(now) {
            let Some(msg) = fusion.pop(run_now) else {
                break;
            };
            pacer.spend();
            rate.send(msg)?;
            health.published(&msg, monotonic_ns());
        }
        if health.due(now) {
            health_out.send(health.take(now, &fusion, &source))?;
        }
        Ok(any)
    };
    let how = Wake {
        stage: "fusion",
        axis: None,
        spin: rt.spin,
        tick: Duration::from_nanos(tick_ns),
    };
    event_loop::run(&node, [&AXIS[0], &AXIS[1], &AXIS[2]], how, step)
}
