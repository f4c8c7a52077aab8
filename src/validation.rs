//! Field-level validation errors shared by every request type: a JSON Pointer and a message, and
//! the helpers every message uses to quote input and print numbers, so no message grows with the
//! size of what a client sent.

use serde::Serialize;

/// Most problems one validation reports; past it a single entry says how many more there were.
/// A request with two million bad entries must not cost two million messages.
pub const MAX_FIELD_ERRORS: usize = 20;

/// Most characters of user input quoted in a message before it is cut with an ellipsis.
pub const MAX_QUOTED_CHARS: usize = 64;

/// One invalid field: where it is in the request and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct FieldError {
    /// JSON Pointer into the request, e.g. `/operating/shaft_speed_rpm`.
    pub pointer: String,
    /// What is wrong, naming the value and the limit.
    pub message: String,
    /// The configured limit the field went beyond, when that is what is wrong (the problem
    /// document shows it as its `limit_name` and `limit`).
    #[serde(skip)]
    #[schema(ignore)]
    pub limit: Option<Limit>,
}

impl FieldError {
    /// A problem at `pointer` that is no configured limit.
    pub fn new(pointer: String, message: String) -> Self {
        Self { pointer, message, limit: None }
    }

    /// A field beyond the configured `limit`.
    pub fn over(pointer: String, message: String, limit: Limit) -> Self {
        Self { pointer, message, limit: Some(limit) }
    }
}

/// A configured limit a request can go beyond: which one, with its value. Each is named by its key
/// in the configuration (`config/default.toml`), which is what a refusal shows as `limit_name`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Limit {
    /// `limits.max_duration_s`: longest output signal (s).
    MaxDurationS(f64),
    /// `limits.max_settle_s`: longest settling time (s).
    MaxSettleS(f64),
    /// `limits.max_steps_per_job`: most internal solver steps of one job.
    MaxStepsPerJob(u64),
    /// `limits.min_sample_rate_hz`: lowest output sample rate (Hz).
    MinSampleRateHz(f64),
    /// `limits.max_sample_rate_hz`: highest output sample rate (Hz).
    MaxSampleRateHz(f64),
    /// `limits.max_channels`: most output channels of one job.
    MaxChannels(usize),
    /// `limits.max_upload_samples`: most samples of an uploaded recording.
    MaxUploadSamples(usize),
    /// `limits.max_campaign_records`: most records of one campaign.
    MaxCampaignRecords(u32),
    /// `limits.max_campaign_steps`: most internal solver steps of one campaign's records together.
    MaxCampaignSteps(u64),
}

impl Limit {
    /// The limit's key in the configuration, e.g. `limits.max_duration_s`.
    pub fn name(self) -> &'static str {
        match self {
            Self::MaxDurationS(_) => "limits.max_duration_s",
            Self::MaxSettleS(_) => "limits.max_settle_s",
            Self::MaxStepsPerJob(_) => "limits.max_steps_per_job",
            Self::MinSampleRateHz(_) => "limits.min_sample_rate_hz",
            Self::MaxSampleRateHz(_) => "limits.max_sample_rate_hz",
            Self::MaxChannels(_) => "limits.max_channels",
            Self::MaxUploadSamples(_) => "limits.max_upload_samples",
            Self::MaxCampaignRecords(_) => "limits.max_campaign_records",
            Self::MaxCampaignSteps(_) => "limits.max_campaign_steps",
        }
    }

    /// Its configured value, as the problem document's `limit` carries it.
    pub fn value(self) -> f64 {
        match self {
            Self::MaxDurationS(v) | Self::MaxSettleS(v) | Self::MinSampleRateHz(v) | Self::MaxSampleRateHz(v) => v,
            Self::MaxStepsPerJob(v) | Self::MaxCampaignSteps(v) => v as f64,
            Self::MaxChannels(v) | Self::MaxUploadSamples(v) => v as f64,
            Self::MaxCampaignRecords(v) => f64::from(v),
        }
    }
}

/// The first configured limit among `errors`, if any of them is a limit refusal.
pub fn limit_of(errors: &[FieldError]) -> Option<Limit> {
    errors.iter().find_map(|e| e.limit)
}

/// Collects every problem of a request so that all of them are reported at once (the first
/// `MAX_FIELD_ERRORS`, then a count of the rest).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FieldErrors {
    errors: Vec<FieldError>,
    /// Problems found past `MAX_FIELD_ERRORS`, counted but not kept.
    dropped: usize,
}

impl FieldErrors {
    /// An empty collection.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records a problem at `pointer`.
    pub fn push(&mut self, pointer: impl Into<String>, message: impl Into<String>) {
        self.push_error(FieldError::new(pointer.into(), message.into()));
    }

    /// Records a field beyond the configured `limit`.
    pub fn push_over(&mut self, pointer: impl Into<String>, message: impl Into<String>, limit: Limit) {
        self.push_error(FieldError::over(pointer.into(), message.into(), limit));
    }

    fn push_error(&mut self, error: FieldError) {
        if self.errors.len() < MAX_FIELD_ERRORS {
            self.errors.push(error);
        } else {
            self.dropped += 1;
        }
    }

    /// Records every problem of `other` with `prefix` prepended to its pointer.
    pub fn extend_under(&mut self, prefix: &str, other: FieldErrors) {
        for e in other.errors {
            self.push_error(FieldError { pointer: format!("{prefix}{}", e.pointer), ..e });
        }
        self.dropped += other.dropped;
    }

    /// True when nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.errors.is_empty()
    }

    /// How many problems were found, the dropped ones included.
    pub fn count(&self) -> usize {
        self.errors.len() + self.dropped
    }

    /// The recorded problems, in the order found, ending with "... and N more" when some were dropped.
    pub fn into_vec(mut self) -> Vec<FieldError> {
        if self.dropped > 0 {
            self.errors.push(FieldError::new(
                String::new(),
                format!("... and {} more (only the first {MAX_FIELD_ERRORS} problems are listed)", self.dropped),
            ));
        }
        self.errors
    }

    /// The kept problems, borrowed (without the "... and N more" entry).
    pub fn as_slice(&self) -> &[FieldError] {
        &self.errors
    }

    /// `Ok(value)` when nothing was recorded, else every problem.
    pub fn finish<T>(self, value: T) -> Result<T, Vec<FieldError>> {
        if self.errors.is_empty() { Ok(value) } else { Err(self.into_vec()) }
    }

    /// Checks that `value` is finite and within `[min, max]`, recording a problem otherwise; an end
    /// that is a configured [`Limit`] is named on the problem when the value is beyond it.
    pub fn check_range(
        &mut self,
        pointer: &str,
        value: f64,
        min: impl Into<Bound>,
        max: impl Into<Bound>,
        unit: &str,
    ) -> bool {
        let (min, max) = (min.into(), max.into());
        if !value.is_finite() {
            self.push(pointer, format!("must be a finite number, got {}", number(value)));
            false
        } else if value < min.value() || value > max.value() {
            let message = format!(
                "{} is outside the allowed range [{}, {}]{}",
                with_unit(value, unit),
                number(min.value()),
                number(max.value()),
                unit_suffix(unit)
            );
            let beyond = if value < min.value() { min } else { max };
            match beyond {
                Bound::Limit(limit) => self.push_over(pointer, message, limit),
                Bound::Value(_) => self.push(pointer, message),
            }
            false
        } else {
            true
        }
    }

    /// Checks that `value` is finite and `> 0` and at most `max`.
    pub fn check_positive(&mut self, pointer: &str, value: f64, max: impl Into<Bound>, unit: &str) -> bool {
        let max = max.into();
        if !value.is_finite() {
            self.push(pointer, format!("must be a finite number, got {}", number(value)));
            false
        } else if value <= 0.0 {
            self.push(pointer, format!("{} must be greater than 0", with_unit(value, unit)));
            false
        } else if value > max.value() {
            let message = format!("{} exceeds the limit of {}", with_unit(value, unit), with_unit(max.value(), unit));
            match max {
                Bound::Limit(limit) => self.push_over(pointer, message, limit),
                Bound::Value(_) => self.push(pointer, message),
            }
            false
        } else {
            true
        }
    }
}

/// One end of an allowed range: a number the physics or the format sets, or a configured limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    /// A fixed number.
    Value(f64),
    /// A configured limit (its value is the bound).
    Limit(Limit),
}

impl Bound {
    /// The bound's number.
    pub fn value(self) -> f64 {
        match self {
            Self::Value(v) => v,
            Self::Limit(limit) => limit.value(),
        }
    }
}

impl From<f64> for Bound {
    fn from(value: f64) -> Self {
        Self::Value(value)
    }
}

impl From<Limit> for Bound {
    fn from(limit: Limit) -> Self {
        Self::Limit(limit)
    }
}

/// A number as messages print it: the shortest text that reads back to the same f64, in
/// scientific notation when it is large (>= 1e6) or small (< 1e-4), so `1e308` stays `1e308`.
pub fn number(value: f64) -> String {
    let magnitude = value.abs();
    if !value.is_finite() || value == 0.0 || (1e-4..1e6).contains(&magnitude) {
        format!("{value}")
    } else {
        format!("{value:e}")
    }
}

/// `number(value)` followed by its unit, or alone when the quantity has none.
pub fn with_unit(value: f64, unit: &str) -> String {
    format!("{}{}", number(value), unit_suffix(unit))
}

/// " unit", or nothing for a unitless quantity (no double or trailing spaces in messages).
fn unit_suffix(unit: &str) -> String {
    if unit.is_empty() { String::new() } else { format!(" {unit}") }
}

/// User text as a message quotes it: in double quotes, escaped, and cut after `MAX_QUOTED_CHARS`
/// characters with an ellipsis and the full length, so a 20 MB name costs a line, not 20 MB.
pub fn quote(text: &str) -> String {
    match text.char_indices().nth(MAX_QUOTED_CHARS) {
        None => format!("{text:?}"),
        Some((cut, _)) => {
            let shown = &text[..cut];
            format!("{:?}... ({} characters)", shown, text.chars().count())
        }
    }
}

/// `text` with every long span between backticks or double quotes cut as `quote` cuts it: serde's
/// messages quote the input (unknown fields, variants, strings) without a bound.
pub fn shorten_quoted(text: &str) -> String {
    let mut out = String::with_capacity(text.len().min(4 * MAX_QUOTED_CHARS + 256));
    let mut rest = text;
    while let Some(open) = rest.find(['`', '"']) {
        let delimiter = rest.as_bytes()[open] as char;
        out.push_str(&rest[..=open]);
        let after = &rest[open + 1..];
        let Some(close) = after.find(delimiter) else {
            out.push_str(&cut(after));
            return out;
        };
        let inner = &after[..close];
        out.push_str(&cut(inner));
        out.push(delimiter);
        rest = &after[close + 1..];
    }
    out.push_str(rest);
    out
}

/// Names found in the input (columns, keys, variables), comma-separated: at most
/// `MAX_FIELD_ERRORS` of them, each cut as `quote` cuts, then how many more there are.
pub fn listing(names: &[String]) -> String {
    let mut out: Vec<String> = names.iter().take(MAX_FIELD_ERRORS).map(|n| cut(n)).collect();
    if names.len() > MAX_FIELD_ERRORS {
        out.push(format!("... and {} more", names.len() - MAX_FIELD_ERRORS));
    }
    out.join(", ")
}

/// The first `MAX_QUOTED_CHARS` characters of `inner`, then "..." and the full length (unquoted).
pub fn cut(inner: &str) -> String {
    match inner.char_indices().nth(MAX_QUOTED_CHARS) {
        None => inner.to_string(),
        Some((at, _)) => format!("{}... ({} characters)", &inner[..at], inner.chars().count()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_compact_and_round_trip() {
        assert_eq!(number(1e308), "1e308");
        assert_eq!(number(2100.0), "2100");
        assert_eq!(number(0.25), "0.25");
        assert_eq!(number(0.0), "0");
        assert_eq!(number(2.5e-6), "2.5e-6");
        assert_eq!(number(1e6), "1e6");
        assert_eq!(number(-3.5e7), "-3.5e7");
        assert_eq!(number(999_999.5), "999999.5");
        assert_eq!(number(f64::INFINITY), "inf");
        for v in [1e308, 5e-324, 0.1 + 0.2, 123456789.123, -1e-5, 7.92] {
            assert_eq!(number(v).parse::<f64>().unwrap(), v, "{v}");
        }
    }

    #[test]
    fn range_messages_have_no_stray_spaces() {
        let mut e = FieldErrors::new();
        e.check_range("/a", 0.0, 0.5, 1.0, "");
        e.check_range("/b", 1e308, 10.0, 30000.0, "rpm");
        e.check_positive("/c", 0.0, 1.0, "");
        e.check_positive("/d", 2e6, 1e6, "N");
        let m: Vec<String> = e.into_vec().into_iter().map(|e| e.message).collect();
        assert_eq!(m[0], "0 is outside the allowed range [0.5, 1]");
        assert_eq!(m[1], "1e308 rpm is outside the allowed range [10, 30000] rpm");
        assert_eq!(m[2], "0 must be greater than 0");
        assert_eq!(m[3], "2e6 N exceeds the limit of 1e6 N");
    }

    #[test]
    fn the_list_is_capped_with_a_count_of_the_rest() {
        let mut e = FieldErrors::new();
        for i in 0..1000 {
            e.push(format!("/x/{i}"), "bad");
        }
        assert_eq!(e.count(), 1000);
        let v = e.into_vec();
        assert_eq!(v.len(), MAX_FIELD_ERRORS + 1);
        assert_eq!(v[MAX_FIELD_ERRORS - 1].pointer, format!("/x/{}", MAX_FIELD_ERRORS - 1));
        assert!(v[MAX_FIELD_ERRORS].message.starts_with("... and 980 more"), "{}", v[MAX_FIELD_ERRORS].message);
        let mut few = FieldErrors::new();
        few.push("/a", "bad");
        assert_eq!(few.into_vec().len(), 1);
    }

    #[test]
    fn quoted_input_is_cut_with_its_length() {
        assert_eq!(quote("UER204"), "\"UER204\"");
        let long = "x".repeat(1_000_000);
        let q = quote(&long);
        assert!(q.len() < 100, "{q}");
        assert!(q.ends_with("... (1000000 characters)"), "{q}");
        // Multi-byte characters are never split.
        let q = quote(&"é".repeat(100));
        assert!(q.contains("(100 characters)"), "{q}");
        let s = shorten_quoted(&format!("unknown field `{long}`, expected `seed`"));
        assert!(s.len() < 150 && s.ends_with("characters)`, expected `seed`"), "{s}");
        assert_eq!(shorten_quoted("invalid type: string \"fast\""), "invalid type: string \"fast\"");
        let names: Vec<String> = (0..1000).map(|i| format!("{i}{long}")).collect();
        let l = listing(&names);
        assert!(l.len() < 3000 && l.ends_with(", ... and 980 more"), "{}", &l[l.len() - 40..]);
        assert_eq!(listing(&["a".into(), "b".into()]), "a, b");
    }
}
