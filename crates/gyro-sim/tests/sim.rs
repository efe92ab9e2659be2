//! Behaviour of the simulator through its public API.
#![allow(clippy::needless_range_loop)] // per-axis parallel arrays

use gyro_sim::{
    nominal_config_toml, AxisPhysics, MotionProfile, Scenario, SimConfig, SimError, Simulator,
    StreamFaults, Truth, Turns, MAX_DITHER_FREQ_RATE_HZ_PER_S,
};
use rlg_wire::{sample_flags, RawSample};

const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);

fn short(scenario: Scenario, seed: u64, duration_s: f64) -> SimConfig {
    let mut cfg = scenario.config(seed);
    cfg.duration_s = duration_s;
    cfg
}

fn run(cfg: &SimConfig) -> Vec<(RawSample, Truth)> {
    Simulator::new(cfg).expect("valid config").collect()
}

#[test]
fn same_seed_same_output_other_seed_other_output() {
    let cfg = short(Scenario::Maneuver, 11, 5.0);
    let a = run(&cfg);
    let b = run(&cfg);
    assert_eq!(a.len(), 10_000);
    assert_eq!(a, b);
    let c = run(&SimConfig { seed: 12, ..cfg });
    assert_ne!(a, c);
}

#[test]
fn samples_follow_the_time_base() {
    let cfg = short(Scenario::Static, 1, 1.0);
    let sim = Simulator::new(&cfg).unwrap();
    assert_eq!(sim.len(), 2000);
    for (k, (s, t)) in sim.enumerate() {
        assert_eq!(s.seq, k as u64);
        assert_eq!(s.span, 1);
        assert_eq!(s.missing, 0);
        assert_eq!(s.flags, 0);
        assert_eq!(s.t_s, (k + 1) as f64 / 2000.0);
        assert_eq!(t.t_s, s.t_s);
    }
}

/// With phi0 = 0 the dither angle is 0 at t = 0, so the RLG counter can be
/// recomputed from the truth alone.
#[test]
fn rlg_counter_is_exact_quantization_of_truth() {
    let mut cfg = short(Scenario::Maneuver, 5, 20.0);
    for a in &mut cfg.axes {
        a.dither_phase0_rad = Some(0.0);
    }
    let mut sum = [0i64; 3];
    for (s, t) in Simulator::new(&cfg).unwrap() {
        for i in 0..3 {
            sum[i] += i64::from(s.rlg[i]);
            let w = cfg.axes[i].rlg_pulse_arcsec * ARCSEC;
            let c = ((t.case_angle_rad[i] + t.dither_angle_rad[i]) / w + cfg.axes[i].c0_rlg).floor()
                as i64;
            assert_eq!(sum[i], c, "axis {i} seq {}", s.seq);
        }
    }
}

/// Stripping with the true K and bias reproduces the case angle to within
/// the quantization plus the (true) phase-lag error `A * lag`.
#[test]
fn stripping_with_truth_recovers_case_angle() {
    for scenario in [Scenario::Paper, Scenario::Maneuver, Scenario::Random] {
        let cfg = short(scenario, 3, 30.0);
        let mut acc = [0.0f64; 3];
        let mut worst = [0.0f64; 3];
        for (s, t) in Simulator::new(&cfg).unwrap() {
            for i in 0..3 {
                acc[i] += f64::from(s.rlg[i]) - t.k[i] * (f64::from(s.vf[i]) - t.vf_bias_counts[i]);
                let w = cfg.axes[i].rlg_pulse_arcsec * ARCSEC;
                worst[i] = worst[i].max((acc[i] - t.case_angle_rad[i] / w).abs());
            }
        }
        for i in 0..3 {
            let a = &cfg.axes[i];
            let amp_counts = a.mean_amplitude_rad() * 1.2 / (a.rlg_pulse_arcsec * ARCSEC);
            let k =
                a.vf_pulse_arcsec / (a.vf_gain * (1.0 - a.gain_drift.abs()) * a.rlg_pulse_arcsec);
            let bound =
                amp_counts * (a.vf_phase_lag_deg.to_radians() + 2.0 * a.gain_drift.abs()) + 2.0 + k;
            assert!(
                worst[i] < bound,
                "{scenario} axis {i}: {} >= {bound}",
                worst[i]
            );
        }
    }
}

#[test]
fn truth_k_and_lag_match_parameters() {
    let cfg = short(Scenario::Paper, 2, 1.0);
    let (_, t) = Simulator::new(&cfg).unwrap().next().unwrap();
    for i in 0..3 {
        let a = &cfg.axes[i];
        let k = a.vf_pulse_arcsec / (a.vf_gain * a.rlg_pulse_arcsec);
        assert!((t.k[i] / k - 1.0).abs() < 1e-5, "axis {i}");
        assert!((t.phase_lag_rad[i] - a.vf_phase_lag_deg.to_radians()).abs() < 1e-12);
        assert!((t.dither_hz[i] - a.initial_dither_hz()).abs() < 0.01);
        // Offset counts per sample: offset * dt / w_vf.
        let b = a.offset_initial_dps.to_radians() / 2000.0 / (a.vf_pulse_arcsec * ARCSEC);
        assert!((t.vf_bias_counts[i] / b - 1.0).abs() < 0.01, "axis {i}");
    }
}

#[test]
fn turns_reach_ninety_degrees_in_under_a_second() {
    let mut cfg = short(Scenario::Maneuver, 4, 14.0);
    cfg.motion = MotionProfile {
        turns: Some(Turns::default()),
        ..MotionProfile::none()
    };
    let turns = Turns::default();
    assert!(turns.duration_s < 1.0);
    let truth: Vec<Truth> = run(&cfg).into_iter().map(|(_, t)| t).collect();
    for axis in 0..3 {
        let start = turns.start_s + axis as f64 * (turns.duration_s + turns.rest_s);
        let at =
            |t: f64| truth[(t * 2000.0).round() as usize - 1].case_angle_rad[axis].to_degrees();
        assert!(at(start).abs() < 1e-9);
        assert!((at(start + turns.duration_s) - 90.0).abs() < 1e-9);
        assert!((at(start + turns.duration_s + 1.0) - 90.0).abs() < 1e-9);
    }
    // The maneuver preset itself turns 90 deg (plus vibration of <= 3 deg).
    let m: Vec<Truth> = run(&short(Scenario::Maneuver, 4, 10.0))
        .into_iter()
        .map(|(_, t)| t)
        .collect();
    let max_x = m
        .iter()
        .map(|t| t.case_angle_rad[0].to_degrees())
        .fold(f64::MIN, f64::max);
    assert!((86.0..95.0).contains(&max_x), "{max_x}");
}

#[test]
fn dither_frequency_rate_bound_respected() {
    let mut cfg = short(Scenario::Static, 8, 200.0);
    cfg.drift_horizon_s = None;
    cfg.rate_hz = 1000.0;
    for a in &mut cfg.axes {
        a.nominal_dither_hz *= 0.6;
        a.freq_rw_hz_per_sqrt_s = 0.5; // far beyond the bound: clamped
        a.freq_rw_bound_hz = 2.0;
        a.freq_drift_hz = 4.0; // 0.02 Hz/s linear
    }
    let mut prev: Option<Truth> = None;
    let mut max_rate = [0.0f64; 3];
    for (_, t) in Simulator::new(&cfg).unwrap() {
        if let Some(p) = prev {
            for i in 0..3 {
                let r = (t.dither_hz[i] - p.dither_hz[i]).abs() / (t.t_s - p.t_s);
                max_rate[i] = max_rate[i].max(r);
            }
        }
        prev = Some(t);
    }
    for r in max_rate {
        assert!(r <= MAX_DITHER_FREQ_RATE_HZ_PER_S * (1.0 + 1e-6), "{r}");
        assert!(
            r > 0.9 * MAX_DITHER_FREQ_RATE_HZ_PER_S,
            "{r}: walk should hit the bound"
        );
    }
}

#[test]
fn paper_frequency_drifts_as_configured() {
    let mut cfg = Scenario::Paper.config(1);
    cfg.rate_hz = 100.0; // only the frequency matters here; dither < rate/2 is not
    for a in &mut cfg.axes {
        a.nominal_dither_hz = 40.0;
        a.freq_rw_hz_per_sqrt_s = 0.0;
    }
    let last = Simulator::new(&cfg).unwrap().last().unwrap().1;
    for i in 0..3 {
        let a = &cfg.axes[i];
        let expect = a.initial_dither_hz() + a.freq_drift_hz;
        assert!((last.dither_hz[i] - expect).abs() < 1e-9, "axis {i}");
    }
}

#[test]
fn amplitude_jitter_within_twenty_percent() {
    let cfg = short(Scenario::Paper, 6, 10.0);
    let mut ratios: [Vec<f64>; 3] = Default::default();
    for (_, t) in Simulator::new(&cfg).unwrap() {
        for i in 0..3 {
            let a = cfg.axes[i].mean_amplitude_rad();
            let r = t.dither_amplitude_rad[i] / a;
            assert!((0.8 - 1e-12..=1.2 + 1e-12).contains(&r), "{r}");
            assert!(t.dither_angle_rad[i].abs() <= t.dither_amplitude_rad[i]);
            ratios[i].push(r);
        }
    }
    for r in &ratios {
        let lo = r.iter().copied().fold(f64::MAX, f64::min);
        let hi = r.iter().copied().fold(f64::MIN, f64::max);
        let mean = r.iter().sum::<f64>() / r.len() as f64;
        assert!(
            lo < 0.81 && hi > 1.19 && (mean - 1.0).abs() < 0.02,
            "{lo} {hi} {mean}"
        );
    }
}

#[test]
fn dropped_rows_make_gaps_without_changing_physics() {
    let cfg = short(Scenario::Maneuver, 9, 10.0);
    let full = run(&cfg);
    let dropped_cfg = SimConfig {
        faults: StreamFaults {
            drop_fraction: 0.1,
            drop_burst_max: 3,
        },
        ..cfg.clone()
    };
    let part = run(&dropped_cfg);
    let frac = 1.0 - part.len() as f64 / full.len() as f64;
    assert!((0.08..0.12).contains(&frac), "{frac}");
    let mut prev_seq: Option<u64> = None;
    for (s, t) in &part {
        let k = s.seq as usize;
        assert_eq!((s.rlg, s.vf), (full[k].0.rlg, full[k].0.vf));
        assert_eq!(*t, full[k].1);
        let expect_missing = prev_seq.map_or(s.seq, |p| s.seq - p - 1);
        assert_eq!(u64::from(s.missing), expect_missing);
        assert_eq!(s.flags & sample_flags::GAP != 0, s.missing > 0);
        assert!(s.missing <= 3);
        prev_seq = Some(s.seq);
    }
    assert_eq!(part[0].0.seq, 0);
}

#[test]
fn vf_stop_fault_zeroes_vf() {
    let mut cfg = short(Scenario::Static, 2, 4.0);
    cfg.axes[1].vf_stop_s = Some(2.0);
    for (s, t) in Simulator::new(&cfg).unwrap() {
        if t.t_s >= 2.0 {
            assert_eq!(s.vf[1], 0);
        } else {
            assert!(s.vf[1] != 0 || t.dither_angle_rad[1].abs() < 1e-3);
        }
        if t.t_s > 2.01 {
            assert!(s.vf[0] != 0 || s.vf[2] != 0);
        }
    }
}

#[test]
fn dither_stop_fault_locks_the_rlg_in() {
    let mut cfg = short(Scenario::Static, 2, 4.0);
    cfg.axes[2].dither_stop_s = Some(1.0);
    let mut after = 0i64;
    for (s, t) in Simulator::new(&cfg).unwrap() {
        if t.t_s > 1.01 {
            assert_eq!(t.dither_angle_rad[2], 0.0);
            assert_eq!(t.dither_hz[2], 0.0);
            after += i64::from(s.rlg[2].abs());
            // The V/F only sees its offset now: a few counts per sample at most.
            assert!(s.vf[2].abs() <= 1, "{}", s.vf[2]);
        }
    }
    assert_eq!(after, 0, "earth rate is below lock-in");
}

#[test]
fn nominal_config_is_nominal_and_parses() {
    let cfg = Scenario::Paper.config(0);
    let text = nominal_config_toml(&cfg);
    let v: toml::Table = toml::from_str(&text).expect("valid TOML");
    assert_eq!(v["sampling"]["rate_hz"].as_float(), Some(2000.0));
    for (name, a) in ["x", "y", "z"].iter().zip(&cfg.axes) {
        let ax = &v["axis"][*name];
        assert_eq!(ax["dither_hz"].as_float(), Some(a.nominal_dither_hz));
        assert_eq!(ax["rlg_pulse_arcsec"].as_float(), Some(a.rlg_pulse_arcsec));
        assert_eq!(ax["vf_pulse_arcsec"].as_float(), Some(a.vf_pulse_arcsec));
        assert_eq!(ax.as_table().map(|t| t.len()), Some(3));
    }
    assert!(!text.contains("413.7"), "true frequency must not leak");
}

#[test]
fn config_deserializes_with_defaults_and_rejects_unknown_keys() {
    let text = r#"
        rate_hz = 1000.0
        duration_s = 2.0
        seed = 3
        [motion.turns]
        duration_s = 0.5
        [[axes]]
        nominal_dither_hz = 300.0
        [[axes]]
        nominal_dither_hz = 350.0
        vf_gain = 1.05
        [[axes]]
        nominal_dither_hz = 400.0
        vf_stop_s = 1.0
    "#;
    let cfg: SimConfig = toml::from_str(text).expect("parses");
    assert_eq!(cfg.axes[1].vf_gain, 1.05);
    assert_eq!(cfg.axes[0].amp_jitter, AxisPhysics::default().amp_jitter);
    assert_eq!(cfg.motion.turns.as_ref().map(|t| t.duration_s), Some(0.5));
    assert_eq!(cfg.axes[2].vf_stop_s, Some(1.0));
    cfg.validate().unwrap();
    assert_eq!(Simulator::new(&cfg).unwrap().count(), 2000);

    let bad = "rate_hz = 1000.0\nrate = 3\n";
    assert!(toml::from_str::<SimConfig>(bad).is_err());
    let bad_axis = "[[axes]]\nvf_gian = 1.0\n";
    assert!(toml::from_str::<SimConfig>(bad_axis).is_err());

    // Round trip through TOML.
    let paper = Scenario::Paper.config(5);
    let s = toml::to_string(&paper).unwrap();
    assert_eq!(toml::from_str::<SimConfig>(&s).unwrap(), paper);
}

#[test]
fn validation_names_the_key() {
    let mut cfg = Scenario::Paper.config(0);
    cfg.axes[1].nominal_dither_hz = 1500.0;
    match cfg.validate() {
        Err(SimError::InvalidParameter { key, .. }) => assert_eq!(key, "axes[1].nominal_dither_hz"),
        other => panic!("{other:?}"),
    }
    let mut cfg = Scenario::Paper.config(0);
    cfg.axes[2].amp_jitter = f64::NAN;
    let e = Simulator::new(&cfg).unwrap_err();
    assert!(e.to_string().contains("axes[2].amp_jitter"), "{e}");
    let mut cfg = Scenario::Paper.config(0);
    cfg.duration_s = 5.0;
    cfg.drift_horizon_s = None;
    cfg.axes[0].freq_drift_hz = 0.5; // 0.1 Hz/s
    assert!(cfg.validate().is_err());
    let mut cfg = Scenario::Maneuver.config(0);
    if let Some(t) = cfg.motion.turns.as_mut() {
        t.duration_s = 0.0;
    }
    assert!(cfg
        .validate()
        .unwrap_err()
        .to_string()
        .contains("motion.turns.duration_s"));
}

#[test]
fn scenarios_by_name_all_valid() {
    assert_eq!(Scenario::names().len(), Scenario::ALL.len());
    for (name, s) in Scenario::names().iter().zip(Scenario::ALL) {
        assert_eq!(Scenario::from_name(name).unwrap(), s);
        assert_eq!(s.name(), *name);
        assert_eq!(name.parse::<Scenario>().unwrap(), s);
        for seed in 0..20 {
            let cfg = s.config(seed);
            cfg.validate()
                .unwrap_or_else(|e| panic!("{name} seed {seed}: {e}"));
            let f: Vec<f64> = cfg.axes.iter().map(|a| a.nominal_dither_hz).collect();
            assert!(f[0] != f[1] && f[1] != f[2] && f[0] != f[2]);
            for a in &cfg.axes {
                assert!(a.nominal_dither_hz >= 300.0 && a.nominal_dither_hz <= 800.0);
                assert!(a.nominal_dither_hz < 0.45 * cfg.rate_hz);
                assert!(a.freq_offset_hz.abs() <= 2.0);
                assert!((a.vf_gain - 1.0).abs() <= 0.1);
                assert!((0.5..=2.0).contains(&a.vf_phase_lag_deg));
            }
        }
    }
    assert_eq!(Scenario::from_name("PAPER").unwrap(), Scenario::Paper);
    assert!(matches!(
        Scenario::from_name("nope"),
        Err(SimError::UnknownScenario { .. })
    ));
    assert_eq!(Scenario::Paper.config(0).duration_s, 2000.0);
    assert_ne!(Scenario::Random.config(1), Scenario::Random.config(2));
}

#[test]
fn shortened_preset_is_a_prefix_of_the_full_run() {
    let long = run(&short(Scenario::Maneuver, 21, 3.0));
    let short_run = run(&short(Scenario::Maneuver, 21, 1.5));
    assert_eq!(short_run.len(), 3000);
    assert_eq!(&long[..3000], &short_run[..]);
}
