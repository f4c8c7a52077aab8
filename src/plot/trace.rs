//! A signal against time: a waveform, or the fault size as it grows.

use super::{Caption, PlotError, Size, axes, frame, min_max_columns};
use plotters::prelude::*;

/// Evenly sampled values to draw against time.
#[derive(Debug, Clone, Copy)]
pub struct Trace<'a> {
    /// What the values are, e.g. `accel_y` or `fault size`.
    pub quantity: &'a str,
    /// Their unit, e.g. `m/s^2` or `mm`.
    pub unit: &'a str,
    /// Time of the first value (s).
    pub start_s: f64,
    /// Time between values (s).
    pub step_s: f64,
    /// The values.
    pub values: &'a [f64],
}

/// The trace as an SVG document: reduced to one min/max pair per pixel column, so every peak of a
/// long record is drawn and the document stays small.
pub fn trace_svg(trace: &Trace<'_>, caption: &Caption, size: Size) -> Result<String, PlotError> {
    let columns = min_max_columns(trace.values, trace.start_s, trace.step_s, size.width as usize);
    let end_s = trace.start_s + trace.step_s * trace.values.len().saturating_sub(1) as f64;
    let end_s = if end_s > trace.start_s { end_s } else { trace.start_s + trace.step_s.max(1e-9) };
    let low = columns.iter().map(|c| c.min).fold(f64::INFINITY, f64::min);
    let high = columns.iter().map(|c| c.max).fold(f64::NEG_INFINITY, f64::max);
    let (low, high) = match (low.is_finite(), high.is_finite()) {
        (true, true) if high > low => {
            let pad = 0.05 * (high - low);
            (low - pad, high + pad)
        }
        (true, true) => (low - low.abs().max(1.0) * 0.1, high + high.abs().max(1.0) * 0.1),
        _ => (-1.0, 1.0),
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (size.width, size.height)).into_drawing_area();
        let body = frame(&root, caption, size)?;
        let y_desc = format!("{} ({})", trace.quantity, trace.unit);
        axes(&body, size, trace.start_s..end_s, low..high, ("time (s)", &y_desc), &columns)?;
        root.present().map_err(PlotError::of)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn twenty_seconds_at_200_khz_draws_in_a_few_hundred_kilobytes() {
        let fs = 200_000.0;
        let values: Vec<f64> =
            (0..4_000_000).map(|i| (i as f64 * 0.37).sin() * (1.0 + (i % 7919) as f64 * 1e-4)).collect();
        let trace = Trace { quantity: "accel_y", unit: "m/s^2", start_s: 0.0, step_s: 1.0 / fs, values: &values };
        let caption = Caption { title: "a <long> & \"quoted\" record".into(), subtitle: None, band_origin: None };
        for size in [Size::default(), Size { width: 1600, height: 800 }] {
            let svg = trace_svg(&trace, &caption, size).unwrap();
            assert!(svg.len() < 300_000, "{} bytes at {size:?}", svg.len());
            // Still XML, with the title's markup characters escaped.
            let doc = roxmltree::Document::parse(&svg).unwrap();
            let title = doc.descendants().find(|n| n.has_tag_name("text")).and_then(|n| n.text()).unwrap_or("");
            assert_eq!(title.trim(), "a <long> & \"quoted\" record");
            assert_eq!(doc.root_element().attribute("width"), Some(size.width.to_string().as_str()));
        }
    }
}
