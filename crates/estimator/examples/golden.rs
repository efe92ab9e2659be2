//! Golden hashes of the estimator's outputs: one 64-bit FNV-1a hash per case
//! of the exact f64 bits of every output field (and of the reconstruction),
//! over the simulator presets and the stream faults the crate's tests use.
//! A refactor that keeps every hash keeps the behaviour bit for bit.
//!
//! `cargo run --release -p rlg-estimator --example golden`
#![allow(clippy::needless_range_loop)]

use gyro_sim::{BitFlip, FlipCounter, Scenario, SimConfig, Simulator};
use rlg_estimator::{
    AxisEstimator, AxisInput, AxisOutput, EstimatorConfig, EstimatorSettings, FrozenStrip, State,
    WarmStart, WindowKind,
};

/// FNV-1a over 64-bit words.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn u(&mut self, x: u64) {
        for b in x.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn f(&mut self, x: f64) {
        self.u(x.to_bits());
    }
    fn out(&mut self, o: &AxisOutput) {
        self.f(o.dtheta_rad);
        self.f(o.dtheta_counts);
        self.u(u64::from(o.valid));
        self.u(u64::from(o.restarted));
        self.u(state_code(o.state));
        self.u(u64::from(o.reason.code()));
        self.f(o.k_gain);
        self.f(o.bias_counts);
        self.f(o.freq_hz);
        self.f(o.phase_rad);
        self.f(o.residual_counts);
        self.f(o.amp_vf_counts);
        self.f(o.amp_rlg_counts);
    }
    fn est(&mut self, e: &AxisEstimator, o: &AxisOutput) {
        self.out(o);
        self.f(e.reconstruction_counts());
        self.u(state_code(e.state()));
    }
}

fn state_code(s: State) -> u64 {
    match s {
        State::Warming => 0,
        State::Converged => 1,
        State::Degraded => 2,
    }
}

fn settings(cfg: &SimConfig, axis: usize) -> EstimatorSettings {
    let a = &cfg.axes[axis];
    EstimatorSettings::with_defaults(
        cfg.rate_hz,
        a.nominal_dither_hz,
        a.rlg_pulse_arcsec,
        a.vf_pulse_arcsec,
    )
}

fn cfgs_with(cfg: &SimConfig, f: impl Fn(&mut EstimatorSettings)) -> [EstimatorConfig; 3] {
    std::array::from_fn(|a| {
        let mut s = settings(cfg, a);
        f(&mut s);
        EstimatorConfig::new(s).expect("valid settings")
    })
}

fn cfgs(cfg: &SimConfig) -> [EstimatorConfig; 3] {
    cfgs_with(cfg, |_| {})
}

/// The raw samples of `cfg`, with the periods of every sample for which
/// `latch(seq)` holds latched onto the next one (a span).
fn samples(cfg: &SimConfig, latch: impl Fn(u64) -> bool) -> Vec<rlg_types::RawSample> {
    let mut out = Vec::new();
    let mut pending: Option<rlg_types::RawSample> = None;
    for (s, _) in Simulator::new(cfg).expect("valid sim config") {
        let s = match pending.take() {
            Some(mut p) if s.missing == 0 => {
                p.latch(&s);
                p
            }
            _ => s,
        };
        if latch(s.seq) {
            pending = Some(s);
        } else {
            out.push(s);
        }
    }
    out
}

/// Runs the three axes' estimators over `ss`; `restart_at` (sample index,
/// warm) restarts every axis there.
fn run_est(
    c: [EstimatorConfig; 3],
    ss: &[rlg_types::RawSample],
    restarts: &[(usize, bool)],
) -> u64 {
    let mut e = c.map(AxisEstimator::new);
    let mut h = Fnv::new();
    let mut last: [Option<AxisOutput>; 3] = [None; 3];
    for (i, s) in ss.iter().enumerate() {
        for &(at, warm) in restarts {
            if at == i {
                for a in 0..3 {
                    let w = last[a].filter(|_| warm).map(|o| WarmStart {
                        k_gain: o.k_gain,
                        bias_counts: o.bias_counts,
                        freq_hz: o.freq_hz,
                        phase_rad: o.phase_rad,
                    });
                    e[a].restart(w);
                }
            }
        }
        for a in 0..3 {
            let o = e[a].update(AxisInput::from_sample(s, rlg_types::Axis::ALL[a]));
            h.est(&e[a], &o);
            last[a] = Some(o);
        }
    }
    h.0
}

fn case(name: &str, hash: u64) {
    println!("{name:<40} {hash:016x}");
}

fn preset(scen: Scenario, seed: u64, dur: f64) -> SimConfig {
    let mut cfg = scen.config(seed);
    cfg.duration_s = cfg.duration_s.min(dur);
    cfg
}

fn main() {
    // every preset, shortened
    for scen in Scenario::ALL {
        let cfg = preset(scen, 7, 30.0);
        case(
            &format!("preset {}", scen.name()),
            run_est(cfgs(&cfg), &samples(&cfg, |_| false), &[]),
        );
    }
    for seed in [1, 2, 3] {
        let cfg = preset(Scenario::Random, seed, 20.0);
        case(
            &format!("random seed {seed}"),
            run_est(cfgs(&cfg), &samples(&cfg, |_| false), &[]),
        );
    }
    for scen in [Scenario::Realistic, Scenario::RealisticManeuver] {
        let cfg = preset(scen, 3, 60.0);
        case(
            &format!("{} 60 s", scen.name()),
            run_est(cfgs(&cfg), &samples(&cfg, |_| false), &[]),
        );
    }

    // settings variants
    let cfg = preset(Scenario::Maneuver, 5, 25.0);
    let ss = samples(&cfg, |_| false);
    type Variant = (&'static str, fn(&mut EstimatorSettings));
    let variants: [Variant; 5] = [
        ("exponential window", |s| s.window = WindowKind::Exponential),
        ("no ramp", |s| s.ramp = false),
        ("fixed frequency", |s| s.track_frequency = false),
        ("no phase compensation", |s| s.phase_compensation = false),
        ("nominal 2 Hz off", |s| s.dither_hz += 2.0),
    ];
    for (name, f) in variants {
        case(
            &format!("maneuver {name}"),
            run_est(cfgs_with(&cfg, f), &ss, &[]),
        );
    }
    {
        let mut cfg = preset(Scenario::Maneuver, 8, 25.0);
        cfg.drift_horizon_s = Some(25.0);
        for (a, sign) in cfg.axes.iter_mut().zip([1.0, -1.0, 1.0]) {
            a.freq_offset_hz = 2.0 * sign;
            a.freq_drift_hz = 0.0495 * 25.0 * sign;
            a.freq_rw_hz_per_sqrt_s = 0.0;
        }
        case(
            "maneuver frequency drift",
            run_est(cfgs(&cfg), &samples(&cfg, |_| false), &[]),
        );
    }

    // lost CAN frames (latched spans of 2-50), merged samples
    for scen in [Scenario::Static, Scenario::Maneuver] {
        let mut cfg = preset(scen, 9, 30.0);
        cfg.counter_faults = gyro_sim::CounterFaults::lossy_can();
        case(
            &format!("{} lossy can", scen.name()),
            run_est(cfgs(&cfg), &samples(&cfg, |_| false), &[]),
        );
        let cfg = preset(scen, 9, 25.0);
        case(
            &format!("{} merged every 97", scen.name()),
            run_est(cfgs(&cfg), &samples(&cfg, |q| q > 3000 && q % 97 == 0), &[]),
        );
    }
    // long latched spans (a driver restart)
    for (k0, m) in [(24_000u64, 20u64), (24_000, 500), (24_000, 5_000)] {
        let mut cfg = preset(Scenario::Demo, 4, 25.0);
        cfg.rate_hz = 2000.0;
        case(
            &format!("demo span {m}"),
            run_est(cfgs(&cfg), &samples(&cfg, |q| q > k0 && q < k0 + m), &[]),
        );
    }

    // CSV gaps
    for scen in [Scenario::Static, Scenario::Maneuver] {
        let mut cfg = preset(scen, 9, 30.0);
        cfg.faults.drop_fraction = 0.01;
        cfg.faults.drop_burst_max = 60;
        case(
            &format!("{} csv gaps", scen.name()),
            run_est(cfgs(&cfg), &samples(&cfg, |_| false), &[]),
        );
    }
    {
        // gaps during the warm-up too, and a gap longer than a window
        let mut cfg = preset(Scenario::Paper, 11, 25.0);
        cfg.faults.drop_fraction = 0.002;
        cfg.faults.drop_burst_max = 3;
        let mut ss = samples(&cfg, |q| q > 2000 && q % 97 == 0);
        let mut carry = 0u32;
        ss.retain_mut(|s| {
            if s.seq >= 30_000 && s.seq < 31_500 {
                carry += s.missing + s.span;
                false
            } else {
                s.missing += std::mem::take(&mut carry);
                true
            }
        });
        case("paper gaps and spans", run_est(cfgs(&cfg), &ss, &[]));
        case(
            "paper gaps, cold and warm restarts",
            run_est(cfgs(&cfg), &ss, &[(8_000, false), (20_000, true)]),
        );
        case(
            "paper gaps, restarts, exponential",
            run_est(
                cfgs_with(&cfg, |s| s.window = WindowKind::Exponential),
                &ss,
                &[(8_000, false), (20_000, true)],
            ),
        );
    }

    // corrupted counter values (implausible), latched and not
    for scen in [Scenario::Static, Scenario::Maneuver] {
        for (counter, bit, latched) in [
            (FlipCounter::Rlg, 14u32, false),
            (FlipCounter::Vf, 14, false),
            (FlipCounter::Rlg, 14, true),
            (FlipCounter::Vf, 12, true),
        ] {
            let mut cfg = preset(scen, 2, 16.0);
            cfg.counter_faults.bit_flips = vec![
                BitFlip {
                    at_s: 10.0,
                    axis: 0,
                    counter,
                    bit,
                    latched,
                },
                BitFlip {
                    at_s: 0.5,
                    axis: 1,
                    counter,
                    bit,
                    latched,
                },
            ];
            let max_counts = (2000.0 * 3600.0 / cfg.rate_hz).ceil() as u32;
            let mut ss = Vec::new();
            let mut held: Option<rlg_types::RawSample> = None;
            for (mut s, _) in Simulator::new(&cfg).expect("sim") {
                if let Some(mut h) = held.take() {
                    h.latch(&s);
                    h.flags &= !(rlg_types::SampleFlags::COUNTER_AMBIGUITY
                        | rlg_types::SampleFlags::IMPLAUSIBLE_ANY);
                    h.flag_implausible(max_counts);
                    s = h;
                } else if latched && s.clone().flag_implausible(max_counts) {
                    held = Some(s);
                    continue;
                } else {
                    s.flag_implausible(max_counts);
                }
                ss.push(s);
            }
            case(
                &format!("{} flip {counter:?} {bit} {latched}", scen.name()),
                run_est(cfgs(&cfg), &ss, &[]),
            );
        }
    }

    // dying dithers, a stopped V/F, a V/F gain step, a dither building up
    {
        let mut cfg = preset(Scenario::Static, 3, 14.0);
        for a in cfg.axes.iter_mut() {
            a.ring_down_s = Some(8.0);
            a.ring_down_tau_s = 0.5;
        }
        case(
            "ring-down",
            run_est(cfgs(&cfg), &samples(&cfg, |_| false), &[]),
        );
        let mut cfg = preset(Scenario::Static, 4, 30.0);
        cfg.drift_horizon_s = Some(30.0);
        for a in cfg.axes.iter_mut() {
            a.sag_start_s = Some(8.0);
            a.sag_duration_s = 15.0;
            a.sag_fraction = 0.1;
        }
        case("sag", run_est(cfgs(&cfg), &samples(&cfg, |_| false), &[]));
        let mut cfg = preset(Scenario::Static, 2, 14.0);
        cfg.axes[0].vf_stop_s = Some(8.0);
        cfg.axes[1].dither_stop_s = Some(8.0);
        case(
            "vf stop, dither stop",
            run_est(cfgs(&cfg), &samples(&cfg, |_| false), &[]),
        );
        let mut cfg = preset(Scenario::Static, 5, 25.0);
        for a in cfg.axes.iter_mut() {
            a.dither_start_s = Some(2.0);
            a.dither_build_s = 3.0;
        }
        case(
            "dither building up",
            run_est(cfgs(&cfg), &samples(&cfg, |_| false), &[]),
        );
        let cfg = preset(Scenario::Static, 6, 35.0);
        case(
            "long warm-up (buffer drained)",
            run_est(
                cfgs_with(&cfg, |s| s.converge_s = 25.0),
                &samples(&cfg, |_| false),
                &[],
            ),
        );
        let cfg = preset(Scenario::Static, 2, 20.0);
        let mut ss = samples(&cfg, |_| false);
        let mut scaled = 0.0f64;
        for s in ss.iter_mut().filter(|s| s.t_s >= 8.0) {
            let before = scaled.round();
            scaled += 0.88 * s.vf[0] as f64;
            s.vf[0] = (scaled.round() - before) as i32;
        }
        case("vf gain step", run_est(cfgs(&cfg), &ss, &[]));
    }

    // garbage input (a fixed pseudo-random stream)
    {
        let mut s = EstimatorSettings::with_defaults(2000.0, 412.0, 1.5, 1.2);
        s.converge_s = 0.2;
        let c = EstimatorConfig::new(s).expect("valid");
        let mut e = AxisEstimator::new(c);
        let mut h = Fnv::new();
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut seq = 0u64;
        for _ in 0..20_000 {
            let r = next();
            let ev = (r % 200) as u8;
            let rlg = ((r >> 8) % 800) as i32 - 400;
            let vf = ((r >> 20) % 800) as i32 - 400;
            let span = if ev > 190 {
                1 + ((r >> 32) % 3) as u32
            } else {
                1
            };
            let missing = if ev < 5 { ((r >> 40) % 3) as u32 } else { 0 };
            if ev == 100 {
                e.restart(None);
            }
            seq += u64::from(missing) + u64::from(span);
            let o = e.update(AxisInput {
                seq,
                span,
                missing,
                rlg,
                vf,
                rlg_implausible: ev == 50,
                vf_implausible: ev == 51,
            });
            h.est(&e, &o);
        }
        case("garbage", h.0);
    }

    // the stand-in: a worker dead for 1 s, a stalled one
    for scen in [Scenario::Static, Scenario::Maneuver] {
        for death in [true, false] {
            let mut cfg = preset(scen, 3, 25.0);
            if death {
                cfg.counter_faults = gyro_sim::CounterFaults::lossy_can();
            } else {
                cfg.faults.drop_fraction = 0.002;
                cfg.faults.drop_burst_max = 5;
            }
            let c = cfgs(&cfg);
            let mut est = c.clone().map(AxisEstimator::new);
            let mut frozen = c.clone().map(|c| FrozenStrip::new(&c));
            let mut h = Fnv::new();
            let mut restarted = false;
            let mut worker_valid = [false; 3];
            let (t0, t1) = (12.0, 13.0);
            for (s, _) in Simulator::new(&cfg).expect("sim") {
                for a in 0..3 {
                    let i = AxisInput::from_sample(&s, rlg_types::Axis::ALL[a]);
                    if a == 0 && s.t_s >= t0 && s.t_s < t1 {
                        if !death {
                            let o = est[a].update(i);
                            h.est(&est[a], &o);
                        }
                        h.f(frozen[a].strip(i));
                        continue;
                    }
                    if a == 0 && death && s.t_s >= t1 && !restarted {
                        restarted = true;
                        est[a] = AxisEstimator::new(c[a].clone());
                        est[a].restart(Some(frozen[a].params()));
                    }
                    let o = est[a].update(i);
                    h.est(&est[a], &o);
                    let steady = o.valid && worker_valid[a];
                    worker_valid[a] = o.valid;
                    if frozen[a].active() {
                        if !steady {
                            h.f(frozen[a].strip(i));
                            continue;
                        }
                        frozen[a].release();
                    }
                    frozen[a].observe(i);
                    if o.valid {
                        frozen[a].set_params(WarmStart {
                            k_gain: o.k_gain,
                            bias_counts: o.bias_counts,
                            freq_hz: o.freq_hz,
                            phase_rad: o.phase_rad,
                        });
                    }
                    h.f(frozen[a].bias());
                }
            }
            case(
                &format!(
                    "{} stand-in {}",
                    scen.name(),
                    if death { "death" } else { "stall" }
                ),
                h.0,
            );
        }
    }
}
