//! Extractors whose rejections are problem documents with a pointer to what is wrong.

use super::error::ApiError;
use crate::store::JobId;
use crate::validation::FieldError;
use axum::body::Bytes;
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::{StatusCode, header, request::Parts};
use serde::de::DeserializeOwned;
use std::time::Duration;

/// The body limit in force, so the 413 problem can name it.
#[derive(Debug, Clone, Copy)]
pub struct BodyLimit(pub usize);

/// How long a body may take to arrive whole, so a stalled client cannot hold a connection forever.
#[derive(Debug, Clone, Copy)]
pub struct BodyReadTimeout(pub Duration);

/// Reads the whole body within the configured limit (413 beyond it) and timeout (408 after it).
pub async fn read_body(req: Request) -> Result<Bytes, ApiError> {
    let limit = req.extensions().get::<BodyLimit>().map_or(usize::MAX, |l| l.0);
    let timeout = req.extensions().get::<BodyReadTimeout>().map(|t| t.0);
    let read = Bytes::from_request(req, &());
    let read = match timeout {
        Some(within) => tokio::time::timeout(within, read)
            .await
            .map_err(|_| ApiError::BodyReadTimeout { timeout_s: within.as_secs_f64() })?,
        None => read.await,
    };
    read.map_err(|rejection| {
        if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::PayloadTooLarge { limit }
        } else {
            ApiError::MalformedBody(FieldError { pointer: String::new(), message: rejection.body_text() })
        }
    })
}

/// The declared `Content-Length`, when the request has one that parses.
pub fn declared_length(headers: &axum::http::HeaderMap) -> Option<u64> {
    headers.get(header::CONTENT_LENGTH)?.to_str().ok()?.trim().parse().ok()
}

/// The request's media type without parameters, lowercased (`application/json`).
pub fn media_type(parts_headers: &axum::http::HeaderMap) -> Option<String> {
    let value = parts_headers.get(header::CONTENT_TYPE)?.to_str().ok()?;
    Some(value.split(';').next().unwrap_or("").trim().to_ascii_lowercase())
}

/// True for `application/json` and `application/*+json`.
pub fn is_json(media: &str) -> bool {
    media == "application/json" || (media.starts_with("application/") && media.ends_with("+json"))
}

/// Parses JSON: a syntax error is a 400 `malformed-body`; a type error or unknown field is a 422 with its pointer.
pub fn parse_json_body<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let value = crate::sim::parse_json::<T>(bytes).map_err(|e| {
        if serde_json::from_slice::<serde::de::IgnoredAny>(bytes).is_err() {
            ApiError::MalformedBody(e)
        } else {
            ApiError::Validation(vec![e])
        }
    })?;
    // serde lets a struct come from an array (`[]` would pass as `{}`): request documents are objects.
    if bytes.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
        return Err(ApiError::Validation(vec![FieldError {
            pointer: String::new(),
            message: "the request body must be a JSON object".into(),
        }]));
    }
    Ok(value)
}

/// A JSON request body (`Content-Type: application/json` required), parsed with the failing field's pointer.
#[derive(Debug)]
pub struct JsonBody<T> {
    /// The parsed value.
    pub value: T,
    /// The raw bytes (for idempotency hashing).
    pub bytes: Bytes,
}

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for JsonBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, _state: &S) -> Result<Self, Self::Rejection> {
        let media = media_type(req.headers());
        match media.as_deref() {
            Some(m) if is_json(m) => {}
            other => {
                return Err(ApiError::UnsupportedMediaType {
                    got: other.unwrap_or("none").to_string(),
                    expected: "application/json",
                });
            }
        }
        let bytes = read_body(req).await?;
        let value = parse_json_body(&bytes)?;
        Ok(Self { value, bytes })
    }
}

/// A request body of any media type, read whole within the configured limit (413 beyond it).
#[derive(Debug)]
pub struct RawBody {
    /// The media type without parameters, lowercased, if the request named one.
    pub media_type: Option<String>,
    /// The bytes.
    pub bytes: Bytes,
}

impl<S: Send + Sync> FromRequest<S> for RawBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, _state: &S) -> Result<Self, Self::Rejection> {
        let media_type = media_type(req.headers());
        let bytes = read_body(req).await?;
        Ok(Self { media_type, bytes })
    }
}

/// Query parameters parsed with serde; an unknown or ill-typed parameter is a 400 naming it (pointer `/name`).
#[derive(Debug)]
pub struct Params<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequestParts<S> for Params<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, Self::Rejection> {
        let query = parts.uri.query().unwrap_or("");
        parse_query(query).map(Params)
    }
}

/// Parses a query string into `T`, naming the failing parameter.
pub fn parse_query<T: DeserializeOwned>(query: &str) -> Result<T, ApiError> {
    let de = serde_urlencoded::Deserializer::new(form_urlencoded::parse(query.as_bytes()));
    serde_path_to_error::deserialize(de).map_err(|e| {
        let name = e.path().to_string();
        let pointer = if name == "." || name.is_empty() { String::new() } else { format!("/{name}") };
        ApiError::InvalidParameter(FieldError { pointer, message: e.into_inner().to_string() })
    })
}

/// Parses a job id from the path; anything but a UUID is a 400 with pointer `/id`.
pub fn parse_job_id(text: &str) -> Result<JobId, ApiError> {
    JobId::parse_str(text).map_err(|_| {
        ApiError::InvalidParameter(FieldError {
            pointer: "/id".into(),
            message: format!("{text:?} is not a simulation id (a UUID such as 0190b2f4-8c1e-7cc0-a2b5-7f3e1d9c4a10)"),
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Q {
        #[allow(dead_code)]
        limit: Option<u32>,
        #[allow(dead_code)]
        kind: Option<String>,
    }

    #[test]
    fn query_errors_name_the_parameter() {
        let e = parse_query::<Q>("limit=abc").unwrap_err();
        let p = e.problem();
        assert_eq!(p.status, 400);
        assert_eq!(p.errors[0].pointer, "/limit");
        let e = parse_query::<Q>("limt=3").unwrap_err();
        assert!(e.problem().errors[0].message.contains("limt"));
        assert!(parse_query::<Q>("limit=3&kind=fft").is_ok());
    }

    #[test]
    fn json_syntax_is_400_and_schema_is_422() {
        #[derive(Debug, Deserialize)]
        #[serde(deny_unknown_fields)]
        struct B {
            #[allow(dead_code)]
            a: f64,
        }
        assert_eq!(parse_json_body::<B>(b"{\"a\": ").unwrap_err().status(), StatusCode::BAD_REQUEST);
        let e = parse_json_body::<B>(b"{\"a\": \"x\"}").unwrap_err();
        assert_eq!(e.status(), StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(e.problem().errors[0].pointer, "/a");
        assert_eq!(
            parse_json_body::<B>(b"{\"a\": 1, \"b\": 2}").unwrap_err().status(),
            StatusCode::UNPROCESSABLE_ENTITY
        );
    }

    #[test]
    fn ids_must_be_uuids() {
        assert_eq!(parse_job_id("42").unwrap_err().problem().errors[0].pointer, "/id");
        assert!(parse_job_id("0190b2f4-8c1e-7cc0-a2b5-7f3e1d9c4a10").is_ok());
    }
}
