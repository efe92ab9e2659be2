//! The monitor on recorded-like health messages (values as a real `rlgd run`
//! on the embedded default publishes them), no processes:
//!
//! * `verdict`: the ok / degraded / failed rules and their exit codes, the
//!   unit conversions, stale and no-daemon handling, the JSON document;
//! * `dashboard`: the ratatui dashboard drawn into the test backend, its
//!   content asserted (values, reasons, banners, pause, axis selection,
//!   sparklines).

use rlg_config::AxisConfig;
use rlg_ipc::{AxisHealth, HealthMsg, StageHealth, StagesMsg};
use rlgmon::{AxisNominal, Monitor, Nominal};

const S: u64 = 1_000_000_000;
/// Monotonic time of the recording's first message.
const T0: u64 = 1_000 * S;

fn nominal() -> Nominal {
    let axis = |dither_hz, rlg, vf| AxisNominal {
        config: AxisConfig {
            dither_hz,
            rlg_pulse_arcsec: rlg,
            vf_pulse_arcsec: vf,
        },
        min_dither_fraction: 0.3,
    };
    Nominal {
        source: "<embedded default>".into(),
        rate_hz: 2000.0,
        axes: [
            axis(412.0, 1.5, 1.2),
            axis(523.0, 1.5, 1.2),
            axis(617.0, 1.2, 1.0),
        ],
    }
}

/// A converged axis as the embedded default's simulated gyro reports it.
fn axis(a: usize, seq: u64) -> AxisHealth {
    let k = [0.747489, 0.860352, 0.764407][a];
    let bias = [0.36505, -0.12183, 0.22188][a];
    let freq = [413.698, 521.817, 618.506][a];
    AxisHealth {
        k_gain: k,
        bias_counts: bias,
        freq_hz: freq,
        phase_rad: [0.03133, 0.01226, 0.02286][a],
        residual_counts: [10.94, 8.94, 12.66][a],
        amp_vf_counts: [151.5, 124.9, 165.0][a],
        amp_rlg_counts: [113.3, 107.4, 125.9][a],
        last_seq: seq,
        state: 1,
        reason: 0,
        valid: 1,
        integrity_pulses: [-1.04, 1.26, -1.55][a],
        integrity_worst_pulses: [1.04, 1.26, 1.55][a],
        dither_cycles: seq / 5,
        ..Default::default()
    }
}

/// The health message of `t_s` seconds into a healthy 2 kHz run.
fn healthy(t_s: f64) -> HealthMsg {
    let seq = (t_s * 2000.0) as u64;
    let mut h = HealthMsg {
        t_ns: T0 + (t_s * 1e9) as u64,
        seq,
        published: seq + 1,
        restarts: 3,
        rate_hz: 2000.0,
        latency_us: [206.0, 1169.0, 2131.0],
        axes: [axis(0, seq), axis(1, seq), axis(2, seq)],
        ..Default::default()
    };
    h.source.t_ns = h.t_ns - 70_000_000;
    h.source.stats.samples = seq + 1;
    h
}

fn stages(t_s: f64, restarts_y: u32) -> StagesMsg {
    let mut m = StagesMsg {
        t_ns: T0 + (t_s * 1e9) as u64,
        supervisor_cpu_pct: 8.0,
        ..Default::default()
    };
    for (k, s) in m.stages.iter_mut().enumerate() {
        *s = StageHealth {
            cpu_pct: [14.0, 4.0, 9.0, 4.0, 10.0][k],
            rss_kib: 9000 + k as u64 * 100,
            restarts: if k == 2 { restarts_y } else { 0 },
            pid: 3505 + k as u32,
            up: 1,
            pad: [0; 7],
        };
    }
    m
}

/// The axis as the estimator reports a stopped V/F counter (degraded,
/// `vf-lost`), with V/F dither amplitude `amp_vf`.
fn stop_vf(h: &mut AxisHealth, amp_vf: f64) {
    h.state = 2;
    h.reason = 4;
    h.valid = 0;
    h.amp_vf_counts = amp_vf;
}

/// A monitor fed `secs` of health at 10 Hz (each message altered by
/// `edit`), stages at 1 Hz; returns it and the receive time of the last.
fn feed(secs: f64, mut edit: impl FnMut(f64, &mut HealthMsg)) -> (Monitor, u64) {
    let mut mon = Monitor::new(nominal(), 1.0);
    mon.on_open(T0);
    let n = (secs * 10.0).round() as usize;
    let mut last = T0;
    for k in 0..=n {
        let t = k as f64 * 0.1;
        let mut h = healthy(t);
        edit(t, &mut h);
        last = h.t_ns + 1_000_000;
        mon.on_health(h, last);
        if k % 10 == 0 {
            mon.on_stages(stages(t, 0), last);
        }
    }
    (mon, last)
}

mod verdict {
    use super::*;
    use rlgmon::model::{dither_peak_dps, Daemon, DitherWarning};
    use rlgmon::Status;

    #[test]
    fn healthy_pipeline_is_ok_with_exit_code_0() {
        let (mon, now) = feed(5.0, |_, _| {});
        let s = mon.snapshot(now + 50_000_000);
        assert_eq!(s.problems, vec![], "no problems");
        assert_eq!(s.status, Status::Ok);
        assert_eq!(s.exit_code, 0);
        assert_eq!(s.daemon, Daemon::Running);
        let axes = s.axes.as_ref().expect("axes");
        assert_eq!(axes[0].state, "converged");
        assert_eq!(axes[0].reason, "ok");
        assert_eq!(axes[1].k_gain, Some(0.860352));
        let p = s.pipeline.as_ref().expect("pipeline");
        assert_eq!(p.latency_us.p99, Some(1169.0));
        assert_eq!(s.stages.as_ref().expect("stages").stages[4].name, "driver");
    }

    #[test]
    fn bias_rate_is_counts_times_estimated_weight_times_rate() {
        let a = nominal().axes[0].config;
        // 0.5 counts/period x (0.8 x 1.5 arcsec) x 2000/s = 1200 arcsec/s = 1200 deg/h
        assert!((a.bias_deg_h(0.5, 0.8, 2000.0) - 1200.0).abs() < 1e-9);
        // without a usable K: the nominal V/F weight (1.2 arcsec)
        assert!((a.bias_deg_h(0.5, f64::NAN, 2000.0) - 1200.0).abs() < 1e-9);
        assert!((a.bias_deg_h(0.5, 0.0, 1000.0) - 600.0).abs() < 1e-9);
    }

    #[test]
    fn dither_peak_rate_inverts_the_sampled_sinusoid() {
        // increments of theta' = 100 deg/s sin(w t) over 2 kHz periods, in
        // 1.5-arcsec pulses (unquantised): their amplitude gives back 100 deg/s
        let (r, f, fs, w_arcsec) = (100.0_f64, 412.0_f64, 2000.0_f64, 1.5_f64);
        let w = std::f64::consts::TAU * f;
        let theta = |t: f64| -r / w * (w * t).cos() * 3600.0 / w_arcsec;
        let amp = (1..20_000)
            .map(|k| {
                let t = k as f64 / fs;
                (theta(t) - theta(t - 1.0 / fs)).abs()
            })
            .fold(0.0, f64::max);
        let got = dither_peak_dps(amp, w_arcsec, f, fs);
        assert!((got - r).abs() < 0.01, "{got}");
        assert!(dither_peak_dps(amp, w_arcsec, 0.0, fs).is_nan());
    }

    #[test]
    fn stopped_vf_degrades_the_axis_with_exit_code_1_and_says_why() {
        let (mon, now) = feed(5.0, |t, h| {
            if t > 3.0 {
                stop_vf(&mut h.axes[0], 0.0);
            }
        });
        let s = mon.snapshot(now);
        assert_eq!(s.status, Status::Degraded);
        assert_eq!(s.exit_code, 1);
        let p = &s.problems[0];
        assert_eq!(
            (p.code, p.axis),
            ("axis-degraded", Some(rlg_types::Axis::X))
        );
        assert!(p.text.contains("vf-lost"), "{}", p.text);
        let axes = s.axes.as_ref().expect("axes");
        assert_eq!(axes[0].reason, "vf-lost");
        assert!(!axes[0].valid);
        // the RLG still dithers: a V/F failure is no lock-in warning
        assert_eq!(axes[0].dither_warning, None);
        let j = s.to_json().expect("json");
        assert!(j.contains(r#""status":"degraded""#), "{j}");
        assert!(j.contains(r#""reason":"vf-lost""#), "{j}");
    }

    #[test]
    fn no_daemon_fails_with_exit_code_2_and_shows_no_numbers() {
        let mut mon = Monitor::new(nominal(), 1.0);
        mon.on_absent("service does not exist");
        let s = mon.snapshot(T0);
        assert_eq!((s.status, s.exit_code), (Status::Failed, 2));
        assert_eq!(s.daemon, Daemon::NoDaemon);
        assert_eq!(s.problems[0].code, "no-daemon");
        assert!(s.axes.is_none() && s.pipeline.is_none());
        let j = s.to_json().expect("json");
        assert!(j.contains(r#""daemon":"no-daemon""#), "{j}");
        assert!(j.contains(r#""axes":null"#), "{j}");
    }

    #[test]
    fn stale_health_fails_and_hides_the_old_numbers() {
        let (mon, last) = feed(3.0, |_, _| {});
        assert_eq!(mon.snapshot(last + 900_000_000).daemon, Daemon::Running);
        let s = mon.snapshot(last + 2 * S);
        assert_eq!((s.status, s.daemon), (Status::Failed, Daemon::Stale));
        assert!(s.axes.is_none() && s.pipeline.is_none(), "no old numbers");
        let ls = s.last_seen.expect("last seen");
        assert_eq!(ls.seq, 6000);
        assert!((ls.age_s - 2.0).abs() < 1e-6);
        assert!(s.problems[0].text.contains("stopped publishing"));
    }

    #[test]
    fn an_old_message_received_late_is_stale_too() {
        let mut mon = Monitor::new(nominal(), 1.0);
        mon.on_open(T0);
        // made 5 s before it was read (a buffered message of a frozen daemon)
        mon.on_health(healthy(0.0), T0 + 5 * S);
        assert_eq!(mon.snapshot(T0 + 5 * S).daemon, Daemon::Stale);
    }

    #[test]
    fn a_publisher_that_never_sends_is_stale_after_the_limit() {
        let mut mon = Monitor::new(nominal(), 1.0);
        mon.on_open(T0);
        assert_eq!(mon.snapshot(T0 + S / 2).daemon, Daemon::Waiting);
        assert_eq!(mon.snapshot(T0 + S / 2).status, Status::Failed);
        assert_eq!(mon.snapshot(T0 + 2 * S).daemon, Daemon::Stale);
    }

    #[test]
    fn samples_that_stop_flowing_fail_while_health_goes_on() {
        let (mon, now) = feed(4.0, |t, h| {
            if t > 2.5 {
                *h = healthy(2.5);
                h.t_ns = T0 + (t * 1e9) as u64;
                h.rate_hz = 0.0;
            }
        });
        let s = mon.snapshot(now);
        assert_eq!(s.status, Status::Failed);
        let p = s.problems.iter().find(|p| p.code == "no-samples");
        assert!(p.expect("no-samples").text.contains("1.5 s"), "{:?}", p);
    }

    #[test]
    fn no_axis_valid_fails() {
        let (mon, now) = feed(2.0, |_, h| {
            for a in &mut h.axes {
                a.state = 0;
                a.reason = 2;
                a.valid = 0;
            }
        });
        let s = mon.snapshot(now);
        assert_eq!(s.status, Status::Failed);
        assert!(s.problems.iter().any(|p| p.code == "no-axis-valid"));
        assert!(s
            .problems
            .iter()
            .any(|p| p.code == "axis-warming" && p.text == "axis z warming (settling)"));
    }

    #[test]
    fn growing_source_errors_degrade_and_old_ones_do_not() {
        let gaps = |t: f64, h: &mut HealthMsg| {
            h.source.stats.gaps = if t < 2.0 { 0 } else { 4 };
            h.source.stats.missing = if t < 2.0 { 0 } else { 9 };
        };
        let (mon, now) = feed(5.0, gaps);
        let s = mon.snapshot(now);
        assert_eq!(s.status, Status::Degraded);
        let p = s.problems.iter().find(|p| p.code == "source-errors");
        assert!(
            p.expect("source-errors")
                .text
                .contains("gaps +4, missing +9"),
            "{p:?}"
        );
        assert_eq!(s.pipeline.as_ref().expect("pipeline").errors_in_window, 13);
        // 10 s later the window no longer holds the growth
        let (mon, now) = feed(14.0, gaps);
        assert_eq!(mon.snapshot(now).status, Status::Ok);
    }

    #[test]
    fn samples_skipped_on_rlg_rate_degrade_unless_the_source_had_a_gap() {
        // after a stall, 1930 sample periods never published
        let skip = |t: f64, h: &mut HealthMsg| {
            if t > 3.0 {
                h.seq += 1930;
            }
        };
        let (mon, now) = feed(5.0, skip);
        let s = mon.snapshot(now);
        assert_eq!(s.status, Status::Degraded);
        let p = s.problems.iter().find(|p| p.code == "samples-skipped");
        assert!(
            p.expect("samples-skipped")
                .text
                .starts_with("rlg/rate skipped 1930 sample periods"),
            "{p:?}"
        );
        // a recording's seq jump: the periods are missing at the source
        let (mon, now) = feed(5.0, |t, h| {
            skip(t, h);
            if t > 3.0 {
                h.source.stats.missing = 1930;
                h.source.stats.gaps = 1;
            }
        });
        let s = mon.snapshot(now);
        assert!(
            s.problems.iter().all(|p| p.code != "samples-skipped"),
            "{:?}",
            s.problems
        );
    }

    #[test]
    fn a_collapsing_or_stopped_dither_warns_of_lock_in() {
        let (mon, now) = feed(40.0, |t, h| {
            if t > 39.0 {
                h.axes[2].amp_rlg_counts = 20.0; // well below 0.3 x 125.9
            }
        });
        let s = mon.snapshot(now);
        let axes = s.axes.as_ref().expect("axes");
        assert_eq!(axes[2].dither_warning, Some(DitherWarning::Collapsed));
        assert!(s.problems.iter().any(|p| p.code == "dither-collapsed"));
        let (mon, now) = feed(2.0, |_, h| h.axes[1].amp_rlg_counts = 0.2);
        let s = mon.snapshot(now);
        assert_eq!(
            s.axes.as_ref().expect("axes")[1].dither_warning,
            Some(DitherWarning::Stopped)
        );
        assert_eq!(s.status, Status::Degraded);
    }

    #[test]
    fn no_lock_in_warning_before_the_first_fit() {
        // fusion's health before any axis message, then a filling window
        let (mon, now) = feed(1.0, |t, h| {
            let filling = AxisHealth {
                reason: 1,
                k_gain: 0.8,
                ..Default::default()
            };
            h.axes = [AxisHealth::default(), filling, filling];
            if t > 0.5 {
                h.axes[2].reason = 2; // settling: the window is full
            }
        });
        let s = mon.snapshot(now);
        let w: Vec<_> = s
            .axes
            .expect("axes")
            .iter()
            .map(|a| a.dither_warning)
            .collect();
        assert_eq!(w, [None, None, Some(DitherWarning::Stopped)]);
        // and warming values stay out of the sparkline history
        assert!(mon.history().all(|p| p.k_gain[1].is_nan()));
    }

    #[test]
    fn a_restarted_stage_degrades_for_ten_seconds() {
        let (mut mon, now) = feed(3.0, |_, _| {});
        mon.on_stages(stages(3.0, 1), now);
        let s = mon.snapshot(now);
        assert_eq!(s.status, Status::Degraded);
        assert!(s
            .problems
            .iter()
            .any(|p| p.text.starts_with("stage estimator-y restarted +1")));
    }

    #[test]
    fn stand_in_and_integrity_alarm_degrade() {
        let (mon, now) = feed(2.0, |_, h| {
            h.axes[1].stand_in = 1;
            h.axes[1].valid = 0;
            h.axes[0].integrity_alarm = 1;
            h.axes[0].integrity_pulses = 4.2;
        });
        let s = mon.snapshot(now);
        assert_eq!(s.status, Status::Degraded);
        let codes: Vec<&str> = s.problems.iter().map(|p| p.code).collect();
        for c in ["stand-in", "integrity-alarm", "axis-invalid"] {
            assert!(codes.contains(&c), "{codes:?}");
        }
    }

    #[test]
    fn json_schema_names_every_section() {
        let (mon, now) = feed(2.0, |_, h| h.axes[0].integrity_pulses = f64::NAN);
        let v: serde_json::Value =
            serde_json::from_str(&mon.snapshot(now).to_json_pretty().expect("json"))
                .expect("valid JSON");
        assert_eq!(v["schema"], "rlgmon-health/1");
        assert_eq!(v["exit_code"], 0);
        assert!(v["axes"][0]["integrity_pulses"].is_null(), "NaN is null");
        assert_eq!(v["axes"][2]["nominal_hz"], 617.0);
        assert!(v["pipeline"]["source"]["lost_frames"].is_u64());
        assert_eq!(v["stages"]["stages"][0]["name"], "fusion");
    }
}

mod dashboard {
    use super::*;
    use rlgmon::ui::{render_lines, Key, UiState};

    fn screen(mon: &Monitor, ui: &UiState, now: u64) -> Vec<String> {
        render_lines(mon, ui, now, 160, 45)
    }

    fn has(lines: &[String], s: &str) -> bool {
        lines.iter().any(|l| l.contains(s))
    }

    /// The row of the axes table whose label is `label`, split at the
    /// column starts of axes x, y, z (from the header row).
    fn cells(lines: &[String], label: &str) -> [String; 3] {
        let header = lines
            .iter()
            .find(|l| l.contains("axis x") && l.contains("axis y"))
            .expect("axes header");
        let col = |n: &str| {
            header
                .chars()
                .collect::<Vec<_>>()
                .windows(6)
                .position(|w| w.iter().collect::<String>() == format!("axis {n}"))
                .expect("column")
                - 2 // the cell starts at the selection mark
        };
        let starts = [col("x"), col("y"), col("z"), usize::MAX];
        let row = lines
            .iter()
            .find(|l| l.trim_start_matches('│').trim_start().starts_with(label))
            .unwrap_or_else(|| panic!("row {label}"));
        let chars: Vec<char> = row.chars().collect();
        std::array::from_fn(|k| {
            chars[starts[k].min(chars.len())..starts[k + 1].min(chars.len())]
                .iter()
                .collect::<String>()
                .split('│')
                .next()
                .unwrap_or_default()
                .trim()
                .to_string()
        })
    }

    #[test]
    fn healthy_run_shows_each_axis_and_the_pipeline() {
        let (mon, now) = feed(60.0, |_, _| {});
        let l = screen(&mon, &UiState::new(), now);
        assert!(l[0].contains(" OK "), "{}", l[0]);
        assert!(has(&l, "OK: stripping healthy on all three axes"));
        assert_eq!(cells(&l, "state"), ["converged", "converged", "converged"]);
        assert_eq!(cells(&l, "reason"), ["ok", "ok", "ok"]);
        assert_eq!(cells(&l, "K (nominal)")[0], "0.747489 (0.8000)");
        // 0.36505 x 0.747489 x 1.5 x 2000 = 818.613 deg/h
        assert_eq!(cells(&l, "as rate")[0], "+818.61 deg/h");
        assert_eq!(cells(&l, "dither freq")[2], "618.506 Hz");
        assert_eq!(cells(&l, "- nominal")[1], "-1.183 Hz (of 523.0)");
        assert_eq!(cells(&l, "lock-in"), ["no", "no", "no"]);
        assert_eq!(cells(&l, "strip - trap")[2], "-1.55 p (worst 1.55)");
        assert!(has(&l, "p50 206  p99 1169  max 2131 us"));
        assert!(has(&l, "2000.0 Hz (nominal 2000)"));
        assert!(has(&l, "estimator-y  up    3507"));
        // a minute of history: the sparklines hold about 60 points
        assert!(has(&l, "axis x: V/F bias, K and dither over the last 60 s"));
        let bars = l
            .iter()
            .filter(|r| r.chars().any(|c| "▁▂▃▄▅▆▇█".contains(c)))
            .count();
        assert!(bars >= 3, "sparkline rows: {bars}");
    }

    #[test]
    fn a_stopped_vf_shows_vf_lost_in_its_column() {
        let (mon, now) = feed(10.0, |t, h| {
            if t > 6.0 {
                stop_vf(&mut h.axes[0], 0.3);
            }
        });
        let l = screen(&mon, &UiState::new(), now);
        assert!(l[0].contains(" DEGRADED "), "{}", l[0]);
        assert!(has(&l, "axis x degraded (vf-lost)"));
        assert_eq!(cells(&l, "state"), ["degraded", "converged", "converged"]);
        assert_eq!(cells(&l, "reason"), ["vf-lost", "ok", "ok"]);
        assert_eq!(cells(&l, "valid"), ["NO", "yes", "yes"]);
        assert_eq!(cells(&l, "dither V/F")[0], "0.3 counts");
    }

    #[test]
    fn a_stopped_dither_shows_the_lock_in_warning() {
        let (mon, now) = feed(3.0, |_, h| {
            h.axes[1].amp_rlg_counts = 0.1;
            h.axes[1].state = 2;
            h.axes[1].reason = 3;
        });
        let l = screen(&mon, &UiState::new(), now);
        assert_eq!(cells(&l, "lock-in")[1], "DITHER STOPPED");
        assert_eq!(cells(&l, "reason")[1], "dither-lost");
        assert!(has(
            &l,
            "axis y dither stopped (RLG amplitude 0.10 counts): LOCK-IN"
        ));
    }

    #[test]
    fn no_daemon_says_so_and_shows_no_values() {
        let mut mon = Monitor::new(nominal(), 1.0);
        mon.on_absent("service does not exist");
        let l = screen(&mon, &UiState::new(), T0);
        assert!(l[0].contains(" FAILED "), "{}", l[0]);
        assert!(has(&l, "NO DAEMON: no rlgd is publishing rlg/health"));
        assert_eq!(cells(&l, "K (nominal)"), ["—", "—", "—"]);
        assert!(!has(&l, "converged"));
    }

    #[test]
    fn stale_data_is_flagged_and_not_shown_as_current() {
        let (mon, last) = feed(5.0, |_, _| {});
        let l = screen(&mon, &UiState::new(), last + 3 * S);
        assert!(
            has(&l, "STALE: no health for 3.0 s (last seq 10000)"),
            "{l:#?}"
        );
        assert_eq!(cells(&l, "state"), ["—", "—", "—"]);
        assert_eq!(cells(&l, "K (nominal)"), ["—", "—", "—"], "no old K");
        // the sparklines keep the history, but nothing is "now"
        assert!(has(&l, "K           now - "), "{l:#?}");
    }

    #[test]
    fn pause_freezes_the_view_until_pressed_again() {
        let (mut mon, now) = feed(3.0, |_, _| {});
        let mut ui = UiState::new();
        assert!(!ui.on_key(Key::Pause, &mon, now));
        let mut h = healthy(3.1);
        h.axes[0].k_gain = 0.751234;
        mon.on_health(h, now + 100_000_000);
        let l = screen(&mon, &ui, now + 100_000_000);
        assert!(has(&l, "PAUSED"));
        assert_eq!(cells(&l, "K (nominal)")[0], "0.747489 (0.8000)");
        ui.on_key(Key::Pause, &mon, now + 100_000_000);
        let l = screen(&mon, &ui, now + 100_000_000);
        assert!(!has(&l, "PAUSED"));
        assert_eq!(cells(&l, "K (nominal)")[0], "0.751234 (0.8000)");
    }

    #[test]
    fn arrow_keys_pick_the_axis_in_detail_and_q_quits() {
        let (mon, now) = feed(3.0, |_, _| {});
        let mut ui = UiState::new();
        ui.on_key(Key::Next, &mon, now);
        let l = screen(&mon, &ui, now);
        assert!(has(&l, "▶ axis y"));
        assert!(has(&l, " axis y: V/F bias, K and dither"));
        assert!(has(&l, "K           now 0.860352"));
        ui.on_key(Key::Prev, &mon, now);
        ui.on_key(Key::Prev, &mon, now);
        assert!(has(&screen(&mon, &ui, now), " axis z: V/F bias"));
        assert!(ui.on_key(Key::Quit, &mon, now));
    }
}
