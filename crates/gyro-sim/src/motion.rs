//! Closed-form case motion of one axis.

use std::f64::consts::TAU;

use rand::Rng;

use crate::config::MotionProfile;
use crate::rng::{rng, Stream};

/// One sinusoid `a * (sin(w t + p) - sin(p))`, zero at t = 0.
#[derive(Debug, Clone, Copy)]
struct Sine {
    a: f64,
    w: f64,
    p: f64,
    a_sin_p: f64,
}

impl Sine {
    fn new(a: f64, f_hz: f64, p: f64) -> Self {
        Self {
            a,
            w: TAU * f_hz,
            p,
            a_sin_p: a * p.sin(),
        }
    }
    fn angle(&self, t: f64) -> f64 {
        self.a * (self.w * t + self.p).sin() - self.a_sin_p
    }
}

/// Turn schedule of one axis (see [`crate::Turns`]).
#[derive(Debug, Clone, Copy)]
struct AxisTurns {
    angle: f64,
    first: f64,
    duration: f64,
    period: f64,
    alternate: bool,
}

impl AxisTurns {
    fn angle(&self, t: f64) -> f64 {
        if t < self.first || self.angle == 0.0 {
            return 0.0;
        }
        let rel = t - self.first;
        let n = (rel / self.period).floor();
        let x = rel - n * self.period;
        let odd = n.rem_euclid(2.0) == 1.0;
        let (done, sign) = if self.alternate {
            (
                if odd { self.angle } else { 0.0 },
                if odd { -1.0 } else { 1.0 },
            )
        } else {
            (n * self.angle, 1.0)
        };
        let partial = if x < self.duration {
            let u = x / self.duration;
            u - (TAU * u).sin() / TAU
        } else {
            1.0
        };
        done + sign * self.angle * partial
    }
}

/// Case angle of one axis, rad, `theta_c(0) = 0`.
#[derive(Debug, Clone)]
pub(crate) struct AxisMotion {
    earth_rad_s: f64,
    micro: Vec<Sine>,
    turns: Option<AxisTurns>,
    vib: Option<Sine>,
}

impl AxisMotion {
    pub(crate) fn new(m: &MotionProfile, axis: usize, seed: u64) -> Self {
        let mut r = rng(seed, Stream::Init, axis);
        // Draw order is fixed: vibration phase, then micro-motion components.
        let vib_phase: f64 = r.random_range(0.0..TAU);
        let n = m.micro.components as usize;
        let amp = (m.micro.amplitude_arcsec[axis] / 3600.0).to_radians() / (n.max(1) as f64).sqrt();
        let micro = (0..n)
            .map(|_| {
                let a = amp * r.random_range(0.5..1.5);
                let f = if m.micro.freq_max_hz > m.micro.freq_min_hz {
                    r.random_range(m.micro.freq_min_hz..m.micro.freq_max_hz)
                } else {
                    m.micro.freq_min_hz
                };
                let p = r.random_range(0.0..TAU);
                Sine::new(a, f, p)
            })
            .filter(|s| s.a != 0.0)
            .collect();
        let turns = m.turns.as_ref().map(|t| AxisTurns {
            angle: t.angle_deg[axis].to_radians(),
            first: t.start_s + axis as f64 * (t.duration_s + t.rest_s),
            duration: t.duration_s,
            period: 3.0 * (t.duration_s + t.rest_s),
            alternate: t.alternate,
        });
        let vib = m.vibration.as_ref().and_then(|v| {
            let a = v.amplitude_deg[axis].to_radians();
            let p = v.phase_rad.map_or(vib_phase, |p| p[axis]);
            (a != 0.0).then(|| Sine::new(a, v.freq_hz[axis], p))
        });
        Self {
            earth_rad_s: (m.earth_rate_deg_h / 3600.0).to_radians() * m.earth_dir_cos[axis],
            micro,
            turns,
            vib,
        }
    }

    /// `theta_c(t)`, rad.
    pub(crate) fn angle(&self, t: f64) -> f64 {
        let mut a = self.earth_rad_s * t;
        for s in &self.micro {
            a += s.angle(t);
        }
        if let Some(tr) = &self.turns {
            a += tr.angle(t);
        }
        if let Some(v) = &self.vib {
            a += v.angle(t);
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Turns;

    #[test]
    fn turns_reach_their_angle_and_alternate() {
        let mut m = MotionProfile::none();
        m.turns = Some(Turns::default());
        let t = Turns::default();
        for axis in 0..3 {
            let am = AxisMotion::new(&m, axis, 1);
            let start = t.start_s + axis as f64 * (t.duration_s + t.rest_s);
            assert_eq!(am.angle(start - 1e-6), 0.0);
            let end = start + t.duration_s;
            assert!((am.angle(end).to_degrees() - 90.0).abs() < 1e-9);
            assert!((am.angle(end + 1.0).to_degrees() - 90.0).abs() < 1e-9);
            // Mid-turn at half the angle (raised cosine is symmetric).
            assert!((am.angle(start + t.duration_s / 2.0).to_degrees() - 45.0).abs() < 1e-9);
            // Second turn of this axis goes back.
            let period = 3.0 * (t.duration_s + t.rest_s);
            assert!(am.angle(end + period).abs() < 1e-9);
        }
    }
}
