//! Behaviour of the simulator through its public API.
#![allow(clippy::needless_range_loop)] // per-axis parallel arrays

use gyro_sim::{
    nominal_config_toml, AxisPhysics, MotionProfile, Scenario, SimConfig, SimError, Simulator,
    StreamFaults, Truth, Turns, MAX_DITHER_FREQ_RATE_HZ_PER_S,
};
use rlg_types::{RawSample, SampleFlags};

const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);

fn short(scenario: Scenario, seed: u64, duration_s: f64) -> SimConfig {
    let mut cfg = scenario.config(seed);
    cfg.duration_s = duration_s;
    cfg
}

fn run(cfg: &SimConfig) -> Vec<(RawSample, Truth)> {
    Simulator::new(cfg).expect("valid config").collect()
}

/// `2/n sum x_k e^{-j w k}` (`w` in rad/sample): the complex amplitude of
/// the tone `a cos(w k + p)` is `a e^{j p}`.
fn tone(x: &[f64], w: f64) -> (f64, f64) {
    let (mut re, mut im) = (0.0, 0.0);
    for (k, v) in x.iter().enumerate() {
        let p = w * k as f64;
        re += v * p.cos();
        im -= v * p.sin();
    }
    let n = x.len() as f64;
    (2.0 * re / n, 2.0 * im / n)
}

/// Amplitude of the tone at `w` rad/sample in `x`.
fn tone_amplitude(x: &[f64], w: f64) -> f64 {
    let (re, im) = tone(x, w);
    re.hypot(im)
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
        assert_eq!(s.flags, SampleFlags::empty());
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
        assert_eq!(s.flags.intersects(SampleFlags::GAP), s.missing > 0);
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
    for (axis, a) in rlg_types::Axis::ALL.into_iter().zip(&cfg.axes) {
        let ax = &v["axis"][axis.name()];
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

/// FNV-1a over every field of the samples and of the truth fields that
/// existed before the real-gyro knobs (so the golden values below pin the
/// default behaviour bit for bit).
fn fingerprint(cfg: &SimConfig) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: u64| {
        for b in x.to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for (s, t) in Simulator::new(cfg).expect("valid config") {
        eat(s.seq);
        eat(s.t_s.to_bits());
        eat(u64::from(s.span));
        eat(u64::from(s.missing));
        eat(u64::from(s.flags.bits()));
        for i in 0..3 {
            eat(s.rlg[i] as u64);
            eat(s.vf[i] as u64);
        }
        eat(t.seq);
        eat(t.t_s.to_bits());
        for v in [
            t.case_angle_rad,
            t.dither_angle_rad,
            t.dither_amplitude_rad,
            t.k,
            t.vf_bias_counts,
            t.dither_hz,
            t.phase_lag_rad,
        ] {
            for x in v {
                eat(x.to_bits());
            }
        }
    }
    h
}

/// The configurations pinned by [`defaults_are_bit_identical_to_before`]:
/// every preset (2 s), four random gyros, and the old faults and options.
fn pinned_configs() -> Vec<(String, SimConfig)> {
    let mut v: Vec<(String, SimConfig)> = Scenario::ALL
        .iter()
        .filter(|s| !s.name().starts_with("realistic"))
        .map(|s| (s.name().to_string(), short(*s, 3, 2.0)))
        .collect();
    for seed in 1..=4 {
        v.push((format!("random-{seed}"), short(Scenario::Random, seed, 2.0)));
    }
    let mut c = short(Scenario::Maneuver, 9, 2.0);
    c.faults.drop_fraction = 0.1;
    c.faults.drop_burst_max = 3;
    v.push(("drops".into(), c));
    let mut c = short(Scenario::Static, 2, 2.0);
    c.axes[1].vf_stop_s = Some(1.0);
    c.axes[2].dither_stop_s = Some(0.5);
    c.axes[0].amp_step = true;
    v.push(("stops-amp-step".into(), c));
    v
}

#[test]
fn defaults_are_bit_identical_to_before() {
    // Computed on da105fc, before the real-gyro knobs existed.
    let golden: &[(&str, u64)] = &[
        ("paper", 0xa1a70a48d6849642),
        ("maneuver", 0x869d308899cbe61d),
        ("vibration", 0x8f7cffb85a207776),
        ("static", 0x3b8805862daec165),
        ("demo", 0xeff1718e91b91420),
        ("random", 0xe3dfdcd4b6c0a0c1),
        ("random-1", 0x19bdc1ff730d13dc),
        ("random-2", 0x8181d1547ceaf40c),
        ("random-3", 0xe3dfdcd4b6c0a0c1),
        ("random-4", 0x798c45750b2ebb48),
        ("drops", 0x7012e380cc2046fb),
        ("stops-amp-step", 0x84dfc650b59c90ad),
    ];
    let got: Vec<(String, u64)> = pinned_configs()
        .into_iter()
        .map(|(n, c)| {
            let h = fingerprint(&c);
            (n, h)
        })
        .collect();
    assert_eq!(golden.len(), got.len(), "golden table incomplete");
    for ((gn, gh), (n, h)) in golden.iter().zip(&got) {
        assert_eq!((*gn, *gh), (n.as_str(), *h), "{n} changed");
    }
}

// ---- real-gyro behaviour: dither envelope (ring-down, sag, cold start) ----

/// A quiet gyro for the knob tests: no case motion, constant frequency,
/// no amplitude jitter (so the envelope alone shapes the amplitude).
fn quiet(seed: u64, duration_s: f64) -> SimConfig {
    let mut cfg = short(Scenario::Static, seed, duration_s);
    cfg.motion = MotionProfile::none();
    for a in &mut cfg.axes {
        a.amp_jitter = 0.0;
        a.freq_rw_hz_per_sqrt_s = 0.0;
        a.freq_drift_hz = 0.0;
        a.gain_drift = 0.0;
        a.offset_rw_dps_per_sqrt_s = 0.0;
    }
    cfg
}

/// The truth at time `t` (the sample whose latch is at `t`).
fn at(run: &[(RawSample, Truth)], rate_hz: f64, t: f64) -> &Truth {
    let k = ((t * rate_hz).round() as usize).saturating_sub(1);
    &run[k].1
}

/// The other axes' samples and truth are those of `base`.
fn other_axes_unchanged(a: &[(RawSample, Truth)], base: &[(RawSample, Truth)], axis: usize) {
    assert_eq!(a.len(), base.len());
    for ((s, t), (bs, bt)) in a.iter().zip(base) {
        for i in (0..3).filter(|i| *i != axis) {
            assert_eq!((s.rlg[i], s.vf[i]), (bs.rlg[i], bs.vf[i]), "axis {i}");
            assert_eq!(t.dither_angle_rad[i], bt.dither_angle_rad[i]);
        }
    }
}

#[test]
fn ring_down_decays_to_one_over_e_after_tau() {
    let base = quiet(1, 6.0);
    let mut cfg = base.clone();
    cfg.axes[0].ring_down_s = Some(2.0);
    cfg.axes[0].ring_down_tau_s = 1.0;
    let r = run(&cfg);
    let a = cfg.axes[0].mean_amplitude_rad();
    let amp = |t: f64| at(&r, 2000.0, t).dither_amplitude_rad[0];
    assert_eq!(amp(1.9), a);
    assert_eq!(amp(2.0), a);
    assert!(
        (amp(3.0) / a - (-1.0f64).exp()).abs() < 1e-9,
        "{}",
        amp(3.0) / a
    );
    assert!((amp(5.0) / a - (-3.0f64).exp()).abs() < 1e-9);
    // The V/F sees it too: its dither tone falls by 1/e from t0 to t0 + tau.
    let vf: Vec<f64> = r.iter().map(|(s, _)| f64::from(s.vf[0])).collect();
    let w = std::f64::consts::TAU * r[0].1.dither_hz[0] / 2000.0;
    let tone = |t: f64| {
        let k = (t * 2000.0) as usize;
        tone_amplitude(&vf[k - 50..k + 50], w)
    };
    let ratio = tone(3.0) / tone(1.5);
    assert!((ratio - (-1.0f64).exp()).abs() < 0.02, "{ratio}");
    // The frequency goes on (a free spring rings at its resonance).
    assert!(at(&r, 2000.0, 5.0).dither_hz[0] > 400.0);
    other_axes_unchanged(&r, &run(&base), 0);
}

#[test]
fn a_fast_ring_down_ends_in_lock_in() {
    let mut cfg = short(Scenario::Static, 2, 3.0);
    cfg.axes[1].ring_down_s = Some(1.0);
    cfg.axes[1].ring_down_tau_s = 0.05;
    let mut after = 0i64;
    for (s, t) in Simulator::new(&cfg).unwrap() {
        // peak rate 100 deg/s * exp(-20) at t = 2 s: far below lock-in
        if t.t_s > 2.0 {
            after += i64::from(s.rlg[1].abs());
        }
    }
    assert_eq!(after, 0, "static case rates are below lock-in");
}

#[test]
fn sag_falls_to_its_fraction_and_stays() {
    use gyro_sim::SagShape;
    let base = quiet(3, 8.0);
    for shape in [SagShape::Linear, SagShape::Exponential] {
        let mut cfg = base.clone();
        cfg.axes[2].sag_start_s = Some(1.0);
        cfg.axes[2].sag_duration_s = 4.0;
        cfg.axes[2].sag_fraction = 0.3;
        cfg.axes[2].sag_shape = shape;
        let r = run(&cfg);
        let a = cfg.axes[2].mean_amplitude_rad();
        let amp = |t: f64| at(&r, 2000.0, t).dither_amplitude_rad[2] / a;
        let mid = match shape {
            SagShape::Linear => 1.0 - 0.7 * 0.5,
            SagShape::Exponential => 0.3f64.sqrt(),
        };
        assert_eq!(amp(1.0), 1.0);
        assert!((amp(3.0) - mid).abs() < 1e-9, "{shape:?} {}", amp(3.0));
        assert!((amp(5.0) - 0.3).abs() < 1e-9);
        assert!((amp(7.5) - 0.3).abs() < 1e-9);
        // monotone in between
        let mut prev = f64::MAX;
        for (_, t) in &r {
            assert!(t.dither_amplitude_rad[2] <= prev);
            prev = t.dither_amplitude_rad[2];
        }
        assert_eq!(cfg.axes[2].envelope(3.0), mid);
        other_axes_unchanged(&r, &run(&base), 2);
    }
}

#[test]
fn cold_start_builds_the_dither_up_and_unlocks_the_rlg() {
    use gyro_sim::BuildShape;
    for shape in [BuildShape::RaisedCosine, BuildShape::Exponential] {
        let mut cfg = short(Scenario::Static, 4, 6.0);
        for a in &mut cfg.axes {
            a.amp_jitter = 0.0;
        }
        cfg.axes[0].dither_start_s = Some(1.0);
        cfg.axes[0].dither_build_s = 2.0;
        cfg.axes[0].dither_build_shape = shape;
        let r = run(&cfg);
        let a = cfg.axes[0].mean_amplitude_rad();
        let amp = |t: f64| at(&r, 2000.0, t).dither_amplitude_rad[0] / a;
        let (mid, end) = match shape {
            BuildShape::RaisedCosine => (0.5, 1.0),
            BuildShape::Exponential => (-(-1.5f64).exp_m1(), -(-3.0f64).exp_m1()),
        };
        assert_eq!(amp(0.5), 0.0);
        assert_eq!(amp(1.0), 0.0);
        assert!((amp(2.0) - mid).abs() < 1e-9, "{shape:?} {}", amp(2.0));
        assert!((amp(3.0) - end).abs() < 1e-9);
        // the frequency law runs from t = 0
        assert!((at(&r, 2000.0, 1.5).dither_hz[0] - cfg.axes[0].initial_dither_hz()).abs() < 0.1);
        // locked in (no pulses) while the dither is absent, then every
        // pulse of the block's motion from there on: no jump at unlock
        let w = cfg.axes[0].rlg_pulse_arcsec * ARCSEC;
        let mut sum = 0i64;
        let mut unlocked_at: Option<(f64, f64)> = None;
        for (s, t) in &r {
            sum += i64::from(s.rlg[0]);
            if t.t_s <= 1.0 {
                assert_eq!(s.rlg[0], 0, "t {}", t.t_s);
            }
            let block = (t.case_angle_rad[0] + t.dither_angle_rad[0]) / w;
            if sum != 0 && unlocked_at.is_none() {
                unlocked_at = Some((t.t_s, block - sum as f64));
            }
            if let Some((_, lost)) = unlocked_at {
                // counts follow the block from the unlock on (quantization only)
                assert!((block - sum as f64 - lost).abs() < 2.0, "t {}", t.t_s);
            }
            assert!(s.rlg[0].abs() < 200, "no jump: {}", s.rlg[0]);
        }
        let (t_unlock, _) = unlocked_at.expect("the RLG unlocks");
        assert!((1.0..1.3).contains(&t_unlock), "{t_unlock}");
    }
}

#[test]
fn envelope_knobs_are_validated_by_key() {
    let key = |cfg: &SimConfig| match cfg.validate() {
        Err(SimError::InvalidParameter { key, .. }) => key,
        other => panic!("{other:?}"),
    };
    let mut cfg = Scenario::Static.config(0);
    cfg.axes[0].ring_down_s = Some(1.0);
    cfg.axes[0].ring_down_tau_s = 0.0;
    assert_eq!(key(&cfg), "axes[0].ring_down_tau_s");
    let mut cfg = Scenario::Static.config(0);
    cfg.axes[1].sag_fraction = 1.5;
    assert_eq!(key(&cfg), "axes[1].sag_fraction");
    let mut cfg = Scenario::Static.config(0);
    cfg.axes[1].sag_fraction = 0.0;
    cfg.axes[1].sag_shape = gyro_sim::SagShape::Exponential;
    assert_eq!(key(&cfg), "axes[1].sag_fraction");
    let mut cfg = Scenario::Static.config(0);
    cfg.axes[2].dither_start_s = Some(-1.0);
    assert_eq!(key(&cfg), "axes[2].dither_start_s");
    let mut cfg = Scenario::Static.config(0);
    cfg.axes[2].dither_build_s = f64::NAN;
    assert_eq!(key(&cfg), "axes[2].dither_build_s");
    let mut cfg = Scenario::Static.config(0);
    cfg.axes[0].sag_duration_s = 0.0;
    assert_eq!(key(&cfg), "axes[0].sag_duration_s");
    // TOML spelling
    let text = "[[axes]]\nring_down_s = 3.0\nring_down_tau_s = 0.5\nsag_shape = \"exponential\"\n\
                dither_build_shape = \"exponential\"\n[[axes]]\n[[axes]]\n";
    let cfg: SimConfig = toml::from_str(text).expect("parses");
    assert_eq!(cfg.axes[0].ring_down_s, Some(3.0));
    assert_eq!(cfg.axes[0].sag_shape, gyro_sim::SagShape::Exponential);
}

// ---- counter faults: lost frames, corrupted values, missing rows ----

#[test]
fn lost_frames_merge_into_spans_that_carry_every_pulse() {
    use gyro_sim::CounterFaults;
    let base = short(Scenario::Maneuver, 7, 30.0);
    let full = run(&base);
    let mut cfg = base.clone();
    cfg.counter_faults = CounterFaults {
        frame_loss_fraction: 0.01,
        frame_loss_run_min: 2,
        frame_loss_run_max: 50,
        ..CounterFaults::default()
    };
    let lossy = run(&cfg);
    let mut prev: Option<u64> = None;
    let mut lost = 0u64;
    let mut runs = Vec::new();
    for (s, t) in &lossy {
        let first = prev.map_or(0, |p| p + 1);
        let span = s.seq - first + 1;
        assert_eq!(u64::from(s.span), span, "seq {}", s.seq);
        assert_eq!(s.missing, 0);
        assert_eq!(s.flags.intersects(SampleFlags::SPAN), span > 1);
        assert_eq!(s.t_s, full[s.seq as usize].0.t_s);
        let mut rlg = [0i32; 3];
        let mut vf = [0i32; 3];
        let mut bias = [0.0f64; 3];
        for (fs, ft) in &full[first as usize..=s.seq as usize] {
            for i in 0..3 {
                rlg[i] += fs.rlg[i];
                vf[i] += fs.vf[i];
                bias[i] += ft.vf_bias_counts[i];
            }
        }
        assert_eq!((s.rlg, s.vf), (rlg, vf), "seq {}", s.seq);
        let ft = &full[s.seq as usize].1;
        assert_eq!(t.case_angle_rad, ft.case_angle_rad);
        assert_eq!(t.k, ft.k);
        for i in 0..3 {
            assert!((t.vf_bias_counts[i] - bias[i]).abs() < 1e-9);
        }
        if span > 1 {
            lost += span - 1;
            runs.push(span - 1);
        }
        prev = Some(s.seq);
    }
    let frac = lost as f64 / full.len() as f64;
    assert!((0.006..0.014).contains(&frac), "{frac}");
    assert!(runs.iter().all(|r| (2..=50).contains(r)), "{runs:?}");
    assert!(runs.iter().any(|r| *r > 40) && runs.iter().any(|r| *r < 10));
}

fn flip(
    at_s: f64,
    axis: usize,
    counter: gyro_sim::FlipCounter,
    bit: u32,
    latched: bool,
) -> gyro_sim::BitFlip {
    gyro_sim::BitFlip {
        at_s,
        axis,
        counter,
        bit,
        latched,
    }
}

#[test]
fn a_latched_bit_flip_returns_to_the_truth_one_sample_later() {
    use gyro_sim::FlipCounter::{Rlg, Vf};
    let base = short(Scenario::Static, 5, 3.0);
    let clean = run(&base);
    let mut cfg = base.clone();
    cfg.counter_faults.bit_flips = vec![flip(1.0, 1, Vf, 3, true), flip(2.0, 0, Rlg, 10, true)];
    let bad = run(&cfg);
    assert_eq!(bad.len(), clean.len());
    // the latched counter values C_k (sums from t = 0) decide the sign
    let mut c = [[0i64; 3]; 2];
    for (k, ((s, t), (cs, ct))) in bad.iter().zip(&clean).enumerate() {
        assert_eq!(t, ct, "the truth knows nothing of it");
        for i in 0..3 {
            c[0][i] += i64::from(cs.rlg[i]);
            c[1][i] += i64::from(cs.vf[i]);
        }
        let expect = |ctr: usize, axis: usize, bit: u32, at: usize| -> i32 {
            let sign = if (c[ctr][axis].rem_euclid(65_536) >> bit) & 1 == 1 {
                -1
            } else {
                1
            };
            if k == at {
                sign << bit
            } else {
                0
            }
        };
        // sample 1999 (t = 1.0) is flipped; 2000 returns
        let dvf1 = s.vf[1] - cs.vf[1];
        let drlg0 = s.rlg[0] - cs.rlg[0];
        match k {
            1999 => assert_eq!(dvf1, expect(1, 1, 3, 1999)),
            2000 => assert_eq!(dvf1, -(bad[1999].0.vf[1] - clean[1999].0.vf[1])),
            3999 => assert_eq!(drlg0, expect(0, 0, 10, 3999)),
            4000 => assert_eq!(drlg0, -(bad[3999].0.rlg[0] - clean[3999].0.rlg[0])),
            _ => assert_eq!((s.rlg, s.vf), (cs.rlg, cs.vf), "k {k}"),
        }
        if k == 1999 || k == 3999 {
            assert_eq!(s.flags, SampleFlags::empty(), "the simulator flags nothing");
        }
    }
    assert_eq!((bad[1999].0.vf[1] - clean[1999].0.vf[1]).abs(), 8);
    assert_eq!((bad[3999].0.rlg[0] - clean[3999].0.rlg[0]).abs(), 1024);
}

#[test]
fn a_flip_of_bit_15_wraps_as_a_16_bit_decoder_reads_it() {
    use gyro_sim::FlipCounter::Rlg;
    let base = short(Scenario::Static, 6, 1.0);
    let clean = run(&base);
    let mut cfg = base.clone();
    cfg.counter_faults.bit_flips = vec![flip(0.5, 2, Rlg, 15, true)];
    let bad = run(&cfg);
    for k in [999usize, 1000] {
        let (d, c) = (bad[k].0.rlg[2], clean[k].0.rlg[2]);
        assert!((-32_768..=32_767).contains(&d), "{d}");
        assert_eq!((i64::from(d) - i64::from(c)).rem_euclid(65_536), 32_768);
    }
    let sum = |r: &[(RawSample, Truth)]| r.iter().map(|(s, _)| i64::from(s.rlg[2])).sum::<i64>();
    assert_eq!((sum(&bad) - sum(&clean)).rem_euclid(65_536), 0);
}

#[test]
fn a_csv_bit_flip_xors_one_increment_for_good() {
    use gyro_sim::FlipCounter::{Rlg, Vf};
    let base = short(Scenario::Static, 8, 2.0);
    let clean = run(&base);
    let mut cfg = base.clone();
    cfg.counter_faults.bit_flips =
        vec![flip(0.75, 2, Vf, 20, false), flip(1.25, 1, Rlg, 31, false)];
    let bad = run(&cfg);
    for (k, ((s, _), (cs, _))) in bad.iter().zip(&clean).enumerate() {
        match k {
            1499 => assert_eq!(s.vf[2], cs.vf[2] ^ (1 << 20)),
            2499 => assert_eq!(s.rlg[1], cs.rlg[1] ^ i32::MIN),
            _ => assert_eq!((s.rlg, s.vf), (cs.rlg, cs.vf), "k {k}"),
        }
    }
}

#[test]
fn a_flip_in_a_lost_frame_never_arrives_and_random_flips_come_at_their_rate() {
    use gyro_sim::FlipCounter::Vf;
    let mut base = short(Scenario::Static, 9, 20.0);
    base.counter_faults.frame_loss_fraction = 0.02;
    let lossy = run(&base);
    // a lost period: one inside a merged span
    let (s, _) = lossy.iter().find(|(s, _)| s.span > 3).unwrap();
    let lost_seq = s.seq - 1;
    let mut cfg = base.clone();
    cfg.counter_faults.bit_flips = vec![flip((lost_seq + 1) as f64 / 2000.0, 0, Vf, 4, true)];
    assert_eq!(run(&cfg), lossy, "the flipped frame was lost");

    // random flips: about rate * duration of them, each one sample, returned
    let mut cfg = short(Scenario::Static, 9, 20.0);
    let clean = run(&cfg);
    cfg.counter_faults.random_bit_flips_per_s = 2.0;
    let bad = run(&cfg);
    let changed = bad
        .iter()
        .zip(&clean)
        .filter(|((s, _), (c, _))| (s.rlg, s.vf) != (c.rlg, c.vf))
        .count();
    // each flip changes its sample and the next one
    assert!((40..=120).contains(&changed), "{changed}");
    let sums = |r: &[(RawSample, Truth)]| {
        let mut v = [0i64; 6];
        for (s, _) in r {
            for i in 0..3 {
                v[i] += i64::from(s.rlg[i]);
                v[3 + i] += i64::from(s.vf[i]);
            }
        }
        v
    };
    let (a, b) = (sums(&bad), sums(&clean));
    for i in 0..6 {
        assert_eq!((a[i] - b[i]).rem_euclid(65_536), 0, "counters return");
    }
}

#[test]
fn missing_rows_come_in_runs_of_one_to_sixty() {
    let base = short(Scenario::Maneuver, 10, 60.0);
    let full = run(&base);
    let mut cfg = base.clone();
    cfg.faults.drop_fraction = 0.01;
    cfg.faults.drop_burst_max = 60;
    let part = run(&cfg);
    let frac = 1.0 - part.len() as f64 / full.len() as f64;
    assert!((0.006..0.014).contains(&frac), "{frac}");
    let mut seen = [false; 61];
    for (s, t) in &part {
        assert!(s.missing <= 60);
        seen[s.missing as usize] = true;
        assert_eq!(
            (s.rlg, s.vf),
            (full[s.seq as usize].0.rlg, full[s.seq as usize].0.vf)
        );
        assert_eq!(*t, full[s.seq as usize].1);
    }
    assert!(seen[1..=10].iter().any(|x| *x) && seen[50..=60].iter().any(|x| *x));
}

#[test]
fn counter_faults_are_validated_by_key() {
    use gyro_sim::FlipCounter::Rlg;
    let key = |cfg: &SimConfig| match cfg.validate() {
        Err(SimError::InvalidParameter { key, .. }) => key,
        other => panic!("{other:?}"),
    };
    let mut cfg = Scenario::Static.config(0);
    cfg.counter_faults.bit_flips = vec![flip(1.0, 0, Rlg, 3, true), flip(1.0, 0, Rlg, 16, true)];
    assert_eq!(key(&cfg), "counter_faults.bit_flips[1].bit");
    cfg.counter_faults.bit_flips[1].latched = false;
    cfg.validate().unwrap();
    cfg.counter_faults.bit_flips[1].axis = 3;
    assert_eq!(key(&cfg), "counter_faults.bit_flips[1].axis");
    let mut cfg = Scenario::Static.config(0);
    cfg.counter_faults.bit_flips = vec![flip(-1.0, 0, Rlg, 3, true)];
    assert_eq!(key(&cfg), "counter_faults.bit_flips[0].at_s");
    let mut cfg = Scenario::Static.config(0);
    cfg.counter_faults.frame_loss_fraction = 0.01;
    cfg.faults.drop_fraction = 0.01;
    assert_eq!(key(&cfg), "counter_faults.frame_loss_fraction");
    cfg.faults.drop_fraction = 0.0;
    cfg.counter_faults.frame_loss_run_max = 1;
    assert_eq!(key(&cfg), "counter_faults.frame_loss_run_max");
    let mut cfg = Scenario::Static.config(0);
    cfg.counter_faults.frame_loss_fraction = f64::NAN;
    assert_eq!(key(&cfg), "counter_faults.frame_loss_fraction");
    let mut cfg = Scenario::Static.config(0);
    cfg.counter_faults.random_bit_flips_per_s = -1.0;
    assert_eq!(key(&cfg), "counter_faults.random_bit_flips_per_s");
    let text = "[counter_faults]\nframe_loss_fraction = 0.01\n\
                [[counter_faults.bit_flips]]\nat_s = 1.5\naxis = 2\ncounter = \"rlg\"\nbit = 4\n";
    let cfg: SimConfig = toml::from_str(text).expect("parses");
    assert_eq!(cfg.counter_faults.frame_loss_run_max, 50);
    assert_eq!(cfg.counter_faults.bit_flips[0].counter, Rlg);
    assert!(cfg.counter_faults.bit_flips[0].latched);
}

// ---- real-gyro behaviour: drive, V/F chain, latches, coupling ----

#[test]
fn pulsed_drive_steps_the_amplitude_at_every_zero_crossing() {
    use gyro_sim::AmplitudeLaw;
    let mut base = quiet(12, 5.0);
    for a in &mut base.axes {
        a.amp_jitter = 0.2;
    }
    for law in [AmplitudeLaw::StepPerCycle, AmplitudeLaw::StepPerHalfCycle] {
        let mut cfg = base.clone();
        for a in &mut cfg.axes {
            a.amp_law = law;
        }
        let r = run(&cfg);
        for i in 0..3 {
            let a = cfg.axes[i].mean_amplitude_rad();
            let (mut same, mut changed, mut crossings) = (0, 0, 0);
            for w in r.windows(2) {
                let (p, t) = (&w[0].1, &w[1].1);
                let (x0, x1) = (p.dither_angle_rad[i], t.dither_angle_rad[i]);
                let r = t.dither_amplitude_rad[i] / a;
                assert!((0.8 - 1e-12..=1.2 + 1e-12).contains(&r), "{r}");
                let step = t.dither_amplitude_rad[i] != p.dither_amplitude_rad[i];
                let crossing = match law {
                    AmplitudeLaw::StepPerHalfCycle => (x0 < 0.0) != (x1 < 0.0),
                    _ => x0 < 0.0 && x1 >= 0.0,
                };
                if crossing {
                    crossings += 1;
                    changed += usize::from(step);
                } else {
                    assert!(
                        !step,
                        "{law:?} axis {i}: step without a crossing at {}",
                        t.t_s
                    );
                    same += 1;
                }
            }
            let f = r[0].1.dither_hz[i];
            let per_s = match law {
                AmplitudeLaw::StepPerHalfCycle => 2.0 * f,
                _ => f,
            };
            assert!(
                (crossings as f64 / 5.0 / per_s - 1.0).abs() < 0.01,
                "{crossings}"
            );
            assert!(changed as f64 > 0.99 * crossings as f64 && same > 0);
        }
    }
    // the older spelling is the same law, bit for bit
    let mut a = base.clone();
    let mut b = base.clone();
    a.axes[0].amp_step = true;
    b.axes[0].amp_law = AmplitudeLaw::StepPerCycle;
    assert_eq!(run(&a), run(&b));
    let text = "[[axes]]\namp_law = \"step-per-half-cycle\"\n[[axes]]\n[[axes]]\n";
    let cfg: SimConfig = toml::from_str(text).expect("parses");
    assert_eq!(cfg.axes[0].amp_law, AmplitudeLaw::StepPerHalfCycle);
}

/// Phase of the tone at `w` in each block of `n` samples, rad (unwrapped).
fn block_phases(x: &[f64], w: f64, n: usize) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    for (b, chunk) in x.chunks_exact(n).enumerate() {
        let (re, im) = tone(chunk, w);
        // the block's own time origin: refer the phase to sample 0
        let mut p = im.atan2(re) + w * (b * n) as f64;
        if let Some(prev) = out.last() {
            p -= std::f64::consts::TAU * ((p - prev) / std::f64::consts::TAU).round();
        }
        out.push(p);
    }
    out
}

#[test]
fn cycle_phase_noise_is_a_random_walk_of_the_set_intensity() {
    let base = quiet(13, 120.0);
    let clean = run(&base);
    let mut cfg = base.clone();
    for a in &mut cfg.axes {
        a.phase_noise_deg_per_sqrt_s = 3.0;
    }
    let noisy = run(&cfg);
    let mut incs = Vec::new();
    for i in 0..3 {
        let w = std::f64::consts::TAU * clean[0].1.dither_hz[i] / 2000.0;
        let series = |r: &[(RawSample, Truth)]| -> Vec<f64> {
            r.iter().map(|(_, t)| t.dither_angle_rad[i]).collect()
        };
        let pn = block_phases(&series(&noisy), w, 50);
        let pc = block_phases(&series(&clean), w, 50);
        let psi: Vec<f64> = pn.iter().zip(&pc).map(|(a, b)| a - b).collect();
        // increments over 1 s (40 blocks of 25 ms)
        incs.extend(
            psi.windows(41)
                .step_by(40)
                .map(|w| (w[40] - w[0]).to_degrees()),
        );
        // the angle stays continuous and the frequency truth noise-free
        assert_eq!(noisy[100].1.dither_hz[i], clean[100].1.dither_hz[i]);
    }
    let n = incs.len() as f64;
    let mean = incs.iter().sum::<f64>() / n;
    let sd = (incs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    assert!(
        (sd / 3.0 - 1.0).abs() < 0.15,
        "{sd} deg per sqrt(s) over {n} increments"
    );
}

/// Cumulative V/F counts of axis `i` minus those of `base`'s run.
fn vf_excess(r: &[(RawSample, Truth)], base: &[(RawSample, Truth)], i: usize) -> Vec<f64> {
    let mut acc = 0i64;
    r.iter()
        .zip(base)
        .map(|((s, _), (b, _))| {
            acc += i64::from(s.vf[i]) - i64::from(b.vf[i]);
            acc as f64
        })
        .collect()
}

#[test]
fn white_vf_noise_is_a_random_walk_in_the_vf_angle() {
    let base = quiet(14, 60.0);
    let clean = run(&base);
    let mut cfg = base.clone();
    let d = 0.01; // deg/s/sqrt(Hz)
    for a in &mut cfg.axes {
        a.vf_white_noise_dps_per_sqrt_hz = d;
    }
    let noisy = run(&cfg);
    let mut ratios = Vec::new();
    for i in 0..3 {
        let w_vf_deg = cfg.axes[i].vf_pulse_arcsec / 3600.0;
        let x = vf_excess(&noisy, &clean, i);
        // over 1 s the angle moves by d * sqrt(1 s) rms
        for w in x.chunks_exact(2000) {
            ratios.push((w[1999] - w[0]) * w_vf_deg / d);
        }
        // the truth knows nothing of it
        assert_eq!(noisy[500].1.vf_bias_counts, clean[500].1.vf_bias_counts);
        assert_eq!(noisy[500].1.k, clean[500].1.k);
    }
    let n = ratios.len() as f64;
    let rms = (ratios.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
    assert!((rms - 1.0).abs() < 0.15, "{rms} over {n}");
}

/// Overlapping Allan deviation of the rate whose angle samples (every
/// `dt`) are `x`, at `tau = m dt`.
fn allan(x: &[f64], m: usize, dt: f64) -> f64 {
    let tau = m as f64 * dt;
    let stride = (m / 4).max(1);
    let (mut s, mut n) = (0.0, 0.0);
    let mut k = 0;
    while k + 2 * m < x.len() {
        let d = x[k + 2 * m] - 2.0 * x[k + m] + x[k];
        s += d * d;
        n += 1.0;
        k += stride;
    }
    (s / (2.0 * tau * tau * n)).sqrt()
}

#[test]
fn flicker_vf_noise_has_its_allan_floor_and_the_slow_part_is_bias() {
    let base = quiet(15, 600.0);
    let clean = run(&base);
    let mut cfg = base.clone();
    let b = 0.05; // deg/s
    for a in &mut cfg.axes {
        a.vf_flicker_dps = b;
    }
    let noisy = run(&cfg);
    for i in 0..3 {
        let w_vf_deg = cfg.axes[i].vf_pulse_arcsec / 3600.0;
        let x: Vec<f64> = vf_excess(&noisy, &clean, i)
            .iter()
            .map(|c| c * w_vf_deg)
            .collect();
        for m in [200, 2000, 20_000] {
            let a = allan(&x, m, 5e-4);
            assert!(
                (a / b - 1.0).abs() < 0.35,
                "axis {i} tau {}: {a}",
                m as f64 / 2000.0
            );
        }
        // what is left after the truth's bias is the fast (unknowable) part
        let mut acc = 0.0;
        let y: Vec<f64> = x
            .iter()
            .zip(noisy.iter().zip(&clean))
            .map(|(x, ((_, tn), (_, tc)))| {
                acc += (tn.vf_bias_counts[i] - tc.vf_bias_counts[i]) * w_vf_deg;
                x - acc
            })
            .collect();
        let slow_gone = allan(&y, 20_000, 5e-4);
        assert!(slow_gone < 0.35 * b, "axis {i}: {slow_gone}");
    }
}

#[test]
fn vf_cubic_adds_a_third_harmonic_and_scales_the_fundamental() {
    let base = quiet(16, 10.0);
    let clean = run(&base);
    let mut cfg = base.clone();
    let c3 = 0.05;
    cfg.axes[0].vf_cubic = c3;
    let nl = run(&cfg);
    let a = &cfg.axes[0];
    // u - u_lin = g c3 x^3 / A^2 = g c3 A (3/4 sin(phi) - 1/4 sin(3 phi)), counts:
    let scale = a.vf_gain * c3 * a.mean_amplitude_rad() / (a.vf_pulse_arcsec * ARCSEC);
    let x = vf_excess(&nl, &clean, 0);
    let w = std::f64::consts::TAU * clean[0].1.dither_hz[0] / 2000.0;
    let h1 = tone_amplitude(&x, w) / scale;
    let h3 = tone_amplitude(&x, 3.0 * w) / scale;
    assert!((h1 / 0.75 - 1.0).abs() < 0.02, "{h1}");
    assert!((h3 / 0.25 - 1.0).abs() < 0.02, "{h3}");
    // the truth's K is the gain at the fundamental
    let ratio = nl[777].1.k[0] / clean[777].1.k[0];
    assert!((ratio * (1.0 + 0.75 * c3) - 1.0).abs() < 1e-12, "{ratio}");
    other_axes_unchanged(&nl, &clean, 0);
}

#[test]
fn latch_jitter_is_common_gaussian_and_the_truth_follows_it() {
    let mut cfg = short(Scenario::Maneuver, 17, 10.0);
    for a in &mut cfg.axes {
        a.dither_phase0_rad = Some(0.0);
    }
    let clean = run(&cfg);
    cfg.latch_jitter_s = 1e-6;
    let r = run(&cfg);
    let j: Vec<f64> = r.iter().map(|(_, t)| t.latch_jitter_s).collect();
    let n = j.len() as f64;
    let mean = j.iter().sum::<f64>() / n;
    let sd = (j.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    assert!(mean.abs() < 3e-6 / n.sqrt(), "{mean}");
    assert!((sd / 1e-6 - 1.0).abs() < 0.02, "{sd}");
    assert!(j.iter().all(|x| x.abs() <= 4e-6));
    // the counters are latched at t_k + j_k: the RLG is the exact
    // quantization of the truth (taken at the same instant); t_s is nominal
    let mut sum = [0i64; 3];
    let mut differs = 0;
    for (k, ((s, t), (cs, _))) in r.iter().zip(&clean).enumerate() {
        assert_eq!(s.t_s, (k + 1) as f64 / 2000.0);
        assert_eq!(t.t_s, s.t_s);
        for i in 0..3 {
            sum[i] += i64::from(s.rlg[i]);
            let w = cfg.axes[i].rlg_pulse_arcsec * ARCSEC;
            let c = ((t.case_angle_rad[i] + t.dither_angle_rad[i]) / w + cfg.axes[i].c0_rlg).floor()
                as i64;
            assert_eq!(sum[i], c, "axis {i} seq {}", s.seq);
        }
        differs += usize::from(s.rlg != cs.rlg || s.vf != cs.vf);
    }
    assert!(differs > r.len() / 20, "{differs}");
}

#[test]
fn latch_skew_is_a_phase_lag_and_the_truth_includes_it() {
    let base = quiet(18, 10.0);
    let mut cfg = base.clone();
    let skew = [-20e-6, 5e-6, 0.0];
    for i in 0..3 {
        cfg.axes[i].vf_latch_skew_s = skew[i];
    }
    let r0 = run(&base);
    let r1 = run(&cfg);
    for i in 0..3 {
        let f = r1[0].1.dither_hz[i];
        let w = std::f64::consts::TAU * f / 2000.0;
        // V/F phase against the RLG, from the increments
        let rel = |r: &[(RawSample, Truth)]| {
            let rlg: Vec<f64> = r.iter().map(|(s, _)| f64::from(s.rlg[i])).collect();
            let vf: Vec<f64> = r.iter().map(|(s, _)| f64::from(s.vf[i])).collect();
            let (a, b) = (tone(&rlg, w), tone(&vf, w));
            // arg(vf / rlg): minus the lag
            (b.1 * a.0 - b.0 * a.1).atan2(b.0 * a.0 + b.1 * a.1)
        };
        let extra_lag = -(rel(&r1) - rel(&r0));
        let expect = -std::f64::consts::TAU * f * skew[i];
        assert!(
            (extra_lag - expect).abs() < 0.002_f64.to_radians().max(0.02 * expect.abs()),
            "axis {i}: {} vs {} deg",
            extra_lag.to_degrees(),
            expect.to_degrees()
        );
        let truth = r1[5000].1.phase_lag_rad[i] - r0[5000].1.phase_lag_rad[i];
        assert!((truth - expect).abs() < 1e-9, "axis {i}");
    }
}

#[test]
fn cross_coupling_puts_the_other_axis_tone_at_minus_forty_db() {
    let base = quiet(19, 10.0);
    let mut cfg = base.clone();
    cfg.axes[0].dither_coupling = [0.0, 0.01, 0.0];
    let r = run(&cfg);
    let w1 = std::f64::consts::TAU * r[0].1.dither_hz[1] / 2000.0;
    let series = |f: &dyn Fn(&RawSample) -> i32| -> Vec<f64> {
        r.iter().map(|(s, _)| f64::from(f(s))).collect()
    };
    let ax = &cfg.axes;
    let rlg0 = tone_amplitude(&series(&|s| s.rlg[0]), w1) * ax[0].rlg_pulse_arcsec;
    let rlg1 = tone_amplitude(&series(&|s| s.rlg[1]), w1) * ax[1].rlg_pulse_arcsec;
    let db = 20.0 * (rlg0 / rlg1).log10();
    assert!((db + 40.0).abs() < 0.3, "RLG {db} dB");
    let vf0 = tone_amplitude(&series(&|s| s.vf[0]), w1) * ax[0].vf_pulse_arcsec / ax[0].vf_gain;
    let db = 20.0 * (vf0 / rlg1).log10();
    assert!((db + 40.0).abs() < 0.3, "V/F {db} dB");
    // both channels carry it alike: the truth's K strips it
    let stripped: Vec<f64> = r
        .iter()
        .map(|(s, t)| f64::from(s.rlg[0]) - t.k[0] * (f64::from(s.vf[0]) - t.vf_bias_counts[0]))
        .collect();
    let left = tone_amplitude(&stripped, w1) * ax[0].rlg_pulse_arcsec;
    assert!(left < 0.05 * rlg0, "{left} of {rlg0}");
    other_axes_unchanged(&r, &run(&base), 0);
}

/// A named change of a configuration.
type Knob = (&'static str, Box<dyn Fn(&mut SimConfig)>);

#[test]
fn gyro_knobs_are_validated_by_key() {
    use gyro_sim::AmplitudeLaw;
    let key = |cfg: &SimConfig| match cfg.validate() {
        Err(SimError::InvalidParameter { key, .. }) => key,
        other => panic!("{other:?}"),
    };
    let cases: Vec<Knob> = vec![
        (
            "axes[0].amp_step",
            Box::new(|c| {
                c.axes[0].amp_step = true;
                c.axes[0].amp_law = AmplitudeLaw::StepPerHalfCycle;
            }),
        ),
        (
            "axes[1].phase_noise_deg_per_sqrt_s",
            Box::new(|c| c.axes[1].phase_noise_deg_per_sqrt_s = -1.0),
        ),
        (
            "axes[2].vf_white_noise_dps_per_sqrt_hz",
            Box::new(|c| c.axes[2].vf_white_noise_dps_per_sqrt_hz = f64::INFINITY),
        ),
        (
            "axes[0].vf_flicker_dps",
            Box::new(|c| c.axes[0].vf_flicker_dps = f64::NAN),
        ),
        ("axes[1].vf_cubic", Box::new(|c| c.axes[1].vf_cubic = 0.2)),
        (
            "axes[2].vf_latch_skew_s",
            Box::new(|c| c.axes[2].vf_latch_skew_s = 2e-3),
        ),
        (
            "axes[0].dither_coupling[0]",
            Box::new(|c| c.axes[0].dither_coupling[0] = 0.01),
        ),
        (
            "axes[1].dither_coupling[2]",
            Box::new(|c| c.axes[1].dither_coupling[2] = 0.5),
        ),
        ("latch_jitter_s", Box::new(|c| c.latch_jitter_s = 1e-4)),
        ("latch_jitter_s", Box::new(|c| c.latch_jitter_s = -1e-6)),
    ];
    for (want, set) in cases {
        let mut cfg = Scenario::Static.config(0);
        set(&mut cfg);
        assert_eq!(key(&cfg), want);
        assert!(Simulator::new(&cfg).is_err(), "no panic, an error");
    }
}

/// The truth's stripping: `rlg - K H(vf - b)` with `H(z) = u + v z^-1`
/// the two-tap phase advance by the true lag at the true frequency
/// (`H(e^{jw}) = e^{j lag}`). Max |integrated error - its value at
/// `warmup_s`| after `warmup_s`, RLG pulses.
fn truth_strip_error(cfg: &SimConfig, warmup_s: f64) -> [f64; 3] {
    strip_error_with(cfg, warmup_s, true)
}

/// [`truth_strip_error`], with the latch skew left out of the truth's
/// phase if `skew_in_truth` is false.
fn strip_error_with(cfg: &SimConfig, warmup_s: f64, skew_in_truth: bool) -> [f64; 3] {
    let w_rlg: [f64; 3] = std::array::from_fn(|i| cfg.axes[i].rlg_pulse_arcsec * ARCSEC);
    let mut prev_d = [0.0f64; 3];
    let mut acc = [0.0f64; 3];
    let mut at_warmup: Option<[f64; 3]> = None;
    let mut worst = [0.0f64; 3];
    for (s, t) in Simulator::new(cfg).expect("valid config") {
        let mut err = [0.0; 3];
        for i in 0..3 {
            let w = std::f64::consts::TAU * t.dither_hz[i] / cfg.rate_hz;
            let phi = if skew_in_truth {
                t.phase_lag_rad[i]
            } else {
                t.phase_lag_rad[i]
                    + std::f64::consts::TAU * t.dither_hz[i] * cfg.axes[i].vf_latch_skew_s
            };
            let (u, v) = ((w + phi).sin() / w.sin(), -phi.sin() / w.sin());
            let d = f64::from(s.vf[i]) - t.vf_bias_counts[i];
            acc[i] += f64::from(s.rlg[i]) - t.k[i] * (u * d + v * prev_d[i]);
            prev_d[i] = d;
            err[i] = acc[i] - t.case_angle_rad[i] / w_rlg[i];
        }
        if t.t_s >= warmup_s {
            let e0 = *at_warmup.get_or_insert(err);
            for i in 0..3 {
                worst[i] = worst[i].max((err[i] - e0[i]).abs());
            }
        }
    }
    worst
}

#[test]
fn the_truth_strips_every_gyro_knob_to_quantization() {
    use gyro_sim::AmplitudeLaw;
    let base = short(Scenario::Maneuver, 20, 30.0);
    let floor = truth_strip_error(&base, 5.0);
    let knobs: Vec<Knob> = vec![
        (
            "pulsed drive",
            Box::new(|c| {
                c.axes
                    .iter_mut()
                    .for_each(|a| a.amp_law = AmplitudeLaw::StepPerHalfCycle)
            }),
        ),
        (
            "phase noise",
            Box::new(|c| {
                c.axes
                    .iter_mut()
                    .for_each(|a| a.phase_noise_deg_per_sqrt_s = 3.0)
            }),
        ),
        (
            "white V/F",
            Box::new(|c| {
                c.axes
                    .iter_mut()
                    .for_each(|a| a.vf_white_noise_dps_per_sqrt_hz = 5e-6)
            }),
        ),
        (
            "flicker V/F",
            Box::new(|c| c.axes.iter_mut().for_each(|a| a.vf_flicker_dps = 1e-5)),
        ),
        (
            "cubic",
            Box::new(|c| c.axes.iter_mut().for_each(|a| a.vf_cubic = 0.01)),
        ),
        ("jitter", Box::new(|c| c.latch_jitter_s = 1e-6)),
        (
            "skew",
            Box::new(|c| c.axes.iter_mut().for_each(|a| a.vf_latch_skew_s = -5e-6)),
        ),
        (
            "coupling",
            Box::new(|c| {
                c.axes[0].dither_coupling = [0.0, 0.01, 0.01];
                c.axes[1].dither_coupling = [0.01, 0.0, 0.01];
                c.axes[2].dither_coupling = [0.01, 0.01, 0.0];
            }),
        ),
        (
            "ring-down",
            Box::new(|c| c.axes[0].ring_down_s = Some(20.0)),
        ),
        (
            "sag",
            Box::new(|c| {
                c.axes[1].sag_start_s = Some(5.0);
                c.axes[1].sag_duration_s = 20.0;
            }),
        ),
        (
            "cold start",
            Box::new(|c| c.axes[2].dither_start_s = Some(0.0)),
        ),
    ];
    eprintln!("{:>14}: {:.2?}", "none", floor);
    for (name, set) in knobs {
        let mut cfg = base.clone();
        set(&mut cfg);
        let e = truth_strip_error(&cfg, 5.0);
        eprintln!("{name:>14}: {e:.2?}");
        for i in 0..3 {
            assert!(
                e[i] < floor[i].max(1.5) + 1.0,
                "{name} axis {i}: {} vs {}",
                e[i],
                floor[i]
            );
        }
    }
    // a skew strips like the same lag of the V/F (both are a pure delay;
    // the two-tap phase correction at the carrier leaves more of a larger
    // delay's amplitude-modulation sidebands, the same for both), and
    // worse when the truth's phase leaves it out
    let mut skewed = base.clone();
    let mut lagged = base.clone();
    for i in 0..3 {
        skewed.axes[i].vf_latch_skew_s = -20e-6;
        lagged.axes[i].vf_phase_lag_deg += 360.0 * base.axes[i].initial_dither_hz() * 20e-6;
    }
    let (es, el) = (
        truth_strip_error(&skewed, 5.0),
        truth_strip_error(&lagged, 5.0),
    );
    let blind = strip_error_with(&skewed, 5.0, false);
    eprintln!("skew 20 us: {es:.2?}, same lag: {el:.2?}, skew left out: {blind:.2?}");
    for i in 0..3 {
        assert!((es[i] - el[i]).abs() < 0.5, "axis {i}");
        assert!(blind[i] > es[i] + 2.0, "axis {i}");
    }
}

// ---- the realistic presets ----

#[test]
fn realistic_presets_have_every_gyro_behaviour_and_no_fault() {
    use gyro_sim::{AmplitudeLaw, CounterFaults};
    for s in [Scenario::Realistic, Scenario::RealisticManeuver] {
        let cfg = s.config(1);
        assert_eq!(cfg.duration_s, 120.0);
        assert_eq!(cfg.rate_hz, 2000.0);
        assert_eq!(cfg.latch_jitter_s, 1e-6);
        assert_eq!(cfg.faults, StreamFaults::default());
        assert_eq!(cfg.counter_faults, CounterFaults::default());
        assert_eq!(cfg.motion.turns.is_some(), s == Scenario::RealisticManeuver);
        let paper = Scenario::paper_axes();
        let mut skews = Vec::new();
        for (i, a) in cfg.axes.iter().enumerate() {
            assert_eq!(a.amp_law, AmplitudeLaw::StepPerHalfCycle);
            assert_eq!(a.amp_jitter, 0.2);
            assert!((1.0..=5.0).contains(&a.phase_noise_deg_per_sqrt_s));
            assert!(a.vf_white_noise_dps_per_sqrt_hz > 0.0 && a.vf_flicker_dps > 0.0);
            assert!((0.003..=0.01).contains(&a.vf_cubic));
            assert!((5e-6..=20e-6).contains(&a.vf_latch_skew_s.abs()));
            skews.push(a.vf_latch_skew_s);
            let strongest = a.dither_coupling.iter().fold(0.0f64, |m, c| m.max(c.abs()));
            assert!((20.0 * strongest.log10() + 40.0).abs() < 0.5);
            assert!(!a.has_envelope() && a.dither_stop_s.is_none() && a.vf_stop_s.is_none());
            // the paper gyro underneath
            assert_eq!(a.nominal_dither_hz, paper[i].nominal_dither_hz);
            assert_eq!(a.vf_gain, paper[i].vf_gain);
            assert_eq!(a.vf_phase_lag_deg, paper[i].vf_phase_lag_deg);
        }
        assert!(skews[0] != skews[1] && skews[1] != skews[2] && skews[0] != skews[2]);
    }
    // a shortened realistic run is a prefix of the full one
    let long = run(&short(Scenario::RealisticManeuver, 21, 3.0));
    let short_run = run(&short(Scenario::RealisticManeuver, 21, 1.5));
    assert_eq!(&long[..3000], &short_run[..]);
}

#[test]
fn the_truth_strips_the_realistic_presets_to_quantization() {
    for s in [Scenario::Realistic, Scenario::RealisticManeuver] {
        let cfg = s.config(1);
        let start = std::time::Instant::now();
        let n = Simulator::new(&cfg).unwrap().count();
        let took = start.elapsed().as_secs_f64();
        let e = truth_strip_error(&cfg, 5.0);
        eprintln!(
            "{s}: {n} samples simulated in {took:.3} s; truth strip max error {e:.2?} pulses"
        );
        for i in 0..3 {
            assert!(e[i] < 3.0, "{s} axis {i}: {}", e[i]);
        }
    }
}
