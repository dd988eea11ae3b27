//! The odds under noise: the grasp sampled under `[uncertainty]`, each contact perturbed
//! independently, and the fraction of samples that are force-closure (and hold each load),
//! with a Clopper–Pearson interval.
//!
//! Sample i's noise depends only on (seed, i): it is drawn from ChaCha8 seeded with `seed`
//! on stream i, a counter-based generator, so samples can run in any order on any number
//! of threads and the output stays byte-identical. Per contact, in file order, the draws
//! are: the position's (3 spatial, 2 planar), the normal's (2 spatial, 1 planar), then one
//! for μ and one for γ, always all of them whether used or not.

use nalgebra::{Rotation3, Vector3};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use statrs::distribution::{Beta, ContinuousCDF};

use crate::contact::{ContactModel, Space};
use crate::error::Error;
use crate::grasp_map::{self, GraspMap};
use crate::model::{Grasp, Uncertainty};
use crate::quality::{self, Norm, Sections};
use crate::settings::Settings;

/// Summary statistics of a sampled quantity (percentiles interpolate linearly between
/// order statistics).
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    pub mean: f64,
    pub p05: f64,
    pub p50: f64,
    pub p95: f64,
}

/// The odds of one load.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadOdds {
    pub hold_probability: f64,
    pub interval: (f64, f64),
}

/// The report's `robust` object.
#[derive(Debug, Clone, PartialEq)]
pub struct Robust {
    pub samples: usize,
    pub seed: u64,
    pub force_closure_probability: f64,
    /// Two-sided 95 % Clopper–Pearson interval of the probability.
    pub interval: (f64, f64),
    /// Of the samples' margins (those that have one); None when none has.
    pub margin: Option<Stats>,
    pub loads: Vec<LoadOdds>,
    /// Of the samples' ε_L1 (0 for samples that are not force-closure), when asked.
    pub epsilon_l1: Option<Stats>,
}

/// What one sample gave.
#[derive(Clone)]
struct Sample {
    closed: bool,
    margin: Option<f64>,
    holds: Vec<bool>,
    epsilon_l1: Option<f64>,
}

/// Sample the grasp `samples` times under `noise` from `seed`, on the current rayon pool.
pub fn robust(
    grasp: &Grasp,
    noise: &Uncertainty,
    samples: usize,
    seed: u64,
    quality: bool,
    settings: &Settings,
) -> Result<Robust, Error> {
    // Sampled coefficients stay in the ranges a file may give (μ ≤ max_mu, γ ≤ max_mu times
    // the grasp's size max(ℓ, L)), where lognormal noise of large σ would leave them.
    let size = {
        let positions: Vec<_> = grasp.contacts.iter().map(|c| c.position()).collect();
        let (_, spread, coincide) = crate::grasp_map::centroid_and_spread(&positions);
        crate::grasp_map::torsion_size(spread, coincide, grasp.characteristic_length())
    };
    let draw = |i: usize| {
        let g = perturbed(
            grasp,
            noise,
            seed,
            i as u64,
            (settings.max_mu, settings.max_mu * size),
        );
        sample(&g, quality, settings)
    };
    // Without noise every draw is scaled by zero and each sample is the grasp itself: one
    // analysis stands for all (a symmetric grasp's ε alone takes 0.2 s, 1,000 of them
    // minutes).
    let still = noise.position == 0.0 && noise.normal == 0.0 && noise.mu == 0.0;
    let results: Vec<Sample> = if still && samples > 0 {
        vec![draw(0)?; samples]
    } else {
        (0..samples)
            .into_par_iter()
            .map(draw)
            .collect::<Result<_, Error>>()?
    };
    let n = samples;
    let closed = results.iter().filter(|s| s.closed).count();
    let margins: Vec<f64> = results.iter().filter_map(|s| s.margin).collect();
    let loads = (0..grasp.loads.len())
        .map(|l| {
            let held = results.iter().filter(|s| s.holds[l]).count();
            LoadOdds {
                hold_probability: held as f64 / n as f64,
                interval: clopper_pearson(held, n),
            }
        })
        .collect();
    let epsilon_l1 = quality.then(|| {
        let e: Vec<f64> = results.iter().filter_map(|s| s.epsilon_l1).collect();
        stats(&e)
    });
    Ok(Robust {
        samples: n,
        seed,
        force_closure_probability: closed as f64 / n as f64,
        interval: clopper_pearson(closed, n),
        margin: stats(&margins),
        loads,
        epsilon_l1: epsilon_l1.flatten(),
    })
}

/// The grasp with sample `i`'s noise (README, "The odds under noise"); sampled μ are held
/// in [1e-100, `max_mu`] and γ in [1e-100, `max_gamma`].
pub fn perturbed(
    grasp: &Grasp,
    noise: &Uncertainty,
    seed: u64,
    i: u64,
    (max_mu, max_gamma): (f64, f64),
) -> Grasp {
    const LEAST: f64 = 1e-100;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(i);
    let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
    let mut out = grasp.clone();
    for c in &mut out.contacts {
        let r = *c.pose.rotation.matrix();
        match grasp.space {
            Space::Spatial => {
                let dp = Vector3::new(g(), g(), g()) * noise.position;
                c.pose.translation.vector += dp;
                let (g1, g2) = (g(), g());
                let omega = (r.column(0) * g1 + r.column(1) * g2) * noise.normal;
                c.pose.rotation = Rotation3::new(omega) * c.pose.rotation;
            }
            Space::Planar => {
                let dp = Vector3::new(g(), g(), 0.0) * noise.position;
                c.pose.translation.vector += dp;
                let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), noise.normal * g());
                c.pose.rotation = turn * c.pose.rotation;
            }
        }
        let (gm, gg) = (g(), g());
        let mu_of = |mu: f64| (mu * (noise.mu * gm).exp()).clamp(LEAST, max_mu);
        let gamma_of = |gamma: f64| (gamma * (noise.mu * gg).exp()).clamp(LEAST, max_gamma);
        c.model = match c.model {
            ContactModel::Frictionless => ContactModel::Frictionless,
            ContactModel::PlanarFriction { mu } => ContactModel::PlanarFriction { mu: mu_of(mu) },
            ContactModel::PointFriction { mu } => ContactModel::PointFriction { mu: mu_of(mu) },
            ContactModel::SoftFinger { mu, gamma } => ContactModel::SoftFinger {
                mu: mu_of(mu),
                gamma: gamma_of(gamma),
            },
        };
    }
    out
}

fn sample(grasp: &Grasp, quality: bool, settings: &Settings) -> Result<Sample, Error> {
    let map = GraspMap::new(grasp)?;
    let rank = grasp_map::rank(&map, settings);
    let closure = crate::closure::closure(&map, &rank, settings)?;
    let closed = closure.force_closure();
    let holds = crate::loads::loads(grasp, &map, &rank, closed, settings)?
        .iter()
        .map(|h| h.holds())
        .collect();
    let epsilon_l1 = quality.then(|| {
        if closed {
            quality::epsilon(&map, Sections::Exact, Norm::L1, &settings.epsilon).value
        } else {
            0.0
        }
    });
    Ok(Sample {
        closed,
        margin: closure.margin,
        holds,
        epsilon_l1,
    })
}

/// The two-sided 95 % Clopper–Pearson interval of k successes in n trials:
/// [Beta(0.025; k, n − k + 1), Beta(0.975; k + 1, n − k)], with 0 and 1 at the ends.
pub fn clopper_pearson(k: usize, n: usize) -> (f64, f64) {
    let quantile = |p: f64, a: usize, b: usize| {
        Beta::new(a as f64, b as f64).map_or(f64::NAN, |beta| beta.inverse_cdf(p))
    };
    let lower = if k == 0 {
        0.0
    } else {
        quantile(0.025, k, n - k + 1)
    };
    let upper = if k == n {
        1.0
    } else {
        quantile(0.975, k + 1, n - k)
    };
    (lower, upper)
}

/// Mean and the 5th, 50th and 95th percentiles (linear between order statistics).
fn stats(values: &[f64]) -> Option<Stats> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let at = |q: f64| {
        let x = q * (v.len() - 1) as f64;
        let (i, t) = (x.floor() as usize, x.fract());
        if i + 1 < v.len() {
            v[i] + t * (v[i + 1] - v[i])
        } else {
            v[i]
        }
    };
    Some(Stats {
        mean: v.iter().sum::<f64>() / v.len() as f64,
        p05: at(0.05),
        p50: at(0.5),
        p95: at(0.95),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clopper_pearson_matches_known_values() {
        // k = 0 of 10: upper = 1 − 0.025^(1/10) = 0.30850 (closed form for k = 0).
        let (lo, hi) = clopper_pearson(0, 10);
        assert_eq!(lo, 0.0);
        assert!((hi - (1.0 - 0.025f64.powf(0.1))).abs() < 1e-9, "{hi}");
        // k = n: the mirror image.
        let (lo, hi) = clopper_pearson(10, 10);
        assert!((lo - 0.025f64.powf(0.1)).abs() < 1e-9 && hi == 1.0);
        // 5 of 10: [0.187086, 0.812914] (tabulated).
        let (lo, hi) = clopper_pearson(5, 10);
        assert!(
            (lo - 0.187086).abs() < 1e-6 && (hi - 0.812914).abs() < 1e-6,
            "{lo} {hi}"
        );
    }

    #[test]
    fn percentiles_interpolate() {
        let s = stats(&[4.0, 1.0, 3.0, 2.0, 5.0]).unwrap();
        assert_eq!((s.mean, s.p50), (3.0, 3.0));
        assert!((s.p05 - 1.2).abs() < 1e-12 && (s.p95 - 4.8).abs() < 1e-12);
        assert!(stats(&[]).is_none());
    }
}
