//! Pictures of results as SVG: spectra with their fault markers and verdict, and traces over time
//! (waveforms, the fault size), and a life's indicator over its hours. Pure: values in, an SVG document out; the shell serves and caches it.
//!
//! Drawn with plotters' SVG backend only, in a light theme, with generic font families (no font
//! files: the viewer's sans-serif is used), so a picture renders the same offline anywhere.

mod reduce;
mod spectrum;
mod trace;
mod trend;

pub use reduce::{Column, min_max_columns};
pub use spectrum::spectrum_svg;
pub use trace::{Trace, trace_svg};
pub use trend::{LifeTrend, trend_svg};

/// Smallest width accepted (px).
pub const MIN_WIDTH_PX: u32 = 320;
/// Largest width (px).
pub const MAX_WIDTH_PX: u32 = 4000;
/// Smallest height (px).
pub const MIN_HEIGHT_PX: u32 = 200;
/// Largest height (px).
pub const MAX_HEIGHT_PX: u32 = 3000;
/// Default width (px).
pub const DEFAULT_WIDTH_PX: u32 = 800;
/// Default height (px).
pub const DEFAULT_HEIGHT_PX: u32 = 400;

/// The size of a picture, within the bounds above.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Size {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
}

impl Default for Size {
    fn default() -> Self {
        Self { width: DEFAULT_WIDTH_PX, height: DEFAULT_HEIGHT_PX }
    }
}

impl Size {
    /// Text and margins grow with the picture, so 1600x800 reads like 800x400 enlarged.
    fn scale(self) -> f64 {
        (f64::from(self.width) / f64::from(DEFAULT_WIDTH_PX))
            .min(f64::from(self.height) / f64::from(DEFAULT_HEIGHT_PX))
            .max(0.6)
    }

    fn px(self, base: f64) -> u32 {
        (base * self.scale()).round().max(1.0) as u32
    }
}

/// What a picture says above its axes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Caption {
    /// First line: what the signal is (bearing, speed, fault and size).
    pub title: String,
    /// Second line: how it was analysed (band, channel), when there is something to say.
    pub subtitle: Option<String>,
    /// Spectra: where the envelope band came from, when the analysis alone cannot say (e.g. "the
    /// simulation's plan"); default "as given" or "chosen by the kurtogram".
    pub band_origin: Option<&'static str>,
}

/// A picture that could not be drawn (never the caller's fault: the inputs are checked before).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the plot could not be drawn: {0}")]
pub struct PlotError(pub String);

impl PlotError {
    fn of(e: impl std::fmt::Display) -> Self {
        Self(e.to_string())
    }
}

/// The colours of the light theme.
mod theme {
    use plotters::style::RGBColor;
    pub const BACKGROUND: RGBColor = RGBColor(255, 255, 255);
    pub const TEXT: RGBColor = RGBColor(33, 37, 41);
    pub const GRID: RGBColor = RGBColor(226, 230, 234);
    pub const GRID_LIGHT: RGBColor = RGBColor(243, 245, 247);
    pub const SIGNAL: RGBColor = RGBColor(31, 95, 168);
    pub const DETECTED: RGBColor = RGBColor(200, 40, 40);
    pub const UNDETECTED: RGBColor = RGBColor(150, 150, 150);
    pub const BAND: RGBColor = RGBColor(90, 90, 90);
    /// Font families named, never files: every viewer has one of these.
    pub const FONT: &str = "sans-serif";
}

type Area<'a> = plotters::drawing::DrawingArea<plotters::backend::SVGBackend<'a>, plotters::coord::Shift>;

/// Fills the background, writes the caption and returns the area below it for the chart.
fn frame<'a>(root: &Area<'a>, caption: &Caption, size: Size) -> Result<Area<'a>, PlotError> {
    use plotters::prelude::*;
    root.fill(&theme::BACKGROUND).map_err(PlotError::of)?;
    let (title_px, subtitle_px, pad) = (size.px(15.0), size.px(11.5), size.px(8.0) as i32);
    let title = TextStyle::from((theme::FONT, title_px).into_font().style(FontStyle::Bold)).color(&theme::TEXT);
    root.draw(&Text::new(caption.title.clone(), (pad, pad), title)).map_err(PlotError::of)?;
    let mut header = pad + title_px as i32 + pad / 2;
    if let Some(subtitle) = &caption.subtitle {
        let style = TextStyle::from((theme::FONT, subtitle_px).into_font()).color(&theme::BAND);
        root.draw(&Text::new(subtitle.clone(), (pad, header), style)).map_err(PlotError::of)?;
        header += subtitle_px as i32 + pad / 2;
    }
    Ok(root.split_vertically(header).1)
}

type Chart<'a, 'b> = plotters::chart::ChartContext<
    'a,
    plotters::backend::SVGBackend<'b>,
    plotters::coord::cartesian::Cartesian2d<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
>;

/// The axes of every picture: `x` and `y` ranges, their descriptions, the grid and the signal's
/// min/max columns drawn as one polyline.
fn axes<'a, 'b>(
    body: &'a Area<'b>,
    size: Size,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    (x_desc, y_desc): (&str, &str),
    columns: &[Column],
) -> Result<Chart<'a, 'b>, PlotError> {
    use plotters::prelude::*;
    let label_font = (theme::FONT, size.px(11.0)).into_font().color(&theme::TEXT);
    let mut chart = ChartBuilder::on(body)
        .margin(size.px(10.0))
        .x_label_area_size(size.px(38.0))
        .y_label_area_size(size.px(70.0))
        .build_cartesian_2d(x, y)
        .map_err(PlotError::of)?;
    chart
        .configure_mesh()
        .bold_line_style(theme::GRID)
        .light_line_style(theme::GRID_LIGHT)
        .axis_style(theme::TEXT)
        .label_style(label_font.clone())
        .axis_desc_style(label_font)
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|v| short_number(*v))
        .y_label_formatter(&|v| short_number(*v))
        .x_labels(10)
        .y_labels(6)
        .draw()
        .map_err(PlotError::of)?;
    // One vertical stroke per column, from its min to its max, joined in order.
    let points = columns.iter().flat_map(|c| [(c.x, c.min), (c.x, c.max)]);
    chart.draw_series(LineSeries::new(points, theme::SIGNAL.stroke_width(1))).map_err(PlotError::of)?;
    Ok(chart)
}

/// Engineering notation short enough for an axis: 0, 12.5, 3.2k, 1.5e-4.
fn short_number(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-2..1e5).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 1e3 && (v / 1e3).fract().abs() < 1e-9 {
        format!("{}k", v / 1e3)
    } else {
        let text = format!("{v:.3}");
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_on_axes_are_short_and_exact_where_they_can_be() {
        assert_eq!(short_number(0.0), "0");
        assert_eq!(short_number(250.0), "250");
        assert_eq!(short_number(2000.0), "2k");
        assert_eq!(short_number(12.5), "12.5");
        assert_eq!(short_number(0.000_15), "1.5e-4");
        assert_eq!(short_number(-3.25), "-3.25");
    }

    #[test]
    fn pictures_scale_their_text_with_their_size() {
        assert_eq!(Size::default().px(12.0), 12);
        assert_eq!(Size { width: 1600, height: 800 }.px(12.0), 24);
        assert_eq!(Size { width: 320, height: 200 }.px(10.0), 6);
    }
}
