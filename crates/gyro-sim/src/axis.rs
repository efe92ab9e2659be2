//! Physics of one axis: dither, V/F chain, counters (equations on
//! [`crate::AxisPhysics`]).

use std::f64::consts::TAU;

use rand::Rng;

use crate::config::{AxisPhysics, MotionProfile, MAX_DITHER_FREQ_RATE_HZ_PER_S};
use crate::motion::AxisMotion;
use crate::rng::{rng, sub_seed, unit_hash, PwlWalk, Stream};

/// Knot spacing of the frequency and offset random walks, s.
const WALK_STEP_S: f64 = 1.0;

const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);

/// Everything the simulator reports about one axis at one latch.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct AxisStep {
    pub d_rlg: i32,
    pub d_vf: i32,
    pub case_angle: f64,
    pub dither_angle: f64,
    pub dither_amplitude: f64,
    pub k: f64,
    pub bias_counts: f64,
    pub dither_hz: f64,
    pub phase_lag_rad: f64,
}

#[derive(Debug, Clone)]
pub(crate) struct AxisModel {
    w_rlg: f64,
    w_vf: f64,
    c0_rlg: f64,
    c0_vf: f64,
    // Dither.
    f0: f64,
    drift_rate: f64,
    cyc0: f64,
    amp_mean: f64,
    amp_jitter: f64,
    amp_step: bool,
    amp_key: u64,
    freq_walk: PwlWalk,
    lag_cycles: f64,
    dither_stop_s: Option<f64>,
    stop_cycle: Option<i64>,
    // V/F chain.
    vf_gain: f64,
    gain_drift: f64,
    gain_tau: f64,
    gain_norm: f64,
    off_final: f64,
    off_delta: f64,
    off_tau: f64,
    offset_walk: PwlWalk,
    vf_stop_s: Option<f64>,
    lock_in: f64,
    motion: AxisMotion,
    // Counter references and state.
    theta_d0: f64,
    u0: f64,
    prev_t: f64,
    prev_case: f64,
    prev_offset: f64,
    prev_c_rlg: i64,
    prev_c_vf: i64,
    rlg_angle: f64,
    locked: bool,
}

/// Quantizes `x / w + c0` to the latched counter value.
fn counter(angle: f64, w: f64, c0: f64) -> i64 {
    let c = (angle / w + c0).floor();
    // Validation keeps the counts far inside i64; saturate rather than panic.
    c.clamp(i64::MIN as f64, i64::MAX as f64) as i64
}

fn increment(now: i64, prev: i64) -> i32 {
    let d = now.saturating_sub(prev);
    d.clamp(i32::MIN as i64, i32::MAX as i64) as i32
}

impl AxisModel {
    /// `duration` is the drift horizon `T` (for the drift normalisation).
    pub(crate) fn new(
        p: &AxisPhysics,
        motion: &MotionProfile,
        axis: usize,
        seed: u64,
        duration: f64,
    ) -> Self {
        let mut init = rng(seed, Stream::Init, 10 + axis);
        let phi0 = match p.dither_phase0_rad {
            Some(v) => v,
            None => init.random_range(0.0..TAU),
        };
        let drift_rate = p.freq_drift_hz / duration;
        let rw_budget =
            ((MAX_DITHER_FREQ_RATE_HZ_PER_S - drift_rate.abs()) * 0.999).max(0.0) * WALK_STEP_S;
        let freq_walk = PwlWalk::new(
            WALK_STEP_S,
            p.freq_rw_hz_per_sqrt_s * WALK_STEP_S.sqrt(),
            rw_budget,
            p.freq_rw_bound_hz,
            rng(seed, Stream::Freq, axis),
        );
        let offset_walk = PwlWalk::new(
            WALK_STEP_S,
            p.offset_rw_dps_per_sqrt_s.to_radians() * WALK_STEP_S.sqrt(),
            f64::INFINITY,
            f64::INFINITY,
            rng(seed, Stream::Offset, axis),
        );
        let gain_norm = -(-duration / p.gain_drift_tau_s).exp_m1();
        let mut m = Self {
            w_rlg: p.rlg_pulse_arcsec * ARCSEC,
            w_vf: p.vf_pulse_arcsec * ARCSEC,
            c0_rlg: p.c0_rlg,
            c0_vf: p.c0_vf,
            f0: p.initial_dither_hz(),
            drift_rate,
            cyc0: phi0.rem_euclid(TAU) / TAU,
            amp_mean: p.mean_amplitude_rad(),
            amp_jitter: p.amp_jitter,
            amp_step: p.amp_step,
            amp_key: sub_seed(seed, Stream::Amplitude, axis),
            freq_walk,
            lag_cycles: p.vf_phase_lag_deg / 360.0,
            dither_stop_s: p.dither_stop_s,
            stop_cycle: None,
            vf_gain: p.vf_gain,
            gain_drift: p.gain_drift,
            gain_tau: p.gain_drift_tau_s,
            gain_norm: if gain_norm > 0.0 { gain_norm } else { 1.0 },
            off_final: p.offset_final_dps.to_radians(),
            off_delta: (p.offset_initial_dps - p.offset_final_dps).to_radians(),
            off_tau: p.offset_warmup_tau_s,
            offset_walk,
            vf_stop_s: p.vf_stop_s,
            lock_in: p.lock_in_dps.to_radians(),
            motion: AxisMotion::new(motion, axis, seed),
            theta_d0: 0.0,
            u0: 0.0,
            prev_t: 0.0,
            prev_case: 0.0,
            prev_offset: 0.0,
            prev_c_rlg: 0,
            prev_c_vf: 0,
            rlg_angle: 0.0,
            locked: false,
        };
        // Counter references at t = 0 (the stop fault cannot act before its
        // first sample, so these are the running dither values).
        m.theta_d0 = m.dither(0.0).0;
        let tau0 = m.lag_cycles / m.freq(0.0);
        m.u0 = m.gain(0.0) * m.dither(-tau0).0;
        m
    }

    /// True dither frequency `f(s)`, Hz.
    fn freq(&self, s: f64) -> f64 {
        self.f0 + self.drift_rate * s + self.freq_walk.eval(s).0
    }

    /// Dither phase in cycles, `phi(s) / (2 pi)`.
    fn cycles(&self, s: f64) -> f64 {
        self.cyc0 + self.f0 * s + 0.5 * self.drift_rate * s * s + self.freq_walk.eval(s).1
    }

    /// Amplitude of dither cycle `m`, rad.
    pub(crate) fn amplitude_of_cycle(&self, m: i64) -> f64 {
        let u = 2.0 * unit_hash(self.amp_key, m) - 1.0;
        self.amp_mean * (1.0 + self.amp_jitter * u)
    }

    /// `(theta_d(s), A_m)`, rad.
    fn dither(&self, s: f64) -> (f64, f64) {
        let c = self.cycles(s);
        let m = c.floor();
        let mi = m as i64;
        if self.stop_cycle.is_some_and(|ms| mi > ms) {
            return (0.0, 0.0);
        }
        let a = self.amplitude_of_cycle(mi);
        let frac = c - m;
        let a = if self.amp_step {
            a
        } else {
            let prev = self.amplitude_of_cycle(mi - 1);
            prev + (a - prev) * 0.5 * (1.0 - (std::f64::consts::PI * frac).cos())
        };
        (a * (TAU * frac).sin(), a)
    }

    /// True V/F gain factor `g(t)`.
    fn gain(&self, t: f64) -> f64 {
        let shape = -(-t / self.gain_tau).exp_m1() / self.gain_norm;
        self.vf_gain * (1.0 + self.gain_drift * shape)
    }

    /// Integrated V/F offset `O(t)`, rad.
    fn offset_angle(&self, t: f64) -> f64 {
        self.off_final * t - self.off_delta * self.off_tau * (-t / self.off_tau).exp_m1()
            + self.offset_walk.eval(t).1
    }

    /// Advances to the latch at `t` (strictly increasing between calls).
    pub(crate) fn step(&mut self, t: f64) -> AxisStep {
        self.freq_walk.advance_to(t);
        self.offset_walk.advance_to(t);
        if self.stop_cycle.is_none() {
            if let Some(ts) = self.dither_stop_s {
                if t >= ts {
                    self.stop_cycle = Some(self.cycles(t).floor() as i64);
                }
            }
        }
        let (theta_d, amp) = self.dither(t);
        let stopped = self
            .stop_cycle
            .is_some_and(|ms| self.cycles(t).floor() as i64 > ms);
        let f = self.freq(t);
        let tau = self.lag_cycles / f;
        let (theta_dd, _) = self.dither(t - tau);
        let g = self.gain(t);
        let o = self.offset_angle(t);
        let case = self.motion.angle(t);

        // RLG: exact quantization of the block's inertial angle; once the
        // dither has stopped, a dead band (lock-in) on the mean case rate of
        // each interval.
        if self.locked {
            let dc = case - self.prev_case;
            if dc.abs() > self.lock_in * (t - self.prev_t) {
                self.rlg_angle += dc;
            }
        } else {
            self.rlg_angle = case + theta_d - self.theta_d0;
        }
        self.locked = stopped;
        let c_rlg = counter(self.rlg_angle, self.w_rlg, self.c0_rlg);
        let d_rlg = increment(c_rlg, self.prev_c_rlg);
        self.prev_c_rlg = c_rlg;

        let d_vf = if self.vf_stop_s.is_some_and(|ts| t >= ts) {
            0
        } else {
            let c_vf = counter(g * theta_dd + o - self.u0, self.w_vf, self.c0_vf);
            let d = increment(c_vf, self.prev_c_vf);
            self.prev_c_vf = c_vf;
            d
        };
        let bias_counts = (o - self.prev_offset) / self.w_vf;
        self.prev_offset = o;
        self.prev_case = case;
        self.prev_t = t;
        AxisStep {
            d_rlg,
            d_vf,
            case_angle: case,
            dither_angle: theta_d,
            dither_amplitude: amp,
            k: self.w_vf / (g * self.w_rlg),
            bias_counts,
            dither_hz: if stopped { 0.0 } else { f },
            phase_lag_rad: if stopped { 0.0 } else { TAU * f * tau },
        }
    }

    /// Reference probe for tests: `(theta_d(0), u(0))`, and the continuous
    /// V/F input `u(t) - u(0)` at the last latch.
    #[cfg(test)]
    pub(crate) fn references(&self) -> (f64, f64) {
        (self.theta_d0, self.u0)
    }

    #[cfg(test)]
    pub(crate) fn vf_input(&self, t: f64) -> f64 {
        let tau = self.lag_cycles / self.freq(t);
        self.gain(t) * self.dither(t - tau).0 + self.offset_angle(t) - self.u0
    }

    #[cfg(test)]
    pub(crate) fn weights(&self) -> (f64, f64) {
        (self.w_rlg, self.w_vf)
    }

    #[cfg(test)]
    pub(crate) fn cycle_at(&self, t: f64) -> i64 {
        self.cycles(t).floor() as i64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(seed: u64) -> (AxisPhysics, AxisModel) {
        let p = AxisPhysics {
            nominal_dither_hz: 412.0,
            freq_offset_hz: 1.7,
            freq_drift_hz: 0.5,
            freq_rw_hz_per_sqrt_s: 0.01,
            vf_gain: 1.07,
            gain_drift: 0.015,
            vf_phase_lag_deg: 1.8,
            offset_initial_dps: 0.3,
            offset_final_dps: 0.1,
            offset_rw_dps_per_sqrt_s: 0.001,
            vf_pulse_arcsec: 1.2,
            ..AxisPhysics::default()
        };
        let m = AxisModel::new(&p, &MotionProfile::stationary(), 0, seed, 100.0);
        (p, m)
    }

    #[test]
    fn counters_are_exact_quantizations() {
        let (p, mut m) = model(3);
        let rate = 2000.0;
        let (mut sum_rlg, mut sum_vf) = (0i64, 0i64);
        let (w_rlg, w_vf) = m.weights();
        let (theta_d0, _) = m.references();
        for k in 0..200_000u64 {
            let t = (k + 1) as f64 / rate;
            let s = m.step(t);
            sum_rlg += s.d_rlg as i64;
            sum_vf += s.d_vf as i64;
            let c_rlg =
                ((s.case_angle + s.dither_angle - theta_d0) / w_rlg + p.c0_rlg).floor() as i64;
            assert_eq!(sum_rlg, c_rlg, "rlg at k={k}");
            let c_vf = (m.vf_input(t) / w_vf + p.c0_vf).floor() as i64;
            assert_eq!(sum_vf, c_vf, "vf at k={k}");
        }
    }

    #[test]
    fn amplitude_jitter_within_bounds_and_spread() {
        let (p, m) = model(5);
        let a = p.mean_amplitude_rad();
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for c in -1..100_000 {
            let r = m.amplitude_of_cycle(c) / a - 1.0;
            assert!(r.abs() <= 0.2 + 1e-12);
            lo = lo.min(r);
            hi = hi.max(r);
        }
        assert!(lo < -0.199 && hi > 0.199, "{lo} {hi}");
    }

    #[test]
    fn step_amplitude_changes_only_at_upward_zero_crossings() {
        let (_, mut m) = model(9);
        m.amp_step = true;
        // Dense sampling: the angle is continuous (no jumps bigger than the
        // maximum rate allows) and the amplitude is constant within a cycle.
        let dt = 1.0e-6;
        let mut prev = m.step(dt);
        let mut prev_cycle = m.cycle_at(dt);
        let max_rate = 100f64.to_radians() * 1.21 * 1.01;
        for k in 2..200_000u64 {
            let t = k as f64 * dt;
            let s = m.step(t);
            assert!((s.dither_angle - prev.dither_angle).abs() <= max_rate * dt);
            let c = m.cycle_at(t);
            if c == prev_cycle {
                assert_eq!(s.dither_amplitude, prev.dither_amplitude);
            }
            prev = s;
            prev_cycle = c;
        }
    }

    #[test]
    fn smooth_amplitude_keeps_rate_continuous() {
        let (_, mut m) = model(9);
        assert!(!m.amp_step, "smooth is the default");
        // second differences of the densely sampled angle stay bounded by
        // the physical angular acceleration (a rate jump would show as one
        // second difference of order dA * omega * dt)
        let dt = 1.0e-6;
        let mut a = m.step(dt).dither_angle;
        let mut b = m.step(2.0 * dt).dither_angle;
        let w = std::f64::consts::TAU * 414.0;
        let amp = 100f64.to_radians() / w * 1.2;
        let mut changed = false;
        let mut prev_amp = m.step(3.0 * dt).dither_amplitude;
        for k in 3..200_000u64 {
            let s = m.step(k as f64 * dt);
            let c = s.dither_angle;
            let acc = (c - 2.0 * b + a) / (dt * dt);
            assert!(acc.abs() <= 1.6 * amp * w * w, "k {k}: acceleration {acc}");
            changed |= s.dither_amplitude != prev_amp;
            prev_amp = s.dither_amplitude;
            a = b;
            b = c;
        }
        assert!(changed, "amplitude varies within the cycle");
    }
}
