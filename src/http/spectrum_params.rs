//! The parameters of `GET /v1/simulations/{id}/spectrum`, validated against the job (channels, Nyquist),
//! turned into `signal::AnalysisOptions`, and the cache of computed spectra per job and parameters.

use super::error::ApiError;
use crate::signal::limits::MAX_HARMONICS;
use crate::signal::{AnalysisOptions, BandSelection, Preprocess, SpectrumKind};
use crate::sim::request::{Channel, SpeedProfileSpec};
use crate::store::{JobId, JobRecord};
use crate::validation::FieldError;
use axum::body::Bytes;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::sync::Mutex;
use utoipa::IntoParams;

/// Query of the spectrum endpoint.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct SpectrumParams {
    /// `envelope` (the squared-envelope spectrum; the default at constant speed), `fft` (the amplitude
    /// spectrum), `order_envelope` (the envelope resampled in shaft angle, in orders; the default when
    /// the job's speed varies) or `order` (the signal resampled in angle).
    pub kind: Option<SpectrumKind>,
    /// The acceleration channel to analyse (default `accel_sensor` when the job has it, else `accel_y`, else the first).
    pub channel: Option<String>,
    /// Lower edge of the envelope band (Hz); give it with `band_high_hz`. Default: the job's
    /// `plan.envelope_band_hz`. The band used is always returned, never clamped.
    pub band_low_hz: Option<f64>,
    /// Upper edge of the envelope band (Hz), at most the Nyquist frequency.
    pub band_high_hz: Option<f64>,
    /// Highest frequency returned (Hz), at most the Nyquist frequency. Default: the highest fault
    /// marker for `envelope`, Nyquist for `fft`.
    pub max_hz: Option<f64>,
    /// Harmonics of each fault frequency to mark, 1..=20 (default 3).
    pub harmonics: Option<u32>,
    /// `none` (default here) or `cepstrum_whitening`: the preprocessing before the envelope. A
    /// simulation without slip is strictly periodic, and whitening would remove its fault lines
    /// with the other discrete components; the job's summary diagnosis reads it unwhitened too.
    pub preprocess: Option<Preprocess>,
    /// `full_band` (default) or `kurtogram`: the envelope band when neither the query nor the plan gives one.
    pub band_selection: Option<BandSelection>,
}

impl super::extract::QueryParams for SpectrumParams {
    fn expects(name: &str) -> Option<String> {
        match name {
            "harmonics" => Some(format!("an integer in 1..={MAX_HARMONICS}")),
            "kind" => Some("a spectrum kind: envelope, fft, order or order_envelope".into()),
            "preprocess" => Some("cepstrum_whitening or none".into()),
            "band_selection" => Some("full_band or kurtogram".into()),
            _ => None,
        }
    }
}

/// Validated spectrum parameters for one job.
#[derive(Debug, Clone, PartialEq)]
pub struct SpectrumRequest {
    /// Which spectrum.
    pub kind: SpectrumKind,
    /// Index of the channel in the job's channels.
    pub channel_index: usize,
    /// Its name.
    pub channel: String,
    /// Envelope band (Hz), when given.
    pub band_hz: Option<(f64, f64)>,
    /// Highest frequency returned (Hz), when given.
    pub max_hz: Option<f64>,
    /// Harmonics to mark, when given.
    pub harmonics: Option<u32>,
    /// Preprocessing, when given.
    pub preprocess: Option<Preprocess>,
    /// Band selection, when given.
    pub band_selection: Option<BandSelection>,
}

/// Where the envelope band of a simulation's spectrum came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum BandOrigin {
    /// `band_low_hz` and `band_high_hz` of the query.
    Query,
    /// The job's `plan.envelope_band_hz`: [0.5 f_ring,min, 2.5 f_ring,max] of the static tangent (MODEL.md §7).
    Plan,
    /// Chosen by `band_selection` (the whole band, or the fast kurtogram): no band was given and the
    /// plan's lies above this signal's Nyquist frequency.
    Selection,
}

/// Whether the job's speed varies (its request's speed profile is not `constant`): its spectra are
/// then in orders by default.
pub fn speed_varies(record: &JobRecord) -> bool {
    record
        .request
        .pointer("/operating/speed_profile")
        .and_then(|profile| SpeedProfileSpec::deserialize(profile).ok())
        .is_some_and(|profile| !matches!(profile, SpeedProfileSpec::Constant))
}

/// Whether a job's channel (by name) is an acceleration, the only kind spectra analyse.
fn is_acceleration(name: &str) -> bool {
    Channel::from_name(name).is_some_and(Channel::is_acceleration)
}

fn field(pointer: &str, message: String) -> FieldError {
    FieldError::new(pointer.into(), message)
}

/// Checks every parameter against the job's plan; all problems are reported together.
pub fn validate(params: &SpectrumParams, record: &JobRecord) -> Result<SpectrumRequest, ApiError> {
    let plan = &record.plan;
    let nyquist = plan.sample_rate_hz / 2.0;
    let mut errors = Vec::new();
    let variable_speed = speed_varies(record);
    let kind = match params.kind {
        Some(kind) => kind,
        None if variable_speed => SpectrumKind::OrderEnvelope,
        None => SpectrumKind::Envelope,
    };
    let acceleration: Vec<&str> =
        plan.channels.iter().zip(&plan.units).filter(|(c, _)| is_acceleration(c)).map(|(c, _)| c.as_str()).collect();
    let channel = match &params.channel {
        Some(c) => Some(c.clone()),
        // The housing accelerometer's reading first: what a monitoring backend measures (MODEL.md §10).
        None if acceleration.contains(&"accel_sensor") => Some("accel_sensor".into()),
        None if acceleration.contains(&"accel_y") => Some("accel_y".into()),
        None => acceleration.first().map(|c| c.to_string()),
    };
    let channel_index = match &channel {
        Some(name) => match plan.channels.iter().position(|c| c == name) {
            Some(i) if is_acceleration(name) => Some(i),
            Some(i) => {
                errors.push(field(
                    "/channel",
                    format!(
                        "{name} is in {}; spectra analyse acceleration channels ({}): {}",
                        plan.units[i],
                        Channel::AccelX.unit(),
                        if acceleration.is_empty() {
                            "this simulation has none".into()
                        } else {
                            acceleration.join(", ")
                        }
                    ),
                ));
                None
            }
            None => {
                errors.push(field(
                    "/channel",
                    format!("{name:?} is not a channel of this simulation; it has {}", plan.channels.join(", ")),
                ));
                None
            }
        },
        None => {
            errors.push(field(
                "/channel",
                format!(
                    "this simulation has no acceleration channel to analyse (it has {}); run one with accel_x or accel_y",
                    plan.channels.join(", ")
                ),
            ));
            None
        }
    };
    let mut frequency = |pointer: &str, v: Option<f64>| -> Option<f64> {
        let v = v?;
        if !v.is_finite() || v <= 0.0 {
            errors.push(field(pointer, format!("{v} Hz must be a positive number")));
            None
        } else if v > nyquist {
            errors.push(field(
                pointer,
                format!(
                    "{v} Hz is above the Nyquist frequency {nyquist} Hz of this signal ({} Hz sampling)",
                    plan.sample_rate_hz
                ),
            ));
            None
        } else {
            Some(v)
        }
    };
    let low = frequency("/band_low_hz", params.band_low_hz);
    let high = frequency("/band_high_hz", params.band_high_hz);
    let max_hz = frequency("/max_hz", params.max_hz);
    let band_hz = match (params.band_low_hz, params.band_high_hz) {
        (None, None) => None,
        (Some(_), None) => {
            errors.push(field("/band_high_hz", "give band_high_hz with band_low_hz".into()));
            None
        }
        (None, Some(_)) => {
            errors.push(field("/band_low_hz", "give band_low_hz with band_high_hz".into()));
            None
        }
        (Some(_), Some(_)) => match (low, high) {
            (Some(l), Some(h)) if l < h => Some((l, h)),
            (Some(l), Some(h)) => {
                errors.push(field("/band_high_hz", format!("{h} Hz is not above band_low_hz {l} Hz")));
                None
            }
            _ => None,
        },
    };
    if let Some(n) = params.harmonics
        && !(1..=MAX_HARMONICS).contains(&n)
    {
        errors.push(field("/harmonics", format!("{n} is outside 1..={MAX_HARMONICS}")));
    }
    match (channel_index, channel) {
        (Some(channel_index), Some(channel)) if errors.is_empty() => Ok(SpectrumRequest {
            kind,
            channel_index,
            channel,
            band_hz,
            max_hz,
            harmonics: params.harmonics,
            preprocess: params.preprocess,
            band_selection: params.band_selection,
        }),
        _ => Err(ApiError::Validation(errors)),
    }
}

impl SpectrumRequest {
    /// The analysis options, with the band from the query, else the job's plan band when it fits below
    /// Nyquist, else none (`band_selection` chooses); and where the band came from.
    pub fn options(&self, plan_band_hz: Option<[f64; 2]>, nyquist_hz: f64) -> (AnalysisOptions, BandOrigin) {
        let defaults = AnalysisOptions::default();
        let (band, origin) = match (self.band_hz, plan_band_hz) {
            (Some((l, h)), _) => (Some((l, h)), BandOrigin::Query),
            (None, Some([l, h])) if l > 0.0 && l < h && h <= nyquist_hz => (Some((l, h)), BandOrigin::Plan),
            (None, _) => (None, BandOrigin::Selection),
        };
        let options = AnalysisOptions {
            kind: self.kind,
            band_low_hz: band.map(|b| b.0),
            band_high_hz: band.map(|b| b.1),
            max_hz: self.max_hz,
            harmonics: self.harmonics.unwrap_or(defaults.harmonics),
            preprocess: self.preprocess.unwrap_or(Preprocess::None),
            band_selection: self.band_selection.unwrap_or(defaults.band_selection),
            ..defaults
        };
        (options, origin)
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Key {
    /// A spectrum's JSON document.
    Spectrum(SpectrumKey),
    /// A picture: the job and its validated parameters in one canonical string.
    Picture { job: JobId, what: String },
}

impl Key {
    fn job(&self) -> JobId {
        match self {
            Key::Spectrum(k) => k.job,
            Key::Picture { job, .. } => *job,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct SpectrumKey {
    job: JobId,
    kind: SpectrumKind,
    channel: usize,
    band: Option<(u64, u64)>,
    max_hz: Option<u64>,
    harmonics: Option<u32>,
    preprocess: Option<Preprocess>,
    band_selection: Option<BandSelection>,
}

impl SpectrumKey {
    fn of(job: JobId, r: &SpectrumRequest) -> Key {
        Key::Spectrum(Self {
            job,
            kind: r.kind,
            channel: r.channel_index,
            band: r.band_hz.map(|(l, h)| (l.to_bits(), h.to_bits())),
            max_hz: r.max_hz.map(f64::to_bits),
            harmonics: r.harmonics,
            preprocess: r.preprocess,
            band_selection: r.band_selection,
        })
    }
}

#[derive(Default)]
struct Entries {
    clock: u64,
    bytes: usize,
    map: HashMap<Key, (u64, Bytes)>,
}

/// Computed spectra (their serialized documents) and pictures per job and parameters, within one
/// count and byte budget; the least recently used goes first.
pub struct SpectrumCache {
    capacity: usize,
    max_bytes: usize,
    entries: Mutex<Entries>,
}

impl SpectrumCache {
    /// A cache of at most `capacity` documents and `max_bytes` bytes (either 0 disables it).
    pub fn new(capacity: usize, max_bytes: usize) -> Self {
        Self { capacity, max_bytes, entries: Mutex::new(Entries::default()) }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Entries> {
        self.entries.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The cached document of `job` for `request`, if any.
    pub fn get(&self, job: JobId, request: &SpectrumRequest) -> Option<Bytes> {
        self.get_key(&SpectrumKey::of(job, request))
    }

    /// The cached picture of `job` described by `what` (its validated parameters), if any.
    pub fn get_picture(&self, job: JobId, what: &str) -> Option<Bytes> {
        self.get_key(&Key::Picture { job, what: what.to_string() })
    }

    /// Stores a picture of `job`, as [`SpectrumCache::put`] stores documents.
    pub fn put_picture(&self, job: JobId, what: &str, picture: Bytes) {
        self.put_key(Key::Picture { job, what: what.to_string() }, picture);
    }

    fn get_key(&self, key: &Key) -> Option<Bytes> {
        let mut guard = self.lock();
        let e = &mut *guard;
        e.clock += 1;
        let now = e.clock;
        e.map.get_mut(key).map(|(used, v)| {
            *used = now;
            v.clone()
        })
    }

    /// Stores a document, evicting the least recently used until it fits; one larger than a quarter
    /// of the byte budget is not kept.
    pub fn put(&self, job: JobId, request: &SpectrumRequest, document: Bytes) {
        self.put_key(SpectrumKey::of(job, request), document);
    }

    fn put_key(&self, key: Key, document: Bytes) {
        if self.capacity == 0 || document.len() > self.max_bytes / 4 {
            return;
        }
        let mut guard = self.lock();
        let e = &mut *guard;
        e.clock += 1;
        if let Some((_, old)) = e.map.remove(&key) {
            e.bytes -= old.len();
        }
        while !e.map.is_empty() && (e.map.len() >= self.capacity || e.bytes + document.len() > self.max_bytes) {
            let Some(oldest) = e.map.iter().min_by_key(|(_, (used, _))| *used).map(|(k, _)| k.clone()) else { break };
            if let Some((_, v)) = e.map.remove(&oldest) {
                e.bytes -= v.len();
            }
        }
        e.bytes += document.len();
        e.map.insert(key, (e.clock, document));
    }

    /// Forgets every spectrum and picture of `job` (deleted or evicted).
    pub fn forget(&self, job: JobId) {
        let mut guard = self.lock();
        let e = &mut *guard;
        let mut freed = 0;
        e.map.retain(|k, (_, v)| {
            let keep = k.job() != job;
            if !keep {
                freed += v.len();
            }
            keep
        });
        e.bytes -= freed;
    }

    /// Bytes of documents held now.
    pub fn bytes_used(&self) -> usize {
        self.lock().bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::{JobStatus, SeriesPlan};

    fn record() -> JobRecord {
        let plan = SeriesPlan {
            channels: vec!["accel_x".into(), "accel_y".into(), "vel_x".into()],
            units: vec!["m/s^2".into(), "m/s^2".into(), "m/s".into()],
            sample_rate_hz: 25600.0,
            total_samples: 2560,
        };
        JobRecord { status: JobStatus::Succeeded, progress: 1.0, ..JobRecord::queued("simulation", plan) }
    }

    fn pointers(params: SpectrumParams) -> Vec<String> {
        match validate(&params, &record()) {
            Err(ApiError::Validation(errors)) => errors.into_iter().map(|e| e.pointer).collect(),
            other => panic!("expected a validation error, got {other:?}"),
        }
    }

    #[test]
    fn defaults_pick_accel_y_and_the_plan_band_unless_one_is_given() {
        let r = validate(&SpectrumParams::default(), &record()).unwrap();
        assert_eq!((r.kind, r.channel.as_str(), r.channel_index), (SpectrumKind::Envelope, "accel_y", 1));
        let (o, origin) = r.options(Some([1000.0, 5000.0]), 12800.0);
        assert_eq!((o.band_low_hz, o.band_high_hz, origin), (Some(1000.0), Some(5000.0), BandOrigin::Plan));
        assert_eq!(o.harmonics, AnalysisOptions::default().harmonics);
        // A plan band above Nyquist is not clamped: the kurtogram chooses, and says so.
        let (o, origin) = r.options(Some([1000.0, 5000.0]), 2000.0);
        assert_eq!((o.band_low_hz, origin), (None, BandOrigin::Selection));
        let p = SpectrumParams { band_low_hz: Some(2000.0), band_high_hz: Some(4000.0), ..Default::default() };
        let r = validate(&p, &record()).unwrap();
        assert_eq!(r.band_hz, Some((2000.0, 4000.0)));
        let (o, origin) = r.options(Some([1000.0, 5000.0]), 12800.0);
        assert_eq!((o.band_low_hz, o.band_high_hz, origin), (Some(2000.0), Some(4000.0), BandOrigin::Query));
    }

    #[test]
    fn bad_bands_channels_and_harmonics_point_at_the_parameter() {
        let above = SpectrumParams { band_low_hz: Some(1000.0), band_high_hz: Some(13000.0), ..Default::default() };
        assert_eq!(pointers(above), ["/band_high_hz"]);
        let inverted = SpectrumParams { band_low_hz: Some(5000.0), band_high_hz: Some(1000.0), ..Default::default() };
        assert_eq!(pointers(inverted), ["/band_high_hz"]);
        assert_eq!(pointers(SpectrumParams { band_low_hz: Some(1000.0), ..Default::default() }), ["/band_high_hz"]);
        assert_eq!(pointers(SpectrumParams { max_hz: Some(-1.0), ..Default::default() }), ["/max_hz"]);
        assert_eq!(pointers(SpectrumParams { max_hz: Some(f64::NAN), ..Default::default() }), ["/max_hz"]);
        assert_eq!(pointers(SpectrumParams { channel: Some("disp_x".into()), ..Default::default() }), ["/channel"]);
        assert_eq!(pointers(SpectrumParams { channel: Some("vel_x".into()), ..Default::default() }), ["/channel"]);
        assert_eq!(pointers(SpectrumParams { harmonics: Some(0), ..Default::default() }), ["/harmonics"]);
        assert_eq!(pointers(SpectrumParams { harmonics: Some(21), ..Default::default() }), ["/harmonics"]);
        let fft = SpectrumParams { kind: Some(SpectrumKind::Fft), ..Default::default() };
        assert_eq!(validate(&fft, &record()).unwrap().kind, SpectrumKind::Fft);
    }

    #[test]
    fn the_cache_returns_what_was_put_and_evicts_the_least_recently_used() {
        let cache = SpectrumCache::new(2, 1 << 20);
        let job = JobId::now_v7();
        let a = validate(&SpectrumParams::default(), &record()).unwrap();
        let b = SpectrumRequest { kind: SpectrumKind::Fft, ..a.clone() };
        let c = SpectrumRequest { harmonics: Some(3), ..a.clone() };
        cache.put(job, &a, Bytes::from_static(b"1"));
        cache.put(job, &b, Bytes::from_static(b"22"));
        assert_eq!(cache.get(job, &a).as_deref(), Some(&b"1"[..]));
        cache.put(job, &c, Bytes::from_static(b"333"));
        assert!(cache.get(job, &b).is_none(), "b was the least recently used");
        assert!(cache.get(job, &a).is_some() && cache.get(job, &c).is_some());
        assert_eq!(cache.bytes_used(), 4);
        cache.forget(job);
        assert!(cache.get(job, &a).is_none());
        assert_eq!(cache.bytes_used(), 0);
    }

    #[test]
    fn the_cache_stays_within_its_byte_budget() {
        let cache = SpectrumCache::new(100, 400);
        let job = JobId::now_v7();
        let base = validate(&SpectrumParams::default(), &record()).unwrap();
        for h in 1..=10 {
            cache.put(job, &SpectrumRequest { harmonics: Some(h), ..base.clone() }, Bytes::from(vec![0u8; 90]));
            assert!(cache.bytes_used() <= 400);
        }
        assert_eq!(cache.bytes_used(), 360, "the four most recent fit");
        assert!(cache.get(job, &SpectrumRequest { harmonics: Some(10), ..base.clone() }).is_some());
        assert!(cache.get(job, &SpectrumRequest { harmonics: Some(6), ..base.clone() }).is_none());
        cache.put(job, &base, Bytes::from(vec![0u8; 101]));
        assert!(cache.get(job, &base).is_none(), "larger than a quarter of the budget: not kept");
    }
}
