//! The three ways to run the monitor: [`once`] (one snapshot, for
//! monitoring systems), [`watch`] (a line per second, for logs) and [`tui`]
//! (the live dashboard). Each owns a [`Feed`] and a [`Monitor`].

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use rlg_ipc::monotonic_ns;

use crate::feed::Feed;
use crate::model::{Monitor, Nominal, Snapshot, NO_SAMPLES_S};
use crate::text::{line, utc_now};
use crate::ui::{self, Key, UiState};
use crate::MonError;

/// Longest a `--once` observation lasts, s: long enough for one `rlg/stages`
/// message (1 Hz) and a second of health counters (10 Hz).
pub const ONCE_OBSERVE_S: f64 = 1.3;
/// Poll period of `--watch` and of the dashboard, ms.
pub const POLL_MS: u64 = 50;

/// Settings shared by the modes.
#[derive(Debug, Clone)]
pub struct Options {
    /// The daemon's configuration (figures derived from it).
    pub nominal: Nominal,
    /// Health older than this is stale, s.
    pub stale_s: f64,
    /// iceoryx2 node name of this monitor.
    pub node_name: String,
    /// The daemon's iceoryx2 instance (built by the binary from its environment).
    pub ipc: rlg_ipc::IpcContext,
}

fn stop_flag() -> Result<Arc<AtomicBool>, MonError> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).map_err(MonError::Signal)?;
    }
    Ok(stop)
}

/// Observes `rlg/health` (and `rlg/stages`) for at most [`ONCE_OBSERVE_S`]
/// and returns the verdict: at once when there is no daemon, as soon as a
/// stages message and a second of health arrived when there is one.
pub fn once(o: &Options) -> Result<Snapshot, MonError> {
    let mut feed = Feed::new(&o.ipc, &o.node_name)?;
    let mut mon = Monitor::new(o.nominal.clone(), o.stale_s);
    let t0 = monotonic_ns();
    let deadline = t0 + (ONCE_OBSERVE_S.max(o.stale_s + 0.1) * 1e9) as u64;
    loop {
        feed.poll(&mut mon)?;
        let now = monotonic_ns();
        if mon.is_absent() || now >= deadline {
            break;
        }
        let enough_health = mon.window_span_s() >= NO_SAMPLES_S;
        // the supervisor publishes rlg/stages at 1 Hz: wait for one unless
        // there is none (fusion running alone)
        if enough_health && (mon.has_stages() || now - t0 > 1_100_000_000) {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(mon.snapshot(monotonic_ns()))
}

/// Writes one record per second to `out` (a [`line()`], or with `json` the
/// snapshot as one JSON object per line) until SIGINT, SIGTERM or SIGHUP.
pub fn watch(o: &Options, out: &mut dyn Write, json: bool) -> Result<(), MonError> {
    let stop = stop_flag()?;
    let mut feed = Feed::new(&o.ipc, &o.node_name)?;
    let mut mon = Monitor::new(o.nominal.clone(), o.stale_s);
    let mut next = monotonic_ns() + 1_000_000_000;
    while !stop.load(Ordering::Relaxed) {
        feed.poll(&mut mon)?;
        let now = monotonic_ns();
        if now >= next {
            next += 1_000_000_000;
            let s = mon.snapshot(now);
            if json {
                let j = s.to_json().map_err(MonError::Json)?;
                writeln!(out, "{j}").map_err(MonError::Output)?;
            } else {
                writeln!(out, "{}", line(&s, &utc_now())).map_err(MonError::Output)?;
            }
            out.flush().map_err(MonError::Output)?;
        }
        std::thread::sleep(Duration::from_millis(POLL_MS));
    }
    Ok(())
}

fn key_of(e: &Event) -> Option<Key> {
    let Event::Key(k) = e else {
        return None;
    };
    if k.kind == KeyEventKind::Release {
        return None;
    }
    match k.code {
        KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => Some(Key::Quit),
        KeyCode::Char('q') | KeyCode::Char('Q') | KeyCode::Esc => Some(Key::Quit),
        KeyCode::Char('p') | KeyCode::Char('P') | KeyCode::Char(' ') => Some(Key::Pause),
        KeyCode::Left | KeyCode::Up => Some(Key::Prev),
        KeyCode::Right | KeyCode::Down | KeyCode::Tab => Some(Key::Next),
        _ => None,
    }
}

/// The live dashboard until `q` (or SIGINT, SIGTERM, SIGHUP). The terminal
/// is restored on every way out, a panic included (ratatui's panic hook).
pub fn tui(o: &Options) -> Result<(), MonError> {
    let stop = stop_flag()?;
    let mut feed = Feed::new(&o.ipc, &o.node_name)?;
    let mut mon = Monitor::new(o.nominal.clone(), o.stale_s);
    let mut terminal = ratatui::try_init().map_err(MonError::Terminal)?;
    let r = (|| -> Result<(), MonError> {
        let mut ui = UiState::new();
        while !stop.load(Ordering::Relaxed) {
            feed.poll(&mut mon)?;
            terminal
                .draw(|f| ui::draw(f, &mon, &ui, monotonic_ns()))
                .map_err(MonError::Terminal)?;
            if event::poll(Duration::from_millis(100)).map_err(MonError::Terminal)? {
                let e = event::read().map_err(MonError::Terminal)?;
                if let Some(k) = key_of(&e) {
                    if ui.on_key(k, &mon, monotonic_ns()) {
                        break;
                    }
                }
            }
        }
        Ok(())
    })();
    ratatui::restore();
    r
}
