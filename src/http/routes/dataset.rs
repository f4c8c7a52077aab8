//! `GET /v1/campaigns/{id}/dataset`: the campaign's signals as one NumPy `.npz`, streamed as its
//! records finish (written by `campaign::dataset`, one chunk in memory at a time).

use super::campaigns::{document, parse_campaign_id, visible_campaign};
use crate::auth::Principal;
use crate::campaign::dataset::{records_of, shape, write_npz};
use crate::http::error::ApiError;
use crate::http::extract::{Params, QueryParams};
use crate::http::series_body::channel_body;
use crate::http::state::AppState;
use crate::problem::Problem;
use crate::validation::FieldError;
use axum::extract::{Path, State};
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use std::sync::Arc;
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

/// The campaign's signals and labels as a NumPy `.npz`, streamed as records finish.
#[utoipa::path(
    get, path = "/v1/campaigns/{id}/dataset", tag = "campaigns",
    params(("id" = uuid::Uuid, Path, description = "Campaign id (UUID)"), DatasetParams),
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
    let records = records_of(&**app.store(), &campaign).await?;
    let shape =
        shape(&records).map_err(|message| ApiError::Validation(vec![FieldError::new("/format".into(), message)]))?;
    let (tx, body) = channel_body();
    let store = Arc::clone(app.store());
    tokio::spawn(async move {
        if let Err(e) = write_npz(&*store, &document, &shape, &tx).await {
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
