//! The loop of the stages that consume streams ([`worker`](super::worker),
//! [`fusion`](super::fusion)): each opens its outputs, builds its pure core
//! and hands this loop its inputs and a `step` that drains them (true if
//! anything arrived). The loop runs `step` until SIGINT/SIGTERM or its
//! first error:
//!
//! * `[realtime.<stage>] spin = true`: busy-polling the inputs'
//!   [`Subscription`]s, [`spin_idle`](crate::daemon::realtime::spin_idle)
//!   when nothing arrived;
//! * otherwise in a WaitSet woken by the inputs' notifications ([`Inbox`]
//!   listeners) and by an interval tick: after each wake-up the pending
//!   notifications are consumed and `step` runs once (so a lost wake-up
//!   costs at most one tick, and deadlines are seen without input).
//!
//! The stop flag is read before every wait, so a signal is acted on within
//! one tick wherever it arrives: in the wait (EINTR ends it), in `step`, or
//! between the two. (iceoryx2's `wait_and_process` returns only on EINTR,
//! so a signal handled outside the wait was lost there: the stage ran on
//! until the supervisor killed it after its grace.)

use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use rlg_ipc::{Inbox, Service, Subscription};

use crate::daemon::realtime;

/// How a stage's loop waits, and what its log lines say.
#[derive(Debug, Clone, Copy)]
pub struct Wake {
    /// The `stage` field of the log lines.
    pub stage: &'static str,
    /// Their `axis` field, if any.
    pub axis: Option<&'static str>,
    /// Busy-poll instead of waiting (`[realtime.<stage>] spin`).
    pub spin: bool,
    /// The WaitSet's interval tick: `step` runs at least this often, and a
    /// stop is seen within it.
    pub tick: Duration,
}

/// Runs `step` on `inputs` (each subscribed with its service's whole
/// buffer) until SIGINT or SIGTERM, or until `step` fails (its error is
/// returned).
pub fn run<T, E, const N: usize>(
    node: &Node<ipc::Service>,
    inputs: [&Service<T>; N],
    how: Wake,
    step: impl FnMut([&Subscription<T>; N]) -> Result<bool, E>,
) -> Result<()>
where
    T: rlg_ipc::Payload,
    anyhow::Error: From<E>,
{
    let stop = realtime::stop_flag()?;
    run_until(node, inputs, how, &stop, step)
}

/// [`run`] until `stop` is set.
fn run_until<T, E, const N: usize>(
    node: &Node<ipc::Service>,
    inputs: [&Service<T>; N],
    how: Wake,
    stop: &AtomicBool,
    mut step: impl FnMut([&Subscription<T>; N]) -> Result<bool, E>,
) -> Result<()>
where
    T: rlg_ipc::Payload,
    anyhow::Error: From<E>,
{
    let (stage, axis) = (how.stage, how.axis);
    if how.spin {
        let mut subs = Vec::with_capacity(N);
        for svc in inputs {
            subs.push(Subscription::open(node, svc, svc.qos().max_buffer)?);
        }
        tracing::info!(stage, axis, "running (busy-polling)");
        while !stop.load(Ordering::Relaxed) {
            if !step(std::array::from_fn(|i| &subs[i]))? {
                realtime::spin_idle();
            }
        }
    } else {
        let mut inboxes = Vec::with_capacity(N);
        for svc in inputs {
            inboxes.push(Inbox::open(node, svc, svc.qos().max_buffer)?);
        }
        let waitset = waitset()?;
        let mut guards = Vec::with_capacity(N);
        for (svc, inbox) in inputs.iter().zip(&inboxes) {
            guards.push(
                waitset
                    .attach_notification(inbox.listener())
                    .with_context(|| format!("attach {}", svc.name()))?,
            );
        }
        let _tick = waitset.attach_interval(how.tick).context("interval")?;
        tracing::info!(stage, axis, "running");
        while !stop.load(Ordering::Relaxed) {
            let mut failure = None;
            let r = waitset
                .wait_and_process_once(|id| {
                    for (g, inbox) in guards.iter().zip(&inboxes) {
                        if id.has_event_from(g) {
                            if let Err(e) = inbox.consume_events() {
                                failure = Some(e);
                                return CallbackProgression::Stop;
                            }
                        }
                    }
                    CallbackProgression::Continue
                })
                .map_err(|e| anyhow!("waitset: {e:?}"))?;
            if let Some(e) = failure {
                return Err(e.into());
            }
            // AllEventsHandled, or Interrupt: EINTR (a signal, or a
            // SIGSTOP/SIGCONT pair: a stalled and continued stage carries on)
            debug_assert!(matches!(
                r,
                WaitSetRunResult::AllEventsHandled | WaitSetRunResult::Interrupt
            ));
            // drain on events and on ticks alike
            step(std::array::from_fn(|i| inboxes[i].subscription()))?;
        }
    }
    tracing::info!(stage, axis, "stopped");
    Ok(())
}

/// A WaitSet with iceoryx2's signal handling disabled: the stop flag is
/// ours ([`realtime::stop_flag`]), and an interrupted wait returns.
fn waitset() -> Result<WaitSet<ipc::Service>> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("waitset: {e:?}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rlg_ipc::{IpcContext, Outbox, Qos, ServiceWatch};

    const IN: Service<u64> = Service::new("loop/in", Qos::INTERNAL);

    /// Publishes `1..=n` on `IN` (prefix `prefix`) once the loop subscribed,
    /// and keeps its publisher until the loop unsubscribed: a publisher's
    /// samples live in its own shared memory and vanish with it, received
    /// or not.
    fn feed(prefix: &str, n: u64) -> Result<()> {
        let ctx = IpcContext::with_prefix(prefix)?;
        let node = ctx.node("loop-feed")?;
        let t = std::time::Instant::now();
        let watch = loop {
            match ServiceWatch::open_existing(&node, &IN) {
                Ok(w) if w.subscribers() > 0 => break w,
                _ => {
                    anyhow::ensure!(t.elapsed() < Duration::from_secs(20), "no subscriber");
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
        };
        let out = Outbox::open(&node, &IN)?;
        for k in 1..=n {
            out.publish(k)?;
        }
        out.notify()?;
        while watch.subscribers() > 0 {
            anyhow::ensure!(t.elapsed() < Duration::from_secs(20), "still subscribed");
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(())
    }

    /// Runs the loop in a thread on a fresh prefix, `1..=n` arriving on
    /// `IN`; `step` sees the stop flag. `None`: the loop did not end within 5 s.
    fn run_loop(
        spin: bool,
        n: u64,
        mut step: impl FnMut(&Subscription<u64>, &AtomicBool) -> Result<bool> + Send + 'static,
    ) -> Option<Result<()>> {
        static K: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let k = K.fetch_add(1, Ordering::Relaxed);
        let prefix = format!("rlgdloop{}n{k}_", std::process::id());
        let (tx, rx) = std::sync::mpsc::channel();
        let p = prefix.clone();
        std::thread::spawn(move || {
            let r = (|| {
                let ctx = IpcContext::with_prefix(&p)?;
                let node = ctx.node("loop-test")?;
                let stop = AtomicBool::new(false);
                let how = Wake {
                    stage: "test",
                    axis: None,
                    spin,
                    tick: Duration::from_millis(20),
                };
                run_until(&node, [&IN], how, &stop, |[sub]| step(sub, &stop))
            })();
            let _ = tx.send(r);
        });
        let fed = std::thread::spawn(move || feed(&prefix, n));
        let r = rx.recv_timeout(Duration::from_secs(5)).ok();
        if r.is_some() || fed.is_finished() {
            // (a failed feeder: the loop waits for samples that never came)
            fed.join().expect("feeder").expect("fed");
        }
        r
    }

    #[test]
    fn a_stop_during_a_step_ends_the_loop_within_a_tick() {
        // the signal handler sets the flag while the stage is not blocked
        // in the wait, so no EINTR follows (the bug: wait_and_process ran on)
        for spin in [false, true] {
            let mut seen = 0;
            let r = run_loop(spin, 500, move |sub, stop| {
                let mut any = false;
                while let Some(k) = sub.receive()? {
                    assert_eq!(k, seen + 1, "in order, none lost");
                    seen = k;
                    any = true;
                }
                if seen == 500 {
                    stop.store(true, Ordering::Relaxed);
                }
                Ok(any)
            });
            r.expect("the loop ended").expect("no error");
        }
    }

    #[test]
    fn the_first_step_error_is_returned() {
        for spin in [false, true] {
            let r = run_loop(spin, 1, |sub, _| match sub.receive()? {
                Some(_) => Err(anyhow!("step failed")),
                None => Ok(false),
            });
            let e = r.expect("the loop ended").expect_err("the error");
            assert_eq!(e.to_string(), "step failed");
        }
    }
}
