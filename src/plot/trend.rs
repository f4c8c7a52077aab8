//! An indicator over a life: one point per snapshot against the life's hours, with the time the
//! diagnosis first names the fault (red) and the failure (grey) marked.

use super::{Caption, Column, PlotError, Size, axes, frame, theme};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// A life's indicator to draw.
#[derive(Debug, Clone, Copy)]
pub struct LifeTrend<'a> {
    /// The indicator's column, e.g. `accel_y.rms_m_s2`.
    pub indicator: &'a str,
    /// (time h, value) of every finished snapshot, in life order.
    pub points: &'a [(f64, f64)],
    /// When the diagnosis first names the fault (h).
    pub detection_h: Option<f64>,
    /// When the defect reached the failure size (h).
    pub failure_h: Option<f64>,
}

/// The trend as an SVG document.
pub fn trend_svg(trend: &LifeTrend<'_>, caption: &Caption, size: Size) -> Result<String, PlotError> {
    let columns: Vec<Column> = trend.points.iter().map(|&(x, v)| Column { x, min: v, max: v }).collect();
    let end_h = trend.points.iter().map(|p| p.0).chain(trend.failure_h).fold(0.0, f64::max);
    let end_h = if end_h > 0.0 { end_h * 1.02 } else { 1.0 };
    let low = trend.points.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let high = trend.points.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let (low, high) = match (low.is_finite(), high.is_finite()) {
        (true, true) if high > low => (low - 0.05 * (high - low), high + 0.05 * (high - low)),
        (true, true) => (low - low.abs().max(1.0) * 0.1, high + high.abs().max(1.0) * 0.1),
        _ => (0.0, 1.0),
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (size.width, size.height)).into_drawing_area();
        let body = frame(&root, caption, size)?;
        let mut chart = axes(&body, size, 0.0..end_h, low..high, ("life (h)", trend.indicator), &columns)?;
        let dot = size.px(2.0);
        chart
            .draw_series(trend.points.iter().map(|&(x, v)| Circle::new((x, v), dot, theme::SIGNAL.filled())))
            .map_err(PlotError::of)?;
        let label = (theme::FONT, size.px(11.0)).into_font();
        for (at, colour, text) in
            [(trend.detection_h, theme::DETECTED, "detected"), (trend.failure_h, theme::UNDETECTED, "failure size")]
        {
            let Some(at) = at else { continue };
            chart
                .draw_series(LineSeries::new([(at, low), (at, high)], colour.stroke_width(size.px(1.5))))
                .map_err(PlotError::of)?;
            // Labels right of a mark in the left part, left of it near the right edge (where they would be cut).
            let near_end = at > 0.6 * end_h;
            let side = if near_end { HPos::Right } else { HPos::Left };
            let style = TextStyle::from(label.clone()).color(&colour).pos(Pos::new(side, VPos::Top));
            let text = if near_end { format!("{text} {at:.2} h ") } else { format!(" {text} {at:.2} h") };
            chart.draw_series([Text::new(text, (at, high), style)]).map_err(PlotError::of)?;
        }
        root.present().map_err(PlotError::of)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trend_is_one_point_per_snapshot_with_its_marks() {
        let points: Vec<(f64, f64)> = (0..220).map(|k| (k as f64 / 60.0, 5.0 + (k * k) as f64 * 0.006)).collect();
        let trend = LifeTrend {
            indicator: "accel_y.rms_m_s2",
            points: &points,
            detection_h: Some(0.45),
            failure_h: Some(3.64),
        };
        let caption = Caption { title: "life".into(), subtitle: None, band_origin: None };
        let svg = trend_svg(&trend, &caption, Size::default()).unwrap();
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let circles = doc.descendants().filter(|n| n.has_tag_name("circle")).count();
        assert_eq!(circles, 220);
        let texts: Vec<&str> = doc.descendants().filter_map(|n| n.text()).collect();
        assert!(texts.iter().any(|t| t.contains("detected 0.45 h")), "{texts:?}");
        assert!(texts.iter().any(|t| t.contains("failure size 3.64 h")), "{texts:?}");
        assert!(texts.iter().any(|t| t.contains("accel_y.rms_m_s2")), "{texts:?}");
    }
}
