//! What `rlgmon` needs of a configuration: the sample rate, pulse weights,
//! nominal dither frequencies and the collapse fraction of each axis, from
//! the validated [`Config`] (so the monitor derives its figures exactly as
//! the daemon is configured).

use crate::config::Config;

/// The monitor's view of `cfg`.
pub fn nominal(cfg: &Config) -> rlgmon::Nominal {
    rlgmon::Nominal {
        source: cfg.source.clone(),
        rate_hz: cfg.rate_hz,
        axes: std::array::from_fn(|a| {
            let s = &cfg.estimators[a].settings;
            rlgmon::AxisNominal {
                dither_hz: s.dither_hz,
                rlg_pulse_arcsec: s.rlg_pulse_arcsec,
                vf_pulse_arcsec: s.vf_pulse_arcsec,
                min_dither_fraction: s.min_dither_fraction,
            }
        }),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn embedded_default_gives_the_configured_axes() {
        let n = super::nominal(&crate::config::Config::embedded_default());
        assert_eq!(n.rate_hz, 2000.0);
        assert_eq!(n.axes.map(|a| a.dither_hz), [412.0, 523.0, 617.0]);
        assert_eq!(n.axes[2].rlg_pulse_arcsec, 1.2);
        assert_eq!(n.axes[2].vf_pulse_arcsec, 1.0);
    }
}
