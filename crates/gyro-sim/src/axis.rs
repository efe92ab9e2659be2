//! Physics of one axis: dither, V/F chain, counters (equations on
//! [`crate::AxisPhysics`]).

use std::f64::consts::TAU;

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;

use crate::config::{AmplitudeLaw, Envelope, SimConfig, MAX_DITHER_FREQ_RATE_HZ_PER_S};
use crate::motion::AxisMotion;
use crate::rng::{rng, sub_seed, unit_hash, PwlWalk, Stream};

/// Knot spacing of the frequency and offset random walks, s.
const WALK_STEP_S: f64 = 1.0;

const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);

/// Time constants of the flicker noise's Gauss-Markov components, s; the
/// first [`FLICKER_FAST`] are noise, the others bias (see
/// [`crate::AxisPhysics::vf_flicker_dps`]).
const FLICKER_TAU_S: [f64; 5] = [0.01, 0.1, 1.0, 10.0, 100.0];
const FLICKER_FAST: usize = 2;

/// Everything the simulator reports about one axis at one latch.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct AxisStep {
    pub d_rlg: i32,
    pub d_vf: i32,
    pub c_rlg: i64,
    pub c_vf: i64,
    pub case_angle: f64,
    pub dither_angle: f64,
    pub dither_amplitude: f64,
    pub k: f64,
    pub bias_counts: f64,
    pub dither_hz: f64,
    pub phase_lag_rad: f64,
}

/// The dither evaluations of one latch, before the cross-axis coupling
/// is added ([`AxisModel::prepare`]).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Latch {
    /// RLG latch instant `t_k + j_k`.
    t_r: f64,
    /// V/F latch instant `t_r + skew`.
    t_v: f64,
    /// Time the V/F sees the dither of, `t_v - tau`.
    pub src: f64,
    /// True frequency at `t_v`.
    f_v: f64,
    /// Pure delay of the V/F at `t_v`.
    tau: f64,
    /// Own dither `(theta, A)` at `t_r`.
    pub own_r: (f64, f64),
    /// Own dither `(theta, A)` at `src`.
    own_v: (f64, f64),
    /// The dither has stopped (after `dither_stop_s`).
    stopped: bool,
}

/// Flicker noise: a sum of first-order Gauss-Markov processes.
#[derive(Debug, Clone)]
struct Flicker {
    x: [f64; 5],
    a: [f64; 5],
    s: [f64; 5],
    rng: Pcg64,
}

impl Flicker {
    fn new(b_rad_s: f64, period: f64, mut rng: Pcg64) -> Self {
        let q = b_rad_s * b_rad_s * std::f64::consts::LN_10 / (2.0 * std::f64::consts::LN_2);
        let a = FLICKER_TAU_S.map(|tau| (-period / tau).exp());
        let s = a.map(|a| (q * (1.0 - a * a)).sqrt());
        let x = [0; 5].map(|_| {
            let n: f64 = StandardNormal.sample(&mut rng);
            q.sqrt() * n
        });
        Self { x, a, s, rng }
    }

    /// Advances one latch; returns the (fast, slow) rate integrals over `dt`, rad.
    fn step(&mut self, dt: f64) -> (f64, f64) {
        let (mut fast, mut slow) = (0.0, 0.0);
        for i in 0..5 {
            let n: f64 = StandardNormal.sample(&mut self.rng);
            let x = self.a[i] * self.x[i] + self.s[i] * n;
            let inc = 0.5 * (self.x[i] + x) * dt;
            self.x[i] = x;
            if i < FLICKER_FAST {
                fast += inc;
            } else {
                slow += inc;
            }
        }
        (fast, slow)
    }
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
    amp_law: AmplitudeLaw,
    amp_key: u64,
    freq_walk: PwlWalk,
    phase_walk: Option<PwlWalk>,
    env: Option<Envelope>,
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
    vf_cubic: f64,
    inv_amp_mean2: f64,
    /// `3/4 c3 (1 + amp_jitter^2 / 3)`: the cubic's gain at the mean square amplitude.
    cubic_k: f64,
    skew: f64,
    coupling: [f64; 3],
    coupled: bool,
    white: Option<(f64, Pcg64)>,
    flicker: Option<Flicker>,
    lock_in: f64,
    motion: AxisMotion,
    // Counter references and state.
    theta_d0: f64,
    u0: f64,
    prev_t: f64,
    prev_t_v: f64,
    prev_case: f64,
    prev_offset: f64,
    prev_c_rlg: i64,
    prev_c_vf: i64,
    noise_angle: f64,
    slow_angle: f64,
    rlg_angle: f64,
    rlg_lost: f64,
    locked: bool,
    /// The V/F input `u - u0` of the last latch (unit tests).
    #[cfg(test)]
    last_u: f64,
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
    /// Axis `axis` of `cfg`. The counter references need the other axes'
    /// dithers when they are coupled: call [`AxisModel::init_references`]
    /// before the first latch.
    pub(crate) fn new(cfg: &SimConfig, axis: usize) -> Self {
        let p = &cfg.axes[axis];
        let seed = cfg.seed;
        let duration = cfg.drift_horizon();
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
        let phase_walk = (p.phase_noise_deg_per_sqrt_s > 0.0).then(|| {
            let knot = cfg.phase_knot_s(axis);
            PwlWalk::new(
                knot,
                p.phase_noise_deg_per_sqrt_s.to_radians() * knot.sqrt(),
                f64::INFINITY,
                f64::INFINITY,
                rng(seed, Stream::PhaseNoise, axis),
            )
        });
        let period = 1.0 / cfg.rate_hz;
        let white = (p.vf_white_noise_dps_per_sqrt_hz > 0.0).then(|| {
            (
                p.vf_white_noise_dps_per_sqrt_hz.to_radians(),
                rng(seed, Stream::VfWhite, axis),
            )
        });
        let flicker = (p.vf_flicker_dps > 0.0).then(|| {
            Flicker::new(
                p.vf_flicker_dps.to_radians(),
                period,
                rng(seed, Stream::VfFlicker, axis),
            )
        });
        let amp_mean = p.mean_amplitude_rad();
        let gain_norm = -(-duration / p.gain_drift_tau_s).exp_m1();
        Self {
            w_rlg: p.rlg_pulse_arcsec * ARCSEC,
            w_vf: p.vf_pulse_arcsec * ARCSEC,
            c0_rlg: p.c0_rlg,
            c0_vf: p.c0_vf,
            f0: p.initial_dither_hz(),
            drift_rate,
            cyc0: phi0.rem_euclid(TAU) / TAU,
            amp_mean,
            amp_jitter: p.amp_jitter,
            amp_law: p.amplitude_law(),
            amp_key: sub_seed(seed, Stream::Amplitude, axis),
            freq_walk,
            phase_walk,
            env: p.has_envelope().then(|| Envelope::of(p)),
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
            vf_cubic: p.vf_cubic,
            inv_amp_mean2: if amp_mean > 0.0 {
                1.0 / (amp_mean * amp_mean)
            } else {
                0.0
            },
            cubic_k: 0.75 * p.vf_cubic * (1.0 + p.amp_jitter * p.amp_jitter / 3.0),
            skew: p.vf_latch_skew_s,
            coupling: p.dither_coupling,
            coupled: p.dither_coupling.iter().any(|c| *c != 0.0),
            white,
            flicker,
            lock_in: p.lock_in_dps.to_radians(),
            motion: AxisMotion::new(&cfg.motion, axis, seed),
            theta_d0: 0.0,
            u0: 0.0,
            prev_t: 0.0,
            prev_t_v: 0.0,
            prev_case: 0.0,
            prev_offset: 0.0,
            prev_c_rlg: 0,
            prev_c_vf: 0,
            noise_angle: 0.0,
            slow_angle: 0.0,
            rlg_angle: 0.0,
            rlg_lost: 0.0,
            locked: false,
            #[cfg(test)]
            last_u: 0.0,
        }
    }

    /// The cross-axis coupling fractions `c_ij` of this axis.
    pub(crate) fn coupling(&self) -> [f64; 3] {
        self.coupling
    }

    /// True if another axis' dither couples into this one.
    pub(crate) fn is_coupled(&self) -> bool {
        self.coupled
    }

    /// The reference latch (RLG at t = 0, V/F at t = skew): its
    /// [`Latch`] with the walks not yet advanced.
    pub(crate) fn reference_latch(&self) -> Latch {
        self.evaluate(0.0)
    }

    /// Sets the counter references at t = 0 (the stop fault cannot act
    /// before its first sample, so these are the running dither values);
    /// `coupled_r`, `coupled_v` are the other axes' dither contributions at
    /// the reference latch (0 without coupling).
    pub(crate) fn init_references(&mut self, l: &Latch, coupled_r: f64, coupled_v: f64) {
        self.theta_d0 = if self.coupled {
            l.own_r.0 + coupled_r
        } else {
            l.own_r.0
        };
        let x = if self.coupled {
            l.own_v.0 + coupled_v
        } else {
            l.own_v.0
        };
        self.u0 = self.gain(l.t_v) * self.nonlinear(x);
        if self.skew != 0.0 {
            let o = self.offset_angle(l.t_v);
            self.u0 += o;
            self.prev_offset = o;
            self.prev_t_v = l.t_v;
        }
    }

    /// True dither frequency `f(s)`, Hz.
    fn freq(&self, s: f64) -> f64 {
        self.f0 + self.drift_rate * s + self.freq_walk.eval(s).0
    }

    /// Dither phase in cycles, `phi(s) / (2 pi)`.
    fn cycles(&self, s: f64) -> f64 {
        let c = self.cyc0 + self.f0 * s + 0.5 * self.drift_rate * s * s + self.freq_walk.eval(s).1;
        match &self.phase_walk {
            Some(w) => c + w.eval(s).0 / TAU,
            None => c,
        }
    }

    /// Amplitude draw `m` (a cycle or a half cycle), rad.
    pub(crate) fn amplitude_of_cycle(&self, m: i64) -> f64 {
        let u = 2.0 * unit_hash(self.amp_key, m) - 1.0;
        self.amp_mean * (1.0 + self.amp_jitter * u)
    }

    /// `(theta_d(s), E(s) A(s))` of this axis' own dither, rad.
    pub(crate) fn dither(&self, s: f64) -> (f64, f64) {
        let c = self.cycles(s);
        let m = c.floor();
        let mi = m as i64;
        if self.stop_cycle.is_some_and(|ms| mi > ms) {
            return (0.0, 0.0);
        }
        let frac = c - m;
        let a = match self.amp_law {
            AmplitudeLaw::Smooth => {
                let a = self.amplitude_of_cycle(mi);
                let prev = self.amplitude_of_cycle(mi - 1);
                prev + (a - prev) * 0.5 * (1.0 - (std::f64::consts::PI * frac).cos())
            }
            AmplitudeLaw::StepPerCycle => self.amplitude_of_cycle(mi),
            AmplitudeLaw::StepPerHalfCycle => self.amplitude_of_cycle((2.0 * c).floor() as i64),
        };
        let a = match &self.env {
            Some(e) => a * e.eval(s),
            None => a,
        };
        (a * (TAU * frac).sin(), a)
    }

    /// The V/F chain's odd nonlinearity `x + c3 x^3 / A^2`.
    fn nonlinear(&self, x: f64) -> f64 {
        if self.vf_cubic == 0.0 {
            x
        } else {
            x + self.vf_cubic * x * x * x * self.inv_amp_mean2
        }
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

    /// The own-dither evaluations of the latch at `t_r`.
    fn evaluate(&self, t_r: f64) -> Latch {
        let stopped = self
            .stop_cycle
            .is_some_and(|ms| self.cycles(t_r).floor() as i64 > ms);
        let own_r = self.dither(t_r);
        let t_v = t_r + self.skew;
        let f_v = self.freq(t_v);
        let tau = self.lag_cycles / f_v;
        let src = t_v - tau;
        Latch {
            t_r,
            t_v,
            src,
            f_v,
            tau,
            own_r,
            own_v: self.dither(src),
            stopped,
        }
    }

    /// Advances the random processes to `t_adv` (the latest instant this
    /// latch evaluates, strictly increasing between calls), arms the stop
    /// fault and evaluates the own dither of the latch at `t_r`.
    pub(crate) fn prepare(&mut self, t_r: f64, t_adv: f64) -> Latch {
        self.freq_walk.advance_to(t_adv);
        self.offset_walk.advance_to(t_adv);
        if let Some(w) = &mut self.phase_walk {
            w.advance_to(t_adv);
        }
        if self.stop_cycle.is_none() {
            if let Some(ts) = self.dither_stop_s {
                if t_r >= ts {
                    self.stop_cycle = Some(self.cycles(t_r).floor() as i64);
                }
            }
        }
        self.evaluate(t_r)
    }

    /// Latches both counters; `coupled_r`, `coupled_v` are the other axes'
    /// dither contributions `sum_j c_ij theta_d,j` at `l.t_r` and `l.src`.
    pub(crate) fn finish(&mut self, l: &Latch, coupled_r: f64, coupled_v: f64) -> AxisStep {
        let t = l.t_r;
        let (own, amp) = l.own_r;
        let theta_d = if self.coupled { own + coupled_r } else { own };
        let stopped = l.stopped;
        let f = l.f_v;
        let tau = l.tau;
        let x_v = if self.coupled {
            l.own_v.0 + coupled_v
        } else {
            l.own_v.0
        };
        let g = self.gain(l.t_v);
        let mut o = self.offset_angle(l.t_v);
        let case = self.motion.angle(t);

        // V/F pickoff noise, integrated from the previous V/F latch.
        if self.white.is_some() || self.flicker.is_some() {
            let dt = l.t_v - self.prev_t_v;
            if let Some((sigma, r)) = &mut self.white {
                let n: f64 = StandardNormal.sample(r);
                self.noise_angle += *sigma * dt.max(0.0).sqrt() * n;
            }
            if let Some(fl) = &mut self.flicker {
                let (fast, slow) = fl.step(dt);
                self.noise_angle += fast;
                self.slow_angle += slow;
            }
            o += self.slow_angle;
        }

        // RLG: exact quantization of the block's inertial angle; once the
        // dither has stopped, or while the envelope keeps its peak rate
        // below lock-in, a dead band (lock-in) on the mean case rate of
        // each interval.
        let env_locked = self
            .env
            .as_ref()
            .is_some_and(|e| e.eval(t) * self.amp_mean * TAU * f < self.lock_in);
        if self.locked {
            let dc = case - self.prev_case;
            if dc.abs() > self.lock_in * (t - self.prev_t) {
                self.rlg_angle += dc;
            }
            if self.env.is_some() {
                // what the block turned and the counter missed
                self.rlg_lost = case + theta_d - self.theta_d0 - self.rlg_angle;
            }
        } else if self.env.is_some() {
            self.rlg_angle = case + theta_d - self.theta_d0 - self.rlg_lost;
        } else {
            self.rlg_angle = case + theta_d - self.theta_d0;
        }
        self.locked = stopped || env_locked;
        let c_rlg = counter(self.rlg_angle, self.w_rlg, self.c0_rlg);
        let d_rlg = increment(c_rlg, self.prev_c_rlg);
        self.prev_c_rlg = c_rlg;

        let d_vf = if self.vf_stop_s.is_some_and(|ts| t >= ts) {
            0
        } else {
            let mut u = g * self.nonlinear(x_v) + o;
            if self.white.is_some() || self.flicker.is_some() {
                u += self.noise_angle;
            }
            #[cfg(test)]
            {
                self.last_u = u - self.u0;
            }
            let c_vf = counter(u - self.u0, self.w_vf, self.c0_vf);
            let d = increment(c_vf, self.prev_c_vf);
            self.prev_c_vf = c_vf;
            d
        };
        let bias_counts = (o - self.prev_offset) / self.w_vf;
        self.prev_offset = o;
        self.prev_case = case;
        self.prev_t = t;
        self.prev_t_v = l.t_v;
        // describing-function gain of the cubic at the mean square
        // amplitude the V/F sees, E^2 A^2 (1 + j^2 / 3): a gain that
        // followed each cycle's draw would, summed against the dither
        // increments, drift (sum u dK does not average out)
        let g_fund = if self.vf_cubic == 0.0 {
            g
        } else {
            let e = self.env.as_ref().map_or(1.0, |e| e.eval(l.src));
            g * (1.0 + self.cubic_k * e * e)
        };
        let lag = if self.skew == 0.0 {
            TAU * f * tau
        } else {
            TAU * f * (tau - self.skew)
        };
        AxisStep {
            d_rlg,
            d_vf,
            c_rlg,
            c_vf: self.prev_c_vf,
            case_angle: case,
            dither_angle: theta_d,
            dither_amplitude: amp,
            k: self.w_vf / (g_fund * self.w_rlg),
            bias_counts,
            dither_hz: if stopped { 0.0 } else { f },
            phase_lag_rad: if stopped { 0.0 } else { lag },
        }
    }

    /// One latch at `t` without jitter or coupling (unit tests).
    #[cfg(test)]
    pub(crate) fn step(&mut self, t: f64) -> AxisStep {
        let l = self.prepare(t, t);
        self.finish(&l, 0.0, 0.0)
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
    use crate::config::{AxisPhysics, MotionProfile};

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
        let cfg = SimConfig {
            axes: [p.clone(), AxisPhysics::default(), AxisPhysics::default()],
            motion: MotionProfile::stationary(),
            seed,
            drift_horizon_s: Some(100.0),
            ..SimConfig::default()
        };
        let mut m = AxisModel::new(&cfg, 0);
        let r = m.reference_latch();
        m.init_references(&r, 0.0, 0.0);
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

    /// With every V/F knob on (noise, nonlinearity, skew, pulsed drive,
    /// phase noise) the V/F counter is still the exact quantization of its
    /// (noisy) input.
    #[test]
    fn noisy_vf_counter_is_exact_quantization_of_its_input() {
        let p = AxisPhysics {
            vf_pulse_arcsec: 1.2,
            vf_gain: 1.05,
            amp_law: AmplitudeLaw::StepPerHalfCycle,
            phase_noise_deg_per_sqrt_s: 5.0,
            vf_white_noise_dps_per_sqrt_hz: 1e-3,
            vf_flicker_dps: 1e-2,
            vf_cubic: 0.01,
            vf_latch_skew_s: -15e-6,
            ..AxisPhysics::default()
        };
        let cfg = SimConfig {
            axes: [p.clone(), AxisPhysics::default(), AxisPhysics::default()],
            seed: 4,
            ..SimConfig::default()
        };
        let mut m = AxisModel::new(&cfg, 0);
        let r = m.reference_latch();
        m.init_references(&r, 0.0, 0.0);
        let (_, w_vf) = m.weights();
        let mut sum = 0i64;
        for k in 0..100_000u64 {
            let t = (k + 1) as f64 / 2000.0;
            let s = m.step(t);
            sum += i64::from(s.d_vf);
            assert_eq!(sum, (m.last_u / w_vf + p.c0_vf).floor() as i64, "k {k}");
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
        m.amp_law = AmplitudeLaw::StepPerCycle;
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
        assert_eq!(m.amp_law, AmplitudeLaw::Smooth, "smooth is the default");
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
