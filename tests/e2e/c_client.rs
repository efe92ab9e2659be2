//! C and C++ consumers (issue 14, point 1): `examples/c/attitude.c` and
//! `examples/c/receive.cpp`, built here with the system `cc` / `c++`
//! against `librlg_client_c` (static and shared), subscribe to a real
//! `rlgd run` over iceoryx2 shared memory. The daemon replays a simulated
//! *static* gyro (`rlgd sim --scenario static`), so the truth is known: the
//! C program's integrated angle must match the simulator's case angle
//! within a few RLG pulses while the input carries ~100 deg/s of dither,
//! at 2000 Hz, without a gap. Also: a clear error when no daemon runs, and
//! when the daemon belongs to another user (ignored by a plain `cargo test`
//! with the reason: it needs root; `.ci/run` runs it as root).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::common;
use common::{watchdog, Guard};

fn rlgd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rlgd"))
}

/// `target/<profile>`: the test binary lives in its `deps/`.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary");
    exe.parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps/<test>")
        .to_path_buf()
}

/// `librlg_client_c.{a,so}`, built by cargo for this test (crates/rlg-client-c
/// is a dev-dependency of the root package): cargo leaves a staticlib and
/// a cdylib under their plain names in `deps/`.
fn library(ext: &str) -> PathBuf {
    let name = format!("librlg_client_c.{ext}");
    let p = profile_dir().join("deps").join(&name);
    assert!(
        p.exists(),
        "{} missing: `cargo test` builds it (crates/rlg-client-c is a dev-dependency of rlgd)",
        p.display()
    );
    p
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Links of a Rust staticlib on Linux (`rustc --print native-static-libs`).
const NATIVE_LIBS: [&str; 5] = ["-lgcc_s", "-lpthread", "-ldl", "-lm", "-lrt"];

/// Compiles `src` with `compiler` into `exe`; panics with the compiler's
/// output, or a clear message when there is no compiler.
fn compile(compiler: &str, std: &str, src: &Path, exe: &Path, shared: bool) {
    let mut c = Command::new(compiler);
    c.args([std, "-O2", "-Wall", "-Wextra", "-Werror", "-I"])
        .arg(repo().join("include"))
        .arg(src)
        .arg("-o")
        .arg(exe);
    if shared {
        let dir = profile_dir().join("deps");
        c.arg("-L")
            .arg(&dir)
            .arg(format!("-Wl,-rpath,{}", dir.display()))
            .arg("-lrlg_client_c");
        // the .so was linked by rustc and is found by rpath at run time
        let _ = library("so");
    } else {
        c.arg(library("a"));
    }
    c.args(NATIVE_LIBS);
    let out = c.output().unwrap_or_else(|e| {
        panic!("could not run `{compiler}` ({e}): this test needs a C and C++ compiler (Debian: apt-get install gcc g++)")
    });
    assert!(
        out.status.success(),
        "`{compiler}` failed on {}:\n{}{}",
        src.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `examples/c/attitude.c` built into `exe`, on the static or the shared
/// library.
fn compile_attitude(exe: &Path, shared: bool) {
    compile(
        "cc",
        "-std=c11",
        &repo().join("examples/c/attitude.c"),
        exe,
        shared,
    );
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The numbers of the output line starting with `key:`.
fn numbers(out: &str, key: &str) -> Vec<f64> {
    let line = out
        .lines()
        .find(|l| l.starts_with(&format!("{key}:")))
        .unwrap_or_else(|| panic!("no `{key}:` line in\n{out}"));
    line[key.len() + 1..]
        .split(|c: char| c.is_whitespace() || c == '(' || c == ')' || c == ',')
        .filter_map(|w| w.parse::<f64>().ok())
        .collect()
}

/// Waits until `rlg/rate` of prefix `p` can be opened (the daemon is up).
fn wait_for_daemon(p: &str, limit: Duration) {
    let t = Instant::now();
    loop {
        match rlg_client::RateClient::builder("c-client-probe")
            .prefix(p)
            .open()
        {
            Ok(_) => return,
            Err(e) if t.elapsed() > limit => panic!("rlgd did not come up: {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

/// The simulator's case angle (rad) at `seq`, from `truth.csv`.
fn truth_at(truth: &Path, seqs: &[u64]) -> Vec<[f64; 3]> {
    let mut r = rlg_wire::TruthReader::open(truth).expect("truth.csv");
    let mut out = vec![[f64::NAN; 3]; seqs.len()];
    while let Some(row) = r.read_row().expect("truth row") {
        for (k, s) in seqs.iter().enumerate() {
            if row.seq == *s {
                out[k] = row.theta_rad;
            }
        }
    }
    out
}

/// RMS of the raw RLG channel's rate, deg/s, over rows `from..=to` of
/// `raw.csv`: the dither the daemon strips.
fn raw_rlg_rms(raw: &Path, from: u64, to: u64, pulse_arcsec: [f64; 3], rate_hz: f64) -> [f64; 3] {
    let text = std::fs::read_to_string(raw).expect("raw.csv");
    let mut sq = [0.0; 3];
    let mut n = 0.0;
    for line in text.lines().skip(1).filter(|l| !l.starts_with('#')) {
        let f: Vec<&str> = line.split(',').collect();
        let seq: u64 = f[0].parse().expect("seq");
        if seq < from || seq > to {
            continue;
        }
        for a in 0..3 {
            let counts: f64 = f[2 + a].parse().expect("rlg count");
            let dps = counts * pulse_arcsec[a] / 3600.0 * rate_hz;
            sq[a] += dps * dps;
        }
        n += 1.0;
    }
    sq.map(|s| (s / n).sqrt())
}

#[test]
fn c_and_cpp_clients_read_a_running_daemon() {
    let _turn = common::turn();
    let _watchdog = watchdog(Duration::from_secs(240));
    let d = tempfile::tempdir().expect("tmp");
    let rec = d.path().join("rec");
    // a static gyro: 16 s (warm-up, then the 5 s the C program integrates)
    let st = rlgd()
        .args([
            "sim",
            "--scenario",
            "static",
            "--seed",
            "14",
            "--duration",
            "16",
        ])
        .arg("--no-candump")
        .arg("--out")
        .arg(&rec)
        .stdout(Stdio::null())
        .status()
        .expect("rlgd sim");
    assert!(st.success());
    let cfg = rlg_config::Config::load(&rec.join("config.toml")).expect("config");

    let attitude = d.path().join("attitude");
    let attitude_so = d.path().join("attitude_shared");
    let receive = d.path().join("receive");
    compile_attitude(&attitude, false);
    compile_attitude(&attitude_so, true);
    compile(
        "c++",
        "-std=c++17",
        &repo().join("examples/c/receive.cpp"),
        &receive,
        false,
    );

    let p = common::prefix("cc");
    // no daemon: a clear message and exit 2, from both libraries' builds
    for exe in [&attitude, &attitude_so] {
        let o = Command::new(exe)
            .args(["5", &p])
            .output()
            .expect("attitude");
        let (out, err) = text(&o);
        eprintln!("no daemon, {}: {err}", exe.display());
        assert_eq!(o.status.code(), Some(2), "{out}{err}");
        assert!(
            err.contains("no rlgd publishing on `rlg/rate`")
                && err.contains("RLG_STATUS_NO_DAEMON"),
            "{err}"
        );
    }
    let o = Command::new(&receive)
        .args(["10", &p])
        .output()
        .expect("receive");
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("RLG_STATUS_NO_DAEMON"), "{err}");

    let daemon = Guard(
        rlgd()
            .args(["run", "--quiet", "--config"])
            .arg(rec.join("config.toml"))
            .arg("--input")
            .arg(rec.join("raw.csv"))
            .env("RLGD_IOX2_PREFIX", &p)
            .stdout(Stdio::null())
            .spawn()
            .expect("rlgd run"),
    );
    wait_for_daemon(&p, Duration::from_secs(30));
    let c = Command::new(&attitude)
        .args(["5", &p])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("attitude");
    let cpp = Command::new(&receive)
        .args(["2000", &p])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("receive");
    let c = c.wait_with_output().expect("attitude output");
    let cpp = cpp.wait_with_output().expect("receive output");

    drop(daemon);

    let (out, err) = text(&c);
    eprintln!("attitude.c:\n{out}{err}");
    assert!(c.status.success(), "{out}{err}");
    let (cpp_out, cpp_err) = text(&cpp);
    eprintln!("receive.cpp:\n{cpp_out}{cpp_err}");
    assert!(cpp.status.success(), "{cpp_out}{cpp_err}");
    let r: Vec<u64> = cpp_out
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .take(5)
        .collect();
    assert_eq!(
        r,
        vec![2000, 0, 0, 0, 1],
        "received gaps duplicates resets publishers"
    );

    // rate: by the samples' latch time (the stream) and as received
    let rate = numbers(&out, "rate");
    assert!((rate[0] - 2000.0).abs() < 5.0, "{rate:?}");
    assert!((1500.0..2500.0).contains(&rate[2]), "received at {rate:?}");
    let samples = numbers(&out, "samples");
    let (n, seq0, seq1) = (samples[0], samples[1] as u64, samples[2] as u64);
    assert_eq!(n as u64, seq1 - seq0, "one message per sample");
    assert!((n - 10_000.0).abs() <= 2.0, "{n} samples in 5 s");
    // continuity: no gap, duplicate, reset or invalid sample
    assert_eq!(numbers(&out, "sequence"), vec![0.0; 6], "{out}");

    // the dither is gone: per-sample rate RMS against the raw RLG channel's
    let rms = numbers(&out, "rate rms");
    let pulse = cfg.axes.map(|a| a.rlg_pulse_arcsec);
    let raw = raw_rlg_rms(&rec.join("raw.csv"), seq0 + 1, seq1, pulse, cfg.rate_hz);
    eprintln!(
        "rate RMS deg/s: raw RLG {raw:.1?}, stripped {:.3?}",
        &rms[..3]
    );
    for a in 0..3 {
        assert!(raw[a] > 30.0, "the input carries dither: {raw:?}");
        assert!(rms[a] < 2.0, "axis {a}: stripped rate RMS {} deg/s", rms[a]);
    }
    // the integrated angle is the truth's (a static gyro: earth rate only)
    let angle = numbers(&out, "angle");
    let t = truth_at(&rec.join("truth.csv"), &[seq0, seq1]);
    for a in 0..3 {
        let truth_arcsec = (t[1][a] - t[0][a]) * 180.0 / std::f64::consts::PI * 3600.0;
        let err_pulses = (angle[a] - truth_arcsec) / pulse[a];
        eprintln!(
            "axis {a}: angle {:.3} arcsec, truth {truth_arcsec:.3} arcsec (earth rate), error {err_pulses:+.2} pulses",
            angle[a]
        );
        assert!(err_pulses.abs() < 3.0, "axis {a}: {err_pulses} pulses");
    }
    let att = numbers(&out, "attitude");
    assert!(att.iter().all(|x| x.abs() < 0.05), "attitude {att:?} deg");
}

#[test]
#[ignore = "needs root and setpriv (util-linux) to run a client as nobody; .ci/run runs it as root with --ignored"]
fn a_client_without_access_is_refused_naming_it() {
    let _turn = common::turn();
    let _watchdog = watchdog(Duration::from_secs(120));
    // SAFETY: geteuid has no preconditions.
    assert_eq!(unsafe { libc::geteuid() }, 0, "run as root");
    let d = tempfile::tempdir().expect("tmp");
    let attitude = d.path().join("attitude");
    compile_attitude(&attitude, false);
    let p = common::prefix("cd");
    let (cfg_dir, daemon) = common::spawn_run(&p, 10.0, rlg_config::EMBEDDED_DEFAULT);
    wait_for_daemon(&p, Duration::from_secs(30));
    // the daemon's files are owner-only: nobody cannot open rlg/rate
    let (code, err) = as_nobody(&attitude, &p);
    // the daemon first, then its config
    drop(daemon);
    drop(cfg_dir);
    eprintln!("as nobody: {err}");
    assert_eq!(code, Some(3), "{err}");
    assert!(
        err.contains("permission denied") && err.contains("RLG_STATUS_ACCESS_DENIED"),
        "{err}"
    );
}

/// Runs a copy of `exe` as `nobody` against the daemon on prefix `p` (as
/// root, with `setpriv`): its exit code and stderr.
fn as_nobody(exe: &Path, p: &str) -> (Option<i32>, String) {
    use std::os::unix::fs::PermissionsExt;
    // a copy another user may execute (the test folder may be private)
    let public = tempfile::Builder::new()
        .prefix("rlgd-c-client")
        .tempdir_in("/tmp")
        .expect("tmp");
    std::fs::set_permissions(public.path(), std::fs::Permissions::from_mode(0o755)).expect("chmod");
    let copy = public.path().join("attitude");
    std::fs::copy(exe, &copy).expect("copy");
    let o = Command::new("setpriv")
        .args([
            "--reuid",
            "65534",
            "--regid",
            "65534",
            "--clear-groups",
            "--",
        ])
        .arg(&copy)
        .args(["1", p])
        .current_dir("/")
        .env("HOME", "/nonexistent")
        .output()
        .expect("setpriv (util-linux) runs");
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}
