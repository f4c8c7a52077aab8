//! `/v1/campaigns`: create (plan every record, commit them with the campaign), list, status,
//! cancel/delete, and the manifest of the dataset.

use crate::auth::Principal;
use crate::campaign::dataset::records_of;
use crate::campaign::manifest::{Manifest, manifest};
use crate::campaign::trend::{TrendDocument, trend};
use crate::campaign::{CampaignDocument, CampaignRequest, PlanError, plan};
use crate::http::error::ApiError;
use crate::http::extract::{JsonBody, Params, QueryParams, page, page_expects};
use crate::http::routes::simulations::simulation_job;
use crate::http::state::AppState;
use crate::http::views::{CampaignList, CampaignStatus, ManifestDocument};
use crate::plot;
use crate::problem::Problem;
use crate::store::{CampaignCancel, CampaignId, CampaignQuery, CampaignRecord, CampaignTally, StoreError};
use crate::validation::{FieldError, limit_of};
use axum::Json;
use axum::extract::{Path, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

pub(crate) fn parse_campaign_id(text: &str) -> Result<CampaignId, ApiError> {
    CampaignId::parse_str(text).map_err(|_| {
        ApiError::InvalidParameter(FieldError::new(
            "/id".into(),
            format!("{text:?} is not a campaign id (a UUID such as 0190b2f4-8c1e-7cc0-a2b5-7f3e1d9c4a10)"),
        ))
    })
}

/// The campaign `id` as `principal` may see it: another tenant's, live or deleted, is `404`.
pub(crate) async fn visible_campaign(
    app: &AppState,
    principal: &Principal,
    id: CampaignId,
) -> Result<(CampaignRecord, CampaignTally), ApiError> {
    match app.store().campaign(id).await {
        Ok((campaign, tally)) if principal.sees(&campaign.tenant) => Ok((campaign, tally)),
        Ok(_) => Err(ApiError::CampaignNotFound(id)),
        Err(StoreError::CampaignGone(id)) => match app.store().deleted_tenant(id).await? {
            Some(tenant) if principal.sees(&tenant) => Err(ApiError::CampaignGone(id)),
            _ => Err(ApiError::CampaignNotFound(id)),
        },
        Err(e) => Err(e.into()),
    }
}

pub(crate) fn document(campaign: &CampaignRecord) -> Result<CampaignDocument, ApiError> {
    serde_json::from_value(campaign.document.clone())
        .map_err(|e| ApiError::Internal(format!("campaign {} does not decode: {e}", campaign.id)))
}

fn status(campaign: &CampaignRecord, tally: &CampaignTally) -> Result<CampaignStatus, ApiError> {
    Ok(CampaignStatus::of(campaign, &document(campaign)?, tally))
}

fn refusal(e: PlanError) -> ApiError {
    match e {
        PlanError::Invalid(errors) => ApiError::Validation(errors),
        // A record beyond a simulation limit is refused as that limit.
        PlanError::Simulations { errors, causes } => match limit_of(&causes) {
            Some(limit) => ApiError::OverLimit { errors, limit },
            None => ApiError::Validation(errors),
        },
        PlanError::OverLimit { errors, limit } => ApiError::OverLimit { errors, limit },
    }
}

/// Plans every record of a campaign and queues them all with it.
#[utoipa::path(
    post, path = "/v1/campaigns", tag = "campaigns",
    request_body(content = CampaignRequest, content_type = "application/json",
        description = "A `sweep` (a base simulation request, axes and a design) or a `life` (a base whose fault \
            grows by the staged law, and the life's time scale). Unknown fields are refused."),
    responses(
        (status = 202, description = "Every record is queued", body = CampaignStatus,
            headers(("Location" = String, description = "The campaign's status URL"))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 408, description = "The body did not arrive whole within server.body_read_timeout_s", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body larger than server.body_limit_bytes", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Content-Type is not application/json", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid fields, an axis that does not fit the request, a record that would be \
            refused as a simulation (named by its axis values), or a limit exceeded (limit_name: \
            limits.max_campaign_records, limits.max_campaign_steps, store.max_bytes or a simulation limit)",
            body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "Shutting down; retry after Retry-After seconds (another instance)", body = Problem,
            content_type = "application/problem+json", headers(("Retry-After" = u64, description = "Seconds"))),
    )
)]
pub async fn create_campaign(
    State(app): State<AppState>,
    principal: Principal,
    body: JsonBody<CampaignRequest>,
) -> Result<Response, ApiError> {
    let retry_after_s = app.config().jobs.retry_after_s;
    if app.queue().is_draining() {
        return Err(ApiError::Draining { retry_after_s });
    }
    let request = body.value;
    let limits = app.config().limits.campaign_limits();
    // Every record is normalised (its model built and its static state solved): solver work, off the reactor.
    let planned = tokio::task::spawn_blocking(move || plan(&request, &limits))
        .await
        .map_err(|e| ApiError::Internal(format!("campaign planning failed: {e}")))?
        .map_err(refusal)?;
    let kind = match planned.document.request {
        CampaignRequest::Sweep { .. } => "sweep",
        CampaignRequest::Life { .. } => "life",
    };
    let campaign = CampaignRecord {
        id: CampaignId::now_v7(),
        tenant: principal.tenant.clone(),
        kind: kind.into(),
        created_at: chrono::Utc::now(),
        records: planned.records.len() as u32,
        cancel_requested: false,
        document: serde_json::to_value(&planned.document).map_err(|e| ApiError::Internal(e.to_string()))?,
    };
    let jobs = planned
        .records
        .into_iter()
        .map(|simulation| simulation_job(simulation, &app, &principal))
        .collect::<Result<Vec<_>, _>>()?;
    app.queue().submit_campaign(&campaign, jobs).await.map_err(|e| ApiError::from_submit(e, retry_after_s))?;
    tracing::info!(target: "audit", action = "create", tenant = %principal.tenant, key = principal.key_label(),
        campaign = %campaign.id, records = campaign.records, "campaign created");
    let tally = CampaignTally { queued: u64::from(campaign.records), ..CampaignTally::default() };
    let view = CampaignStatus::of(&campaign, &planned.document, &tally);
    let mut response = (StatusCode::ACCEPTED, Json(view)).into_response();
    if let Ok(value) = HeaderValue::from_str(&format!("/v1/campaigns/{}", campaign.id)) {
        response.headers_mut().insert(header::LOCATION, value);
    }
    Ok(response)
}

/// The named campaigns.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CampaignPresetList {
    /// Every campaign preset.
    pub items: Vec<crate::campaign::presets::CampaignPreset>,
}

/// Named campaigns (a CWRU-like classification sweep, an XJTU-SY-like life); POST `{"preset": name}`
/// to run one, with any field beside it replacing the preset's.
#[utoipa::path(get, path = "/v1/campaign-presets", tag = "campaigns",
    responses((status = 200, description = "Every campaign preset", body = CampaignPresetList)))]
pub async fn list_campaign_presets() -> Json<CampaignPresetList> {
    Json(CampaignPresetList { items: crate::campaign::presets::all() })
}

/// Query of the listing.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct CampaignListParams {
    /// Page size, 1..=100 (default 20).
    #[param(minimum = 1, maximum = 100)]
    pub limit: Option<usize>,
    /// `next_cursor` of the previous page.
    pub cursor: Option<String>,
}

impl QueryParams for CampaignListParams {
    fn expects(name: &str) -> Option<String> {
        page_expects(name)
    }
}

/// Lists campaigns, newest first.
#[utoipa::path(
    get, path = "/v1/campaigns", tag = "campaigns", params(CampaignListParams),
    responses(
        (status = 200, description = "One page, newest first", body = CampaignList),
        (status = 400, description = "An unknown or repeated parameter", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A limit outside 1..=100 or a cursor that is no next_cursor", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn list_campaigns(
    State(app): State<AppState>,
    principal: Principal,
    Params(params): Params<CampaignListParams>,
) -> Result<Json<CampaignList>, ApiError> {
    let (limit, cursor) = page(params.limit, params.cursor.as_deref())?;
    let query = CampaignQuery { limit, cursor, tenant: principal.tenant_filter() };
    let page = app.store().list_campaigns(&query).await?;
    let items = page.campaigns.iter().map(|(c, t)| status(c, t)).collect::<Result<Vec<_>, _>>()?;
    Ok(Json(CampaignList { items, next_cursor: page.next_cursor }))
}

/// A campaign's status: record counts, progress, ETA, the request with its defaults filled in.
#[utoipa::path(
    get, path = "/v1/campaigns/{id}", tag = "campaigns",
    params(("id" = uuid::Uuid, Path, description = "Campaign id (UUID)")),
    responses(
        (status = 200, description = "The status", body = CampaignStatus),
        (status = 400, description = "The id is not a UUID", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such campaign", body = Problem, content_type = "application/problem+json"),
        (status = 410, description = "Deleted", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn get_campaign(
    State(app): State<AppState>,
    principal: Principal,
    Path(id): Path<String>,
) -> Result<Json<CampaignStatus>, ApiError> {
    let id = parse_campaign_id(&id)?;
    let (campaign, tally) = visible_campaign(&app, &principal, id).await?;
    Ok(Json(status(&campaign, &tally)?))
}

/// Cancels a campaign's unfinished records, or deletes a finished campaign with all its records.
#[utoipa::path(
    delete, path = "/v1/campaigns/{id}", tag = "campaigns",
    params(("id" = uuid::Uuid, Path, description = "Campaign id (UUID)")),
    responses(
        (status = 202, description = "Records were unfinished: queued ones are cancelled, running ones stop within \
            about a second; finished records stay (DELETE again to delete the campaign)", body = CampaignStatus),
        (status = 204, description = "Every record had finished: the campaign and its records are deleted (their ids \
            answer 410 from now on)"),
        (status = 400, description = "The id is not a UUID", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such campaign", body = Problem, content_type = "application/problem+json"),
        (status = 410, description = "Already deleted", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn delete_campaign(
    State(app): State<AppState>,
    principal: Principal,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let id = parse_campaign_id(&id)?;
    visible_campaign(&app, &principal, id).await?;
    let outcome = app.queue().cancel_campaign(id).await?;
    let action = match outcome {
        CampaignCancel::Stopping { .. } => "cancel",
        CampaignCancel::Deleted => "delete",
    };
    tracing::info!(target: "audit", action, tenant = %principal.tenant, key = principal.key_label(), campaign = %id,
        "campaign {action}");
    match outcome {
        CampaignCancel::Stopping { .. } => {
            let (campaign, tally) = app.store().campaign(id).await?;
            Ok((StatusCode::ACCEPTED, Json(status(&campaign, &tally)?)).into_response())
        }
        CampaignCancel::Deleted => Ok(StatusCode::NO_CONTENT.into_response()),
    }
}

/// Format of the manifest.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ManifestFormat {
    /// A document with the columns and one object per record.
    #[default]
    Json,
    /// RFC 4180 CSV with a header row.
    Csv,
}

/// Query of the manifest.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ManifestParams {
    /// `json` (default) or `csv`.
    pub format: Option<ManifestFormat>,
}

impl QueryParams for ManifestParams {}

/// The dataset's manifest: one row per record with its id, axis values, labels, fault frequencies,
/// seed, status and indicators.
#[utoipa::path(
    get, path = "/v1/campaigns/{id}/manifest", tag = "campaigns",
    params(("id" = uuid::Uuid, Path, description = "Campaign id (UUID)"), ManifestParams),
    responses(
        (status = 200, description = "The manifest. Columns: index, id, status, seed, one per axis (named by its \
            pointer), fault_location, fault_size_mm, shaft_speed_rpm, radial_load_n, ftf_hz, bsf_hz, bpfo_hz, bpfi_hz, \
            (a life: time_h, rul_h), then per channel <channel>.rms_<unit>, <channel>.peak_<unit>, \
            <channel>.kurtosis, <channel>.crest_factor and, for accelerations, <channel>.envelope_bpfo_m2_s4, \
            _bpfi_m2_s4, _2bsf_m2_s4 (the squared envelope at the fault lines); empty until the record succeeded.",
            content((ManifestDocument = "application/json"), (String = "text/csv"))),
        (status = 400, description = "The id is not a UUID, or a parameter is unknown or repeated", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such campaign", body = Problem, content_type = "application/problem+json"),
        (status = 410, description = "Deleted", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "An unknown format", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn get_manifest(
    State(app): State<AppState>,
    principal: Principal,
    Path(id): Path<String>,
    Params(params): Params<ManifestParams>,
) -> Result<Response, ApiError> {
    let id = parse_campaign_id(&id)?;
    let (campaign, _) = visible_campaign(&app, &principal, id).await?;
    let document = document(&campaign)?;
    let records = records_of(&**app.store(), &campaign).await?;
    let table = manifest(&document, &records);
    Ok(match params.format.unwrap_or_default() {
        ManifestFormat::Json => {
            Json(ManifestDocument { campaign_id: id, records: table.json_rows(), columns: table.columns })
                .into_response()
        }
        ManifestFormat::Csv => csv_response(&table),
    })
}

fn csv_response(table: &Manifest) -> Response {
    let mut response = table.csv().into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("text/csv; charset=utf-8"));
    response
}

/// Format of the trend.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TrendFormat {
    /// The document: failure, detections, scores, columns and one object per snapshot.
    #[default]
    Json,
    /// RFC 4180 CSV of the snapshots, with a header row.
    Csv,
    /// A picture of one indicator over the life, the detection and the failure marked.
    Svg,
}

/// Query of the trend.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct TrendParams {
    /// `json` (default), `csv` or `svg`.
    pub format: Option<TrendFormat>,
    /// `svg`: the indicator column drawn (default the first channel's RMS, e.g. `accel_y.rms_m_s2`).
    pub indicator: Option<String>,
    /// `svg`: width of the picture (px), 320..=4000; default 800.
    #[param(minimum = 320, maximum = 4000)]
    pub width: Option<u32>,
    /// `svg`: height of the picture (px), 200..=3000; default 400.
    #[param(minimum = 200, maximum = 3000)]
    pub height: Option<u32>,
}

impl QueryParams for TrendParams {
    fn expects(name: &str) -> Option<String> {
        crate::http::routes::plots::PlotParams::expects(name)
    }
}

/// A life's trend: per snapshot its time, fault size, remaining life and indicators; when the
/// service's diagnosis first names the fault; each indicator's monotonicity and trendability.
#[utoipa::path(
    get, path = "/v1/campaigns/{id}/trend", tag = "campaigns",
    params(("id" = uuid::Uuid, Path, description = "Campaign id (UUID) of a life"), TrendParams),
    responses(
        (status = 200, description = "The trend. CSV: one row per snapshot with the columns index, time_h, \
            fault_size_mm, rul_h, status, id and the manifest's channel columns (the scores and detections are in \
            the JSON document only). SVG: one indicator's finished snapshots against the life's hours, the \
            detection_h and failure_h marked. Snapshots not yet finished have empty indicators; the scores and \
            detections read the finished ones.",
            content((TrendDocument = "application/json"), (String = "text/csv"), (String = "image/svg+xml"))),
        (status = 400, description = "The id is not a UUID, or a parameter is unknown or repeated", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such campaign", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The campaign is a sweep: only a life has a trend", body = Problem, content_type = "application/problem+json"),
        (status = 410, description = "Deleted", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "An unknown format, an indicator that is no numeric channel column, or a size \
            out of bounds", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn get_trend(
    State(app): State<AppState>,
    principal: Principal,
    Path(id): Path<String>,
    Params(params): Params<TrendParams>,
) -> Result<Response, ApiError> {
    let id = parse_campaign_id(&id)?;
    let format = params.format.unwrap_or_default();
    let size = crate::http::routes::plots::picture_size(params.width, params.height).map_err(ApiError::Validation)?;
    let (campaign, _) = visible_campaign(&app, &principal, id).await?;
    let document = document(&campaign)?;
    if !matches!(document.request, CampaignRequest::Life { .. }) {
        return Err(ApiError::CampaignConflict {
            id,
            why: "a trend follows one bearing through its life; this campaign is a sweep (read its manifest)".into(),
        });
    }
    let records = records_of(&**app.store(), &campaign).await?;
    let life = trend(&manifest(&document, &records));
    let report = TrendDocument::of(id, &document, &life);
    Ok(match format {
        TrendFormat::Json => Json(report).into_response(),
        TrendFormat::Csv => csv_response(&life.table()),
        TrendFormat::Svg => {
            let svg = trend_picture(&report, params.indicator.as_deref(), size)?;
            let mut response = svg.into_response();
            response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("image/svg+xml"));
            response
        }
    })
}

/// The picture of one indicator of the trend.
fn trend_picture(report: &TrendDocument, indicator: Option<&str>, size: plot::Size) -> Result<String, ApiError> {
    let numeric: Vec<&str> = report.scores.iter().map(|s| s.column.as_str()).collect();
    let indicator = match indicator {
        Some(name) if numeric.contains(&name) => name,
        Some(name) => {
            return Err(ApiError::Validation(vec![FieldError::new(
                "/indicator".into(),
                format!("{name:?} is no numeric indicator of this life; one of {numeric:?}"),
            )]));
        }
        None => numeric.iter().copied().find(|n| n.contains(".rms_")).or(numeric.first().copied()).unwrap_or(""),
    };
    let points: Vec<(f64, f64)> = report
        .snapshots
        .iter()
        .filter_map(|row| Some((row.get("time_h")?.as_f64()?, row.get(indicator)?.as_f64()?)))
        .collect();
    let caption = plot::Caption {
        title: format!("campaign {}: {indicator} over the life", report.campaign_id),
        subtitle: Some(format!(
            "{} of {} snapshots finished; failure at {}; first named by the diagnosis at {}",
            points.len(),
            report.snapshots.len(),
            report.failure_h.map_or_else(|| "- (censored)".into(), |h| format!("{h:.2} h")),
            report.detection_h.map_or_else(|| "-".into(), |h| format!("{h:.2} h")),
        )),
        band_origin: None,
    };
    let trend =
        plot::LifeTrend { indicator, points: &points, detection_h: report.detection_h, failure_h: report.failure_h };
    plot::trend_svg(&trend, &caption, size).map_err(|e| ApiError::Internal(e.to_string()))
}
