//! The paper's knocker heuristic and Hägglund's defaults.

use crate::problem::KnockerSetting;

/// Result of the heuristic for a stiction estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Recommendation {
    /// Below the cutoff: no compensation.
    NoCompensation {
        /// The estimate.
        d: f64,
        /// The cutoff.
        cutoff: f64,
    },
    /// Switch the knocker on with this setting.
    Knocker(KnockerSetting),
}

/// Srinivasan & Rengaswamy (2005): `a = d/2`, `tau = 2h`, `hk = 5h`; none below `cutoff`.
pub fn paper(d: f64, cutoff: f64) -> Recommendation {
    if d < cutoff {
        Recommendation::NoCompensation { d, cutoff }
    } else {
        Recommendation::Knocker(KnockerSetting {
            a: d / 2.0,
            tau: 2,
            hk: 5,
        })
    }
}

/// The paper's setting regardless of the cutoff.
pub fn paper_setting(d: f64) -> KnockerSetting {
    KnockerSetting {
        a: d / 2.0,
        tau: 2,
        hk: 5,
    }
}

/// Hägglund (2002) defaults: `a = 2%`, `tau = h`, `hk = 2h`.
pub fn hagglund() -> KnockerSetting {
    KnockerSetting {
        a: 2.0,
        tau: 1,
        hk: 2,
    }
}
