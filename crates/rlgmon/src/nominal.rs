//! The monitor's [`Nominal`] from the daemon's validated configuration: the
//! sample rate, pulse weights, nominal dither frequencies and the collapse
//! fraction of each axis, so that the monitor derives its figures exactly as
//! the daemon is configured.

use crate::{AxisNominal, Nominal};

impl Nominal {
    /// The monitor's view of `cfg`.
    pub fn from_config(cfg: &rlg_config::Config) -> Self {
        Self {
            source: cfg.source.clone(),
            rate_hz: cfg.rate_hz,
            axes: std::array::from_fn(|a| AxisNominal {
                config: cfg.axes[a],
                min_dither_fraction: cfg.estimators[a].settings.min_dither_fraction,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::Nominal;

    #[test]
    fn embedded_default_gives_the_configured_axes() {
        let n = Nominal::from_config(&rlg_config::Config::embedded_default());
        assert_eq!(n.rate_hz, 2000.0);
        assert_eq!(n.axes.map(|a| a.config.dither_hz), [412.0, 523.0, 617.0]);
        assert_eq!(n.axes[2].config.rlg_pulse_arcsec, 1.2);
        assert_eq!(n.axes[2].config.vf_pulse_arcsec, 1.0);
    }
}
