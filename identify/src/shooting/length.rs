//! The shooting window's length from the data.
//!
//! The free-run cost of a lightly damped resonance at `f` over a record of `T` s has local
//! minima about `1/T` apart in frequency (Ribeiro, Tiels, Umenberger, Schön & Aguirre,
//! *On the smoothness of nonlinear system identification*, Automatica 2020): a start more
//! than a fraction of `1/(f T)` off in relative frequency sits in the wrong basin. A window
//! of `L` s with its own initial state has basins about `1/(f L)` wide instead, narrowest
//! for the highest resonance. The first window is therefore set by the highest resonance
//! measured in the runs ([`crate::start::features::measured_features`]):
//!
//! - `L = PERIODS / f_high`: [`PERIODS`] periods of it (a start 30 % off in that mode then
//!   drifts by about one cycle over a window, which the window's own state still follows);
//! - at most `PHASE_CYCLES / (REL_FREQ_ERROR · f_high)`: a 1 % error in it drifts by less
//!   than a quarter cycle over one window (with `PERIODS = 3` this holds with margin,
//!   0.03 cycles; the bound keeps it when `PERIODS` changes);
//! - at least [`MIN_WINDOW_SAMPLES`] samples (the state of a window is estimated from its
//!   own samples and needs several per state).
//!
//! The slower resonances are resolved by the later stages, whose windows grow
//! ([`crate::shooting::homotopy`]). Measured on the drawn-rig campaigns of
//! `tests/shooting.rs`: three periods of the *lowest* resonance as the first window
//! (0.07–0.14 s there) left 4 of 6 seeds off the truth after two stages of 20 LM
//! iterations; three periods of the highest (floored at 40 ms) brought all 6 in.
//!
//! Without a measured resonance the window is [`FALLBACK_WINDOW_S`]. A setting overrides the
//! rule ([`crate::shooting::ShootingSettings::window_s`]).

use crate::campaign::FitRun;
use crate::start::features::measured_features;

/// Periods of the highest measured resonance in the first window.
pub const PERIODS: f64 = 3.0;

/// Relative frequency error the window must keep within a quarter cycle (1 %).
pub const REL_FREQ_ERROR: f64 = 0.01;

/// Phase drift allowed over a window at [`REL_FREQ_ERROR`], in cycles.
pub const PHASE_CYCLES: f64 = 0.25;

// The periods rule stays within the 1 % rule (0.03 cycles at 1 % over 3 periods).
const _: () = assert!(PERIODS < PHASE_CYCLES / REL_FREQ_ERROR);

/// Fewest samples in a window.
pub const MIN_WINDOW_SAMPLES: usize = 40;

/// Window used when the runs show no resonance, in s.
pub const FALLBACK_WINDOW_S: f64 = 0.2;

/// Where a window length came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LengthSource {
    /// [`PERIODS`] periods of the highest measured resonance, bounded by the 1 % rule.
    Data,
    /// No resonance was measured: [`FALLBACK_WINDOW_S`].
    Fallback,
    /// Given in the settings.
    Setting,
}

/// A window length and why.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WindowLength {
    /// Length in s.
    pub window_s: f64,
    /// Lowest measured resonance in Hz (NaN when none).
    pub lowest_hz: f64,
    /// Highest measured resonance in Hz (NaN when none).
    pub highest_hz: f64,
    /// Where it came from.
    pub source: LengthSource,
}

/// The rule on given resonances: `min(PERIODS / f_high, PHASE_CYCLES / (REL_FREQ_ERROR ·
/// f_high))`, then at least `MIN_WINDOW_SAMPLES · sample_period_s`. Non-finite or
/// non-positive frequencies are ignored.
pub fn window_from_resonances(hz: &[f64], sample_period_s: f64) -> WindowLength {
    let ok: Vec<f64> = hz
        .iter()
        .copied()
        .filter(|f| f.is_finite() && *f > 0.0)
        .collect();
    let floor_s = if sample_period_s.is_finite() && sample_period_s > 0.0 {
        MIN_WINDOW_SAMPLES as f64 * sample_period_s
    } else {
        0.0
    };
    if ok.is_empty() {
        return WindowLength {
            window_s: FALLBACK_WINDOW_S.max(floor_s),
            lowest_hz: f64::NAN,
            highest_hz: f64::NAN,
            source: LengthSource::Fallback,
        };
    }
    let lo = ok.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = ok.iter().copied().fold(0.0, f64::max);
    let periods_s = PERIODS / hi;
    let phase_s = PHASE_CYCLES / (REL_FREQ_ERROR * hi);
    WindowLength {
        window_s: periods_s.min(phase_s).max(floor_s),
        lowest_hz: lo,
        highest_hz: hi,
        source: LengthSource::Data,
    }
}

/// The window length for `runs`: the setting when given, else the rule on the resonances
/// measured in the runs (poles, and zeros of the free link; the force loop's closed-loop
/// poles too, they ring in the force records).
pub fn window_length(runs: &[FitRun], setting_s: Option<f64>) -> WindowLength {
    let ts = runs
        .iter()
        .map(|r| r.sample_period_s)
        .filter(|t| t.is_finite() && *t > 0.0)
        .fold(f64::NAN, f64::min);
    if let Some(s) = setting_s {
        return WindowLength {
            window_s: s,
            lowest_hz: f64::NAN,
            highest_hz: f64::NAN,
            source: LengthSource::Setting,
        };
    }
    let hz: Vec<f64> = measured_features(runs).iter().map(|f| f.hz).collect();
    window_from_resonances(&hz, ts)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Modes at 10 and 40 Hz, 1 kHz: three periods of the highest, 75 ms (a 1 % error
    /// drifts by 0.03 cycles over it). With a third mode at 220 Hz, 3/220 s is under 40
    /// samples: the floor, 40 ms.
    #[test]
    fn periods_of_the_highest_mode_within_the_phase_rule() {
        let w = window_from_resonances(&[10.0, 40.0], 1e-3);
        assert_eq!(w.source, LengthSource::Data);
        assert!((w.window_s - 0.075).abs() < 1e-12, "{w:?}");
        assert!(REL_FREQ_ERROR * 40.0 * w.window_s < PHASE_CYCLES);
        assert_eq!((w.lowest_hz, w.highest_hz), (10.0, 40.0));
        let w = window_from_resonances(&[10.0, 40.0, 220.0], 1e-3);
        assert!((w.window_s - 0.040).abs() < 1e-12, "{w:?}");
        // At 10 kHz the floor is 4 ms and the periods set it.
        let w = window_from_resonances(&[10.0, 40.0, 220.0], 1e-4);
        assert!((w.window_s - 3.0 / 220.0).abs() < 1e-12, "{w:?}");
    }

    #[test]
    fn floors_and_fallbacks() {
        let w = window_from_resonances(&[f64::NAN, -3.0], 1e-3);
        assert_eq!(w.source, LengthSource::Fallback);
        assert_eq!(w.window_s, FALLBACK_WINDOW_S);
        assert_eq!(window_length(&[], Some(0.5)).source, LengthSource::Setting);
    }
}
