//! Spectra and diagnosis: `GET /v1/simulations/{id}/spectrum` of a finished simulation, and
//! `POST /v1/analyses` of an uploaded recording (JSON samples, or a raw CSV, WAV or MAT v5 file).

use crate::bearing::{BearingSpec, Geometry};
use crate::http::error::ApiError;
use crate::http::extract::{Params, RawBody, is_json, parse_job_id, parse_json_body, parse_query};
use crate::http::spectrum_params::{BandOrigin, SpectrumParams, SpectrumRequest, validate};
use crate::http::state::AppState;
use crate::http::views::SimulationSpectrum;
use crate::model::SpeedSchedule;
use crate::plot;
use crate::problem::Problem;
use crate::signal::limits::MAX_ANALYSIS_SAMPLES;
use crate::signal::notes::Note;
use crate::signal::recording::{Column, DecodeOptions, Format, Unit, decode, from_samples};
use crate::signal::{
    Analysis, AnalysisOptions, AngleCurve, BandSelection, ErrorScope, Preprocess, SignalError, SpectrumKind,
    SpeedSource, analyze, analyze_orders, analyze_recording_with_speed,
};
use crate::sim::SimulationRequest;
use crate::store::{JobRecord, JobStatus, read_channel};
use crate::validation::{FieldError, FieldErrors, Limit};
use axum::Json;
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, Uri, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa::{IntoParams, ToSchema};

/// The media types `POST /v1/analyses` reads, for the 415 problem.
const ANALYSIS_MEDIA_TYPES: &str = "application/json, text/csv, audio/wav or application/x-matlab-data";

fn json_document(bytes: Bytes) -> Response {
    let mut response = bytes.into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/json"));
    response
}

/// The shaft angle of a stored request's speed profile over `duration_s` of output, or `None` at
/// constant speed.
fn angle_curve_of(request: &serde_json::Value, duration_s: f64) -> Result<Option<AngleCurve>, ApiError> {
    let request: SimulationRequest = serde_json::from_value(request.clone())
        .map_err(|e| ApiError::Internal(format!("a stored request does not parse: {e}")))?;
    let Some(spec) = request.operating.and_then(|o| o.speed_profile) else { return Ok(None) };
    let profile = crate::sim::normalize::speed_profile(&spec)
        .map_err(|e| ApiError::Internal(format!("a stored speed profile is invalid: {e:?}")))?;
    let Some(profile) = profile else { return Ok(None) };
    // The profile's exact angle on a grid of half a millisecond, from the first output sample.
    let mut schedule = SpeedSchedule::new(profile, 0.0);
    let steps = (duration_s * 2000.0).ceil().max(2.0) as usize;
    let times: Vec<f64> = (0..=steps).map(|i| duration_s * i as f64 / steps as f64).collect();
    let angles: Vec<f64> = times.iter().map(|&t| schedule.output_angle(t)).collect();
    AngleCurve::from_samples(times, angles).map(Some).map_err(|e| ApiError::from_signal(&e, None))
}

/// The bearing geometry and shaft speed of a normalised request (every default is filled in there).
fn bearing_and_speed(request: &serde_json::Value) -> Result<(Geometry, f64), ApiError> {
    let request: SimulationRequest = serde_json::from_value(request.clone())
        .map_err(|e| ApiError::Internal(format!("a stored request does not parse: {e}")))?;
    let geometry = request
        .bearing
        .and_then(|b| b.geometry)
        .ok_or_else(|| ApiError::Internal("a stored request has no geometry".into()))?
        .to_geometry()
        .map_err(|e| ApiError::Internal(format!("a stored geometry is invalid: {e:?}")))?;
    let rpm = request
        .operating
        .and_then(|o| o.shaft_speed_rpm)
        .ok_or_else(|| ApiError::Internal("a stored request has no shaft speed".into()))?;
    Ok((geometry, rpm))
}

/// The spectrum endpoint's pointer for a signal error: its query parameter, when it names one.
fn spectrum_pointer(e: &SignalError) -> Option<String> {
    (e.scope() == ErrorScope::Options).then(|| format!("/{}", e.parameter()))
}

/// Envelope or FFT spectrum of a finished simulation, with fault markers, strongest lines and a diagnosis.
#[utoipa::path(
    get, path = "/v1/simulations/{id}/spectrum", tag = "analysis",
    params(("id" = uuid::Uuid, Path, description = "Simulation id (UUID)"), SpectrumParams),
    responses(
        (status = 200, description = "The analysis of one acceleration channel. `envelope_band` is the band used and \
            `band_origin` says where it came from (the query, the job's `plan.envelope_band_hz`, or the kurtogram when \
            the plan's band lies above Nyquist); a band is never clamped. Computed once per job and parameters, then \
            served from a cache.", body = SimulationSpectrum),
        (status = 400, description = "The id is not a UUID, or a parameter is unknown or repeated", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such simulation", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The simulation has not succeeded", body = Problem, content_type = "application/problem+json"),
        (status = 410, description = "Deleted or evicted", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A value that does not parse or an unknown `kind`, not an acceleration channel of the job, a band or `max_hz` above Nyquist, \
            an inverted or incomplete band, `harmonics` out of range, or a signal too short to analyse", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn get_spectrum(
    State(app): State<AppState>,
    principal: crate::auth::Principal,
    Path(id): Path<String>,
    Params(params): Params<SpectrumParams>,
) -> Result<Response, ApiError> {
    let id = parse_job_id(&id)?;
    let record = crate::http::auth::visible_job(&app, &principal, id).await?;
    let request = validate(&params, &record)?;
    if let Some(document) = app.spectra().get(id, &request) {
        return Ok(json_document(document));
    }
    let body = simulation_spectrum(&app, &record, &request).await?;
    let bytes = Bytes::from(serde_json::to_vec(&body).map_err(|e| ApiError::Internal(e.to_string()))?);
    app.spectra().put(id, &request, bytes.clone());
    Ok(json_document(bytes))
}

/// The analysis of a finished simulation for validated spectrum parameters (not cached here: the
/// JSON document and each picture of it are cached by their callers).
pub async fn simulation_spectrum(
    app: &AppState,
    record: &JobRecord,
    request: &SpectrumRequest,
) -> Result<SimulationSpectrum, ApiError> {
    let id = record.id;
    if record.status != JobStatus::Succeeded {
        return Err(ApiError::JobConflict {
            id,
            status: record.status,
            why: "a spectrum needs a simulation that succeeded".into(),
        });
    }
    let (geometry, rpm) = bearing_and_speed(&record.request)?;
    let plan_band = serde_json::from_value::<[f64; 2]>(record.run["envelope_band_hz"].clone()).ok();
    let fs = record.plan.sample_rate_hz;
    let (options, origin) = request.options(plan_band, fs / 2.0);
    let store = app.store().clone();
    let channel = request.channel_index;
    let samples = usize::try_from(record.plan.total_samples).unwrap_or(0);
    let curve = angle_curve_of(&record.request, samples as f64 / fs)?;
    let load = async move { Ok(read_channel(&*store, id, channel, samples).await?) };
    let outcome = app
        .analyses()
        .run_on(load, move |x, planner| match &curve {
            // A varying speed: spectra in Hz smear, orders are what the diagnosis reads.
            Some(curve) => analyze_orders(&x, fs, &geometry, curve, &options, planner),
            None => analyze(&x, fs, &geometry, rpm, &options, planner),
        })
        .await?;
    let mut analysis = outcome.map_err(|e| ApiError::from_signal(&e, spectrum_pointer(&e)))?;
    let band = &analysis.envelope_band;
    match origin {
        BandOrigin::Plan => {
            // The signal layer saw an explicit band; say where it really came from.
            analysis.notes.retain(|n| !matches!(n, Note::BandGiven { .. }));
            analysis.notes.push(Note::BandFromPlan { low_hz: band.low_hz, high_hz: band.high_hz });
        }
        BandOrigin::Selection => analysis.notes.push(match plan_band {
            Some([low_hz, high_hz]) => Note::PlanBandAboveNyquist { low_hz, high_hz, nyquist_hz: fs / 2.0 },
            None => Note::NoPlanBand,
        }),
        BandOrigin::Query => {}
    }
    Ok(SimulationSpectrum { simulation_id: id, channel: request.channel.clone(), band_origin: origin, analysis })
}

/// A recording sent as JSON: the samples and what they are.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = analysis_request_example)]
pub struct AnalysisRequest {
    /// The samples, in `unit`, at `sample_rate_hz`; at most limits.max_upload_samples.
    #[serde(deserialize_with = "bounded_samples")]
    pub samples: Vec<f64>,
    /// Sample rate (Hz).
    pub sample_rate_hz: f64,
    /// Unit of the samples: g, m/s^2, mm/s^2, in/s^2, or a velocity m/s, mm/s, um/s, in/s (differentiated).
    #[schema(example = "g")]
    pub unit: String,
    /// The bearing, as in a simulation request: a catalog `designation` or an explicit `geometry`.
    pub bearing: BearingSpec,
    /// Nominal shaft speed (rpm); required unless `speed_table` or `tach` gives the speed.
    #[serde(default)]
    pub shaft_speed_rpm: Option<f64>,
    /// A varying speed: points [t_s, rpm] from the record's start, times increasing, linear between
    /// them; the analysis is then in orders (computed order tracking).
    #[serde(default)]
    pub speed_table: Option<Vec<[f64; 2]>>,
    /// A tach signal sampled with `samples` (any unit: the threshold is halfway between its low and
    /// high levels, 2.5 V for 0-5 V pulses); the analysis is then in orders.
    #[serde(default, deserialize_with = "bounded_optional_samples")]
    pub tach: Option<Vec<f64>>,
    /// Rising edges of `tach` per revolution, 1..=65536; default 1.
    #[serde(default)]
    pub tach_pulses_per_rev: Option<u32>,
    /// Envelope band [low, high] (Hz); default: chosen by the fast kurtogram.
    #[serde(default)]
    pub band_hz: Option<[f64; 2]>,
    /// Further analysis options (spectrum kind, window, harmonics, ...); `band_hz` sets their band.
    #[serde(default)]
    pub options: Option<AnalysisOptions>,
}

/// The spec's example, a request that runs as sent (e.g. from the docs page's "Try it out"):
/// 1024 samples (85 ms at 12 kHz) of impacts at the 6205's BPFO at 1797 rpm, ringing at 3 kHz,
/// in g with a little deterministic noise; the analysis calls it `outer_race`. The impacts are
/// strictly periodic (no slip), which is what cepstrum pre-whitening removes with the other
/// discrete components, so the example asks for `preprocess: none`.
fn analysis_request_example() -> serde_json::Value {
    use crate::bearing::{FaultFrequencies, catalog};
    use crate::signal::synthetic::{ImpulseTrain, Noise, add};
    let (fs, n, rpm) = (12_000.0, 1024, 1797.0);
    let bpfo_hz =
        catalog::lookup("6205-2RS JEM").map_or(107.36, |e| FaultFrequencies::at_rpm(&e.geometry, rpm).bpfo_hz);
    let impacts = ImpulseTrain::new(bpfo_hz, 3000.0, 0.05, 1.0).samples(n, fs);
    let signal = add(&impacts, &Noise::new(1).gaussian(n, 0.05));
    // Four decimals keep the example short and still far above the noise.
    let samples: Vec<f64> = signal.iter().map(|x| (x * 1e4).round() / 1e4).collect();
    serde_json::json!({"samples": samples, "sample_rate_hz": fs, "unit": "g",
        "bearing": {"designation": "6205-2RS JEM"}, "shaft_speed_rpm": rpm, "band_hz": [2000, 5000],
        "options": {"preprocess": "none"}})
}

/// The `samples` array, refused as soon as it passes what any analysis accepts, so parsing
/// never holds more than that many values (the configured limit is checked after parsing).
fn bounded_samples<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<Vec<f64>, D::Error> {
    struct Bounded;
    impl<'de> serde::de::Visitor<'de> for Bounded {
        type Value = Vec<f64>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "an array of at most {MAX_ANALYSIS_SAMPLES} numbers")
        }
        fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<f64>, A::Error> {
            let mut values = Vec::new();
            while let Some(v) = seq.next_element::<f64>()? {
                if values.len() == MAX_ANALYSIS_SAMPLES {
                    return Err(serde::de::Error::custom(format!(
                        "more than {MAX_ANALYSIS_SAMPLES} samples: above what one analysis accepts"
                    )));
                }
                values.push(v);
            }
            Ok(values)
        }
    }
    deserializer.deserialize_seq(Bounded)
}

fn bounded_optional_samples<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<Option<Vec<f64>>, D::Error> {
    bounded_samples(deserializer).map(Some)
}

/// Query of a raw upload to `POST /v1/analyses` (CSV, WAV or MAT v5 body).
#[derive(Debug, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct UploadParams {
    /// Catalog designation of the bearing, e.g. `6205-2RS JEM` (required).
    pub bearing: Option<String>,
    /// Nominal shaft speed (rpm) (required).
    pub shaft_speed_rpm: Option<f64>,
    /// Unit of the samples: g, m/s^2, mm/s^2, in/s^2, m/s, mm/s, um/s, in/s (required).
    pub unit: Option<String>,
    /// Sample rate (Hz): required for CSV and for MAT files that carry none; refused if it contradicts a WAV's.
    pub sample_rate_hz: Option<f64>,
    /// MATLAB variable to read, e.g. `X130_DE_time` (required when the file holds several vectors).
    pub variable: Option<String>,
    /// CSV column or WAV channel: zero-based index or header name (required when there are several).
    pub column: Option<String>,
    /// Lower edge of the envelope band (Hz), with `band_high_hz`; default: chosen by `band_selection`.
    pub band_low_hz: Option<f64>,
    /// Upper edge of the envelope band (Hz), at most Nyquist.
    pub band_high_hz: Option<f64>,
    /// `envelope` (default) or `fft`.
    pub kind: Option<SpectrumKind>,
    /// Highest frequency returned (Hz).
    pub max_hz: Option<f64>,
    /// Harmonics per characteristic frequency, 1..=20 (default 3).
    pub harmonics: Option<u32>,
    /// Refine the shaft speed from the shaft lines within +/- 3 % of nominal (default false).
    pub refine_speed: Option<bool>,
    /// `cepstrum_whitening` (default) or `none`: the preprocessing before the envelope.
    pub preprocess: Option<Preprocess>,
    /// `full_band` (default) or `kurtogram`: the envelope band when none is given.
    pub band_selection: Option<BandSelection>,
    /// The tach: a CSV column (index or header), a MATLAB variable or a WAV channel index; the
    /// speed then comes from its rising edges and the analysis is in orders (`shaft_speed_rpm`
    /// is not needed).
    pub tach: Option<String>,
    /// Rising edges of the tach per revolution, 1..=65536 (default 1; an encoder has e.g. 1024).
    pub tach_pulses_per_rev: Option<u32>,
    /// With `Accept: image/svg+xml`: width of the picture (px), 320..=4000; default 800.
    #[param(minimum = 320, maximum = 4000)]
    pub width: Option<u32>,
    /// With `Accept: image/svg+xml`: height of the picture (px), 200..=3000; default 400.
    #[param(minimum = 200, maximum = 3000)]
    pub height: Option<u32>,
}

impl crate::http::extract::QueryParams for UploadParams {
    fn expects(name: &str) -> Option<String> {
        match name {
            "harmonics" => Some("an integer in 1..=20".into()),
            "tach_pulses_per_rev" => Some("an integer in 1..=65536".into()),
            "width" | "height" => crate::http::routes::plots::PlotParams::expects(name),
            _ => None,
        }
    }
}

/// Where a signal error points in a JSON analysis request.
fn json_pointer(e: &SignalError, band_given: bool) -> Option<String> {
    let parameter = e.parameter();
    Some(match e.scope() {
        ErrorScope::Options => match parameter {
            "band_low_hz" if band_given => "/band_hz/0".into(),
            "band_high_hz" if band_given => "/band_hz/1".into(),
            p => format!("/options/{p}"),
        },
        ErrorScope::Bearing => format!("/bearing/geometry/{parameter}"),
        ErrorScope::Input | ErrorScope::Recording => match parameter {
            "file" | "column" | "variable" => "/samples".into(),
            p => format!("/{p}"),
        },
    })
}

/// Where a signal error points in a raw upload: its query parameter, or the body itself.
fn upload_pointer(e: &SignalError) -> Option<String> {
    Some(match (e.scope(), e.parameter()) {
        (ErrorScope::Bearing, _) => "/bearing".into(),
        (_, "file" | "samples") => String::new(),
        (_, p) => format!("/{p}"),
    })
}

fn unit_of(text: &str, pointer: &str) -> Result<Unit, FieldError> {
    text.parse::<Unit>().map_err(|e: SignalError| FieldError::new(pointer.into(), e.to_string()))
}

fn too_many_samples(samples: usize, limit: usize, pointer: &str) -> ApiError {
    ApiError::OverLimit {
        errors: vec![FieldError::over(
            pointer.into(),
            format!("{samples} samples exceeds limits.max_upload_samples = {limit}"),
            Limit::MaxUploadSamples(limit),
        )],
        limit: Limit::MaxUploadSamples(limit),
    }
}

/// A decoded-and-analysed recording, or the signal error and where it points.
type Outcome = Result<Analysis, (SignalError, Option<String>)>;

/// What a picture of an analysed recording says it is, and its size.
struct PictureOf {
    bearing: String,
    size: plot::Size,
}

impl PictureOf {
    fn caption(&self, analysis: &Analysis) -> plot::Caption {
        let source = analysis.recording.as_ref().map_or_else(String::new, |r| format!(" ({})", r.source));
        let speed = &analysis.shaft_speed;
        let speed = if analysis.fault_frequency_ranges.is_some() {
            format!("{:.0} rpm mean", speed.used_rpm)
        } else {
            format!("{:.0} rpm", speed.used_rpm)
        };
        plot::Caption {
            title: format!("{} at {speed}: measured recording{source}", self.bearing),
            subtitle: None,
            band_origin: None,
        }
    }
}

async fn analyse_json(app: &AppState, body: &[u8]) -> Result<(Analysis, PictureOf), ApiError> {
    let request: AnalysisRequest = parse_json_body(body)?;
    let picture = PictureOf {
        bearing: request.bearing.designation.clone().unwrap_or_else(|| "custom bearing".into()),
        size: plot::Size::default(),
    };
    let max_samples = app.config().limits.max_upload_samples;
    if request.samples.len() > max_samples {
        return Err(too_many_samples(request.samples.len(), max_samples, "/samples"));
    }
    let mut errors = FieldErrors::new();
    let unit = unit_of(&request.unit, "/unit").map_err(|e| errors.push(e.pointer, e.message)).ok();
    let bearing = match request.bearing.resolve() {
        Ok(b) => Some(b),
        Err(errs) => {
            for e in errs {
                errors.push(format!("/bearing{}", e.pointer), e.message);
            }
            None
        }
    };
    let mut options = request.options.unwrap_or_default();
    let band_given = request.band_hz.is_some();
    if let Some([low, high]) = request.band_hz {
        if options.band_low_hz.is_some() || options.band_high_hz.is_some() {
            errors.push("/band_hz", "give the band once: band_hz or options.band_low_hz/band_high_hz");
        }
        options.band_low_hz = Some(low);
        options.band_high_hz = Some(high);
    }
    let (Some(unit), Some(bearing)) = (unit, bearing) else { return Err(ApiError::Validation(errors.into_vec())) };
    if !errors.is_empty() {
        return Err(ApiError::Validation(errors.into_vec()));
    }
    let given = [request.shaft_speed_rpm.is_some(), request.speed_table.is_some(), request.tach.is_some()];
    if given.iter().filter(|&&g| g).count() != 1 {
        return Err(ApiError::Validation(vec![FieldError::new(
            "/shaft_speed_rpm".into(),
            "give the speed one way: shaft_speed_rpm (constant), speed_table or tach".into(),
        )]));
    }
    if request.tach_pulses_per_rev.is_some() && request.tach.is_none() {
        return Err(ApiError::Validation(vec![FieldError::new(
            "/tach_pulses_per_rev".into(),
            "applies with tach only".into(),
        )]));
    }
    let table: Option<Vec<(f64, f64)>> = request.speed_table.map(|t| t.iter().map(|p| (p[0], p[1])).collect());
    let (tach, pulses) = (request.tach, request.tach_pulses_per_rev.unwrap_or(1));
    let (samples, rate, rpm) = (request.samples, request.sample_rate_hz, request.shaft_speed_rpm.unwrap_or(0.0));
    let outcome: Outcome = app
        .analyses()
        .run(move |planner| {
            // The recording layer owns the unit conversion (and the differentiation of velocity);
            // it converts the parsed samples in place, without a text round trip.
            let decode_options = DecodeOptions { sample_rate_hz: Some(rate), max_samples, ..DecodeOptions::new(unit) };
            let recording = from_samples(samples, &decode_options).map_err(|e| {
                let p = json_pointer(&e, band_given);
                (e, p)
            })?;
            let speed = match (&table, &tach) {
                (Some(points), _) => SpeedSource::Table(points),
                (None, Some(t)) => SpeedSource::Tach { samples: t, pulses_per_rev: pulses },
                (None, None) => SpeedSource::Nominal(rpm),
            };
            analyze_recording_with_speed(&recording, &bearing.geometry, speed, &options, planner).map_err(|e| {
                let p = json_pointer(&e, band_given);
                (e, p)
            })
        })
        .await?;
    Ok((outcome.map_err(|(e, pointer)| ApiError::from_signal(&e, pointer))?, picture))
}

async fn analyse_upload(
    app: &AppState,
    format: Format,
    query: &str,
    body: Bytes,
) -> Result<(Analysis, PictureOf), ApiError> {
    let params: UploadParams = parse_query(query)?;
    let mut errors = FieldErrors::new();
    let size = match crate::http::routes::plots::picture_size(params.width, params.height) {
        Ok(size) => size,
        Err(refused) => {
            refused.into_iter().for_each(|e| errors.push(e.pointer, e.message));
            plot::Size::default()
        }
    };
    let picture = PictureOf { bearing: params.bearing.clone().unwrap_or_default(), size };
    let mut required = |name: &str, given: bool| {
        if !given {
            errors.push(format!("/{name}"), format!("required with a {} upload", format.name()));
        }
    };
    required("bearing", params.bearing.is_some());
    required("shaft_speed_rpm", params.shaft_speed_rpm.is_some() || params.tach.is_some());
    required("unit", params.unit.is_some());
    if params.tach_pulses_per_rev.is_some() && params.tach.is_none() {
        errors.push("/tach_pulses_per_rev", "applies with tach only");
    }
    let unit =
        params.unit.as_deref().and_then(|u| unit_of(u, "/unit").map_err(|e| errors.push(e.pointer, e.message)).ok());
    let bearing = params.bearing.as_ref().and_then(|name| {
        BearingSpec { designation: Some(name.clone()), geometry: None }
            .resolve()
            .map_err(|errs| errs.into_iter().for_each(|e| errors.push("/bearing", e.message)))
            .ok()
    });
    let rpm_or_tach = params.shaft_speed_rpm.or(params.tach.as_ref().map(|_| 0.0));
    let (Some(unit), Some(bearing), Some(rpm), true) = (unit, bearing, rpm_or_tach, errors.is_empty()) else {
        return Err(ApiError::Validation(errors.into_vec()));
    };
    let max_samples = app.config().limits.max_upload_samples;
    let decode_options = DecodeOptions {
        sample_rate_hz: params.sample_rate_hz,
        column: params.column.as_deref().map(Column::parse),
        variable: params.variable.clone(),
        max_samples,
        ..DecodeOptions::new(unit)
    };
    // The tach read raw from the same file: another column, variable or channel.
    let tach_options = params.tach.as_ref().map(|t| DecodeOptions {
        sample_rate_hz: params.sample_rate_hz,
        column: (format != Format::Mat).then(|| Column::parse(t)),
        variable: (format == Format::Mat).then(|| t.clone()),
        max_samples,
        ..DecodeOptions::new(Unit::MetrePerSecondSquared)
    });
    let pulses = params.tach_pulses_per_rev.unwrap_or(1);
    let defaults = AnalysisOptions::default();
    let options = AnalysisOptions {
        kind: params.kind.unwrap_or(defaults.kind),
        band_low_hz: params.band_low_hz,
        band_high_hz: params.band_high_hz,
        max_hz: params.max_hz,
        harmonics: params.harmonics.unwrap_or(defaults.harmonics),
        refine_speed: params.refine_speed.unwrap_or(defaults.refine_speed),
        preprocess: params.preprocess.unwrap_or(defaults.preprocess),
        band_selection: params.band_selection.unwrap_or(defaults.band_selection),
        ..defaults
    };
    let outcome: Outcome = app
        .analyses()
        .run(move |planner| {
            let with_pointer = |e: SignalError| {
                let p = upload_pointer(&e);
                (e, p)
            };
            let recording = decode(&body, format, &decode_options).map_err(with_pointer)?;
            let tach = match &tach_options {
                Some(o) => Some(decode(&body, format, o).map_err(|e| (e, Some("/tach".to_string())))?),
                None => None,
            };
            drop(body);
            let speed = match &tach {
                Some(t) => SpeedSource::Tach { samples: &t.samples_m_s2, pulses_per_rev: pulses },
                None => SpeedSource::Nominal(rpm),
            };
            analyze_recording_with_speed(&recording, &bearing.geometry, speed, &options, planner).map_err(with_pointer)
        })
        .await?;
    let analysis = outcome.map_err(|(e, pointer)| match e {
        SignalError::TooManySamples { samples, limit, .. } => {
            too_many_samples(usize::try_from(samples).unwrap_or(usize::MAX), limit, "")
        }
        e => ApiError::from_signal(&e, pointer),
    })?;
    Ok((analysis, picture))
}

/// True when the client asks for a picture: `Accept` names `image/svg+xml` before (or without) JSON.
fn wants_svg(headers: &HeaderMap) -> bool {
    let Some(accept) = headers.get(header::ACCEPT).and_then(|v| v.to_str().ok()) else { return false };
    for media in accept.split(',') {
        match media.split(';').next().unwrap_or("").trim().to_ascii_lowercase().as_str() {
            "image/svg+xml" | "image/*" => return true,
            "application/json" | "application/*" => return false,
            _ => {}
        }
    }
    false
}

/// The recording format of a raw upload's media type.
fn upload_format(media_type: &str) -> Option<Format> {
    match media_type {
        "text/csv" | "text/tab-separated-values" => Some(Format::Csv),
        "audio/wav" | "audio/x-wav" | "audio/wave" | "audio/vnd.wave" => Some(Format::Wav),
        "application/x-matlab-data" => Some(Format::Mat),
        _ => None,
    }
}

/// Analyses a measured recording: the same indicators, spectra, markers and diagnosis as a simulation's.
#[utoipa::path(
    post, path = "/v1/analyses", tag = "analysis",
    params(UploadParams),
    request_body(
        description = "Either JSON (`AnalysisRequest`: the samples and what they are; no query parameters), or the raw \
            file as the body — `text/csv`, `audio/wav` or `application/x-matlab-data` (MAT v5, also compressed v7) — \
            with `bearing`, `shaft_speed_rpm`, `unit` and, as the file needs, `sample_rate_hz`, `variable`, `column` \
            as query parameters. Bodies are bounded by server.body_limit_bytes, samples by limits.max_upload_samples.",
        content(
            (AnalysisRequest = "application/json"),
            (String = "text/csv"),
            (Vec<u8> = "audio/wav"),
            (Vec<u8> = "application/x-matlab-data"),
        )
    ),
    responses(
        (status = 200, description = "The analysis: recording provenance and unit conversion, indicators (with the \
            ISO 20816-3 zone), the spectrum, fault markers, strongest lines and the diagnosis (`diagnosis.verdict`). \
            With `Accept: image/svg+xml` the same analysis as a picture: the spectrum of `kind` with its fault markers, \
            the envelope band and the verdict (sized by `width` and `height` on raw uploads)",
            content((Analysis = "application/json"), (String = "image/svg+xml"))),
        (status = 400, description = "Malformed JSON, or a query parameter that is unknown, repeated or given with a JSON body", body = Problem, content_type = "application/problem+json"),
        (status = 408, description = "The body did not arrive whole within server.body_read_timeout_s", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body (or its declared Content-Length) larger than server.body_limit_bytes", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not one of the four media types", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A missing, unparseable or invalid field or parameter (unit, bearing, speed, band, variable, \
            column, sample rate), a file that cannot be decoded, too many samples, or a signal that cannot be analysed", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn create_analysis(
    State(app): State<AppState>,
    uri: Uri,
    headers: HeaderMap,
    body: RawBody,
) -> Result<Response, ApiError> {
    let query = uri.query().unwrap_or("");
    let media = body.media_type.as_deref().unwrap_or("");
    let (analysis, picture) = if is_json(media) {
        if let Some((name, _)) = form_urlencoded::parse(query.as_bytes()).next() {
            return Err(ApiError::InvalidParameter(FieldError::new(
                format!("/{name}"),
                "query parameters describe raw uploads (CSV, WAV, MAT); a JSON request carries its fields in \
                          the body"
                    .into(),
            )));
        }
        analyse_json(&app, &body.bytes).await?
    } else if let Some(format) = upload_format(media) {
        analyse_upload(&app, format, query, body.bytes).await?
    } else {
        return Err(ApiError::UnsupportedMediaType {
            got: body.media_type.unwrap_or_else(|| "none".into()),
            expected: ANALYSIS_MEDIA_TYPES,
        });
    };
    if wants_svg(&headers) {
        let svg = plot::spectrum_svg(&analysis, &picture.caption(&analysis), picture.size)?;
        return Ok(crate::http::routes::plots::svg_response(Bytes::from(svg)));
    }
    Ok(Json(analysis).into_response())
}
