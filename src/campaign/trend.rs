//! A life's trend: the manifest's snapshots on the life axis (time, fault size, remaining life and
//! every channel's indicators), when the service's own diagnosis first names the seeded fault, and
//! the usual prognostics scores of each indicator over the life: monotonicity (Coble & Hines 2009:
//! `|#increases - #decreases| / (n - 1)` over successive snapshots) and trendability (here the
//! absolute Pearson correlation of the indicator with time over one life).

use super::manifest::{Column, Manifest};
use super::plan::CampaignDocument;
use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

/// Columns of the manifest every trend row starts with, in this order.
const LEAD_COLUMNS: [&str; 6] = ["index", "time_h", "fault_size_mm", "rul_h", "status", "id"];

/// The trend of a life.
#[derive(Debug, Clone, PartialEq)]
pub struct Trend {
    /// The columns: [`LEAD_COLUMNS`], then the manifest's channel columns.
    pub columns: Vec<Column>,
    /// One row per snapshot, in life order.
    pub rows: Vec<Vec<Value>>,
    /// When the service's diagnosis first names the fault, per acceleration channel.
    pub detections: Vec<Detection>,
    /// Monotonicity and trendability of every numeric indicator column.
    pub scores: Vec<FeatureScore>,
}

/// A snapshot on the life axis.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct LifePoint {
    /// The snapshot's index in the campaign.
    pub index: u64,
    /// Its time on the life axis (h).
    pub time_h: f64,
    /// The fault size then (mm).
    pub fault_size_mm: Option<f64>,
    /// Hours left until the failure size (null when the life is censored).
    pub rul_h: Option<f64>,
}

/// When one acceleration channel's diagnosis names the seeded fault.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Detection {
    /// The channel whose `<channel>.verdict` is read.
    pub channel: String,
    /// The verdict that names the seeded fault (`outer_race`, `inner_race` or `ball`).
    pub expected_verdict: String,
    /// The first snapshot whose verdict is the expected one; null if none is (yet).
    pub first: Option<LifePoint>,
    /// The first snapshot from which every later finished snapshot's verdict is the expected one.
    pub sustained: Option<LifePoint>,
    /// Finished snapshots with another verdict than `none` or the expected one (a wrong call).
    pub wrong_verdicts: u64,
    /// The first finished snapshot names the fault already: when it became detectable is not known
    /// (a line the healthy bearing has too, such as the varying-compliance vibration at BPFO of a
    /// signal with little noise), so this channel is left out of `detection_h`.
    pub from_first_snapshot: bool,
}

/// How well an indicator tracks the life.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct FeatureScore {
    /// The indicator's column.
    pub column: String,
    /// `|#increases - #decreases| / (n - 1)` over successive snapshots: 1 for a strictly monotonic
    /// indicator, near 0 for noise. Null below 3 snapshots.
    pub monotonicity: Option<f64>,
    /// `|corr(indicator, time)|` (Pearson): 1 for a linear trend. Null below 3 snapshots or for a
    /// constant indicator.
    pub trendability: Option<f64>,
    /// Finished snapshots with a value.
    pub snapshots: u64,
}

/// The verdict that names a seeded fault location (`none` names nothing).
pub fn verdict_of_location(location: &str) -> Option<&'static str> {
    match location {
        "outer" => Some("outer_race"),
        "inner" => Some("inner_race"),
        "ball" => Some("ball"),
        _ => None,
    }
}

/// Monotonicity of a sequence: `|#(x[k+1] > x[k]) - #(x[k+1] < x[k])| / (n - 1)`.
pub fn monotonicity(values: &[f64]) -> Option<f64> {
    if values.len() < 3 {
        return None;
    }
    let (mut up, mut down) = (0i64, 0i64);
    for w in values.windows(2) {
        if w[1] > w[0] {
            up += 1;
        } else if w[1] < w[0] {
            down += 1;
        }
    }
    Some((up - down).unsigned_abs() as f64 / (values.len() - 1) as f64)
}

/// Trendability: the absolute Pearson correlation of `values` with `times`.
pub fn trendability(times: &[f64], values: &[f64]) -> Option<f64> {
    let n = times.len().min(values.len());
    if n < 3 {
        return None;
    }
    let mean = |x: &[f64]| x[..n].iter().sum::<f64>() / n as f64;
    let (mt, mv) = (mean(times), mean(values));
    let (mut stv, mut stt, mut svv) = (0.0, 0.0, 0.0);
    for k in 0..n {
        let (dt, dv) = (times[k] - mt, values[k] - mv);
        stv += dt * dv;
        stt += dt * dt;
        svv += dv * dv;
    }
    (stt > 0.0 && svv > 0.0).then(|| (stv / (stt * svv).sqrt()).abs().min(1.0))
}

/// The trend of a life from its manifest.
pub fn trend(manifest: &Manifest) -> Trend {
    let at = |name: &str| manifest.columns.iter().position(|c| c.name == name);
    let mut picks: Vec<usize> = LEAD_COLUMNS.iter().filter_map(|name| at(name)).collect();
    picks.extend(manifest.indicator_start..manifest.columns.len());
    let columns: Vec<Column> = picks.iter().map(|&i| manifest.columns[i].clone()).collect();
    let rows: Vec<Vec<Value>> =
        manifest.rows.iter().map(|row| picks.iter().map(|&i| row[i].clone()).collect()).collect();

    let cell = |row: &[Value], name: &str| at(name).map_or(&Value::Null, |i| &row[i]).clone();
    let finished: Vec<&Vec<Value>> =
        manifest.rows.iter().filter(|row| cell(row, "status").as_str() == Some("succeeded")).collect();
    let point = |row: &[Value]| LifePoint {
        index: cell(row, "index").as_u64().unwrap_or(0),
        time_h: cell(row, "time_h").as_f64().unwrap_or(f64::NAN),
        fault_size_mm: cell(row, "fault_size_mm").as_f64(),
        rul_h: cell(row, "rul_h").as_f64(),
    };

    let location = manifest.rows.first().map(|row| cell(row, "fault_location")).unwrap_or(Value::Null);
    let expected = location.as_str().and_then(verdict_of_location);
    let mut detections = Vec::new();
    if let Some(expected) = expected {
        for column in manifest.columns[manifest.indicator_start..].iter().filter(|c| c.name.ends_with(".verdict")) {
            let verdicts: Vec<Option<String>> =
                finished.iter().map(|row| cell(row, &column.name).as_str().map(str::to_string)).collect();
            let hit = |v: &Option<String>| v.as_deref() == Some(expected);
            let first_hit = verdicts.iter().position(hit);
            let first = first_hit.map(|k| point(finished[k]));
            let misses_after = verdicts.iter().rposition(|v| !hit(v));
            let sustained = match misses_after {
                None if !verdicts.is_empty() => Some(point(finished[0])),
                Some(k) if k + 1 < verdicts.len() => Some(point(finished[k + 1])),
                _ => None,
            };
            let wrong_verdicts =
                verdicts.iter().filter(|v| !hit(v) && v.as_deref().is_some_and(|s| s != "none")).count() as u64;
            detections.push(Detection {
                channel: column.name.trim_end_matches(".verdict").to_string(),
                expected_verdict: expected.to_string(),
                first,
                sustained,
                wrong_verdicts,
                from_first_snapshot: first_hit == Some(0),
            });
        }
    }

    let times: Vec<f64> = finished.iter().map(|row| cell(row, "time_h").as_f64().unwrap_or(f64::NAN)).collect();
    let mut scores = Vec::new();
    for (offset, column) in manifest.columns[manifest.indicator_start..].iter().enumerate() {
        let i = manifest.indicator_start + offset;
        let pairs: Vec<(f64, f64)> =
            finished.iter().zip(&times).filter_map(|(row, &t)| row[i].as_f64().map(|v| (t, v))).collect();
        if column.name.ends_with(".verdict") {
            continue;
        }
        let (t, v): (Vec<f64>, Vec<f64>) = pairs.into_iter().unzip();
        scores.push(FeatureScore {
            column: column.name.clone(),
            monotonicity: monotonicity(&v),
            trendability: trendability(&t, &v),
            snapshots: v.len() as u64,
        });
    }
    Trend { columns, rows, detections, scores }
}

impl Trend {
    /// The earliest first detection over the channels whose first snapshot did not name the fault
    /// already (h).
    pub fn detection_h(&self) -> Option<f64> {
        self.detections
            .iter()
            .filter(|d| !d.from_first_snapshot)
            .filter_map(|d| d.first.as_ref().map(|p| p.time_h))
            .reduce(f64::min)
    }

    /// The rows as a table with the manifest's CSV rules.
    pub fn table(&self) -> Manifest {
        Manifest { columns: self.columns.clone(), rows: self.rows.clone(), indicator_start: LEAD_COLUMNS.len() }
    }
}

/// A life's trend as JSON: the failure, the detections, the indicators' scores, the columns and
/// one object per snapshot.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct TrendDocument {
    /// The campaign.
    pub campaign_id: uuid::Uuid,
    /// When the defect reached the failure size (h); null when the life was cut at max_duration_h.
    pub failure_h: Option<f64>,
    /// The failure size (mm).
    pub failure_mm: Option<f64>,
    /// The earliest first detection over the acceleration channels (h), leaving out channels whose
    /// first snapshot names the fault already; null while none names it.
    pub detection_h: Option<f64>,
    /// Per acceleration channel: the first snapshot whose verdict names the seeded fault, the first
    /// from which every later one does, and how many named another fault.
    pub detections: Vec<Detection>,
    /// Monotonicity and trendability of every numeric indicator over the finished snapshots.
    pub scores: Vec<FeatureScore>,
    /// The columns of `snapshots`, in CSV order.
    pub columns: Vec<Column>,
    /// One object per snapshot, in life order.
    #[schema(value_type = Vec<Object>)]
    pub snapshots: Vec<serde_json::Value>,
}

impl TrendDocument {
    /// The document of `trend`, a life of `document`.
    pub fn of(id: uuid::Uuid, document: &CampaignDocument, trend: &Trend) -> Self {
        Self {
            campaign_id: id,
            failure_h: document.failure_h,
            failure_mm: document.failure_mm,
            detection_h: trend.detection_h(),
            detections: trend.detections.clone(),
            scores: trend.scores.clone(),
            columns: trend.columns.clone(),
            snapshots: trend.table().json_rows(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(verdicts: &[(&str, &str)]) -> Manifest {
        let names =
            ["index", "status", "fault_location", "time_h", "fault_size_mm", "rul_h", "a.rms_m_s2", "a.verdict"];
        let columns = names.iter().map(|n| Column { name: n.to_string(), description: String::new() }).collect();
        let rows = verdicts
            .iter()
            .enumerate()
            .map(|(k, (status, verdict))| {
                let t = k as f64;
                let verdict = if status == &"succeeded" { Value::from(*verdict) } else { Value::Null };
                vec![
                    Value::from(k),
                    Value::from(*status),
                    Value::from("outer"),
                    Value::from(t),
                    Value::from(0.1 * t),
                    Value::from(10.0 - t),
                    Value::from(1.0 + t * t),
                    verdict,
                ]
            })
            .collect();
        Manifest { columns, rows, indicator_start: 6 }
    }

    #[test]
    fn the_detection_is_the_first_finished_snapshot_that_names_the_fault_and_sustained_the_last_run() {
        let s = "succeeded";
        let life = trend(&table(&[
            (s, "none"),
            (s, "outer_race"),
            (s, "inner_race"),
            (s, "outer_race"),
            ("failed", ""),
            (s, "outer_race"),
        ]));
        let d = &life.detections[0];
        assert_eq!((d.channel.as_str(), d.expected_verdict.as_str()), ("a", "outer_race"));
        assert_eq!(d.first.as_ref().map(|p| (p.index, p.time_h, p.rul_h)), Some((1, 1.0, Some(9.0))));
        // The failed snapshot neither breaks nor makes the run: it has no verdict.
        assert_eq!(d.sustained.as_ref().map(|p| p.index), Some(3));
        assert_eq!((d.wrong_verdicts, d.from_first_snapshot), (1, false));
        assert_eq!(life.detection_h(), Some(1.0));
        // The columns lead with the life axis, then the channel's.
        let names: Vec<&str> = life.columns.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["index", "time_h", "fault_size_mm", "rul_h", "status", "a.rms_m_s2", "a.verdict"]);
        // Scores read the five finished snapshots: 1 + t^2 rises at every step.
        let rms = &life.scores[0];
        assert_eq!((rms.column.as_str(), rms.snapshots, rms.monotonicity), ("a.rms_m_s2", 5, Some(1.0)));

        let early = trend(&table(&[(s, "outer_race"), (s, "outer_race")]));
        assert!(early.detections[0].from_first_snapshot);
        assert_eq!(early.detection_h(), None, "named from the start: when it became detectable is unknown");
        let never = trend(&table(&[(s, "none"), (s, "none")]));
        assert_eq!((never.detections[0].first.as_ref(), never.detections[0].sustained.as_ref()), (None, None));
    }

    #[test]
    fn monotonicity_counts_steps_up_against_steps_down() {
        assert_eq!(monotonicity(&[1.0, 2.0, 3.0, 4.0]), Some(1.0));
        assert_eq!(monotonicity(&[4.0, 3.0, 2.0, 1.0]), Some(1.0));
        // Up, down, up, down: no tendency.
        assert_eq!(monotonicity(&[1.0, 2.0, 1.0, 2.0, 1.0]), Some(0.0));
        // Three up, one down over four steps.
        assert_eq!(monotonicity(&[1.0, 2.0, 3.0, 2.5, 4.0]), Some(0.5));
        assert_eq!(monotonicity(&[1.0, 2.0]), None);
    }

    #[test]
    fn trendability_is_the_absolute_correlation_with_time() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        let line: Vec<f64> = t.iter().map(|x| 3.0 - 2.0 * x).collect();
        assert!((trendability(&t, &line).unwrap() - 1.0).abs() < 1e-12);
        // x = (t - 2)^2 is symmetric about the mean time: uncorrelated with it.
        let bowl: Vec<f64> = t.iter().map(|x| (x - 2.0) * (x - 2.0)).collect();
        assert!(trendability(&t, &bowl).unwrap() < 1e-12);
        // Pearson of (0,1,2,3) with (0,1,4,9): S_tv = 15, S_tt = 5, S_vv = 49 by hand, r = 0.9583.
        let r = trendability(&[0.0, 1.0, 2.0, 3.0], &[0.0, 1.0, 4.0, 9.0]).unwrap();
        assert!((r - 15.0 / (5.0f64 * 49.0).sqrt()).abs() < 1e-12, "{r}");
        assert_eq!(trendability(&t, &[2.0; 5]), None, "a constant has no trend");
    }
}
