//! A spectrum with its fault markers: detected lines in red and labelled, the others grey; the
//! envelope band and resolution under the title; the verdict in the corner.

use super::{Caption, PlotError, Size, axes, frame, min_max_columns, short_number, theme};
use crate::signal::analysis::{Analysis, BandSource, SpectrumAxis, SpectrumKind};
use crate::signal::markers::{Family, Marker};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::collections::HashSet;

/// The labels of the markers that are evidence of a detected fault: the fundamental of each family
/// whose fundamental was detected, and the harmonics and sidebands that supported it. (A family
/// whose fundamental failed keeps its lines grey, whatever supported it.)
fn detected_labels(analysis: &Analysis) -> HashSet<&str> {
    let mut labels = HashSet::new();
    for family in analysis.diagnosis.families.iter().filter(|f| f.fundamental_detected) {
        labels.insert(family.fundamental.as_str());
        labels.extend(family.supporting_harmonics.iter().map(String::as_str));
        labels.extend(family.supporting_sidebands.iter().map(String::as_str));
    }
    labels
}

fn kind_name(kind: SpectrumKind) -> &'static str {
    match kind {
        SpectrumKind::Envelope => "envelope spectrum",
        SpectrumKind::Fft => "spectrum",
        SpectrumKind::Order => "order spectrum",
        SpectrumKind::OrderEnvelope => "order envelope spectrum",
    }
}

/// What the analysis did, for the line under the title.
fn analysis_line(analysis: &Analysis, prefix: Option<&str>, band_origin: Option<&str>) -> String {
    let s = &analysis.spectrum;
    let axis_unit = if s.axis == SpectrumAxis::Order { "orders" } else { "Hz" };
    let mut parts: Vec<String> = prefix.map(str::to_owned).into_iter().collect();
    parts.push(kind_name(s.kind).to_string());
    if matches!(s.kind, SpectrumKind::Envelope | SpectrumKind::OrderEnvelope) {
        let band = &analysis.envelope_band;
        let how = band_origin.unwrap_or(match band.source {
            BandSource::Explicit => "as given",
            BandSource::Kurtogram => "chosen by the kurtogram",
            BandSource::FullBand => "the whole band",
        });
        parts.push(format!("envelope band {:.0}-{:.0} Hz ({how})", band.low_hz, band.high_hz));
    }
    parts.push(format!("resolution {} {axis_unit}", short_number(s.resolution_hz)));
    parts.join(", ")
}

/// The analysis's spectrum as an SVG document, with every fault marker in range drawn at its
/// expected position (fault families' harmonics labelled) and the verdict in the upper right.
pub fn spectrum_svg(analysis: &Analysis, caption: &Caption, size: Size) -> Result<String, PlotError> {
    let s = &analysis.spectrum;
    let max_x = f64::from(s.frequencies_hz.last().copied().unwrap_or(1.0)).max(s.resolution_hz);
    let amplitudes: Vec<f64> = s.amplitudes.iter().map(|&a| f64::from(a)).collect();
    let first_x = s.frequencies_hz.first().map_or(0.0, |&f| f64::from(f));
    let columns = min_max_columns(&amplitudes, first_x, s.resolution_hz, size.width as usize);
    let top = columns.iter().map(|c| c.max).fold(0.0, f64::max);
    // Headroom above the strongest line for the marker labels.
    let top = if top > 0.0 { top * 1.4 } else { 1.0 };
    let detected = detected_labels(analysis);
    let in_orders = s.axis == SpectrumAxis::Order;
    let caption = Caption {
        title: caption.title.clone(),
        subtitle: Some(analysis_line(analysis, caption.subtitle.as_deref(), caption.band_origin)),
        band_origin: None,
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (size.width, size.height)).into_drawing_area();
        let body = frame(&root, &caption, size)?;
        let x_desc = if in_orders { "order (x shaft speed)" } else { "frequency (Hz)" };
        let y_desc = format!("amplitude ({})", s.amplitude_unit);
        let mut chart = axes(&body, size, 0.0..max_x, 0.0..top, (x_desc, &y_desc), &columns)?;

        // Marker lines: undetected first, so detected ones are drawn over them.
        let in_range = |m: &&Marker| m.expected_hz > 0.0 && m.expected_hz <= max_x && m.family != Family::Shaft;
        let mut markers: Vec<&Marker> = analysis.markers.iter().filter(in_range).collect();
        markers.sort_by_key(|m| detected.contains(m.label.as_str()));
        for marker in &markers {
            let found = detected.contains(marker.label.as_str());
            // Sidebands are many: only the ones that counted are drawn.
            if marker.sideband != 0 && !found {
                continue;
            }
            let colour = if found { theme::DETECTED } else { theme::UNDETECTED };
            let x = marker.expected_hz;
            let line_top = if marker.sideband != 0 { top * 0.6 } else { top * 0.72 };
            let style = colour.stroke_width(1 + u32::from(found && marker.sideband == 0));
            chart
                .draw_series(std::iter::once(PathElement::new(vec![(x, 0.0), (x, line_top)], style)))
                .map_err(PlotError::of)?;
        }
        // Labels where they fit, in four rows: detected lines first, then fundamentals, then
        // harmonics; sidebands only when they counted.
        let priority = |m: &&Marker| (!detected.contains(m.label.as_str()), m.harmonic, m.sideband.unsigned_abs());
        markers.sort_by_key(priority);
        let (x_pixels, y_pixels) = chart.plotting_area().get_pixel_range();
        let font_px = size.px(10.5);
        let row_px = font_px as i32 + size.px(3.0) as i32;
        let mut rows: Vec<Vec<(i32, i32)>> = vec![Vec::new(); 4]; // the spans taken in each row
        for marker in markers {
            let found = detected.contains(marker.label.as_str());
            if marker.sideband != 0 && !found {
                continue;
            }
            let (px, _) = chart.backend_coord(&(marker.expected_hz, 0.0));
            let half = (marker.label.len() as f64 * f64::from(font_px) * 0.3).ceil() as i32 + font_px as i32 / 4;
            if px - half < x_pixels.start || px + half > x_pixels.end {
                continue;
            }
            let free = |spans: &Vec<(i32, i32)>| spans.iter().all(|&(a, b)| px + half < a || b < px - half);
            let Some(row) = rows.iter().position(free) else { continue };
            rows[row].push((px - half, px + half));
            let colour = if found { theme::DETECTED } else { theme::UNDETECTED };
            let py = y_pixels.start + size.px(4.0) as i32 + row_px * (row as i32 + 1);
            let text = TextStyle::from((theme::FONT, font_px).into_font())
                .color(&colour)
                .pos(Pos::new(HPos::Center, VPos::Bottom));
            root.draw(&Text::new(marker.label.clone(), (px, py), text)).map_err(PlotError::of)?;
        }

        // The verdict, upper right.
        let d = &analysis.diagnosis;
        let score = d.families.iter().find(|f| f.family == d.verdict).map(|f| f.score);
        let verdict = match score {
            Some(score) => format!("verdict: {} (score {:.1})", d.verdict.name(), score),
            None => format!("verdict: {}", d.verdict.name()),
        };
        let verdict_px = size.px(13.0);
        let text = TextStyle::from((theme::FONT, verdict_px).into_font().style(FontStyle::Bold))
            .color(if d.verdict.name() == "none" { &theme::TEXT } else { &theme::DETECTED })
            .pos(Pos::new(HPos::Right, VPos::Top));
        let corner = (x_pixels.end - size.px(6.0) as i32, y_pixels.start + row_px * 5 + size.px(6.0) as i32);
        root.draw(&Text::new(verdict, corner, text)).map_err(PlotError::of)?;
        root.present().map_err(PlotError::of)?;
    }
    Ok(svg)
}
