//! Reduction for drawing: a long record becomes one (min, max) pair per pixel column, so a plot of
//! millions of samples keeps every peak and stays a few hundred kB.

/// The extremes of the samples that fall in one pixel column.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Column {
    /// Abscissa of the column's first sample (same unit as the `x0 + i * dx` it was given).
    pub x: f64,
    /// Smallest finite sample.
    pub min: f64,
    /// Largest finite sample.
    pub max: f64,
}

/// Splits `values` (sample `i` at `x0 + i * dx`) into at most `columns` runs of equal length and
/// keeps each run's extremes. Fewer samples than columns are kept one per column. Non-finite
/// samples are skipped; a run with none is left out.
pub fn min_max_columns(values: &[f64], x0: f64, dx: f64, columns: usize) -> Vec<Column> {
    let columns = columns.max(1);
    let per_column = values.len().div_ceil(columns).max(1);
    values
        .chunks(per_column)
        .enumerate()
        .filter_map(|(c, run)| {
            let (min, max) = run
                .iter()
                .filter(|v| v.is_finite())
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            (min <= max).then(|| Column { x: x0 + (c * per_column) as f64 * dx, min, max })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_extreme_survives_the_reduction() {
        // A sine with one spike: the spike's column must hold it, and the overall extremes stay.
        let n: usize = 100_000;
        let mut x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.01).sin()).collect();
        x[54_321] = 7.5;
        let cols = min_max_columns(&x, 0.0, 1e-3, 800);
        assert!(cols.len() <= 800 && cols.len() >= 790, "{}", cols.len());
        let top = cols.iter().map(|c| c.max).fold(f64::MIN, f64::max);
        let bottom = cols.iter().map(|c| c.min).fold(f64::MAX, f64::min);
        assert_eq!(top, 7.5);
        assert!((bottom + 1.0).abs() < 1e-6, "{bottom}");
        let spike = cols.iter().find(|c| c.max == 7.5).unwrap();
        let per = n.div_ceil(800) as f64;
        assert!(spike.x <= 54.321 && 54.321 < spike.x + per * 1e-3, "{spike:?}");
    }

    #[test]
    fn short_records_keep_one_sample_per_column_and_skip_gaps() {
        let cols = min_max_columns(&[1.0, f64::NAN, 3.0], 10.0, 0.5, 800);
        assert_eq!(cols, vec![Column { x: 10.0, min: 1.0, max: 1.0 }, Column { x: 11.0, min: 3.0, max: 3.0 }]);
        assert!(min_max_columns(&[], 0.0, 1.0, 10).is_empty());
    }
}
