//! A campaign's dataset read from the store: its records in index order, and its signals and labels
//! as one NumPy `.npz` written as the records finish: one `float32` array per channel (records x
//! samples, NaN past a record's end or for a record that did not succeed), then the label arrays of
//! the manifest. One chunk is in memory at a time, never the dataset. No ids or times go in, so the
//! same campaign and seed give the same bytes. The service streams it as a response body, the CLI
//! into a file.

use super::manifest::manifest;
use super::npz::{MAX_NPZ_BYTES, NpzStream, npy_f64, npy_header, npy_i64, npy_str, npy_u64};
use super::plan::CampaignDocument;
use crate::store::{CampaignRecord, ChunkRead, JobId, JobRecord, JobStatus, Store, StoreError};
use bytes::Bytes;
use serde_json::Value;
use tokio::sync::mpsc;

/// Records read from the store per query.
const RECORDS_PER_READ: u32 = 1000;

/// Samples of NaN padding sent per piece.
const PAD_PIECE: usize = 1 << 16;

/// Label arrays of the manifest's numeric columns, in this order (the life's two last).
const NUMERIC_LABELS: [&str; 9] =
    ["fault_size_mm", "shaft_speed_rpm", "radial_load_n", "ftf_hz", "bsf_hz", "bpfo_hz", "bpfi_hz", "time_h", "rul_h"];

/// Where the `.npz`'s bytes go, piece by piece; a closed receiver stops the writer.
pub type ByteSender = mpsc::Sender<Result<Bytes, std::io::Error>>;

/// Every record of the campaign, in index order.
pub async fn records_of(store: &dyn Store, campaign: &CampaignRecord) -> Result<Vec<JobRecord>, StoreError> {
    let mut records: Vec<JobRecord> = Vec::with_capacity(campaign.records as usize);
    loop {
        let from = records.len() as u32;
        let page = store.campaign_records(campaign.id, from, RECORDS_PER_READ).await?;
        let done = (page.len() as u32) < RECORDS_PER_READ;
        records.extend(page);
        if done {
            return Ok(records);
        }
    }
}

/// What the dataset holds: one array per channel of `records` x `samples`.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetShape {
    /// The records, in index order.
    pub ids: Vec<JobId>,
    /// The channels every record streams.
    pub channels: Vec<String>,
    /// The longest record's samples (shorter ones are NaN-padded).
    pub samples: u64,
}

/// The dataset's shape, or why it cannot be one `.npz`.
pub fn shape(records: &[JobRecord]) -> Result<DatasetShape, String> {
    let channels = records.first().map(|r| r.plan.channels.clone()).unwrap_or_default();
    if let Some(other) = records.iter().find(|r| r.plan.channels != channels) {
        return Err(format!(
            "record {} streams {:?}, record 0 {:?}: an .npz array per channel needs one channel list; fetch each \
             record's series instead",
            other.campaign.as_ref().map_or(0, |c| c.index),
            other.plan.channels,
            channels
        ));
    }
    let samples = records.iter().map(|r| r.plan.total_samples).max().unwrap_or(0);
    let signal_bytes = (channels.len() as u64).saturating_mul(records.len() as u64).saturating_mul(samples) * 4;
    if signal_bytes > MAX_NPZ_BYTES - (1 << 20) {
        return Err(format!(
            "the dataset would take {signal_bytes} bytes, over the 4 GiB an .npz without ZIP64 holds; split the campaign"
        ));
    }
    Ok(DatasetShape { ids: records.iter().map(|r| r.id).collect(), channels, samples })
}

/// Why the writer stopped early.
#[derive(Debug, thiserror::Error)]
pub enum StreamStop {
    /// The receiver was dropped.
    #[error("the reader went away")]
    Gone,
    /// The store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

async fn send(tx: &ByteSender, bytes: Vec<u8>) -> Result<(), StreamStop> {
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

/// Writes the `.npz` of the campaign's records to `tx`, waiting for each record in turn.
pub async fn write_npz(
    store: &dyn Store,
    document: &CampaignDocument,
    shape: &DatasetShape,
    tx: &ByteSender,
) -> Result<(), StreamStop> {
    let DatasetShape { ids, channels, samples } = shape;
    let samples = *samples;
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
