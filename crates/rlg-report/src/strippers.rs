//! The three axes' strippers of one method: rlgd's estimator (exactly the
//! daemon's per-sample step) or one of the baselines, over raw samples.

use rlg_config::Config;
use rlg_estimator::baselines::{AxisStripper, Differentiation, PaperLse, StdRatio, Trapping};
use rlg_estimator::{AxisEstimator, AxisInput, AxisOutput, EstimatorConfig};
use rlg_types::{Axis, RawSample, StrippedRow};

/// Stripping method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Method {
    /// rlgd's estimator (the daemon's).
    Estimator,
    /// The paper as published: fixed-frequency batch LSE, per-sample K.
    Paper,
    /// Eq. (1): STD-ratio gain over the first 30 s, no bias compensation.
    StdRatio,
    /// Reference \[8\]: differenced V/F, STD-ratio gain.
    Differentiation,
    /// RLG summed over whole dither cycles.
    Trapping,
}

/// One axis' stripper of one method. Axes are independent: each sees only
/// its own counters and the sample's flags, so the three may run on three
/// threads, as the daemon's per-axis estimator workers do.
pub enum AxisStrip {
    /// The estimator.
    Estimator(Box<AxisEstimator>),
    /// A baseline.
    Baseline(Box<dyn AxisStripper + Send>),
}

/// What one axis' stripper made of one sample.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AxisStep {
    /// Stripped increment, rad.
    pub dtheta_rad: f64,
    /// The axis' valid bit for this sample.
    pub valid: bool,
}

impl AxisStep {
    /// The stripped row of `s` from its axes' steps (x, y, z): increment
    /// `a` and valid bit `a` are axis `a`'s.
    #[inline]
    pub fn row(s: &RawSample, steps: [AxisStep; 3]) -> StrippedRow {
        StrippedRow {
            seq: s.seq,
            t_s: s.t_s,
            dtheta_rad: steps.map(|st| st.dtheta_rad),
            valid: (0..3).fold(0, |v, a| v | u8::from(steps[a].valid) << a),
        }
    }
}

impl AxisStrip {
    /// The method's stripper for one axis configured by `cfg`.
    pub fn new(cfg: &EstimatorConfig, method: Method) -> Self {
        match method {
            Method::Estimator => AxisStrip::Estimator(Box::new(AxisEstimator::new(cfg.clone()))),
            Method::Paper => AxisStrip::Baseline(Box::new(PaperLse::new(cfg))),
            Method::StdRatio => AxisStrip::Baseline(Box::new(StdRatio::new(cfg, 30.0))),
            Method::Differentiation => {
                AxisStrip::Baseline(Box::new(Differentiation::new(cfg, 30.0)))
            }
            Method::Trapping => AxisStrip::Baseline(Box::new(Trapping::new(cfg))),
        }
    }

    /// Strips `axis` of one sample; `w_rlg_rad` is the axis' RLG pulse
    /// weight (a baseline's increment is in counts). Returns the step and
    /// (estimator only) the estimator's output.
    #[inline]
    pub fn step(
        &mut self,
        s: &RawSample,
        axis: Axis,
        w_rlg_rad: f64,
    ) -> (AxisStep, Option<AxisOutput>) {
        let input = AxisInput::from_sample(s, axis);
        match self {
            AxisStrip::Estimator(e) => {
                let o = e.update(input);
                let step = AxisStep {
                    dtheta_rad: o.dtheta_rad,
                    valid: o.valid_for(s.flags),
                };
                (step, Some(o))
            }
            AxisStrip::Baseline(b) => {
                let o = b.strip(input);
                let step = AxisStep {
                    dtheta_rad: o.dtheta_counts * w_rlg_rad,
                    valid: o.valid,
                };
                (step, None)
            }
        }
    }
}

/// The three axes' strippers.
pub struct Strippers([AxisStrip; 3]);

impl Strippers {
    /// The method's strippers for `cfg`.
    pub fn new(cfg: &Config, method: Method) -> Self {
        Self(std::array::from_fn(|a| {
            AxisStrip::new(&cfg.estimators[a], method)
        }))
    }

    /// The three axes' strippers, x, y, z.
    pub fn into_axes(self) -> [AxisStrip; 3] {
        self.0
    }

    /// Strips one sample of all axes: the same per-sample step the daemon's
    /// estimator stages run. Returns the row and (estimator only) the
    /// per-axis outputs.
    #[inline]
    pub fn step(
        &mut self,
        s: &RawSample,
        w_rlg_rad: &[f64; 3],
    ) -> (StrippedRow, Option<[AxisOutput; 3]>) {
        let mut steps = [AxisStep::default(); 3];
        let mut outs = [None; 3];
        for (a, strip) in self.0.iter_mut().enumerate() {
            (steps[a], outs[a]) = strip.step(s, Axis::ALL[a], w_rlg_rad[a]);
        }
        let row = AxisStep::row(s, steps);
        let outs = match outs {
            [Some(x), Some(y), Some(z)] => Some([x, y, z]),
            _ => None,
        };
        (row, outs)
    }
}
