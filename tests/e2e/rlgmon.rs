//! `rlgmon` against real `rlgd run` processes over real iceoryx2 shared
//! memory (issue 5):
//!
//! * `no_daemon_then_healthy_then_gone`: exit 2 and `no-daemon` before the
//!   daemon starts (and no service left behind), 0 and `ok` once every axis
//!   converged, 2 again after the daemon stopped;
//! * `stopped_vf_is_degraded_with_its_axis_and_reason`: a recording whose
//!   x V/F counter stops, replayed through `rlgd run --input`: exit 1, axis x
//!   `degraded` / `vf-lost`, the other axes ok; the health messages recorded
//!   from that run drawn into ratatui's test backend show it too;
//! * `stalled_fusion_is_stale_then_recovers`: fusion stopped with SIGSTOP
//!   (its process alive, no health published): exit 2 and `stale`, the old
//!   numbers withheld; running again after SIGCONT.
//!
//! Each test has its own iceoryx2 prefix and a watchdog; they run one at a
//! time.

use crate::common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{prefix, spawn_run, watchdog, Guard};
use gyro_sim::{nominal_config_toml, Scenario, Simulator};
use rlg_ipc::{monotonic_ns, OpenError, Subscription, HEALTH};
use serde_json::Value;

/// `rlgmon --once --json` on prefix `p`: its exit code and document.
fn once(p: &str, config: Option<&Path>) -> (i32, Value) {
    let mut c = Command::new(common::rlgmon_bin());
    c.args(["--once", "--json"]).env("RLGD_IOX2_PREFIX", p);
    if let Some(f) = config {
        c.arg("--config").arg(f);
    }
    let out = c.stderr(Stdio::inherit()).output().expect("rlgmon");
    let code = out.status.code().expect("exit code");
    let v = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "rlgmon printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    });
    (code, v)
}

/// [`once`] again until `done` holds or `limit` passed; the last answer.
fn once_until(
    p: &str,
    config: Option<&Path>,
    limit: Duration,
    done: impl Fn(i32, &Value) -> bool,
) -> (i32, Value) {
    let t = Instant::now();
    loop {
        let (code, v) = once(p, config);
        if done(code, &v) || t.elapsed() > limit {
            return (code, v);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn no_daemon_then_healthy_then_gone() {
    let _s = common::turn();
    let _watchdog = watchdog(Duration::from_secs(60));
    let p = prefix("h");
    let (code, v) = once(&p, None);
    assert_eq!(code, 2, "{v:#}");
    assert_eq!(v["status"], "failed");
    assert_eq!(v["daemon"], "no-daemon");
    assert_eq!(v["problems"][0]["code"], "no-daemon");
    assert!(v["axes"].is_null() && v["pipeline"].is_null());
    // rlgmon created nothing: the service still does not exist
    let node = rlg_ipc::IpcContext::with_prefix(&p)
        .expect("prefix")
        .node("test-rlgmon-h")
        .expect("node");
    match Subscription::open_existing(&node, &HEALTH, 1) {
        Err(OpenError::Absent { detail, .. }) => assert_eq!(detail, "service does not exist"),
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("rlg/health exists without a daemon"),
    }
    drop(node);

    let (_d, mut g) = spawn_run(&p, 8.0, rlg_config::EMBEDDED_DEFAULT);
    let t0 = Instant::now();
    let (code, v) = once_until(&p, None, Duration::from_secs(15), |c, _| c == 0);
    eprintln!(
        "ok after {:.1} s: seq {}, rate {} Hz",
        t0.elapsed().as_secs_f64(),
        v["pipeline"]["seq"],
        v["pipeline"]["rate_hz"]
    );
    assert_eq!(code, 0, "{v:#}");
    assert_eq!(v["status"], "ok");
    assert_eq!(v["daemon"], "running");
    assert_eq!(v["problems"].as_array().map(Vec::len), Some(0));
    let nominal_k = [0.8, 0.8, 1.0 / 1.2];
    for a in 0..3 {
        let ax = &v["axes"][a];
        assert_eq!(ax["state"], "converged", "{ax:#}");
        assert_eq!(ax["reason"], "ok");
        assert_eq!(ax["valid"], true);
        let k = ax["k_gain"].as_f64().expect("K");
        assert!((k / nominal_k[a] - 1.0).abs() < 0.1, "axis {a}: K {k}");
        assert!(ax["bias_deg_h"].is_f64() && ax["freq_offset_hz"].is_f64());
    }
    let rate = v["pipeline"]["rate_hz"].as_f64().expect("rate");
    assert!(rate > 1000.0, "rate {rate} Hz");
    let stages = v["stages"]["stages"].as_array().expect("stages");
    assert_eq!(stages.len(), 5);
    assert!(stages.iter().all(|s| s["up"] == true), "{stages:?}");

    // the run ends after 8 s of samples: then there is no daemon
    let t = Instant::now();
    while g.0.try_wait().expect("wait").is_none() && t.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let (code, v) = once(&p, None);
    assert_eq!(code, 2, "{v:#}");
    assert_eq!(v["daemon"], "no-daemon");
}

#[test]
fn stopped_vf_is_degraded_with_its_axis_and_reason() {
    let _s = common::turn();
    let _watchdog = watchdog(Duration::from_secs(60));
    // the embedded default's gyro, whose x V/F counter stops at 3.5 s
    let mut sc = Scenario::Demo.config(1);
    // drifts as over the preset's whole run (as pipeline.rs), 10 s of it
    sc.drift_horizon_s = Some(sc.duration_s);
    sc.duration_s = 10.0;
    sc.axes[0].vf_stop_s = Some(3.5);
    let d = tempfile::tempdir().expect("tmp");
    let raw = d.path().join("raw.csv");
    let cfg = d.path().join("config.toml");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&raw).expect("raw.csv"));
        let mut w = rlg_wire::RawCsvWriter::new(f).expect("header");
        for (s, _) in Simulator::new(&sc).expect("sim") {
            w.write_sample(&s).expect("row");
        }
        w.flush().expect("flush");
    }
    std::fs::write(&cfg, nominal_config_toml(&sc)).expect("config");

    let p = prefix("v");
    let child = Command::new(env!("CARGO_BIN_EXE_rlgd"))
        .args(["run", "--quiet", "--config"])
        .arg(&cfg)
        .arg("--input")
        .arg(&raw)
        .env("RLGD_IOX2_PREFIX", &p)
        .stdout(Stdio::null())
        .spawn()
        .expect("rlgd run");
    let _g = Guard(child);
    let (code, v) = once_until(&p, Some(&cfg), Duration::from_secs(12), |_, v| {
        v["axes"][0]["reason"] == "vf-lost"
    });
    eprintln!("problems: {:#}", v["problems"]);
    assert_eq!(code, 1, "{v:#}");
    assert_eq!(v["status"], "degraded");
    let x = &v["axes"][0];
    assert_eq!(x["state"], "degraded");
    assert_eq!(x["reason"], "vf-lost");
    assert_eq!(x["valid"], false);
    assert!(
        x["dither_warning"].is_null(),
        "the RLG still dithers: {x:#}"
    );
    for a in 1..3 {
        let ax = &v["axes"][a];
        assert_eq!(
            (&ax["state"], &ax["valid"]),
            (&"converged".into(), &true.into())
        );
    }
    let p0 = &v["problems"][0];
    assert_eq!(p0["code"], "axis-degraded");
    assert_eq!(p0["axis"], "x");
    assert_eq!(p0["text"], "axis x degraded (vf-lost)");

    // the dashboard, drawn from health messages recorded from this run
    let node = rlg_ipc::IpcContext::with_prefix(&p)
        .expect("prefix")
        .node("test-rlgmon-v")
        .expect("node");
    let sub = Subscription::open_existing(&node, &HEALTH, 64).expect("rlg/health");
    let nominal = rlgmon::Nominal::from_config(&rlg_config::Config::load(&cfg).expect("config"));
    let mut mon = rlgmon::Monitor::new(nominal, 1.0);
    mon.on_open(monotonic_ns());
    let mut recorded = Vec::new();
    let t = Instant::now();
    while recorded.len() < 10 && t.elapsed() < Duration::from_secs(3) {
        while let Some(m) = sub.receive().expect("receive") {
            recorded.push(m);
            mon.on_health(m, monotonic_ns());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let last = *recorded.last().expect("health messages");
    let lines =
        rlgmon::ui::render_lines(&mon, &rlgmon::ui::UiState::new(), monotonic_ns(), 160, 45);
    let screen = lines.join("\n");
    let row = |label: &str| {
        lines
            .iter()
            .find(|l| l.trim_start_matches('│').starts_with(label))
            .unwrap_or_else(|| panic!("row {label}: {screen}"))
            .clone()
    };
    assert!(screen.contains(" DEGRADED "), "{screen}");
    assert!(screen.contains("axis x degraded (vf-lost)"), "{screen}");
    let reason = row("reason");
    let at = |w: &str| reason.find(w).unwrap_or_else(|| panic!("{w}: {reason}"));
    assert!(at("vf-lost") < at(" ok "), "x first: {reason}");
    assert_eq!(reason.matches(" ok ").count(), 2, "{reason}");
    assert!(row("state").contains("degraded"));
    // the K of axis y as fusion published it
    let k_y = format!("{:.6}", last.axes[1].k_gain);
    assert!(row("K (nominal)").contains(&k_y), "{k_y}: {screen}");
}

#[test]
fn stalled_fusion_is_stale_then_recovers() {
    let _s = common::turn();
    let _watchdog = watchdog(Duration::from_secs(60));
    let p = prefix("s");
    let (_d, _g) = spawn_run(&p, 14.0, rlg_config::EMBEDDED_DEFAULT);
    let (code, v) = once_until(&p, None, Duration::from_secs(12), |c, v| {
        c == 0 && v["stages"]["stages"][0]["pid"].as_u64().unwrap_or(0) > 0
    });
    assert_eq!(code, 0, "{v:#}");
    let fusion = v["stages"]["stages"][0]["pid"].as_u64().expect("pid") as libc::pid_t;
    // SAFETY: signalling the fusion process of this test's pipeline.
    unsafe { libc::kill(fusion, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(1500));
    let (code, v) = once(&p, None);
    // SAFETY: as above.
    unsafe { libc::kill(fusion, libc::SIGCONT) };
    eprintln!("while stopped: {}", v["problems"]);
    assert_eq!(code, 2, "{v:#}");
    assert_eq!(v["daemon"], "stale");
    assert_eq!(v["problems"][0]["code"], "stale");
    assert!(v["axes"].is_null(), "no old numbers: {v:#}");
    let (_, v) = once_until(&p, None, Duration::from_secs(6), |_, v| {
        v["daemon"] == "running"
    });
    assert_eq!(v["daemon"], "running", "{v:#}");
}
