//! The wind model against its definitions: the 1-cosine gust at its samples, and Dryden
//! turbulence measured from a long seeded run — each component's variance against σ² and its power
//! spectral density (Welch: Hann-windowed periodograms, averaged over segments and over the bins
//! of each sixth of a decade) against the spec's analytic spectrum over two decades around its
//! corner frequency.
#![allow(clippy::unwrap_used)] // a failed unwrap is a failed test

use plant::wind::{Dryden, Gust, Wind, WindSettings};
use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

#[test]
fn the_gust_is_the_one_minus_cosine_at_its_samples() {
    let g = Gust {
        start: 2.0,
        length: 1.5,
        velocity: [4.0, -2.0, 1.0],
        returns: false,
    };
    let close = |a: [f64; 3], b: [f64; 3]| {
        a.iter()
            .zip(&b)
            .all(|(x, y)| (x - y).abs() <= 1e-15 * y.abs().max(1.0))
    };
    // Before, at the start: calm. A quarter, a half, all of the way: (1 − cos)/2 = (2 − √2)/4, 1/2, 1.
    assert_eq!(g.at(1.0), [0.0; 3]);
    assert_eq!(g.at(2.0), [0.0; 3]);
    let quarter = (2.0 - 2f64.sqrt()) / 4.0;
    assert!(close(g.at(2.375), [4.0 * quarter, -2.0 * quarter, quarter]));
    assert!(close(g.at(2.75), [2.0, -1.0, 0.5]));
    assert!(close(g.at(3.5), [4.0, -2.0, 1.0]));
    assert_eq!(g.at(100.0), [4.0, -2.0, 1.0]);
    // The full shape falls back the same way and ends calm.
    let back = Gust { returns: true, ..g };
    assert!(close(back.at(4.25), [2.0, -1.0, 0.5]));
    assert_eq!(back.at(5.0), [0.0; 3]);
    assert_eq!(back.at(9.0), [0.0; 3]);
    // At the plant's 1 kHz samples: every sample on the shape (the sample times as a scenario
    // makes them, k·h).
    for k in 0..=4000u32 {
        let t = f64::from(k) * 1e-3;
        let x = ((t - 2.0) / 1.5).clamp(0.0, 1.0);
        let want = 0.5 * (1.0 - (std::f64::consts::PI * x).cos());
        assert!((g.at(t)[0] - 4.0 * want).abs() <= 1e-14, "t = {t}");
    }
}

/// Light turbulence (W₂₀ = 7.7 m/s, 15 kt) at 20 ft, 10 m/s through it.
fn light() -> Dryden {
    Dryden {
        wind_at_6m: 7.7,
        altitude: 6.096,
        airspeed: 10.0,
    }
}

/// The run every spectral test measures: `segments` × `n` samples every `h` s, north-bound steady
/// wind (so u is north, v east, w down).
fn samples(d: Dryden, h: f64, n: usize, segments: usize, seed: u64) -> [Vec<f64>; 3] {
    let settings = WindSettings {
        steady: [7.7, 0.0, 0.0],
        gusts: Vec::new(),
        dryden: Some(d),
        ..Default::default()
    };
    let mut w = Wind::new(settings, h, seed).unwrap();
    let mut out = [Vec::new(), Vec::new(), Vec::new()];
    for _ in 0..n * segments {
        let v = w.turbulence();
        for a in 0..3 {
            out[a].push(v[a]);
        }
        w.advance();
    }
    out
}

#[test]
fn dryden_variances_are_the_intensities_squared() {
    let d = light();
    let sigma = d.intensities();
    let x = samples(d, 0.05, 1 << 16, 50, 7);
    for a in 0..3 {
        let n = x[a].len() as f64;
        let mean = x[a].iter().sum::<f64>() / n;
        let var = x[a].iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        let ratio = var / sigma[a].powi(2);
        eprintln!(
            "axis {a}: σ {:.4} m/s, measured variance / σ² = {ratio:.4}",
            sigma[a]
        );
        assert!((ratio - 1.0).abs() < 0.05, "axis {a}: variance / σ² = {ratio}");
    }
}

#[test]
fn dryden_spectra_are_the_specs_within_one_decibel_over_two_decades() {
    let d = light();
    let (h, n, segments) = (0.05, 1usize << 16, 200);
    let x = samples(d, h, n, segments, 11);
    let fft = FftPlanner::<f64>::new().plan_fft_forward(n);
    // Hann window; Φ(ω_k) = h |X_k|² / (π Σ w²), one-sided in ω like the spec's.
    let w: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos())
        .collect();
    let norm = h / (std::f64::consts::PI * w.iter().map(|v| v * v).sum::<f64>());
    let dw = 2.0 * std::f64::consts::PI / (n as f64 * h);
    let lengths = d.scale_lengths();
    for a in 0..3 {
        let mut psd = vec![0.0; n / 2];
        for seg in x[a].chunks_exact(n) {
            let mut buf: Vec<Complex<f64>> = seg
                .iter()
                .zip(&w)
                .map(|(v, w)| Complex::new(v * w, 0.0))
                .collect();
            fft.process(&mut buf);
            for (p, c) in psd.iter_mut().zip(&buf) {
                *p += c.norm_sqr() * norm / segments as f64;
            }
        }
        // Two decades around the corner V/L, in bands a sixth of a decade wide.
        let corner = d.airspeed / lengths[a];
        let mut worst: f64 = 0.0;
        for b in 0..12 {
            let lo = corner / 10.0 * 10f64.powf(b as f64 / 6.0);
            let hi = lo * 10f64.powf(1.0 / 6.0);
            let bins: Vec<usize> = (1..n / 2)
                .filter(|k| (lo..hi).contains(&(*k as f64 * dw)))
                .collect();
            assert!(
                bins.len() >= 4,
                "axis {a}: band {lo:.4}-{hi:.4} rad/s has {} bins",
                bins.len()
            );
            let measured: f64 = bins.iter().map(|k| psd[*k]).sum::<f64>() / bins.len() as f64;
            let analytic: f64 =
                bins.iter().map(|k| d.spectrum(a, *k as f64 * dw)).sum::<f64>() / bins.len() as f64;
            let db = 10.0 * (measured / analytic).log10();
            worst = worst.max(db.abs());
            assert!(db.abs() <= 1.0, "axis {a}: {db:.2} dB at {lo:.4}-{hi:.4} rad/s");
        }
        eprintln!("axis {a}: corner {corner:.3} rad/s, worst band {worst:.2} dB");
    }
}

#[test]
fn the_same_seed_gives_the_same_bits_and_a_snapshot_continues_them() {
    let settings = WindSettings {
        steady: [3.0, 4.0, 0.0],
        gusts: vec![Gust {
            start: 0.5,
            length: 0.2,
            velocity: [0.0, 2.0, -1.0],
            returns: true,
        }],
        dryden: Some(light()),
        ..Default::default()
    };
    let mut a = Wind::new(settings.clone(), 1e-3, 42).unwrap();
    let mut b = Wind::new(settings.clone(), 1e-3, 42).unwrap();
    let mut other = Wind::new(settings, 1e-3, 43).unwrap();
    let mut copy = None;
    for k in 0..2000u32 {
        let t = f64::from(k) * 1e-3;
        assert_eq!(a.velocity(t).map(f64::to_bits), b.velocity(t).map(f64::to_bits));
        if k == 700 {
            copy = Some(serde_json::from_str::<Wind>(&serde_json::to_string(&a).unwrap()).unwrap());
        }
        a.advance();
        b.advance();
        other.advance();
    }
    assert_ne!(
        a.turbulence(),
        other.turbulence(),
        "another seed, other turbulence"
    );
    // From the snapshot at step 700, the same 1,300 samples.
    let mut c = copy.unwrap();
    let mut d = Wind::new(a.settings().clone(), 1e-3, 42).unwrap();
    for _ in 0..700 {
        d.advance();
    }
    for _ in 0..1300 {
        assert_eq!(c.turbulence().map(f64::to_bits), d.turbulence().map(f64::to_bits));
        c.advance();
        d.advance();
    }
}

#[test]
fn bad_wind_settings_are_refused_naming_the_key() {
    let cases: [(WindSettings, &str); 4] = [
        (
            WindSettings {
                steady: [f64::NAN, 0.0, 0.0],
                ..Default::default()
            },
            "wind.steady",
        ),
        (
            WindSettings {
                gusts: vec![Gust {
                    start: 0.0,
                    length: 0.0,
                    velocity: [1.0; 3],
                    returns: false,
                }],
                ..Default::default()
            },
            "gust.length",
        ),
        (
            WindSettings {
                dryden: Some(Dryden {
                    altitude: 400.0,
                    ..light()
                }),
                ..Default::default()
            },
            "dryden.altitude",
        ),
        (
            WindSettings {
                dryden: Some(Dryden {
                    airspeed: 0.0,
                    ..light()
                }),
                ..Default::default()
            },
            "dryden.airspeed",
        ),
    ];
    for (s, key) in cases {
        let e = Wind::new(s, 1e-3, 1).unwrap_err().to_string();
        assert!(e.contains(key), "{e}");
    }
    assert!(WindSettings::default().is_calm());
}
