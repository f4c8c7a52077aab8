//! Reads a picture back: its texts, polylines and the axes' pixel-to-value maps, from the SVG the
//! service drew (parsed as XML, not matched as strings).

/// A `<text>` element.
#[derive(Debug, Clone)]
pub struct Text {
    pub x: f64,
    pub y: f64,
    pub content: String,
    pub fill: String,
    pub font_px: f64,
}

/// A `<polyline>` element.
#[derive(Debug, Clone)]
pub struct Polyline {
    pub points: Vec<(f64, f64)>,
    pub stroke: String,
    pub stroke_width: f64,
}

/// A linear map from pixels to values on one axis, fitted through its tick labels.
#[derive(Debug, Clone, Copy)]
pub struct Axis {
    pub px0: f64,
    pub value0: f64,
    pub value_per_px: f64,
}

impl Axis {
    pub fn value(&self, px: f64) -> f64 {
        self.value0 + (px - self.px0) * self.value_per_px
    }
    pub fn px(&self, value: f64) -> f64 {
        self.px0 + (value - self.value0) / self.value_per_px
    }
}

/// The parts of a picture the tests look at.
#[derive(Debug, Clone)]
pub struct Picture {
    pub width: f64,
    pub height: f64,
    pub texts: Vec<Text>,
    pub polylines: Vec<Polyline>,
}

fn attr(node: &roxmltree::Node, name: &str) -> f64 {
    node.attribute(name).and_then(|v| v.trim_end_matches("px").parse().ok()).unwrap_or(f64::NAN)
}

/// Parses an axis tick label as the plots write them: `250`, `2k`, `1.5e-4`.
pub fn tick_value(text: &str) -> Option<f64> {
    let t = text.trim();
    match t.strip_suffix('k') {
        Some(thousands) => thousands.parse::<f64>().ok().map(|v| v * 1e3),
        None => t.parse().ok(),
    }
}

impl Picture {
    pub fn parse(svg: &str) -> Picture {
        let doc = roxmltree::Document::parse(svg).unwrap_or_else(|e| panic!("not XML: {e}"));
        let root = doc.root_element();
        assert_eq!(root.tag_name().name(), "svg");
        let mut texts = Vec::new();
        let mut polylines = Vec::new();
        for node in root.descendants() {
            match node.tag_name().name() {
                "text" => texts.push(Text {
                    x: attr(&node, "x"),
                    y: attr(&node, "y"),
                    content: node.text().unwrap_or("").trim().to_string(),
                    fill: node.attribute("fill").unwrap_or("").to_ascii_uppercase(),
                    font_px: attr(&node, "font-size"),
                }),
                "polyline" => polylines.push(Polyline {
                    points: node
                        .attribute("points")
                        .unwrap_or("")
                        .split_whitespace()
                        .filter_map(|p| {
                            let (x, y) = p.split_once(',')?;
                            Some((x.parse().ok()?, y.parse().ok()?))
                        })
                        .collect(),
                    stroke: node.attribute("stroke").unwrap_or("").to_ascii_uppercase(),
                    stroke_width: attr(&node, "stroke-width"),
                }),
                _ => {}
            }
        }
        Picture { width: attr(&root, "width"), height: attr(&root, "height"), texts, polylines }
    }

    /// The first text equal to `content`.
    pub fn text(&self, content: &str) -> &Text {
        self.texts.iter().find(|t| t.content == content).unwrap_or_else(|| {
            panic!("no text {content:?} in {:?}", self.texts.iter().map(|t| &t.content).collect::<Vec<_>>())
        })
    }

    /// The first text containing `part`.
    pub fn text_containing(&self, part: &str) -> &Text {
        self.texts.iter().find(|t| t.content.contains(part)).unwrap_or_else(|| {
            panic!("no text with {part:?} in {:?}", self.texts.iter().map(|t| &t.content).collect::<Vec<_>>())
        })
    }

    /// The x axis: the numeric labels on the lowest row of numbers, fitted to their x positions.
    pub fn x_axis(&self) -> Axis {
        let numeric: Vec<(&Text, f64)> =
            self.texts.iter().filter_map(|t| tick_value(&t.content).map(|v| (t, v))).collect();
        let bottom = numeric.iter().map(|(t, _)| t.y).fold(f64::MIN, f64::max);
        let mut row: Vec<(f64, f64)> =
            numeric.iter().filter(|(t, _)| (t.y - bottom).abs() < 0.5).map(|(t, v)| (t.x, *v)).collect();
        row.sort_by(|a, b| a.0.total_cmp(&b.0));
        fit(&row, "x")
    }

    /// The y axis: the numeric labels in the leftmost column of numbers, fitted to their y positions.
    pub fn y_axis(&self) -> Axis {
        let numeric: Vec<(&Text, f64)> =
            self.texts.iter().filter_map(|t| tick_value(&t.content).map(|v| (t, v))).collect();
        let bottom = numeric.iter().map(|(t, _)| t.y).fold(f64::MIN, f64::max);
        // Right-aligned labels share their x; the x-axis row is excluded.
        let column: Vec<&(&Text, f64)> = numeric.iter().filter(|(t, _)| (t.y - bottom).abs() >= 0.5).collect();
        let left = column.iter().map(|(t, _)| t.x).fold(f64::MAX, f64::min);
        let mut col: Vec<(f64, f64)> =
            column.iter().filter(|(t, _)| (t.x - left).abs() < 0.5).map(|(t, v)| (t.y, *v)).collect();
        col.sort_by(|a, b| a.0.total_cmp(&b.0));
        fit(&col, "y")
    }

    /// Two-point polylines that stand vertical (the fault markers), with their x.
    pub fn vertical_lines(&self) -> Vec<(f64, &Polyline)> {
        self.polylines
            .iter()
            .filter(|p| {
                p.points.len() == 2 && (p.points[0].0 - p.points[1].0).abs() < 1e-6 && p.points[0].1 != p.points[1].1
            })
            .map(|p| (p.points[0].0, p))
            .collect()
    }

    /// The longest polyline (the signal).
    pub fn signal(&self) -> &Polyline {
        self.polylines.iter().max_by_key(|p| p.points.len()).expect("a signal polyline")
    }
}

fn fit(ticks: &[(f64, f64)], name: &str) -> Axis {
    assert!(ticks.len() >= 3, "{name} axis: too few tick labels {ticks:?}");
    let (a, b) = (ticks[0], ticks[ticks.len() - 1]);
    let axis = Axis { px0: a.0, value0: a.1, value_per_px: (b.1 - a.1) / (b.0 - a.0) };
    // Every tick lies on the same line: the labels are an axis, not stray numbers.
    for &(px, v) in ticks {
        let span = (b.1 - a.1).abs();
        assert!((axis.value(px) - v).abs() < 0.01 * span, "{name} axis: tick {v} at {px} px is off the line {ticks:?}");
    }
    axis
}
