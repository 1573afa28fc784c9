//! Spectral estimation against closed forms: white and AR(1) PSDs, Welch variance, delay
//! phase, resonances of discretised second-order systems, and the closed-loop bias of H1.

mod common;

use common::{median, variance, Sdof};
use flexarm_identify::rng::SplitMix64;
use flexarm_identify::spectral::{
    coherence, find_resonances_frf, find_resonances_psd, frf_h1, frf_iv, spectrum, welch_csd,
    welch_psd, DampingMethod, Detrend, FrfEstimator, PeakConfig, WelchConfig,
};
use flexarm_identify::IdentifyError;

#[test]
fn white_noise_level_and_welch_variance() {
    for seed in 0..8 {
        let mut rng = SplitMix64::new(seed);
        let sigma = rng.log_range(0.01, 100.0);
        let fs = rng.range(100.0, 5000.0);
        let cfg = WelchConfig::new(256).unwrap();
        let x = rng.normal_vec(256 * 200, sigma);
        let psd = welch_psd(&x, fs, &cfg).unwrap();
        let expect = 2.0 * sigma * sigma / fs;
        let inner = &psd.density[1..psd.density.len() - 1];
        let ratios: Vec<f64> = inner.iter().map(|d| d / expect).collect();
        let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
        // Mean over 127 bins of ~400 segments: standard error ~ 0.5 %.
        assert!((mean - 1.0).abs() < 0.02, "seed {seed}: mean ratio {mean}");
        // Welch (1967): variance of a 50 %-overlap Hann average is (1 + 2 ρ²) / K with
        // ρ = 1/6 (the window's overlap correlation), so the relative std is sqrt(1.0556 / K).
        let k = psd.segments as f64;
        let rel_std = variance(&ratios).sqrt();
        let theory = (1.0 + 2.0 / 36.0) / k;
        let theory = theory.sqrt();
        assert!(
            (rel_std / theory - 1.0).abs() < 0.2,
            "seed {seed}: rel std {rel_std} vs {theory}"
        );
        // DC and Nyquist are not doubled: half the one-sided level (constant detrend
        // removes DC, so only Nyquist is checked).
        let nyq = psd.density.last().unwrap() / expect;
        assert!(nyq < 1.0, "nyquist ratio {nyq}");
        assert_eq!(psd.freq_hz[1], fs / 256.0);
    }
}

#[test]
fn ar1_process_matches_analytic_psd_and_parseval() {
    for seed in 0..6 {
        let mut rng = SplitMix64::new(100 + seed);
        let a = rng.range(-0.9, 0.9);
        let sigma = rng.range(0.5, 2.0);
        let fs = 1000.0;
        let e = rng.normal_vec(1 << 17, sigma);
        let mut x = vec![0.0; e.len()];
        for n in 1..e.len() {
            x[n] = a * x[n - 1] + e[n];
        }
        let cfg = WelchConfig::new(1024).unwrap();
        let psd = welch_psd(&x, fs, &cfg).unwrap();
        let mut worst: f64 = 0.0;
        let mut mean_ratio = 0.0;
        let nb = psd.freq_hz.len();
        for k in 1..nb - 1 {
            let w = std::f64::consts::TAU * psd.freq_hz[k] / fs;
            let den = 1.0 - 2.0 * a * w.cos() + a * a;
            let expect = 2.0 * sigma * sigma / fs / den;
            let r = psd.density[k] / expect;
            mean_ratio += r / (nb - 2) as f64;
            worst = worst.max((r - 1.0).abs());
        }
        // ~255 segments: per-bin relative std 6.4 %; 5.5 sigma bound over 511 bins.
        assert!(
            (mean_ratio - 1.0).abs() < 0.02,
            "seed {seed} a={a}: mean ratio {mean_ratio}"
        );
        assert!(
            worst < 0.36,
            "seed {seed} a={a}: worst bin deviation {worst}"
        );
        // Parseval: the integral of the density is the variance σ²/(1 − a²).
        let df = psd.freq_hz[1];
        let integral: f64 = psd.density.iter().sum::<f64>() * df;
        let var_theory = sigma * sigma / (1.0 - a * a);
        assert!(
            (integral / var_theory - 1.0).abs() < 0.05,
            "seed {seed}: ∫S df = {integral}, σ²/(1−a²) = {var_theory}"
        );
    }
}

#[test]
fn sine_power_and_linear_detrend() {
    let fs = 1000.0;
    let amp = 3.0;
    let f0 = 62.5; // on a bin of a 1024-sample segment
    let n = 1 << 15;
    // A large ramp that linear detrending must remove.
    let x: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / fs;
            amp * (std::f64::consts::TAU * f0 * t).sin() + 50.0 * t
        })
        .collect();
    let cfg = WelchConfig::new(1024)
        .unwrap()
        .with_detrend(Detrend::Linear);
    let psd = welch_psd(&x, fs, &cfg).unwrap();
    let df = psd.freq_hz[1];
    let total: f64 = psd.density.iter().sum::<f64>() * df;
    // A sine has mean power A²/2.
    assert!(
        (total / (amp * amp / 2.0) - 1.0).abs() < 0.01,
        "power {total}"
    );
    let peak = psd
        .density
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap()
        .0;
    assert_eq!(psd.freq_hz[peak], f0);
    // Without detrending the ramp leaks into low bins.
    let raw = welch_psd(
        &x,
        fs,
        &WelchConfig::new(1024).unwrap().with_detrend(Detrend::None),
    )
    .unwrap();
    assert!(raw.density[1] > 1e3 * psd.density[1]);
}

#[test]
fn csd_of_delay_has_linear_phase_and_unit_coherence() {
    let mut rng = SplitMix64::new(9);
    let fs = 2000.0;
    let d = 3usize;
    let x = rng.normal_vec(1 << 16, 1.0);
    let y: Vec<f64> = (0..x.len())
        .map(|i| if i >= d { 2.0 * x[i - d] } else { 0.0 })
        .collect();
    let cfg = WelchConfig::new(512).unwrap();
    let csd = welch_csd(&x, &y, fs, &cfg).unwrap();
    let psd = welch_psd(&x, fs, &cfg).unwrap();
    let coh = coherence(&x, &y, fs, &cfg).unwrap();
    let selfcsd = welch_csd(&x, &x, fs, &cfg).unwrap();
    for k in 1..csd.freq_hz.len() - 1 {
        assert!((selfcsd.density[k].re - psd.density[k]).abs() < 1e-12 * psd.density[k]);
        assert!(selfcsd.density[k].im.abs() < 1e-12 * psd.density[k]);
        let expect_phase = -std::f64::consts::TAU * csd.freq_hz[k] * d as f64 / fs;
        let dphi = (csd.density[k].arg() - expect_phase + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        assert!(dphi.abs() < 0.05, "bin {k}: phase error {dphi}");
        // A 3-sample shift in a 512-sample window loses ~1 % coherence (misalignment).
        assert!(
            coh.density[k] > 0.97,
            "bin {k}: coherence {}",
            coh.density[k]
        );
    }
    let frf = frf_h1(&x, &y, fs, &cfg).unwrap();
    let mags = frf.magnitude();
    let mut m: Vec<f64> = mags[1..mags.len() - 1].to_vec();
    assert!((median(&mut m) - 2.0).abs() < 0.05);
}

/// Random (f_n, ζ) per seed, white input, output noise: H1 + resonance finder recovers them.
#[test]
fn second_order_resonance_recovered_from_frf_and_psd() {
    let fs = 1000.0;
    let cfg = WelchConfig::new(16384).unwrap();
    let n = 16 * 16384;
    let mut worst_f: f64 = 0.0;
    let mut worst_z: f64 = 0.0;
    let mut worst_zp: f64 = 0.0;
    for seed in 0..12 {
        let mut rng = SplitMix64::new(1000 + seed);
        let fn_hz = rng.range(30.0, 150.0);
        let zeta = rng.log_range(0.01, 0.05);
        let gain = rng.log_range(0.1, 10.0);
        let sys = Sdof::new(fn_hz, zeta, gain, 1.0 / fs);
        let u = rng.normal_vec(n, 1.0);
        let clean = sys.simulate(&u);
        let noise_sd = 0.2 * variance(&clean).sqrt();
        let y: Vec<f64> = clean.iter().map(|v| v + noise_sd * rng.normal()).collect();
        let frf = frf_h1(&u, &y, fs, &cfg).unwrap();
        let modes = find_resonances_frf(&frf, &PeakConfig::default());
        assert_eq!(
            modes.len(),
            1,
            "seed {seed}: fn {fn_hz} zeta {zeta} {modes:?}"
        );
        let m = &modes[0];
        let ef = (m.hz / fn_hz - 1.0).abs();
        let ez = (m
            .zeta
            .unwrap_or_else(|| panic!("seed {seed}: fn {fn_hz} zeta {zeta} {m:?}"))
            / zeta
            - 1.0)
            .abs();
        assert_eq!(m.damping_method, DampingMethod::SdofFit);
        assert!(ef < 0.003, "seed {seed}: f {} vs {fn_hz}", m.hz);
        assert!(ez < 0.10, "seed {seed}: zeta {:?} vs {zeta}", m.zeta);
        assert!(m.coherence.unwrap() > 0.9);
        worst_f = worst_f.max(ef);
        worst_z = worst_z.max(ez);
        // The output PSD alone (white input, so ∝ |G|²): half-power bandwidth.
        let psd = welch_psd(&clean, fs, &cfg).unwrap();
        let pm = find_resonances_psd(&psd, &PeakConfig::default());
        assert_eq!(pm.len(), 1, "seed {seed}: {pm:?}");
        let ezp = (pm[0].zeta.unwrap() / zeta - 1.0).abs();
        assert!(
            (pm[0].hz / fn_hz - 1.0).abs() < 0.005,
            "seed {seed}: psd f {}",
            pm[0].hz
        );
        assert_eq!(pm[0].damping_method, DampingMethod::PowerFit);
        assert!(
            ezp < 0.20,
            "seed {seed}: psd zeta {:?} vs {zeta}",
            pm[0].zeta
        );
        worst_zp = worst_zp.max(ezp);
    }
    eprintln!(
        "SDOF recovery over 12 seeds: worst |Δf/f| = {worst_f:.2e}, worst |Δζ/ζ| (SDOF fit) = \
         {worst_z:.3}, worst |Δζ/ζ| (PSD half-power) = {worst_zp:.3}"
    );
}

#[test]
fn two_modes_found_without_spurious_peaks() {
    let fs = 1000.0;
    let mut rng = SplitMix64::new(77);
    let m1 = Sdof::new(23.7, 0.02, 1.0, 1.0 / fs);
    let m2 = Sdof::new(82.4, 0.015, -0.3, 1.0 / fs);
    let n = 1 << 18;
    let u = rng.normal_vec(n, 1.0);
    let y1 = m1.simulate(&u);
    let y2 = m2.simulate(&u);
    let y: Vec<f64> = y1
        .iter()
        .zip(&y2)
        .map(|(a, b)| a + b + 0.05 * rng.normal())
        .collect();
    let frf = frf_h1(&u, &y, fs, &WelchConfig::new(16384).unwrap()).unwrap();
    let modes = find_resonances_frf(&frf, &PeakConfig::default());
    assert_eq!(modes.len(), 2, "{modes:?}");
    assert!(
        (modes[0].hz - 23.7).abs() < 0.1 && (modes[1].hz - 82.4).abs() < 0.2,
        "{modes:?}"
    );
    assert!(
        (modes[0].zeta.unwrap() / 0.02 - 1.0).abs() < 0.15,
        "{modes:?}"
    );
    assert!(
        (modes[1].zeta.unwrap() / 0.015 - 1.0).abs() < 0.15,
        "{modes:?}"
    );
    let json = serde_json::to_value(&modes[0]).unwrap();
    assert!(json["hz"].is_f64() && json["zeta"].is_f64() && json["coherence"].is_f64());
}

/// Closed loop u = C (r − y), y = G u + v with white r and v of equal variance.
/// Theory (Ljung §13.5): H1 → (G Φ_r − Φ_v / C) / (Φ_r + Φ_v), i.e. halfway to −1/C here,
/// while S_ry / S_ru → G.
#[test]
fn closed_loop_h1_is_biased_toward_minus_inverse_controller_iv_is_not() {
    let fs = 1000.0;
    let g = Sdof::new(40.0, 0.05, 1.0, 1.0 / fs);
    let kp = 0.5; // C = kp; loop gain at resonance 0.5 · 10 = 5, stable with ZOH delay? checked below
    let mut rng = SplitMix64::new(4242);
    let n = 1 << 20;
    let (sr, sv) = (1.0, 1.0);
    let r = rng.normal_vec(n, sr);
    let v = rng.normal_vec(n, sv);
    let (mut u, mut y) = (vec![0.0; n], vec![0.0; n]);
    let mut x = [0.0, 0.0];
    for k in 0..n {
        y[k] = g.gain * x[0] + v[k];
        u[k] = kp * (r[k] - y[k]);
        x = g.step(x, u[k]);
    }
    assert!(y.iter().all(|v| v.abs() < 1e3), "loop must be stable");
    let cfg = WelchConfig::new(2048).unwrap();
    let h1 = frf_h1(&u, &y, fs, &cfg).unwrap();
    let iv = frf_iv(&r, &u, &y, fs, &cfg).unwrap();
    let (mut e_h1, mut e_iv, mut e_th) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..h1.freq_hz.len() {
        let f = h1.freq_hz[k];
        if !(2.0..=60.0).contains(&f) {
            continue;
        }
        let (gr, gi) = g.response(f);
        let gmag = (gr * gr + gi * gi).sqrt();
        let theory = (
            (gr * sr * sr - sv * sv / kp) / (sr * sr + sv * sv),
            gi * sr * sr / (sr * sr + sv * sv),
        );
        let d = |h: rustfft::num_complex::Complex64, t: (f64, f64)| {
            ((h.re - t.0).powi(2) + (h.im - t.1).powi(2)).sqrt()
        };
        e_h1.push(d(h1.response[k], (gr, gi)) / gmag);
        e_iv.push(d(iv.response[k], (gr, gi)) / gmag);
        let tmag = (theory.0.powi(2) + theory.1.powi(2)).sqrt();
        e_th.push(d(h1.response[k], theory) / tmag);
    }
    let (m_h1, m_iv, m_th) = (median(&mut e_h1), median(&mut e_iv), median(&mut e_th));
    eprintln!(
        "closed loop (C = {kp}, Φv/Φr = 1), 2–60 Hz: median |H1 − G|/|G| = {m_h1:.3}, \
         median |H_IV − G|/|G| = {m_iv:.3}, median |H1 − H1_theory|/|H1_theory| = {m_th:.3}"
    );
    assert!(m_h1 > 0.5, "H1 should be strongly biased: {m_h1}");
    // Random error with 1023 segments: a few % (it halves with 4x the data, the bias of H1
    // does not).
    assert!(m_iv < 0.07, "IV should be consistent: {m_iv}");
    assert!(
        m_th < 0.08,
        "H1 should follow the closed-loop bias formula: {m_th}"
    );
    // Below resonance |G| ≈ 1 and −1/C = −2: H1 ≈ (1 − 2)/2 = −0.5 at low frequency.
    let k5 = h1.freq_hz.iter().position(|&f| f >= 5.0).unwrap();
    assert!(
        (h1.response[k5].re + 0.5).abs() < 0.1,
        "H1(5 Hz) = {}",
        h1.response[k5]
    );
    let modes = find_resonances_frf(&iv, &PeakConfig::default());
    assert!(modes.iter().any(|m| (m.hz - 40.0).abs() < 0.5), "{modes:?}");
    // The `spectrum` entry point picks the IV estimator when given the reference.
    let (_, report) = spectrum(&u, &y, Some(&r), fs, &cfg, &PeakConfig::default()).unwrap();
    assert_eq!(report.estimator, FrfEstimator::InstrumentalVariable);
    let main = report
        .resonances
        .iter()
        .max_by(|a, b| a.peak_value.total_cmp(&b.peak_value))
        .unwrap();
    assert!((main.hz - 40.0).abs() < 0.5, "{report:?}");
    assert!((main.zeta.unwrap() / 0.05 - 1.0).abs() < 0.25, "{report:?}");
    let (_, biased) = spectrum(&u, &y, None, fs, &cfg, &PeakConfig::default()).unwrap();
    let bmain = biased
        .resonances
        .iter()
        .max_by(|a, b| a.peak_value.total_cmp(&b.peak_value));
    eprintln!(
        "closed-loop resonance (truth 40 Hz, zeta 0.05, |G| peak 10): IV {:.2} Hz zeta {:.4} \
         peak {:.2}; H1 {:?}",
        main.hz,
        main.zeta.unwrap(),
        main.peak_value,
        bmain.map(|m| (m.hz, m.zeta, m.peak_value))
    );
    let json = serde_json::to_value(&report).unwrap();
    assert_eq!(json["fs_hz"], 1000.0);
    assert!(json["resonances"][0]["hz"].is_f64());
    assert_eq!(json["estimator"], "instrumental_variable");
}

#[test]
fn bad_input_is_an_error_naming_the_signal() {
    let cfg = WelchConfig::new(64).unwrap();
    let short = vec![0.0; 10];
    assert!(matches!(
        welch_psd(&short, 100.0, &cfg),
        Err(IdentifyError::TooShort {
            name: "x",
            len: 10,
            min: 64
        })
    ));
    let mut x = vec![0.0; 200];
    x[17] = f64::NAN;
    assert!(matches!(
        welch_psd(&x, 100.0, &cfg),
        Err(IdentifyError::NonFinite {
            name: "x",
            index: 17,
            ..
        })
    ));
    let y = vec![0.0; 199];
    assert!(matches!(
        frf_h1(&vec![0.0; 200], &y, 100.0, &cfg),
        Err(IdentifyError::LengthMismatch { .. })
    ));
    assert!(welch_psd(&vec![0.0; 200], -1.0, &cfg).is_err());
    assert!(WelchConfig::new(4).is_err());
    assert!(WelchConfig::new(64).unwrap().with_overlap(64).is_err());
    let auto = WelchConfig::for_record(10_000, 8).unwrap();
    assert!(auto.segments_for(10_000) >= 8, "{auto:?}");
}
