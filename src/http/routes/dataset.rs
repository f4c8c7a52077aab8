//! `GET /v1/campaigns/{id}/dataset`: the campaign's signals as one NumPy `.npz`, streamed as its
//! records finish: one `float32` array per channel (records x samples, NaN past a record's end or
//! for a record that did not succeed), then the label arrays of the manifest. Memory holds one chunk
//! at a time, never the dataset. No ids or times go in, so the same campaign and seed give the same bytes.

use super::campaigns::{all_records, document, parse_campaign_id, visible_campaign};
use crate::auth::Principal;
use crate::campaign::CampaignDocument;
use crate::campaign::manifest::manifest;
use crate::campaign::npz::{MAX_NPZ_BYTES, NpzStream, npy_f64, npy_header, npy_i64, npy_str, npy_u64};
use crate::http::error::ApiError;
use crate::http::extract::{Params, QueryParams};
use crate::http::problem::Problem;
use crate::http::series::channel_body;
use crate::http::state::AppState;
use crate::store::{ChunkRead, JobId, JobRecord, JobStatus, Store, StoreError};
use crate::validation::FieldError;
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::Value;
use std::sync::Arc;
use tokio::sync::mpsc;
use utoipa::{IntoParams, ToSchema};

/// Format of the dataset.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum DatasetFormat {
    /// A NumPy `.npz` (a ZIP of `.npy` arrays, stored uncompressed).
    #[default]
    Npz,
}

/// Query of the dataset.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct DatasetParams {
    /// `npz` (the default and only format).
    pub format: Option<DatasetFormat>,
}

impl QueryParams for DatasetParams {}

/// Samples of NaN padding sent per piece.
const PAD_PIECE: usize = 1 << 16;

/// Label arrays of the manifest's numeric columns, in this order (the life's two last).
const NUMERIC_LABELS: [&str; 9] =
    ["fault_size_mm", "shaft_speed_rpm", "radial_load_n", "ftf_hz", "bsf_hz", "bpfo_hz", "bpfi_hz", "time_h", "rul_h"];

/// The campaign's signals and labels as a NumPy `.npz`, streamed as records finish.
#[utoipa::path(
    get, path = "/v1/campaigns/{id}/dataset", tag = "campaigns",
    params(("id" = String, Path, description = "Campaign id (UUID)"), DatasetParams),
    responses(
        (status = 200, description = "A NumPy .npz (`numpy.load` opens it): `<channel>.npy` float32 (records, samples) \
            per channel in the channel's unit, NaN past a record's end and for records that did not succeed; then \
            `index` int64, `seed` uint64, `status` and `fault_location` strings, `samples` int64 (each record's \
            length), float64 `fault_size_mm`, `shaft_speed_rpm`, `radial_load_n`, `ftf_hz`, `bsf_hz`, `bpfo_hz`, \
            `bpfi_hz` (and for a life `time_h`, `rul_h`; NaN where the manifest is empty). The stream waits for each \
            record in turn, so it ends when the campaign does.",
            content((Vec<u8> = "application/x-npz"))),
        (status = 400, description = "The id is not a UUID, or a parameter is unknown or repeated", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such campaign", body = Problem, content_type = "application/problem+json"),
        (status = 410, description = "Deleted", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "An unknown format, records with different channels, or a dataset beyond 4 GiB \
            (the .npz is written without ZIP64)", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn get_dataset(
    State(app): State<AppState>,
    principal: Principal,
    Path(id): Path<String>,
    Params(params): Params<DatasetParams>,
) -> Result<Response, ApiError> {
    let id = parse_campaign_id(&id)?;
    let DatasetFormat::Npz = params.format.unwrap_or_default();
    let (campaign, _) = visible_campaign(&app, &principal, id).await?;
    let document = document(&campaign)?;
    let records = all_records(&app, &campaign).await?;
    let refuse = |message: String| ApiError::Validation(vec![FieldError { pointer: "/format".into(), message }]);
    let channels = records.first().map(|r| r.plan.channels.clone()).unwrap_or_default();
    if let Some(other) = records.iter().find(|r| r.plan.channels != channels) {
        return Err(refuse(format!(
            "record {} streams {:?}, record 0 {:?}: an .npz array per channel needs one channel list; fetch each \
             record's series instead",
            other.campaign.as_ref().map_or(0, |c| c.index),
            other.plan.channels,
            channels
        )));
    }
    let samples = records.iter().map(|r| r.plan.total_samples).max().unwrap_or(0);
    let signal_bytes = (channels.len() as u64).saturating_mul(records.len() as u64).saturating_mul(samples) * 4;
    if signal_bytes > MAX_NPZ_BYTES - (1 << 20) {
        return Err(refuse(format!(
            "the dataset would take {signal_bytes} bytes, over the 4 GiB an .npz without ZIP64 holds; split the campaign"
        )));
    }
    let (tx, body) = channel_body();
    let store = Arc::clone(app.store());
    tokio::spawn(async move {
        let ids: Vec<JobId> = records.iter().map(|r| r.id).collect();
        if let Err(e) = write_npz(&*store, &document, &ids, &channels, samples, &tx).await {
            tracing::warn!(campaign = %id, error = %e, "the dataset stream stopped");
            let _ = tx.send(Err(std::io::Error::other(e.to_string()))).await;
        }
    });
    let mut response = body.into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/x-npz"));
    if let Ok(value) = HeaderValue::from_str(&format!("attachment; filename=\"campaign-{id}.npz\"")) {
        response.headers_mut().insert(header::CONTENT_DISPOSITION, value);
    }
    Ok(response)
}

/// Why the stream stopped early.
#[derive(Debug, thiserror::Error)]
enum StreamStop {
    #[error("the client went away")]
    Gone,
    #[error(transparent)]
    Store(#[from] StoreError),
}

async fn send(tx: &mpsc::Sender<Result<Bytes, std::io::Error>>, bytes: Vec<u8>) -> Result<(), StreamStop> {
    if bytes.is_empty() {
        return Ok(());
    }
    tx.send(Ok(Bytes::from(bytes))).await.map_err(|_| StreamStop::Gone)
}

/// The record once it has finished (followed through the store's notifications).
async fn finished(store: &dyn Store, id: JobId) -> Result<JobRecord, StoreError> {
    let mut watch = store.hub().watch(id);
    loop {
        let record = store.get(id).await?;
        if record.status.is_terminal() {
            return Ok(record);
        }
        watch.changed().await;
    }
}

async fn write_npz(
    store: &dyn Store,
    document: &CampaignDocument,
    ids: &[JobId],
    channels: &[String],
    samples: u64,
    tx: &mpsc::Sender<Result<Bytes, std::io::Error>>,
) -> Result<(), StreamStop> {
    let mut z = NpzStream::new();
    let rows = ids.len() as u64;
    for (c, name) in channels.iter().enumerate() {
        send(tx, z.begin(name)).await?;
        send(tx, z.data(npy_header("<f4", &[rows, samples]))).await?;
        for &id in ids {
            let record = finished(store, id).await?;
            let mut written = 0u64;
            if record.status == JobStatus::Succeeded {
                let mut index = 0;
                while let ChunkRead::Chunk(chunk) = store.read_chunk(id, index).await? {
                    let column = chunk.samples.get(c).map_or(&[][..], |v| &v[..]);
                    let take = column.len().min((samples - written) as usize);
                    let bytes = column[..take].iter().flat_map(|v| v.to_le_bytes()).collect();
                    send(tx, z.data(bytes)).await?;
                    written += take as u64;
                    index += 1;
                }
            }
            while written < samples {
                let n = (samples - written).min(PAD_PIECE as u64) as usize;
                send(tx, z.data(f32::NAN.to_le_bytes().repeat(n))).await?;
                written += n as u64;
            }
        }
        send(tx, z.end()).await?;
    }
    // The labels, from the records as they ended.
    let mut records = Vec::with_capacity(ids.len());
    for &id in ids {
        records.push(store.get(id).await?);
    }
    let table = manifest(document, &records);
    let column = |name: &str| -> Option<Vec<&Value>> {
        let at = table.columns.iter().position(|c| c.name == name)?;
        Some(table.rows.iter().map(|row| &row[at]).collect())
    };
    let text = |name: &str| -> Vec<String> {
        column(name).unwrap_or_default().iter().map(|v| v.as_str().unwrap_or_default().to_string()).collect()
    };
    let index: Vec<i64> = records.iter().map(|r| r.campaign.as_ref().map_or(0, |c| i64::from(c.index))).collect();
    let seeds: Vec<u64> = column("seed").unwrap_or_default().iter().map(|v| v.as_u64().unwrap_or(0)).collect();
    let lengths: Vec<i64> = records.iter().map(|r| r.plan.total_samples as i64).collect();
    send(tx, z.entry("index", npy_i64(&index))).await?;
    send(tx, z.entry("seed", npy_u64(&seeds))).await?;
    send(tx, z.entry("status", npy_str(&text("status")))).await?;
    send(tx, z.entry("fault_location", npy_str(&text("fault_location")))).await?;
    send(tx, z.entry("samples", npy_i64(&lengths))).await?;
    for name in NUMERIC_LABELS {
        if let Some(values) = column(name) {
            let numbers: Vec<f64> = values.iter().map(|v| v.as_f64().unwrap_or(f64::NAN)).collect();
            send(tx, z.entry(name, npy_f64(&numbers))).await?;
        }
    }
    send(tx, z.finish()).await
}
