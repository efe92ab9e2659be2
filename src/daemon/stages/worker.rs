//! `rlgd estimator --axis x|y|z`: one axis' estimator over iceoryx2. In the
//! [`super::event_loop`], woken by `rlg/raw`, it drains every
//! pending sample, runs exactly the estimator of `rlgd strip`, publishes one
//! [`AxisMsg`](rlg_ipc::AxisMsg) per sample on `rlg/axis/<axis>` (the
//! increment in RLG counts) and notifies once per batch.

use std::time::Duration;

use anyhow::Result;
use iceoryx2::prelude::*;
use rlg_config::Config;
use rlg_estimator::{AxisEstimator, AxisInput, WarmStart};
use rlg_fusion::axis_msg;
use rlg_ipc::{Inbox, IpcContext, Outbox, RawMsg, Subscription, AXIS, HEALTH, RAW};

use super::event_loop::{self, Wake};

/// The axis' parameters from the newest `rlg/health` message within ~300 ms,
/// if the axis was valid then.
fn last_good_parameters(node: &Node<ipc::Service>, axis: usize) -> Option<WarmStart> {
    let health = Inbox::open(node, &HEALTH, 4).ok()?;
    let deadline = std::time::Instant::now() + Duration::from_millis(300);
    while std::time::Instant::now() < deadline {
        health.wait(Duration::from_millis(50)).ok()?;
        let mut newest = None;
        while let Ok(Some(h)) = health.receive() {
            newest = Some(h);
        }
        if let Some(h) = newest {
            let a = &h.axes[axis];
            return (a.valid == 1).then_some(WarmStart {
                k_gain: a.k_gain,
                bias_counts: a.bias_counts,
                freq_hz: a.freq_hz,
                phase_rad: a.phase_rad,
            });
        }
    }
    None
}

/// Runs the worker of `axis` until SIGINT/SIGTERM in the
/// [`super::event_loop`] (a WaitSet with a 100 ms tick, or
/// busy-polling with `[realtime.estimator] spin = true`).
pub fn run(ipc: &IpcContext, cfg: &Config, axis: rlg_types::Axis) -> Result<()> {
    let (name, a) = (axis.name(), axis.index());
    let rt = &cfg.realtime[rlg_config::StageKind::Estimator as usize];
    crate::daemon::realtime::apply_realtime("estimator", rt);
    let node = ipc.node(&format!("rlgd-estimator-{name}"))?;
    let out = Outbox::open(&node, &AXIS[a])?;
    let mut est = AxisEstimator::new(cfg.estimators[a].clone());
    // a restarted worker warm-starts from the parameters fusion last
    // published for its axis (rlg/health, ~10 Hz), if that axis was healthy
    if let Some(w) = last_good_parameters(&node, a) {
        tracing::info!(
            stage = "estimator",
            axis = name,
            k = w.k_gain,
            bias = w.bias_counts,
            freq = w.freq_hz,
            "warm start"
        );
        est.restart(Some(w));
    }
    // drains every pending sample (decoded once: `sample()`), publishes one
    // message each and notifies once per batch; true if there was any
    let drain = |[sub]: [&Subscription<RawMsg>; 1]| -> Result<bool, rlg_ipc::IpcError> {
        let mut any = false;
        while let Some(raw) = sub.receive()? {
            let o = est.update(AxisInput::from_sample(&raw.sample(), axis));
            out.publish(axis_msg(a, &raw, &o))?;
            any = true;
        }
        if any {
            out.notify()?;
        }
        Ok(any)
    };
    let how = Wake {
        stage: "estimator",
        axis: Some(name),
        spin: rt.spin,
        tick: Duration::from_millis(100),
    };
    event_loop::run(&node, [&RAW], how, drain)
}
