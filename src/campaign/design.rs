//! Design points: which combination of the axes' values each record gets. A grid takes every
//! combination; a random design draws each axis independently; a Latin hypercube puts one point in
//! each of `count` strata of every axis. Random draws come from the model's seeded generator, so a
//! campaign and its seed give the same points on every machine.

use crate::model::random::Rng;
use serde_json::Value;

/// The values one axis may take.
#[derive(Debug, Clone, PartialEq)]
pub enum Levels {
    /// A finite list (listed values, or a range with `count`).
    Listed(Vec<Value>),
    /// A continuous interval (a range without `count`), linear or logarithmic.
    Interval {
        /// First value.
        from: f64,
        /// Last value.
        to: f64,
        /// Spaced by logarithms.
        log: bool,
    },
}

impl Levels {
    /// The value at `u` in [0, 1): a level picked by rank, or a point of the interval.
    fn at(&self, u: f64) -> Value {
        match self {
            Levels::Listed(values) => {
                let i = ((u * values.len() as f64) as usize).min(values.len().saturating_sub(1));
                values[i].clone()
            }
            Levels::Interval { from, to, log } => Value::from(interpolate(*from, *to, u, *log)),
        }
    }
}

/// `count` points from `from` to `to` inclusive, evenly spaced (by logarithms when `log`).
pub fn range_points(from: f64, to: f64, count: u32, log: bool) -> Vec<f64> {
    match count {
        0 => Vec::new(),
        1 => vec![from],
        n => (0..n)
            .map(|i| {
                // The ends are exactly what the user wrote, not an interpolation's rounding of them.
                match i {
                    0 => from,
                    i if i == n - 1 => to,
                    i => interpolate(from, to, f64::from(i) / f64::from(n - 1), log),
                }
            })
            .collect(),
    }
}

fn interpolate(from: f64, to: f64, u: f64, log: bool) -> f64 {
    if log { (from.ln() + u * (to.ln() - from.ln())).exp() } else { from + u * (to - from) }
}

/// Records of a grid over `levels` (the product of the listed lengths), saturating; `None` when an
/// axis is an interval (a grid needs listed levels).
pub fn grid_size(levels: &[Levels]) -> Option<u64> {
    levels.iter().try_fold(1u64, |n, l| match l {
        Levels::Listed(values) => Some(n.saturating_mul(values.len() as u64)),
        Levels::Interval { .. } => None,
    })
}

/// Every combination, the last axis varying fastest (as nested loops in axis order would).
pub fn grid(levels: &[Vec<Value>]) -> Vec<Vec<Value>> {
    let mut points = vec![Vec::with_capacity(levels.len())];
    for axis in levels {
        points = points
            .into_iter()
            .flat_map(|prefix| {
                axis.iter().map(move |v| {
                    let mut p = prefix.clone();
                    p.push(v.clone());
                    p
                })
            })
            .collect();
    }
    points
}

/// `count` points with every axis drawn independently and uniformly.
pub fn random(levels: &[Levels], count: u32, seed: u64) -> Vec<Vec<Value>> {
    let mut rng = Rng::new(seed);
    (0..count).map(|_| levels.iter().map(|l| l.at(rng.uniform())).collect()).collect()
}

/// `count` points: each axis's [0, 1) split into `count` strata, one uniform point in each, the
/// strata shuffled independently per axis (Fisher-Yates).
pub fn latin_hypercube(levels: &[Levels], count: u32, seed: u64) -> Vec<Vec<Value>> {
    let mut rng = Rng::new(seed);
    let n = count as usize;
    let columns: Vec<Vec<Value>> = levels
        .iter()
        .map(|l| {
            let mut strata: Vec<usize> = (0..n).collect();
            for i in (1..n).rev() {
                let j = ((rng.uniform() * (i + 1) as f64) as usize).min(i);
                strata.swap(i, j);
            }
            strata.iter().map(|&s| l.at((s as f64 + rng.uniform()) / n as f64)).collect()
        })
        .collect();
    (0..n).map(|i| columns.iter().map(|c| c[i].clone()).collect()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_grid_is_the_product_with_the_last_axis_fastest() {
        let points = grid(&[vec![json!(1), json!(2)], vec![json!("a"), json!("b"), json!("c")]]);
        assert_eq!(points.len(), 6);
        assert_eq!(points[0], vec![json!(1), json!("a")]);
        assert_eq!(points[1], vec![json!(1), json!("b")]);
        assert_eq!(points[3], vec![json!(2), json!("a")]);
        assert_eq!(points[5], vec![json!(2), json!("c")]);
    }

    #[test]
    fn ranges_keep_their_ends_and_log_ranges_their_ratios() {
        assert_eq!(range_points(1200.0, 2400.0, 3, false), vec![1200.0, 1800.0, 2400.0]);
        let log = range_points(0.01, 1.0, 3, true);
        assert_eq!((log[0], log[2]), (0.01, 1.0));
        assert!((log[1] - 0.1).abs() < 1e-15, "{log:?}");
        assert_eq!(range_points(5.0, 9.0, 1, false), vec![5.0]);
    }

    #[test]
    fn a_latin_hypercube_has_one_point_in_every_stratum_of_every_axis() {
        let levels = [
            Levels::Interval { from: 0.0, to: 1.0, log: false },
            Levels::Interval { from: 10.0, to: 20.0, log: false },
        ];
        let n = 50;
        let points = latin_hypercube(&levels, n, 3);
        for (axis, (from, to)) in [(0.0, 1.0), (10.0, 20.0)].into_iter().enumerate() {
            let mut strata: Vec<usize> = points
                .iter()
                .map(|p| (((p[axis].as_f64().unwrap() - from) / (to - from)) * f64::from(n)) as usize)
                .collect();
            strata.sort_unstable();
            assert_eq!(strata, (0..n as usize).collect::<Vec<_>>(), "axis {axis}");
        }
        assert_eq!(points, latin_hypercube(&levels, n, 3), "seeded");
        assert_ne!(points, latin_hypercube(&levels, n, 4));
    }

    #[test]
    fn random_points_stay_in_their_domain_and_cover_listed_levels() {
        let levels =
            [Levels::Listed(vec![json!("outer"), json!("inner")]), Levels::Interval { from: 0.1, to: 10.0, log: true }];
        let points = random(&levels, 400, 11);
        let outer = points.iter().filter(|p| p[0] == json!("outer")).count();
        assert!((150..250).contains(&outer), "{outer} of 400 picked the first level");
        let below_one = points.iter().filter(|p| p[1].as_f64().unwrap() < 1.0).count();
        assert!((150..250).contains(&below_one), "log-uniform: half below the geometric middle, got {below_one}");
        assert!(points.iter().all(|p| (0.1..=10.0).contains(&p[1].as_f64().unwrap())));
    }
}
