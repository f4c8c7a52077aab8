//! Pictures: `GET /v1/simulations/{id}/plot` draws a finished simulation's waveform, spectrum,
//! envelope spectrum or fault size as SVG, with the same parameters as its spectrum; pictures are
//! cached beside the spectra.

use super::analysis::simulation_spectrum;
use crate::auth::Principal;
use crate::http::auth::visible_job;
use crate::http::error::ApiError;
use crate::http::extract::{Params, QueryParams, parse_job_id};
use crate::http::spectrum_params::{BandOrigin, SpectrumParams, speed_varies, validate};
use crate::http::state::AppState;
use crate::plot::{self, Caption, Size, Trace};
use crate::problem::Problem;
use crate::series::Selection;
use crate::signal::SpectrumKind;
use crate::store::{JobRecord, JobStatus, read_channel};
use crate::validation::FieldError;
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::{IntoParams, ToSchema};

/// The media type of every picture.
pub const SVG: &str = "image/svg+xml";

/// What to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlotKind {
    /// The signal of one channel against time, reduced to min/max per pixel column.
    Waveform,
    /// The amplitude spectrum (the order spectrum when the job's speed varies), with fault markers.
    Spectrum,
    /// The squared-envelope spectrum (the order envelope spectrum when the speed varies), with fault
    /// markers, the envelope band and the verdict.
    #[default]
    Envelope,
    /// The defect length against time, as the job's size law grew it.
    FaultSize,
}

/// Query of the plot endpoint.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct PlotParams {
    /// `waveform`, `spectrum`, `envelope` (default) or `fault_size`.
    pub kind: Option<PlotKind>,
    /// The channel: for spectra an acceleration channel (default `accel_sensor`, else `accel_y`, else the first), for a
    /// waveform any channel of the job (default the first).
    pub channel: Option<String>,
    /// Spectra: lower edge of the envelope band (Hz), with `band_high_hz`; default the job's plan.
    pub band_low_hz: Option<f64>,
    /// Spectra: upper edge of the envelope band (Hz).
    pub band_high_hz: Option<f64>,
    /// Spectra: highest frequency drawn (Hz); default the highest fault marker (envelope) or Nyquist.
    pub max_hz: Option<f64>,
    /// Spectra: harmonics of each fault frequency marked, 1..=20 (default 3).
    pub harmonics: Option<u32>,
    /// Waveform and fault size: start of the window drawn (s), default 0.
    pub start_s: Option<f64>,
    /// Waveform and fault size: end of the window drawn (s), default the end of the signal.
    pub end_s: Option<f64>,
    /// Width of the picture (px), 320..=4000; default 800.
    #[param(minimum = 320, maximum = 4000)]
    pub width: Option<u32>,
    /// Height of the picture (px), 200..=3000; default 400.
    #[param(minimum = 200, maximum = 3000)]
    pub height: Option<u32>,
}

impl QueryParams for PlotParams {
    fn expects(name: &str) -> Option<String> {
        match name {
            "harmonics" => Some("an integer in 1..=20".into()),
            "width" => Some(format!("an integer in {}..={}", plot::MIN_WIDTH_PX, plot::MAX_WIDTH_PX)),
            "height" => Some(format!("an integer in {}..={}", plot::MIN_HEIGHT_PX, plot::MAX_HEIGHT_PX)),
            _ => None,
        }
    }
}

/// The picture size asked for, within bounds (a 422 naming the parameter beyond them).
pub fn picture_size(width: Option<u32>, height: Option<u32>) -> Result<Size, Vec<FieldError>> {
    let mut errors = Vec::new();
    let mut check = |name: &str, value: Option<u32>, default: u32, min: u32, max: u32| match value {
        None => default,
        Some(v) if (min..=max).contains(&v) => v,
        Some(v) => {
            errors.push(FieldError::new(format!("/{name}"), format!("{v} px is outside {min}..={max}")));
            default
        }
    };
    let width = check("width", width, plot::DEFAULT_WIDTH_PX, plot::MIN_WIDTH_PX, plot::MAX_WIDTH_PX);
    let height = check("height", height, plot::DEFAULT_HEIGHT_PX, plot::MIN_HEIGHT_PX, plot::MAX_HEIGHT_PX);
    if errors.is_empty() { Ok(Size { width, height }) } else { Err(errors) }
}

/// An SVG response (cacheable by the client for as long as the job exists: a finished job's
/// pictures never change).
pub fn svg_response(bytes: Bytes) -> Response {
    let mut response = bytes.into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(SVG));
    response.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("private, max-age=3600"));
    response
}

fn number(value: Option<&Value>) -> Option<f64> {
    value.and_then(Value::as_f64)
}

fn short(v: f64) -> String {
    let text = format!("{v:.2}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Speed in words: `2100 rpm`, `ramp 1200 -> 2400 rpm`, ...
fn speed_words(operating: Option<&Value>) -> String {
    let rpm = number(operating.and_then(|o| o.get("shaft_speed_rpm")));
    let profile = operating.and_then(|o| o.get("speed_profile"));
    let field = |name: &str| number(profile.and_then(|p| p.get(name))).map(short).unwrap_or_else(|| "?".into());
    match profile.and_then(|p| p.get("kind")).and_then(Value::as_str) {
        Some("ramp") => format!("ramp {} -> {} rpm", field("from_rpm"), field("to_rpm")),
        Some("sine") => format!("{} +/- {} rpm", field("mean_rpm"), field("amplitude_rpm")),
        Some("table") => "speed table".into(),
        _ => rpm.map_or_else(|| "? rpm".into(), |r| format!("{} rpm", short(r))),
    }
}

/// The fault in words: `outer race fault 0.3 mm`, `inner race fault 0.1 -> 0.4 mm`, `healthy`.
fn fault_words(fault: Option<&Value>) -> String {
    let location = fault.and_then(|f| f.get("location")).and_then(Value::as_str).unwrap_or("none");
    let place = match location {
        "outer" => "outer race fault",
        "inner" => "inner race fault",
        "ball" => "ball fault",
        _ => return "healthy".into(),
    };
    let size = fault.and_then(|f| f.get("size"));
    let mm = |name: &str| number(size.and_then(|s| s.get(name))).map(short);
    let size = match size.and_then(|s| s.get("law")).and_then(Value::as_str) {
        Some("constant") => mm("size_mm").map(|v| format!("{v} mm")),
        Some("linear") => mm("from_mm").zip(mm("to_mm")).map(|(a, b)| format!("{a} -> {b} mm")),
        Some("staged") => size
            .and_then(|s| s.get("stages_mm"))
            .and_then(|s| s.get(2))
            .and_then(Value::as_f64)
            .map(|end| format!("staged growth to {} mm", short(end))),
        _ => None,
    };
    match size {
        Some(size) => format!("{place} {size}"),
        None => place.into(),
    }
}

/// The title of a simulation's pictures: bearing, speed, load, fault and size.
pub fn simulation_title(request: &Value) -> String {
    let bearing = request.pointer("/bearing/designation").and_then(Value::as_str).unwrap_or("custom bearing");
    let operating = request.get("operating");
    let load = number(operating.and_then(|o| o.get("radial_load_n")))
        .map(|n| if n >= 1000.0 { format!(", {} kN", short(n / 1000.0)) } else { format!(", {} N", short(n)) })
        .unwrap_or_default();
    format!("{bearing} at {}{load}: {}", speed_words(operating), fault_words(request.get("fault")))
}

/// The validated parameters in one canonical string: the picture cache's key.
fn cache_key(kind: PlotKind, params: &PlotParams, size: Size) -> String {
    format!(
        "{kind:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {}x{}",
        params.channel,
        params.band_low_hz.map(f64::to_bits),
        params.band_high_hz.map(f64::to_bits),
        params.max_hz.map(f64::to_bits),
        params.harmonics,
        params.start_s.map(f64::to_bits),
        params.end_s.map(f64::to_bits),
        size.width,
        size.height
    )
}

/// Refuses the parameters that do not apply to `kind`, each by name.
fn refuse_unused(kind: PlotKind, params: &PlotParams) -> Result<(), ApiError> {
    let spectral = matches!(kind, PlotKind::Spectrum | PlotKind::Envelope);
    let given = [
        ("band_low_hz", params.band_low_hz.is_some(), spectral),
        ("band_high_hz", params.band_high_hz.is_some(), spectral),
        ("max_hz", params.max_hz.is_some(), spectral),
        ("harmonics", params.harmonics.is_some(), spectral),
        ("start_s", params.start_s.is_some(), !spectral),
        ("end_s", params.end_s.is_some(), !spectral),
        ("channel", params.channel.is_some(), kind != PlotKind::FaultSize),
    ];
    let errors: Vec<FieldError> = given
        .iter()
        .filter(|(_, given, applies)| *given && !*applies)
        .map(|(name, _, _)| {
            FieldError::new(
                format!("/{name}"),
                format!(
                    "does not apply to kind={}",
                    serde_json::to_value(kind).unwrap_or_default().as_str().unwrap_or("?")
                ),
            )
        })
        .collect();
    if errors.is_empty() { Ok(()) } else { Err(ApiError::Validation(errors)) }
}

async fn draw_spectrum(
    app: &AppState,
    record: &JobRecord,
    kind: PlotKind,
    params: &PlotParams,
    size: Size,
) -> Result<String, ApiError> {
    let spectrum_kind = match (kind, speed_varies(record)) {
        (PlotKind::Spectrum, false) => SpectrumKind::Fft,
        (PlotKind::Spectrum, true) => SpectrumKind::Order,
        (_, false) => SpectrumKind::Envelope,
        (_, true) => SpectrumKind::OrderEnvelope,
    };
    let spectrum_params = SpectrumParams {
        kind: Some(spectrum_kind),
        channel: params.channel.clone(),
        band_low_hz: params.band_low_hz,
        band_high_hz: params.band_high_hz,
        max_hz: params.max_hz,
        harmonics: params.harmonics,
        preprocess: None,
        band_selection: None,
    };
    let request = validate(&spectrum_params, record)?;
    let spectrum = simulation_spectrum(app, record, &request).await?;
    let band_origin = match spectrum.band_origin {
        BandOrigin::Query => "as given",
        BandOrigin::Plan => "the simulation's plan",
        BandOrigin::Selection => "chosen by band_selection",
    };
    let caption = Caption {
        title: simulation_title(&record.request),
        subtitle: Some(spectrum.channel.clone()),
        band_origin: Some(band_origin),
    };
    Ok(plot::spectrum_svg(&spectrum.analysis, &caption, size)?)
}

async fn draw_waveform(
    app: &AppState,
    record: &JobRecord,
    params: &PlotParams,
    size: Size,
) -> Result<String, ApiError> {
    let channel = params.channel.clone().or_else(|| record.plan.channels.first().cloned());
    // The series names its parameter `channels`; here it is `channel`.
    let selection = Selection::of(record, channel.as_deref(), params.start_s, params.end_s).map_err(|errors| {
        ApiError::Validation(
            errors
                .into_iter()
                .map(|e| FieldError { pointer: e.pointer.replace("/channels", "/channel"), ..e })
                .collect(),
        )
    })?;
    let (index, name, unit) = (selection.channels[0], &selection.names[0], &selection.units[0]);
    let samples = usize::try_from(selection.end).unwrap_or(usize::MAX);
    let values = read_channel(&**app.store(), record.id, index, samples).await?;
    let first = usize::try_from(selection.first).unwrap_or(0).min(values.len());
    let fs = selection.sample_rate_hz;
    let trace = Trace { quantity: name, unit, start_s: first as f64 / fs, step_s: 1.0 / fs, values: &values[first..] };
    let caption = Caption {
        title: simulation_title(&record.request),
        subtitle: Some(format!("waveform of {name}")),
        band_origin: None,
    };
    Ok(plot::trace_svg(&trace, &caption, size)?)
}

async fn draw_fault_size(record: &JobRecord, params: &PlotParams, size: Size) -> Result<String, ApiError> {
    let (record, params) = (record.clone(), params.clone());
    // Normalising rebuilds the model's static state: solver work, done on the blocking pool.
    tokio::task::spawn_blocking(move || fault_size_picture(&record, &params, size))
        .await
        .map_err(|e| ApiError::Internal(format!("the fault-size plot panicked: {e}")))?
}

fn fault_size_picture(record: &JobRecord, params: &PlotParams, size: Size) -> Result<String, ApiError> {
    // The window is checked as for the series (any channel will do for that).
    let selection =
        Selection::of(record, record.plan.channels.first().map(String::as_str), params.start_s, params.end_s)
            .map_err(ApiError::Validation)?;
    let request: crate::sim::SimulationRequest = serde_json::from_value(record.request.clone())
        .map_err(|e| ApiError::Internal(format!("a stored request does not parse: {e}")))?;
    let sim = crate::sim::normalize(&request, &crate::sim::Limits::accepted())
        .map_err(|e| ApiError::Internal(format!("a stored request does not normalise: {e:?}")))?;
    let fs = selection.sample_rate_hz;
    let (first, end) = (selection.first as f64 / fs, selection.end as f64 / fs);
    // Two points per pixel column resolve the law's steps.
    let points = (2 * size.width as usize).max(2);
    let step = (end - first) / (points - 1) as f64;
    let times: Vec<f64> = (0..points).map(|i| first + i as f64 * step).collect();
    let sizes = crate::sim::prepare::fault_size_mm(&sim.config, &times)
        .map_err(|e| ApiError::Internal(format!("the size law does not evaluate: {e}")))?
        .ok_or_else(|| {
            ApiError::Validation(vec![FieldError::new(
                "/kind".into(),
                "this simulation has a healthy bearing (fault.location = none): it has no fault size to draw".into(),
            )])
        })?;
    let law = record.request.pointer("/fault/size/law").and_then(Value::as_str).unwrap_or("?");
    let trace = Trace { quantity: "defect length", unit: "mm", start_s: first, step_s: step, values: &sizes };
    let caption = Caption {
        title: simulation_title(&record.request),
        subtitle: Some(format!("fault size, {law} law")),
        band_origin: None,
    };
    Ok(plot::trace_svg(&trace, &caption, size)?)
}

/// A picture of a finished simulation: waveform, spectrum, envelope spectrum or fault size, as SVG.
#[utoipa::path(
    get, path = "/v1/simulations/{id}/plot", tag = "analysis",
    params(("id" = uuid::Uuid, Path, description = "Simulation id (UUID)"), PlotParams),
    responses(
        (status = 200, description = "An SVG picture: axes with units, a title naming bearing, speed, load, fault and \
            size. Spectra mark every fault frequency in range at its expected position (1xBPFO, 2xBPFO, BPFI and its \
            shaft sidebands, ...), detected lines in red and labelled, undetected in grey; the envelope band and \
            resolution are stated under the title and the verdict sits in the upper right. Long waveforms are reduced \
            to min/max per pixel column. Cached per job and parameters.", content_type = "image/svg+xml", body = String),
        (status = 400, description = "The id is not a UUID, or a parameter is unknown or repeated", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such simulation", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The simulation has not succeeded", body = Problem, content_type = "application/problem+json"),
        (status = 410, description = "Deleted or evicted", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A value that does not parse or an unknown `kind`, a size outside its bounds, a \
            parameter that does not apply to the kind, a channel the job lacks, a window outside the signal, a band \
            above Nyquist, or a fault size asked of a healthy bearing", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn get_plot(
    State(app): State<AppState>,
    principal: Principal,
    Path(id): Path<String>,
    Params(params): Params<PlotParams>,
) -> Result<Response, ApiError> {
    let id = parse_job_id(&id)?;
    let record = visible_job(&app, &principal, id).await?;
    let kind = params.kind.unwrap_or_default();
    let size = picture_size(params.width, params.height).map_err(ApiError::Validation)?;
    refuse_unused(kind, &params)?;
    if record.status != JobStatus::Succeeded {
        return Err(ApiError::JobConflict {
            id,
            status: record.status,
            why: "a plot needs a simulation that succeeded".into(),
        });
    }
    let key = cache_key(kind, &params, size);
    if let Some(svg) = app.spectra().get_picture(id, &key) {
        return Ok(svg_response(svg));
    }
    let svg = match kind {
        PlotKind::Spectrum | PlotKind::Envelope => draw_spectrum(&app, &record, kind, &params, size).await?,
        PlotKind::Waveform => draw_waveform(&app, &record, &params, size).await?,
        PlotKind::FaultSize => draw_fault_size(&record, &params, size).await?,
    };
    let svg = Bytes::from(svg);
    app.spectra().put_picture(id, &key, svg.clone());
    Ok(svg_response(svg))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn titles_name_bearing_speed_load_fault_and_size() {
        let request = json!({"bearing": {"designation": "UER204"}, "operating": {"shaft_speed_rpm": 2100.0,
            "radial_load_n": 12000.0}, "fault": {"location": "outer", "size": {"law": "constant", "size_mm": 0.3}}});
        assert_eq!(simulation_title(&request), "UER204 at 2100 rpm, 12 kN: outer race fault 0.3 mm");
        let ramp = json!({"bearing": {"geometry": {}}, "operating": {"shaft_speed_rpm": 1800.0, "radial_load_n": 500.0,
            "speed_profile": {"kind": "ramp", "from_rpm": 1200.0, "to_rpm": 2400.0}},
            "fault": {"location": "inner", "size": {"law": "linear", "from_mm": 0.1, "to_mm": 0.45}}});
        assert_eq!(
            simulation_title(&ramp),
            "custom bearing at ramp 1200 -> 2400 rpm, 500 N: inner race fault 0.1 -> 0.45 mm"
        );
        assert_eq!(fault_words(Some(&json!({"location": "none"}))), "healthy");
    }

    #[test]
    fn sizes_outside_their_bounds_are_refused_by_name() {
        assert_eq!(picture_size(None, None).unwrap(), Size::default());
        assert_eq!(picture_size(Some(1600), Some(800)).unwrap(), Size { width: 1600, height: 800 });
        let errors = picture_size(Some(10), Some(90_000)).unwrap_err();
        let pointers: Vec<&str> = errors.iter().map(|e| e.pointer.as_str()).collect();
        assert_eq!(pointers, ["/width", "/height"]);
    }
}
