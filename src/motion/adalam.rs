//! Local affine consistency of feature matches after AdaLAM (Cavalli et al., "Handcrafted
//! Outlier Detection Revisited", ECCV 2020; kornia's `match_adalam` is the reference
//! implementation), which DC-MOT runs before its RANSAC homography:
//! - seeds: mutual nearest-neighbour matches with a ratio below 0.8 that are the most
//!   distinctive (lowest ratio) within R = sqrt(area / (pi area_ratio)) in the previous frame;
//! - neighbourhoods: the matches within `search_expansion` x R of a seed in both frames whose
//!   orientation change agrees with the seed's within 30 degrees;
//! - verification: per neighbourhood, RANSAC affine hypotheses through the seed and two other
//!   matches, each scored a contrario: with residuals in units of the neighbourhood radius, the
//!   inliers are the k nearest for the largest k whose count (less the three sample matches)
//!   is at least `min_inliers` and `min_confidence` x n x r_k^2 (that many times denser than n
//!   uniformly scattered matches would be); the best hypothesis is refitted on its inliers.
//!
//! Not carried over: the scale-rate test (one pyramid level here) and kornia's windowed
//! eligibility refinement.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::orb::{Feature, Match};
use super::robust::{self, Pair};

/// AdaLAM's settings, with kornia's defaults (`get_adalam_default_config`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdalamParams {
    /// Image area over seed-disc area: R = sqrt(area / (pi area_ratio)).
    pub area_ratio: f64,
    /// Neighbourhoods reach `search_expansion` x R from their seed, in both frames.
    pub search_expansion: f64,
    /// Largest difference between a match's orientation change and its seed's (radians).
    pub orientation_difference: f32,
    pub ransac_iterations: usize,
    pub min_inliers: usize,
    pub min_confidence: f64,
    /// Seeds have a distance ratio (first / second nearest) below this.
    pub seed_ratio: f32,
}

impl Default for AdalamParams {
    fn default() -> Self {
        Self {
            area_ratio: 100.0,
            search_expansion: 4.0,
            orientation_difference: 30f32.to_radians(),
            ransac_iterations: 128,
            min_inliers: 6,
            min_confidence: 200.0,
            seed_ratio: 0.8,
        }
    }
}

/// The a-contrario support of one hypothesis: its inliers' count past the sample, its
/// confidence, and the squared residual radius that bounds them.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Support {
    evidence: usize,
    confidence: f64,
    radius_sq: f64,
}

/// `squared`: the squared residuals (the a-contrario test compares areas, so no root is taken).
fn support(squared: &mut [f64], p: &AdalamParams) -> Option<Support> {
    let n = squared.len() as f64;
    squared.sort_by(f64::total_cmp);
    let mut best = None;
    for (k, &r2) in squared.iter().enumerate() {
        let evidence = (k + 1).saturating_sub(3);
        let area = r2.max(f64::EPSILON);
        if evidence >= p.min_inliers && evidence as f64 >= p.min_confidence * n * area {
            best = Some(Support {
                evidence,
                confidence: evidence as f64 / (n * area),
                radius_sq: r2,
            });
        }
    }
    best
}

fn distance_sq(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)
}

/// The matches some locally consistent neighbourhood explains, in `matches`' order.
pub fn filter(
    prev: &[Feature],
    curr: &[Feature],
    matches: &[Match],
    w: usize,
    h: usize,
    p: &AdalamParams,
    rng: &mut ChaCha8Rng,
) -> Vec<Match> {
    let radius = ((w * h) as f64 / p.area_ratio / std::f64::consts::PI).sqrt();
    let reach = p.search_expansion * radius;
    let ratio = |m: &Match| m.distance as f32 / m.second.max(1) as f32;
    let points: Vec<Pair> = matches
        .iter()
        .map(|m| {
            let (a, b) = (&prev[m.prev], &curr[m.curr]);
            ((a.x as f64, a.y as f64), (b.x as f64, b.y as f64))
        })
        .collect();
    let turn: Vec<f32> = matches
        .iter()
        .map(|m| curr[m.curr].angle - prev[m.prev].angle)
        .collect();
    let near = |a: (f64, f64), b: (f64, f64), r: f64| distance_sq(a, b) < r * r;
    let candidates: Vec<usize> = (0..matches.len())
        .filter(|&i| matches[i].mutual && ratio(&matches[i]) < p.seed_ratio)
        .collect();
    let seeds: Vec<usize> = candidates
        .iter()
        .copied()
        .filter(|&i| {
            candidates.iter().all(|&j| {
                j == i
                    || !near(points[i].0, points[j].0, radius)
                    || ratio(&matches[j]) > ratio(&matches[i])
                    || (ratio(&matches[j]) == ratio(&matches[i]) && j > i)
            })
        })
        .collect();
    let mut kept = vec![false; matches.len()];
    let mut residuals = Vec::new();
    for s in seeds {
        let members: Vec<usize> = (0..matches.len())
            .filter(|&j| {
                near(points[j].0, points[s].0, reach)
                    && near(points[j].1, points[s].1, reach)
                    && angle_between(turn[j], turn[s]) < p.orientation_difference
            })
            .collect();
        if members.len() < p.min_inliers + 3 {
            continue;
        }
        // Seed-centred, in units of the neighbourhood radius.
        let local: Vec<Pair> = members
            .iter()
            .map(|&j| {
                let ((x, y), (u, v)) = points[j];
                let ((sx, sy), (su, sv)) = points[s];
                (
                    ((x - sx) / reach, (y - sy) / reach),
                    ((u - su) / reach, (v - sv) / reach),
                )
            })
            .collect();
        let seed_at = members.iter().position(|&j| j == s).unwrap_or(0);
        let score = |m: &super::Affine, residuals: &mut Vec<f64>| {
            residuals.clear();
            residuals.extend(
                local
                    .iter()
                    .map(|&(a, b)| distance_sq(robust::apply(m, a), b)),
            );
            support(residuals, p)
        };
        let mut best: Option<(super::Affine, Support)> = None;
        for _ in 0..p.ransac_iterations {
            let a = rng.random_range(0..local.len());
            let b = rng.random_range(0..local.len());
            if a == b || a == seed_at || b == seed_at {
                continue;
            }
            let Some(m) = robust::affine_least_squares(&[local[seed_at], local[a], local[b]])
            else {
                continue;
            };
            if let Some(sup) = score(&m, &mut residuals)
                && best.is_none_or(|(_, b)| {
                    (sup.evidence, sup.confidence) > (b.evidence, b.confidence)
                })
            {
                best = Some((m, sup));
            }
        }
        let Some((m, sup)) = best else {
            continue;
        };
        // Refit on the inliers and score again (AdaLAM's `refit`).
        let inliers_of = |m: &super::Affine, r2: f64| -> Vec<usize> {
            (0..local.len())
                .filter(|&i| distance_sq(robust::apply(m, local[i].0), local[i].1) <= r2)
                .collect()
        };
        let on: Vec<Pair> = inliers_of(&m, sup.radius_sq)
            .iter()
            .map(|&i| local[i])
            .collect();
        let (m, sup) = match robust::affine_least_squares(&on)
            .and_then(|r| score(&r, &mut residuals).map(|s| (r, s)))
        {
            Some((r, s)) if s.evidence >= sup.evidence => (r, s),
            _ => (m, sup),
        };
        let count = inliers_of(&m, sup.radius_sq).len() as f64;
        if sup.confidence >= p.min_confidence
            && count * (1.0 - 1.0 / sup.confidence) >= p.min_inliers as f64
        {
            for i in inliers_of(&m, sup.radius_sq) {
                kept[members[i]] = true;
            }
        }
    }
    matches
        .iter()
        .zip(kept)
        .filter_map(|(m, k)| k.then_some(*m))
        .collect()
}

/// The absolute difference of two angles, in [0, pi].
fn angle_between(a: f32, b: f32) -> f32 {
    let d = (a - b).rem_euclid(std::f32::consts::TAU);
    d.min(std::f32::consts::TAU - d)
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};

    use super::*;

    #[test]
    fn keeps_the_consistent_matches_and_drops_scattered_ones() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let (w, h) = (160usize, 128usize);
        let mut prev = Vec::new();
        let mut curr = Vec::new();
        let mut matches = Vec::new();
        for i in 0..300 {
            let (x, y) = (
                rng.random_range(0.0..w as f32),
                rng.random_range(0.0..h as f32),
            );
            // Two in three move with the camera (3, -2); the rest are wrong matches.
            let good = i % 3 != 0;
            let (u, v) = if good {
                (x + 3.0, y - 2.0)
            } else {
                (
                    rng.random_range(0.0..w as f32),
                    rng.random_range(0.0..h as f32),
                )
            };
            let feature = |x, y| Feature {
                x,
                y,
                angle: 0.3,
                descriptor: [0; 4],
            };
            prev.push(feature(x, y));
            curr.push(feature(u, v));
            matches.push(Match {
                prev: i,
                curr: i,
                distance: if good { 10 } else { 30 },
                second: 40,
                mutual: true,
            });
        }
        let kept = filter(
            &prev,
            &curr,
            &matches,
            w,
            h,
            &AdalamParams::default(),
            &mut rng,
        );
        let good = kept.iter().filter(|m| m.prev % 3 != 0).count();
        let bad = kept.len() - good;
        assert!(good >= 180, "kept {good} of 200 consistent matches");
        assert!(bad <= 5, "kept {bad} of 100 scattered matches");
        assert!(filter(&prev, &curr, &[], w, h, &AdalamParams::default(), &mut rng).is_empty());
    }

    #[test]
    fn angles_wrap() {
        assert!((angle_between(0.1, std::f32::consts::TAU - 0.1) - 0.2).abs() < 1e-5);
        assert!((angle_between(3.0, -3.0) - (std::f32::consts::TAU - 6.0)).abs() < 1e-5);
    }
}
