//! The three axes' strippers of one method: rlgd's estimator (exactly the
//! daemon's per-sample step) or one of the baselines, over raw samples.

use rlg_config::Config;
use rlg_estimator::baselines::{AxisStripper, Differentiation, PaperLse, StdRatio, Trapping};
use rlg_estimator::{AxisEstimator, AxisInput, AxisOutput};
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

/// The three axes' strippers.
pub enum Strippers {
    /// The estimator, with its per-sample diagnostics.
    Estimator(Box<[AxisEstimator; 3]>),
    /// A baseline.
    Baseline([Box<dyn AxisStripper>; 3]),
}

impl Strippers {
    /// The method's strippers for `cfg`.
    pub fn new(cfg: &Config, method: Method) -> Self {
        let e = &cfg.estimators;
        match method {
            Method::Estimator => Strippers::Estimator(Box::new(e.clone().map(AxisEstimator::new))),
            Method::Paper => Strippers::Baseline(
                e.clone()
                    .map(|c| Box::new(PaperLse::new(&c)) as Box<dyn AxisStripper>),
            ),
            Method::StdRatio => Strippers::Baseline(
                e.clone()
                    .map(|c| Box::new(StdRatio::new(&c, 30.0)) as Box<dyn AxisStripper>),
            ),
            Method::Differentiation => Strippers::Baseline(
                e.clone()
                    .map(|c| Box::new(Differentiation::new(&c, 30.0)) as Box<dyn AxisStripper>),
            ),
            Method::Trapping => Strippers::Baseline(
                e.clone()
                    .map(|c| Box::new(Trapping::new(&c)) as Box<dyn AxisStripper>),
            ),
        }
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
        let mut row = StrippedRow {
            seq: s.seq,
            t_s: s.t_s,
            dtheta_rad: [0.0; 3],
            valid: 0,
        };
        let input = |a: usize| AxisInput::from_sample(s, Axis::ALL[a]);
        match self {
            Strippers::Estimator(e) => {
                let o = [
                    e[0].update(input(0)),
                    e[1].update(input(1)),
                    e[2].update(input(2)),
                ];
                for a in 0..3 {
                    row.dtheta_rad[a] = o[a].dtheta_rad;
                    if o[a].valid_for(s.flags) {
                        row.valid |= 1 << a;
                    }
                }
                (row, Some(o))
            }
            Strippers::Baseline(b) => {
                for a in 0..3 {
                    let o = b[a].strip(input(a));
                    row.dtheta_rad[a] = o.dtheta_counts * w_rlg_rad[a];
                    if o.valid {
                        row.valid |= 1 << a;
                    }
                }
                (row, None)
            }
        }
    }
}
