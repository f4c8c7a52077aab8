//! Fault markers: where each characteristic line of a bearing should be (f_r, FTF, BPFO, BPFI,
//! BSF, 2 BSF, their harmonics, BPFI +/- k f_r and 2 BSF +/- k FTF), and what a spectrum holds
//! there: the largest bin in a tolerance window, and how far it stands above the local floor.

use super::envelope::Band;
use super::spectrum::Spectrum;
use crate::bearing::FaultFrequencies;
use serde::{Deserialize, Serialize};

/// Which characteristic frequency a marker is a multiple of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// Shaft rotation f_r.
    Shaft,
    /// Fundamental train (cage) frequency.
    Ftf,
    /// Ball pass frequency, outer race.
    Bpfo,
    /// Ball pass frequency, inner race.
    Bpfi,
    /// Ball spin frequency.
    Bsf,
    /// Twice the ball spin frequency: a ball defect's strike rate.
    TwoBsf,
}

/// The fault a marker speaks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// Shaft lines: no fault of the bearing, but they can collide with one.
    Shaft,
    /// Cage (FTF).
    Cage,
    /// Outer race (BPFO).
    OuterRace,
    /// Inner race (BPFI and its f_r sidebands).
    InnerRace,
    /// Ball (2 BSF with its FTF sidebands, and BSF).
    Ball,
}

impl Source {
    /// Short label used in marker names.
    pub fn label(self) -> &'static str {
        match self {
            Source::Shaft => "fr",
            Source::Ftf => "FTF",
            Source::Bpfo => "BPFO",
            Source::Bpfi => "BPFI",
            Source::Bsf => "BSF",
            Source::TwoBsf => "2BSF",
        }
    }

    /// The frequency (Hz) of this source at the given speed.
    pub fn frequency_hz(self, f: &FaultFrequencies) -> f64 {
        match self {
            Source::Shaft => f.shaft_hz,
            Source::Ftf => f.ftf_hz,
            Source::Bpfo => f.bpfo_hz,
            Source::Bpfi => f.bpfi_hz,
            Source::Bsf => f.bsf_hz,
            Source::TwoBsf => f.two_bsf_hz,
        }
    }

    /// The family this source's lines speak for.
    pub fn family(self) -> Family {
        match self {
            Source::Shaft => Family::Shaft,
            Source::Ftf => Family::Cage,
            Source::Bpfo => Family::OuterRace,
            Source::Bpfi => Family::InnerRace,
            Source::Bsf | Source::TwoBsf => Family::Ball,
        }
    }
}

/// Where a marker is expected, before looking at a spectrum.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerSpec {
    /// Name, e.g. `2xBPFI-1fr`.
    pub label: String,
    /// The frequency it is a multiple of.
    pub source: Source,
    /// Harmonic number, 1 = the fundamental.
    pub harmonic: u32,
    /// Sideband order: 0 for the line itself, +/- k for k times `sideband_of` above or below.
    pub sideband: i32,
    /// What the sideband spacing is (f_r for BPFI, FTF for 2 BSF).
    pub sideband_of: Option<Source>,
    /// Expected frequency (Hz).
    pub expected_hz: f64,
}

/// The markers of a bearing at a speed: harmonics 1..=`harmonics` of every source, and sidebands
/// +/- 1..=`sidebands` around each BPFI harmonic (spacing f_r) and each 2 BSF harmonic (FTF).
pub fn marker_specs(f: &FaultFrequencies, harmonics: u32, sidebands: u32) -> Vec<MarkerSpec> {
    let mut out = Vec::new();
    for source in [Source::Shaft, Source::Ftf, Source::Bpfo, Source::Bpfi, Source::Bsf, Source::TwoBsf] {
        let spacing = match source {
            Source::Bpfi => Some(Source::Shaft),
            Source::TwoBsf => Some(Source::Ftf),
            _ => None,
        };
        for h in 1..=harmonics {
            let centre = f64::from(h) * source.frequency_hz(f);
            let base = format!("{h}x{}", source.label());
            out.push(MarkerSpec {
                label: base.clone(),
                source,
                harmonic: h,
                sideband: 0,
                sideband_of: None,
                expected_hz: centre,
            });
            if let Some(of) = spacing {
                for k in 1..=sidebands as i32 {
                    for sign in [-1, 1] {
                        let order = sign * k;
                        let expected_hz = centre + f64::from(order) * of.frequency_hz(f);
                        if expected_hz <= 0.0 {
                            continue;
                        }
                        out.push(MarkerSpec {
                            label: format!("{base}{}{k}{}", if sign < 0 { "-" } else { "+" }, of.label()),
                            source,
                            harmonic: h,
                            sideband: order,
                            sideband_of: Some(of),
                            expected_hz,
                        });
                    }
                }
            }
        }
    }
    out
}

/// How wide to search and where to take the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerSettings {
    /// Half-width of the search window as a fraction of the expected frequency (speed error).
    pub tolerance_fraction: f64,
    /// Minimum half-width of the search window, in bins.
    pub min_bins: f64,
    /// The floor is the median over this many half-widths either side, outside the window.
    pub floor_span: f64,
    /// Lines of two families whose expected frequencies are closer than this fraction (or two
    /// bins) cannot be told apart, whatever the speed error: they collide.
    pub collision_fraction: f64,
}

impl Default for MarkerSettings {
    fn default() -> Self {
        Self { tolerance_fraction: 0.02, min_bins: 2.0, floor_span: 5.0, collision_fraction: 0.01 }
    }
}

/// A marker measured on a spectrum.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Marker {
    /// Name, e.g. `1xBPFO`, `2xBPFI-1fr`, `1x2BSF+1FTF`.
    pub label: String,
    /// The frequency it is a multiple of.
    pub source: Source,
    /// The fault it speaks for.
    pub family: Family,
    /// Harmonic number, 1 = the fundamental.
    pub harmonic: u32,
    /// Sideband order (0: the line itself).
    pub sideband: i32,
    /// Sideband spacing source, when a sideband.
    pub sideband_of: Option<Source>,
    /// Expected frequency at the speed used (Hz).
    pub expected_hz: f64,
    /// The window searched (Hz).
    pub search_hz: Band,
    /// Frequency of the largest bin in the window, interpolated (Hz); absent when the window lies
    /// beyond the spectrum or reaches its DC bin (unresolved).
    pub found_hz: Option<f64>,
    /// Its amplitude, in the spectrum's unit.
    pub amplitude: Option<f64>,
    /// Median amplitude around the window (the local noise floor).
    pub noise_floor: Option<f64>,
    /// Amplitude over the noise floor.
    pub prominence: Option<f64>,
    /// Markers of other families expected within the collision distance (a harmonic collision).
    pub collides_with: Vec<String>,
}

impl Marker {
    /// True when this is a fundamental line (harmonic 1, no sideband).
    pub fn is_fundamental(&self) -> bool {
        self.harmonic == 1 && self.sideband == 0
    }
}

/// Measures each marker on `spectrum`.
pub fn measure_markers(spectrum: &Spectrum, specs: &[MarkerSpec], settings: &MarkerSettings) -> Vec<Marker> {
    let global_max = spectrum.amplitudes.iter().copied().fold(0.0f64, f64::max);
    let floor_min = (global_max * 1e-12).max(f64::MIN_POSITIVE);
    let half_width = |f: f64| (settings.tolerance_fraction * f).max(settings.min_bins * spectrum.resolution_hz);
    let mut markers: Vec<Marker> = specs
        .iter()
        .map(|s| {
            let w = half_width(s.expected_hz);
            let search = Band::new((s.expected_hz - w).max(0.0), s.expected_hz + w);
            // Measurable: the window lies within the spectrum and clear of the DC bin (a line
            // nearer 0 Hz than that is not resolved by this record's length).
            let inside = !spectrum.is_empty()
                && search.high_hz <= spectrum.max_hz() + 1e-9
                && search.low_hz > 0.5 * spectrum.resolution_hz;
            let (mut found_hz, mut amplitude, mut noise_floor, mut prominence) = (None, None, None, None);
            let peak = if inside { spectrum.peak_in(search.low_hz, search.high_hz) } else { None };
            if let Some(peak) = peak {
                let span = settings.floor_span * w;
                let floor = spectrum
                    .median_in(s.expected_hz - span, s.expected_hz + span, Some((search.low_hz, search.high_hz)))
                    .unwrap_or(0.0);
                found_hz = Some(peak.frequency_hz);
                amplitude = Some(peak.amplitude);
                noise_floor = Some(floor);
                prominence = Some(peak.amplitude / floor.max(floor_min));
            }
            Marker {
                label: s.label.clone(),
                source: s.source,
                family: s.source.family(),
                harmonic: s.harmonic,
                sideband: s.sideband,
                sideband_of: s.sideband_of,
                expected_hz: s.expected_hz,
                search_hz: search,
                found_hz,
                amplitude,
                noise_floor,
                prominence,
                collides_with: Vec::new(),
            }
        })
        .collect();
    // Lines of two families this close are one line in any spectrum: say so.
    let expected: Vec<(Family, f64, String)> =
        markers.iter().map(|m| (m.family, m.expected_hz, m.label.clone())).collect();
    let min_distance = settings.min_bins * spectrum.resolution_hz;
    for m in &mut markers {
        m.collides_with = expected
            .iter()
            .filter(|(family, f, _)| {
                *family != m.family
                    && (f - m.expected_hz).abs()
                        <= (settings.collision_fraction * f.max(m.expected_hz)).max(min_distance)
            })
            .map(|(_, _, label)| label.clone())
            .collect();
    }
    markers
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bearing::{Geometry, catalog};

    fn cwru_de() -> Geometry {
        catalog::lookup("6205-2RS JEM").unwrap().geometry
    }

    #[test]
    fn specs_cover_every_source_harmonic_and_sideband() {
        let f = FaultFrequencies::at_rpm(&cwru_de(), 1797.0);
        let specs = marker_specs(&f, 3, 2);
        // 6 sources x 3 harmonics, plus 4 sidebands on each BPFI and 2 BSF harmonic
        assert_eq!(specs.len(), 18 + 2 * 3 * 4);
        let find = |l: &str| specs.iter().find(|s| s.label == l).unwrap_or_else(|| panic!("{l}"));
        assert!((find("1xBPFO").expected_hz - 3.5848 * 1797.0 / 60.0).abs() < 0.01);
        assert!((find("2xBPFI-1fr").expected_hz - (2.0 * f.bpfi_hz - f.shaft_hz)).abs() < 1e-9);
        assert!((find("1x2BSF+2FTF").expected_hz - (f.two_bsf_hz + 2.0 * f.ftf_hz)).abs() < 1e-9);
        assert_eq!(find("3xfr").source.family(), Family::Shaft);
    }

    #[test]
    fn a_line_is_found_within_tolerance_with_its_prominence_and_collisions() {
        let f = FaultFrequencies::at_rpm(&cwru_de(), 1797.0);
        let resolution_hz = 0.1;
        let mut amplitudes = vec![1.0; 10_000];
        // BPFO 1.2 % high (speed drift), 50x the floor; and a line at 3 x BPFO
        let bpfo = f.bpfo_hz * 1.012;
        amplitudes[(bpfo / resolution_hz).round() as usize] = 50.0;
        amplitudes[(3.0 * bpfo / resolution_hz).round() as usize] = 20.0;
        let s = Spectrum { resolution_hz, amplitudes };
        let markers = measure_markers(&s, &marker_specs(&f, 3, 1), &MarkerSettings::default());
        let m = markers.iter().find(|m| m.label == "1xBPFO").unwrap();
        assert!((m.found_hz.unwrap() - bpfo).abs() <= 0.05 + 1e-9, "{:?}", m.found_hz);
        assert_eq!(m.amplitude, Some(50.0));
        assert_eq!(m.noise_floor, Some(1.0));
        assert_eq!(m.prominence, Some(50.0));
        assert!(m.collides_with.is_empty());
        // On the 6205, 3 x BPFO sits in the window of 2 x BPFI (0.7 % apart)
        let m3 = markers.iter().find(|m| m.label == "3xBPFO").unwrap();
        assert!(m3.collides_with.contains(&"2xBPFI".to_string()), "{:?}", m3.collides_with);
        // The window covers 2 % and at least two bins
        let ftf = markers.iter().find(|m| m.label == "1xFTF").unwrap();
        assert!(ftf.search_hz.width_hz() >= 4.0 * resolution_hz - 1e-12);
    }

    #[test]
    fn markers_beyond_the_spectrum_report_nothing() {
        let f = FaultFrequencies::at_rpm(&cwru_de(), 1797.0);
        let s = Spectrum { resolution_hz: 1.0, amplitudes: vec![1.0; 120] };
        let markers = measure_markers(&s, &marker_specs(&f, 2, 0), &MarkerSettings::default());
        let bpfi = markers.iter().find(|m| m.label == "1xBPFI").unwrap();
        assert_eq!((bpfi.found_hz, bpfi.prominence), (None, None));
        let bpfo = markers.iter().find(|m| m.label == "1xBPFO").unwrap();
        assert_eq!(bpfo.prominence, Some(1.0));
    }
}
