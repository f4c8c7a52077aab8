//! Diagnosis from the squared-envelope markers: the evidence per fault family, a confidence
//! derived from it, and a verdict.
//!
//! A family can be the verdict only through its fundamental (BPFO, BPFI, 2 BSF, FTF): the line
//! must stand `min_prominence` times above its local floor, carry at least `min_modulation` of
//! the mean squared envelope (the band's energy modulated at the fault rate), and not be better
//! explained by a colliding line of another family. Harmonics and sidebands only add to the
//! evidence, and only when no other family's line is expected within the collision distance (half
//! the search tolerance, 1 % by default): on the 6205, 3 x BPFO and 2 x BPFI are 0.7 % apart.
//! The ball family is read as a ball defect strikes: the 2 BSF line (both races once per spin),
//! its harmonics, its FTF sidebands (the cage carries the ball in and out of the load zone) and
//! the odd BSF lines.
//!
//! **Confidence.** The squared envelope of Gaussian noise has exponentially distributed bins
//! (chi-squared, 2 degrees of freedom), so one bin exceeds `p` times the median with probability
//! `2^-p`, and the largest of `M` independent bins does with `1 - (1 - 2^-p)^M`. Each measured line
//! of a family (the fundamental over its search window, every harmonic and sideband over its
//! coherence window) gets that chance of being noise; their product `P` is the chance that noise
//! alone shows the family's lines this strongly. The family's `evidence` is `-log10 P` (decades)
//! and its `confidence` is `1 - P`: in [0, 1], rising with the fundamental's prominence and, once
//! the fundamental is detected, with every harmonic or sideband found. The verdict is the detected
//! family with the most evidence; `inconclusive` (both named in `competing`) when a second detected
//! family's evidence is within `COMPETING_DECADES` of it; `none` when no fundamental passes. A
//! noise-free simulation is strictly periodic, so even a healthy bearing's envelope has a clean
//! line at BPFO (varying compliance) over a floor of round-off: its prominence is huge and only the
//! modulation test can hold it back; give simulated signals measurement noise for a meaningful verdict.

use super::envelope::Band;
use super::markers::{Family, Marker, Source};
use super::spectrum::Spectrum;
use serde::Serialize;

/// The verdict of a diagnosis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Outer race defect (BPFO).
    OuterRace,
    /// Inner race defect (BPFI, f_r sidebands).
    InnerRace,
    /// Ball defect (2 BSF, FTF sidebands).
    Ball,
    /// Cage defect (FTF).
    Cage,
    /// No fault line stands out.
    None,
    /// Two families' evidence is too close to pick one: both are named in `competing`.
    Inconclusive,
}

impl Verdict {
    /// The name used in documents.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::OuterRace => "outer_race",
            Verdict::InnerRace => "inner_race",
            Verdict::Ball => "ball",
            Verdict::Cage => "cage",
            Verdict::None => "none",
            Verdict::Inconclusive => "inconclusive",
        }
    }

    fn of(family: Family) -> Verdict {
        match family {
            Family::OuterRace => Verdict::OuterRace,
            Family::InnerRace => Verdict::InnerRace,
            Family::Ball => Verdict::Ball,
            Family::Cage => Verdict::Cage,
            Family::Shaft => Verdict::None,
        }
    }
}

/// Thresholds of the diagnosis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiagnosisSettings {
    /// A fundamental must stand this many times above its local floor.
    pub min_prominence: f64,
    /// A fundamental's line must be at least this fraction of the mean squared envelope.
    pub min_modulation: f64,
    /// A harmonic or sideband supports its family from this prominence on.
    pub support_prominence: f64,
}

/// Default `min_prominence`: ten times the floor's squared-envelope amplitude (10 dB, the
/// squared envelope being a power-like quantity, as `tests/integration/physics.rs` counts decibels).
pub const DEFAULT_MIN_PROMINENCE: f64 = 10.0;
/// Default `min_modulation`.
pub const DEFAULT_MIN_MODULATION: f64 = 0.02;
/// Default `support_prominence`: the largest of a few dozen noise bins is about 3x their median.
pub const DEFAULT_SUPPORT_PROMINENCE: f64 = 4.0;
/// A harmonic or sideband supports its family only within this fraction (or two bins) of where
/// the fundamental as found puts it.
pub const COHERENCE_FRACTION: f64 = 0.005;

impl Default for DiagnosisSettings {
    fn default() -> Self {
        Self {
            min_prominence: DEFAULT_MIN_PROMINENCE,
            min_modulation: DEFAULT_MIN_MODULATION,
            support_prominence: DEFAULT_SUPPORT_PROMINENCE,
        }
    }
}

/// A second detected family whose evidence is within this many decades of the strongest one's
/// (a noise probability within a factor of ten) makes the verdict `inconclusive`.
pub const COMPETING_DECADES: f64 = 1.0;
/// Effective noise bandwidth of the Hann window (bins): neighbouring bins closer than this are not
/// independent, so a window of `w` Hz holds `w / (1.5 resolution)` independent bins.
const HANN_ENBW_BINS: f64 = 1.5;

/// Score of each fault family.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Scores {
    /// Outer race.
    pub outer_race: f64,
    /// Inner race.
    pub inner_race: f64,
    /// Ball.
    pub ball: f64,
    /// Cage.
    pub cage: f64,
}

/// What one family's markers show.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct FamilyEvidence {
    /// The family.
    pub family: Verdict,
    /// Label of its fundamental marker.
    pub fundamental: String,
    /// Prominence of the fundamental over its floor (absent beyond the spectrum).
    pub fundamental_prominence: Option<f64>,
    /// Fundamental amplitude over the mean squared envelope.
    pub fundamental_modulation: Option<f64>,
    /// Whether the fundamental passed every test.
    pub fundamental_detected: bool,
    /// Harmonics (and BSF lines for the ball) that support the family.
    pub supporting_harmonics: Vec<String>,
    /// Sidebands that support the family.
    pub supporting_sidebands: Vec<String>,
    /// Lines left out because another family's window holds them.
    pub collisions: Vec<String>,
    /// The score: the fundamental's dB above the support threshold, plus half the mean of its
    /// harmonics' and a quarter the mean of its sidebands' (lines absent or too weak count 0).
    pub score: f64,
    /// Number of harmonics (and odd BSF lines for the ball) found in support.
    pub harmonics_found: usize,
    /// Number of sidebands found in support.
    pub sidebands_found: usize,
    /// The band whose squared envelope the evidence was read in (Hz).
    pub band: Band,
    /// Decades of evidence: -log10 of the chance that noise alone shows these lines this strongly.
    pub evidence: f64,
    /// 1 - that chance: in [0, 1], monotone in the fundamental's prominence and in each
    /// harmonic's and sideband's (these count once the fundamental is detected).
    pub confidence: f64,
}

/// The verdict, the scores and the evidence.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Diagnosis {
    /// `outer_race`, `inner_race`, `ball`, `cage`, `none`, or `inconclusive` (see `competing`).
    pub verdict: Verdict,
    /// The verdict family's confidence; for `none`, the most confident family's (from its
    /// fundamental alone, as no fundamental passed); for `inconclusive`, the stronger competitor's.
    pub confidence: f64,
    /// The families whose evidence competes, strongest first, when the verdict is `inconclusive`.
    pub competing: Vec<Verdict>,
    /// Score of every family (0 when nothing supports it).
    pub scores: Scores,
    /// The evidence per family.
    pub families: Vec<FamilyEvidence>,
    /// The evidence in words, verdict first.
    pub evidence: Vec<String>,
    /// How the verdict is decided, with the thresholds used.
    pub rule: String,
}

fn decibels_over(prominence: f64, threshold: f64) -> f64 {
    if prominence > threshold { 20.0 * (prominence / threshold).log10() } else { 0.0 }
}

/// The chance that the largest of `bins` independent noise bins of a squared-envelope spectrum
/// stands `prominence` times above their median: `1 - (1 - 2^-p)^M`.
pub fn noise_probability(prominence: f64, bins: f64) -> f64 {
    if !prominence.is_finite() {
        return if prominence > 0.0 { f64::MIN_POSITIVE } else { 1.0 };
    }
    let single = 2f64.powf(-prominence.max(0.0));
    // 1 - (1 - q)^M, without cancellation for small q.
    (-(bins.max(1.0) * (-single).ln_1p()).exp_m1()).clamp(f64::MIN_POSITIVE, 1.0)
}

/// Diagnoses from markers measured on the squared-envelope `spectrum` of `band`, whose mean
/// squared envelope (the line removed at 0 Hz) is `mean_squared_envelope`.
pub fn diagnose(
    spectrum: &Spectrum,
    markers: &[Marker],
    mean_squared_envelope: f64,
    band: Band,
    settings: &DiagnosisSettings,
) -> Diagnosis {
    let mut families = Vec::new();
    for family in [Family::OuterRace, Family::InnerRace, Family::Ball, Family::Cage] {
        families.push(family_evidence(family, spectrum, markers, mean_squared_envelope, band, settings));
    }
    let mut detected: Vec<&FamilyEvidence> = families.iter().filter(|f| f.fundamental_detected).collect();
    detected.sort_by(|a, b| b.evidence.total_cmp(&a.evidence));
    let (verdict, competing) = match detected.as_slice() {
        [] => (Verdict::None, Vec::new()),
        [first, second, ..] if first.evidence - second.evidence < COMPETING_DECADES => {
            (Verdict::Inconclusive, vec![first.family, second.family])
        }
        [first, ..] => (first.family, Vec::new()),
    };
    let confidence = match detected.first() {
        Some(f) => f.confidence,
        None => families.iter().map(|f| f.confidence).fold(0.0, f64::max),
    };
    let score_of = |v: Verdict| families.iter().find(|f| f.family == v).map_or(0.0, |f| f.score);
    let scores = Scores {
        outer_race: score_of(Verdict::OuterRace),
        inner_race: score_of(Verdict::InnerRace),
        ball: score_of(Verdict::Ball),
        cage: score_of(Verdict::Cage),
    };
    let mut evidence = Vec::new();
    match (verdict, competing.as_slice()) {
        (Verdict::None, _) => {
            evidence.push("verdict none: no fault fundamental stands out of the envelope spectrum".into())
        }
        (Verdict::Inconclusive, [a, b]) => evidence.push(format!(
            "verdict inconclusive: {} and {} both stand out, their evidence within {COMPETING_DECADES} decade",
            a.name(),
            b.name()
        )),
        (v, _) => evidence.push(format!(
            "verdict {}: the detected family with the most evidence (confidence {confidence:.3})",
            v.name()
        )),
    }
    for f in &families {
        evidence.push(describe(f, markers, settings));
    }
    let rule = format!(
        "a family can be the verdict only through its fundamental (BPFO, BPFI, 2BSF, FTF) in the squared-envelope \
         spectrum: at least {}x its local median floor, at least {} of the mean squared envelope, and not closer to another \
         family's expected line. Each family's evidence is -log10 of the chance that Gaussian noise shows its lines this \
         strongly (a bin exceeds p times the median with probability 2^-p; the fundamental over its search window, and once \
         it is detected each harmonic, odd BSF line and sideband over its coherence window of 0.5 % or two bins around where \
         the fundamental as found puts it; lines of another family expected within the collision distance are left out); \
         confidence is 1 minus that chance. The detected family with the most evidence wins; inconclusive when a second \
         detected family is within {COMPETING_DECADES} decade of it; none when no fundamental passes. The score (dB above \
         {}x the floor, plus half the mean dB of the harmonics and a quarter that of the sidebands) is kept for comparison.",
        settings.min_prominence, settings.min_modulation, settings.support_prominence
    );
    Diagnosis { verdict, confidence, competing, scores, families, evidence, rule }
}

fn family_evidence(
    family: Family,
    spectrum: &Spectrum,
    markers: &[Marker],
    mean_squared: f64,
    band: Band,
    s: &DiagnosisSettings,
) -> FamilyEvidence {
    let independent = |width_hz: f64| width_hz / (HANN_ENBW_BINS * spectrum.resolution_hz);
    let mine: Vec<&Marker> = markers.iter().filter(|m| m.family == family).collect();
    // The ball's strike rate is 2 BSF; odd BSF harmonics support it (even ones are 2 BSF's own).
    let fundamental = mine.iter().copied().find(|m| m.is_fundamental() && m.source != Source::Bsf);
    let mut collisions = Vec::new();
    let (mut detected, mut score) = (false, 0.0);
    let mut harmonics = Vec::new();
    let mut sidebands = Vec::new();
    let Some(fund) = fundamental else {
        return FamilyEvidence {
            family: Verdict::of(family),
            fundamental: String::new(),
            fundamental_prominence: None,
            fundamental_modulation: None,
            fundamental_detected: false,
            supporting_harmonics: harmonics,
            supporting_sidebands: sidebands,
            collisions,
            score,
            harmonics_found: 0,
            sidebands_found: 0,
            band,
            evidence: 0.0,
            confidence: 0.0,
        };
    };
    let label = fund.label.clone();
    let prominence = fund.prominence;
    let modulation = match (fund.amplitude, mean_squared > 0.0) {
        (Some(a), true) => Some(a / mean_squared),
        (Some(_), false) => Some(0.0),
        _ => None,
    };
    // log10 of the chance that noise alone shows the lines found.
    let mut log_noise = 0.0;
    let mut log_fundamental = 0.0;
    if let Some(found) = fund.found_hz {
        let better_explained = closer_elsewhere(fund, found, markers);
        if better_explained {
            collisions.push(format!("{} (nearer {})", fund.label, fund.collides_with.join(", ")));
        }
        detected = prominence.is_some_and(|p| p >= s.min_prominence)
            && modulation.is_some_and(|q| q >= s.min_modulation)
            && !better_explained;
        score += prominence.map_or(0.0, |p| decibels_over(p, s.support_prominence));
        if let Some(p) = prominence
            && !better_explained
        {
            log_noise += noise_probability(p, independent(fund.search_hz.width_hz())).log10();
        }
        log_fundamental = log_noise;
        // Harmonics and sidebands must sit where the fundamental as found puts them (a speed
        // error or slip moves the whole family together), not merely somewhere in their window.
        let shift = found - fund.expected_hz;
        let (mut harmonic_db, mut harmonic_count, mut sideband_db, mut sideband_count) = (0.0, 0usize, 0.0, 0usize);
        for m in mine.iter().filter(|m| m.label != fund.label) {
            if m.source == Source::Bsf && m.harmonic % 2 == 0 {
                continue;
            }
            if m.noise_floor.is_none() {
                continue;
            }
            if !m.collides_with.is_empty() {
                collisions.push(format!("{} (with {})", m.label, m.collides_with.join(", ")));
                continue;
            }
            if m.sideband == 0 {
                harmonic_count += 1;
            } else {
                sideband_count += 1;
            }
            let carrier = if m.source == Source::Bsf { 0.5 * f64::from(m.harmonic) } else { f64::from(m.harmonic) };
            let coherent_hz = m.expected_hz + carrier * shift;
            let tolerance_hz = (COHERENCE_FRACTION * coherent_hz).max(2.0 * spectrum.resolution_hz);
            let (Some(floor), Some(peak)) = (m.noise_floor, spectrum.peak_near(coherent_hz, tolerance_hz)) else {
                continue;
            };
            let p = peak.amplitude / floor.max(f64::MIN_POSITIVE);
            log_noise += noise_probability(p, independent(2.0 * tolerance_hz)).log10();
            if p < s.support_prominence {
                continue;
            }
            if m.sideband == 0 {
                harmonics.push(m.label.clone());
                harmonic_db += decibels_over(p, s.support_prominence);
            } else {
                sidebands.push(m.label.clone());
                sideband_db += decibels_over(p, s.support_prominence);
            }
        }
        // Means over the family's measurable lines, so a family with many sidebands cannot win
        // on their number in a spectrum full of lines.
        if harmonic_count > 0 {
            score += 0.5 * harmonic_db / harmonic_count as f64;
        }
        if sideband_count > 0 {
            score += 0.25 * sideband_db / sideband_count as f64;
        }
    }
    FamilyEvidence {
        family: Verdict::of(family),
        fundamental: label,
        fundamental_prominence: prominence,
        fundamental_modulation: modulation,
        fundamental_detected: detected,
        collisions,
        score,
        harmonics_found: harmonics.len(),
        sidebands_found: sidebands.len(),
        band,
        // Harmonics and sidebands add to the evidence of a detected fundamental only: a family
        // is classified by its fundamental, so the lines of an undetected one carry nothing.
        evidence: -(if detected { log_noise } else { log_fundamental }),
        confidence: 1.0 - 10f64.powf(if detected { log_noise } else { log_fundamental }),
        supporting_harmonics: harmonics,
        supporting_sidebands: sidebands,
    }
}

/// True when the peak at `found_hz` lies relatively nearer a colliding family's expected line.
fn closer_elsewhere(m: &Marker, found_hz: f64, markers: &[Marker]) -> bool {
    let own = (found_hz / m.expected_hz - 1.0).abs();
    markers.iter().filter(|o| m.collides_with.contains(&o.label)).any(|o| (found_hz / o.expected_hz - 1.0).abs() < own)
}

fn describe(f: &FamilyEvidence, markers: &[Marker], s: &DiagnosisSettings) -> String {
    let name = f.family.name();
    let fundamental = markers.iter().find(|m| m.label == f.fundamental);
    let Some(m) = fundamental else { return format!("{name}: no fundamental marker") };
    let (Some(found), Some(p), Some(q)) = (m.found_hz, f.fundamental_prominence, f.fundamental_modulation) else {
        return format!(
            "{name}: {} at {:.2} Hz is not measured (its window {:.2}-{:.2} Hz reaches the DC bin or lies beyond the spectrum)",
            m.label, m.expected_hz, m.search_hz.low_hz, m.search_hz.high_hz
        );
    };
    let mut text = format!(
        "{name}: {} found at {found:.2} Hz (expected {:.2} Hz), {p:.1}x its floor, {:.1} % of the mean squared envelope",
        m.label,
        m.expected_hz,
        100.0 * q
    );
    if f.fundamental_detected {
        text.push_str(" - detected");
    } else {
        let mut why = Vec::new();
        if p < s.min_prominence {
            why.push(format!("below {}x", s.min_prominence));
        }
        if q < s.min_modulation {
            why.push(format!("below {} % modulation", 100.0 * s.min_modulation));
        }
        if f.collisions.iter().any(|c| c.starts_with(&m.label)) {
            why.push("nearer another family's line".into());
        }
        text.push_str(&format!(" - not detected ({})", why.join(", ")));
    }
    if !f.supporting_harmonics.is_empty() {
        text.push_str(&format!("; harmonics {}", f.supporting_harmonics.join(", ")));
    }
    if !f.supporting_sidebands.is_empty() {
        text.push_str(&format!("; sidebands {}", f.supporting_sidebands.join(", ")));
    }
    if !f.collisions.is_empty() {
        text.push_str(&format!("; set aside {}", f.collisions.join("; ")));
    }
    text.push_str(&format!(
        "; score {:.1}, evidence {:.1} decades, confidence {:.3}",
        f.score, f.evidence, f.confidence
    ));
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bearing::{FaultFrequencies, catalog};
    use crate::signal::markers::{MarkerSettings, marker_specs, measure_markers};
    use crate::signal::spectrum::Spectrum;

    /// A flat unit floor with lines of the given amplitude at the given frequencies.
    fn spectrum_with(lines: &[(f64, f64)]) -> Spectrum {
        let resolution_hz = 0.1;
        let mut amplitudes = vec![1.0; 12_000];
        for &(f, a) in lines {
            amplitudes[(f / resolution_hz).round() as usize] = a;
        }
        Spectrum { resolution_hz, amplitudes }
    }

    fn run(lines: &[(f64, f64)], mean_squared: f64) -> Diagnosis {
        let g = catalog::lookup("6205-2RS JEM").unwrap().geometry;
        let f = FaultFrequencies::at_rpm(&g, 1797.0);
        let spectrum = spectrum_with(lines);
        let markers = measure_markers(&spectrum, &marker_specs(&f, 3, 2), &MarkerSettings::default());
        diagnose(&spectrum, &markers, mean_squared, Band::new(2000.0, 5000.0), &DiagnosisSettings::default())
    }

    fn freqs() -> FaultFrequencies {
        FaultFrequencies::at_rpm(&catalog::lookup("6205-2RS JEM").unwrap().geometry, 1797.0)
    }

    #[test]
    fn an_outer_race_pattern_is_outer_race_even_with_the_3bpfo_2bpfi_collision() {
        let f = freqs();
        let d = run(&[(f.bpfo_hz, 200.0), (2.0 * f.bpfo_hz, 100.0), (3.0 * f.bpfo_hz, 150.0)], 1000.0);
        assert_eq!(d.verdict, Verdict::OuterRace, "{:#?}", d.evidence);
        let outer = &d.families[0];
        assert!(outer.supporting_harmonics.contains(&"2xBPFO".to_string()));
        assert!(outer.collisions.iter().any(|c| c.starts_with("3xBPFO")), "{:?}", outer.collisions);
        // The 3 x BPFO line sits in 2 x BPFI's window, but cannot make an inner race fault
        let inner = &d.families[1];
        assert!(!inner.fundamental_detected);
        assert!(inner.supporting_harmonics.is_empty());
        assert!(d.scores.outer_race > d.scores.inner_race);
    }

    #[test]
    fn an_inner_race_pattern_with_sidebands_is_inner_race() {
        let f = freqs();
        let d = run(
            &[
                (f.bpfi_hz, 80.0),
                (f.bpfi_hz - f.shaft_hz, 30.0),
                (f.bpfi_hz + f.shaft_hz, 25.0),
                (2.0 * f.bpfi_hz, 40.0),
                (f.shaft_hz, 60.0),
            ],
            1000.0,
        );
        assert_eq!(d.verdict, Verdict::InnerRace, "{:#?}", d.evidence);
        let inner = &d.families[1];
        assert_eq!(inner.supporting_sidebands.len(), 2, "{:?}", inner.supporting_sidebands);
        assert!(inner.collisions.iter().any(|c| c.starts_with("2xBPFI")));
    }

    #[test]
    fn a_harmonic_alone_never_makes_a_verdict() {
        let f = freqs();
        // Only 3 x BPFO (= 2 x BPFI within 0.7 %) and shaft lines: no fundamental, no verdict
        let d = run(&[(3.0 * f.bpfo_hz, 500.0), (f.shaft_hz, 100.0), (2.0 * f.shaft_hz, 50.0)], 1000.0);
        assert_eq!(d.verdict, Verdict::None, "{:#?}", d.evidence);
        assert!(d.evidence[0].starts_with("verdict none"));
    }

    #[test]
    fn a_weak_modulation_or_a_low_prominence_is_none() {
        let f = freqs();
        // Prominent, but only 0.5 % of the envelope's mean: a clean but shallow periodicity
        let d = run(&[(f.bpfo_hz, 50.0)], 10_000.0);
        assert_eq!(d.verdict, Verdict::None);
        assert!(d.evidence.iter().any(|e| e.contains("modulation")), "{:#?}", d.evidence);
        // Deep, but only 5x the floor
        let d = run(&[(f.bpfo_hz, 5.0)], 10.0);
        assert_eq!(d.verdict, Verdict::None);
    }

    #[test]
    fn ball_and_cage_are_found_by_their_fundamentals() {
        let f = freqs();
        let d = run(&[(f.two_bsf_hz, 60.0), (f.two_bsf_hz - f.ftf_hz, 20.0), (f.two_bsf_hz + f.ftf_hz, 20.0)], 1000.0);
        assert_eq!(d.verdict, Verdict::Ball, "{:#?}", d.evidence);
        let d = run(&[(f.ftf_hz, 60.0), (2.0 * f.ftf_hz, 20.0)], 1000.0);
        assert_eq!(d.verdict, Verdict::Cage, "{:#?}", d.evidence);
    }
}
