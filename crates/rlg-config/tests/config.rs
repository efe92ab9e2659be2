//! The config crate through its public API: every error names its own
//! file, line and key; `check-config`'s output loads back.

use rlg_config::{Config, DEFAULT_LEVEL, EMBEDDED_DEFAULT};

/// The review's case: an estimator refusal of a pulse weight or of the
/// rate was reported at the `dither_hz` line under a key `axis.x.rate_hz`
/// that does not exist. Each refusal names its own key, on its own line.
#[test]
fn settings_errors_name_their_own_key() {
    for (from, to, line, key) in [
        ("rate_hz = 2000.0", "rate_hz = 0.0", 6, "sampling.rate_hz"),
        (
            "rlg_pulse_arcsec = 1.5\nvf_pulse_arcsec = 1.2\n\n[axis.z]",
            "rlg_pulse_arcsec = -1.5\nvf_pulse_arcsec = 1.2\n\n[axis.z]",
            15,
            "axis.y.rlg_pulse_arcsec",
        ),
        (
            "vf_pulse_arcsec = 1.0",
            "vf_pulse_arcsec = 0.0",
            21,
            "axis.z.vf_pulse_arcsec",
        ),
        (
            "vf_pulse_arcsec = 1.0",
            "vf_pulse_arcsec = 1.0\n[estimator]\nwindow_s = -0.25",
            23,
            "estimator.window_s",
        ),
    ] {
        assert!(EMBEDDED_DEFAULT.contains(from), "{from}");
        let text = EMBEDDED_DEFAULT.replace(from, to);
        let e = Config::parse(&text, "f.toml").expect_err("refused");
        assert_eq!((e.line, e.key.as_str()), (line, key), "{e}");
    }
    // --rate-hz too low for the dither: the rate's key, not a per-axis one
    let c = Config::embedded_default();
    let e = c
        .with_rate_hz(100.0)
        .expect_err("100 Hz is below twice any dither");
    assert!(
        e.key == "sampling.rate_hz" || e.key.ends_with(".dither_hz"),
        "{e}"
    );
    assert!(!e.key.contains("axis.x.rate_hz"), "{e}");
}

/// `check-config`'s output loads back as the same configuration (the
/// `[log] level` then given explicitly: the default it printed).
#[test]
fn effective_toml_loads_back_as_the_same_config() {
    let embedded = Config::embedded_default();
    let tuned = Config::parse(
        &format!(
            "{EMBEDDED_DEFAULT}\n[realtime.fusion]\npriority = 20\ncpus = [0]\n\
             [fusion]\nlate_ms = 250.0\n[log]\nlevel = \"debug\"\n"
        ),
        "tuned.toml",
    )
    .expect("valid");
    for c in [embedded, tuned] {
        let text = c.effective_toml().expect("serialises");
        let back = Config::parse(&text, &c.source).unwrap_or_else(|e| panic!("{e}\n{text}"));
        let mut want = c.clone();
        want.log_level.get_or_insert_with(|| DEFAULT_LEVEL.into());
        assert_eq!(back, want, "{text}");
    }
}

/// The simulator's nominal configuration loads as rlgd's, every value kept.
#[test]
fn nominal_config_toml_loads_with_its_values() {
    let sim = gyro_sim::Scenario::Paper.config(7);
    let c = Config::parse(&gyro_sim::nominal_config_toml(&sim), "<paper>").expect("valid");
    assert_eq!(c.rate_hz, sim.rate_hz);
    for (a, s) in c.axes.iter().zip(&sim.axes) {
        assert_eq!(
            (a.dither_hz, a.rlg_pulse_arcsec, a.vf_pulse_arcsec),
            (s.nominal_dither_hz, s.rlg_pulse_arcsec, s.vf_pulse_arcsec)
        );
    }
}

/// A document that parses but does not deserialise: the key path
/// `serde_path_to_error` tracked (through the `Spanned` wrappers), the
/// line of toml's span.
#[test]
fn deserialisation_errors_name_the_key_path_and_its_line() {
    for (from, to, line, key) in [
        (
            "rate_hz = 2000.0",
            "rate_hz = 2000.0\nrate_hx = 1",
            7,
            "sampling.rate_hx",
        ),
        (
            "dither_hz = 523.0",
            "dither_hz = \"523\"",
            14,
            "axis.y.dither_hz",
        ),
        ("vf_pulse_arcsec = 1.0", "", 18, "axis.z.vf_pulse_arcsec"),
    ] {
        let text = EMBEDDED_DEFAULT.replace(from, to);
        let e = Config::parse(&text, "f.toml").expect_err("refused");
        assert_eq!((e.line, e.key.as_str()), (line, key), "{e}");
    }
    let text = format!("{EMBEDDED_DEFAULT}\n[realtime.driver]\ncpus = [\"a\"]\n");
    let e = Config::parse(&text, "f.toml").expect_err("refused");
    assert_eq!(e.key, "realtime.driver.cpus", "{e}");
    // a missing table at the root: the path is empty
    let e = Config::parse("[log]\nlevel = \"warn\"\n", "f.toml").expect_err("refused");
    assert_eq!(e.key, "sampling", "{e}");
}

/// Found by `fuzz/run.sh` (target `config`): a syntax error on a line
/// that starts with `=`, or at an empty table header, named an empty key.
#[test]
fn a_syntax_error_on_a_keyless_line_still_names_a_key() {
    for (text, key) in [
        ("=]\u{1a}r\0/e_hz .x]\ndi", "-"),
        ("[sampling]\n= 5\n", "sampling"),
        // the second run: an empty table header
        (
            "[sampling]\nratercsec = 1.2\nvf_pulse_arcsec = 1# r.0\n[",
            "-",
        ),
    ] {
        let e = Config::parse(text, "f.toml").expect_err("a syntax error");
        assert_eq!(e.key, key, "{e}");
        let msg = e.to_string();
        assert!(msg.starts_with("f.toml:") && !msg.contains('\n'), "{msg}");
    }
}
