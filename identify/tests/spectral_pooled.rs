//! `spectrum_pooled`: averaging Welch segments over several records. Checked against the
//! single-record estimators (pooling records cut from one long record at segment boundaries
//! must equal Welch on the whole record without overlap) and against the closed-form
//! response of a discretised second-order system.

mod common;

use common::Sdof;
use flexarm_identify::rng::SplitMix64;
use flexarm_identify::spectral::{
    frf_h1, frf_iv, spectrum, spectrum_pooled, FrfEstimator, PeakConfig, SpectrumRecord,
    WelchConfig,
};
use flexarm_identify::IdentifyError;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

#[test]
fn pooling_cut_records_equals_welch_on_the_whole() {
    let mut rng = SplitMix64::new(7);
    let l = 256;
    let cfg = WelchConfig::new(l).unwrap().with_overlap(0).unwrap();
    let u = rng.normal_vec(l * 12, 1.0);
    let sys = Sdof::new(rng.range(20.0, 200.0), rng.range(0.02, 0.1), 1.0, 1e-3);
    let mut y = sys.simulate(&u);
    y.iter_mut().for_each(|v| *v += 0.01 * rng.normal());
    let r: Vec<f64> = u.iter().map(|v| v + 0.3 * rng.normal()).collect();
    let whole_h1 = frf_h1(&u, &y, 1000.0, &cfg).unwrap();
    let whole_iv = frf_iv(&r, &u, &y, 1000.0, &cfg).unwrap();
    // Records of 1, 3, 2, 6 segments.
    let cuts = [0, 1, 4, 6, 12];
    let recs = |with_r: bool| -> Vec<SpectrumRecord<'_>> {
        cuts.windows(2)
            .map(|w| SpectrumRecord {
                input: &u[w[0] * l..w[1] * l],
                output: &y[w[0] * l..w[1] * l],
                reference: with_r.then(|| &r[w[0] * l..w[1] * l]),
            })
            .collect()
    };
    let peaks = PeakConfig::default();
    let (h1, rep) = spectrum_pooled(&recs(false), 1000.0, &cfg, &peaks).unwrap();
    assert_eq!(h1.estimator, FrfEstimator::H1);
    assert_eq!((h1.segments, rep.segments), (12, 12));
    let (iv, _) = spectrum_pooled(&recs(true), 1000.0, &cfg, &peaks).unwrap();
    assert_eq!(iv.estimator, FrfEstimator::InstrumentalVariable);
    for k in 1..h1.freq_hz.len() {
        assert!(
            close(h1.response[k].re, whole_h1.response[k].re, 1e-9),
            "bin {k}"
        );
        assert!(
            close(h1.response[k].im, whole_h1.response[k].im, 1e-9),
            "bin {k}"
        );
        assert!(
            close(h1.coherence[k], whole_h1.coherence[k], 1e-9),
            "bin {k}"
        );
        assert!(
            close(iv.response[k].re, whole_iv.response[k].re, 1e-9),
            "bin {k}"
        );
        assert!(
            close(iv.coherence[k], whole_iv.coherence[k], 1e-9),
            "bin {k}"
        );
        let (a, b) = (&iv.input_coherence, &whole_iv.input_coherence);
        assert!(close(a.as_ref().unwrap()[k], b.as_ref().unwrap()[k], 1e-9));
    }
}

#[test]
fn one_record_is_spectrum_and_many_records_find_the_true_mode() {
    for seed in 0..4 {
        let mut rng = SplitMix64::new(40 + seed);
        let (fn_hz, zeta) = (rng.range(30.0, 120.0), rng.range(0.03, 0.08));
        let sys = Sdof::new(fn_hz, zeta, 1.0, 1e-3);
        let cfg = WelchConfig::new(2048).unwrap();
        let peaks = PeakConfig::default();
        let runs: Vec<(Vec<f64>, Vec<f64>)> = (0..6)
            .map(|_| {
                let u = rng.normal_vec(2048 * 4, 1.0);
                let mut y = sys.simulate(&u);
                y.iter_mut().for_each(|v| *v += 0.02 * rng.normal());
                (u, y)
            })
            .collect();
        let one = [SpectrumRecord {
            input: &runs[0].0,
            output: &runs[0].1,
            reference: None,
        }];
        let (f1, r1) = spectrum_pooled(&one, 1000.0, &cfg, &peaks).unwrap();
        let (f2, r2) = spectrum(&runs[0].0, &runs[0].1, None, 1000.0, &cfg, &peaks).unwrap();
        assert_eq!(f1, f2);
        assert_eq!(r1, r2);
        let all: Vec<SpectrumRecord<'_>> = runs
            .iter()
            .map(|(u, y)| SpectrumRecord {
                input: u,
                output: y,
                reference: None,
            })
            .collect();
        let (_, rep) = spectrum_pooled(&all, 1000.0, &cfg, &peaks).unwrap();
        assert_eq!(rep.segments, 6 * 7);
        assert_eq!(rep.resonances.len(), 1, "seed {seed}: {:?}", rep.resonances);
        let m = &rep.resonances[0];
        assert!(
            (m.hz / fn_hz - 1.0).abs() < 0.01,
            "seed {seed}: {} vs {fn_hz}",
            m.hz
        );
        let z = m.zeta.unwrap();
        assert!(
            (z / zeta - 1.0).abs() < 0.2,
            "seed {seed}: zeta {z} vs {zeta}"
        );
    }
}

#[test]
fn refuses_mixed_references_and_short_or_no_records() {
    let cfg = WelchConfig::new(64).unwrap();
    let x = vec![1.0; 128];
    let peaks = PeakConfig::default();
    let recs = [
        SpectrumRecord {
            input: &x,
            output: &x,
            reference: Some(&x),
        },
        SpectrumRecord {
            input: &x,
            output: &x,
            reference: None,
        },
    ];
    assert!(matches!(
        spectrum_pooled(&recs, 100.0, &cfg, &peaks),
        Err(IdentifyError::InvalidSetting {
            name: "reference",
            ..
        })
    ));
    assert!(matches!(
        spectrum_pooled(&[], 100.0, &cfg, &peaks),
        Err(IdentifyError::TooShort {
            name: "records",
            ..
        })
    ));
    let short = [SpectrumRecord {
        input: &x[..32],
        output: &x[..32],
        reference: None,
    }];
    assert!(matches!(
        spectrum_pooled(&short, 100.0, &cfg, &peaks),
        Err(IdentifyError::TooShort {
            len: 32,
            min: 64,
            ..
        })
    ));
}
