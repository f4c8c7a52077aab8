//! `/v1/bearings` and `/v1/presets`: the catalog, fault frequencies, and named requests.

use crate::bearing::{FaultFrequencies, catalog};
use crate::http::error::ApiError;
use crate::http::extract::Params;
use crate::http::views::{BearingFrequencies, BearingList, BearingView, PresetList};
use crate::problem::Problem;
use crate::validation::{FieldError, FieldErrors};
use axum::Json;
use axum::extract::Path;
use serde::Deserialize;
use utoipa::IntoParams;

/// The bearing catalog with the source of every figure.
#[utoipa::path(get, path = "/v1/bearings", tag = "bearings",
    responses((status = 200, description = "Every catalog entry", body = BearingList)))]
pub async fn list_bearings() -> Json<BearingList> {
    Json(BearingList { items: catalog::entries().iter().map(BearingView::of).collect() })
}

fn find(designation: &str) -> Result<&'static catalog::CatalogEntry, ApiError> {
    catalog::lookup(designation).ok_or_else(|| ApiError::BearingNotFound(designation.to_string()))
}

/// One catalog bearing; the designation is matched ignoring case, spaces and punctuation.
#[utoipa::path(get, path = "/v1/bearings/{designation}", tag = "bearings",
    params(("designation" = String, Path, description = "Designation or alias, e.g. `UER204` or `6205-2RS JEM`")),
    responses(
        (status = 200, description = "The bearing", body = BearingView),
        (status = 404, description = "Not in the catalog", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_bearing(Path(designation): Path<String>) -> Result<Json<BearingView>, ApiError> {
    Ok(Json(BearingView::of(find(&designation)?)))
}

/// Query of the frequencies endpoint.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct FrequencyParams {
    /// Shaft speed (rpm), in (0, 100000]; required.
    #[param(required = true, exclusive_minimum = 0.0, maximum = 100000.0)]
    pub shaft_speed_rpm: Option<f64>,
}

impl crate::http::extract::QueryParams for FrequencyParams {
    fn expects(name: &str) -> Option<String> {
        (name == "shaft_speed_rpm").then(|| "a number of rpm in (0, 100000]".into())
    }
}

/// FTF, BPFO, BPFI and BSF of a catalog bearing at a shaft speed, in Hz and in orders.
#[utoipa::path(get, path = "/v1/bearings/{designation}/frequencies", tag = "bearings",
    params(("designation" = String, Path, description = "Designation or alias"), FrequencyParams),
    responses(
        (status = 200, description = "The frequencies", body = BearingFrequencies),
        (status = 400, description = "An unknown or repeated parameter", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "Not in the catalog", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "shaft_speed_rpm missing, not a number, not positive or too large", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_frequencies(
    Path(designation): Path<String>,
    Params(params): Params<FrequencyParams>,
) -> Result<Json<BearingFrequencies>, ApiError> {
    let entry = find(&designation)?;
    let Some(rpm) = params.shaft_speed_rpm else {
        return Err(ApiError::Validation(vec![FieldError::new(
            "/shaft_speed_rpm".into(),
            "required, e.g. ?shaft_speed_rpm=1797".into(),
        )]));
    };
    let mut errors = FieldErrors::new();
    errors.check_positive("/shaft_speed_rpm", rpm, 100_000.0, "rpm");
    errors.finish(()).map_err(ApiError::Validation)?;
    Ok(Json(BearingFrequencies {
        designation: entry.designation.into(),
        frequencies: FaultFrequencies::at_rpm(&entry.geometry, rpm),
    }))
}

/// Named requests (the paper's four cases and a CWRU-like case); POST `{"preset": name}` to run one.
#[utoipa::path(get, path = "/v1/presets", tag = "simulations",
    responses((status = 200, description = "Every preset", body = PresetList)))]
pub async fn list_presets() -> Json<PresetList> {
    Json(PresetList { items: crate::sim::presets::all() })
}
