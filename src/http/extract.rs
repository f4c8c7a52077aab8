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
            ApiError::MalformedBody(FieldError::new(String::new(), rejection.body_text()))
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
        return Err(ApiError::Validation(vec![FieldError::new(
            String::new(),
            "the request body must be a JSON object".into(),
        )]));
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

/// A query's parameters, with what each accepts beyond its type, so a value that does not parse gets the
/// same explanation as one out of range.
pub trait QueryParams: DeserializeOwned {
    /// What parameter `name` accepts (e.g. `an integer in 1..=100`) when its type alone does not say.
    fn expects(_name: &str) -> Option<String> {
        None
    }
}

/// Query parameters parsed with serde: an unknown or repeated parameter is a 400 `invalid-parameter`, a value
/// that does not parse a 422 `validation`, like a value out of range; each names the parameter (`/name`).
#[derive(Debug)]
pub struct Params<T>(pub T);

impl<S: Send + Sync, T: QueryParams> FromRequestParts<S> for Params<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, Self::Rejection> {
        let query = parts.uri.query().unwrap_or("");
        parse_query(query).map(Params)
    }
}

/// Parses a query string into `T`, naming the failing parameter (see [`Params`] for the statuses).
pub fn parse_query<T: QueryParams>(query: &str) -> Result<T, ApiError> {
    let pairs: Vec<(String, String)> = form_urlencoded::parse(query.as_bytes()).into_owned().collect();
    let mut seen = std::collections::HashSet::new();
    if let Some((name, _)) = pairs.iter().find(|(name, _)| !seen.insert(name.as_str())) {
        return Err(ApiError::InvalidParameter(FieldError::new(
            format!("/{name}"),
            format!("{name} is given more than once; give it once"),
        )));
    }
    let de = serde_urlencoded::Deserializer::new(form_urlencoded::parse(query.as_bytes()));
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let message = e.into_inner().to_string();
        // serde names an unknown field in backquotes: `unknown field `colour`, expected one of ...`.
        if let Some(unknown) = message.strip_prefix("unknown field `").and_then(|rest| rest.split('`').next()) {
            return ApiError::InvalidParameter(FieldError::new(format!("/{unknown}"), message));
        }
        if path == "." || path.is_empty() {
            return ApiError::InvalidParameter(FieldError::new(String::new(), message));
        }
        let value = pairs.iter().find(|(name, _)| *name == path).map_or("", |(_, v)| v.as_str());
        let message = match T::expects(&path) {
            Some(expects) => format!("{path} must be {expects}; got {value:?}"),
            None => format!("{path}={value:?} cannot be read: {message}"),
        };
        ApiError::Validation(vec![FieldError::new(format!("/{path}"), message)])
    })
}

/// Parses a job id from the path; anything but a UUID is a 400 with pointer `/id`.
/// Default page size of a listing.
pub const DEFAULT_PAGE: usize = 20;
/// Largest page size of a listing.
pub const MAX_PAGE: usize = 100;

/// A listing's page size (`limit`, default [`DEFAULT_PAGE`]) and cursor (the `next_cursor` of a
/// previous page), checked; the refusals point at `/limit` and `/cursor`.
pub fn page(limit: Option<usize>, cursor: Option<&str>) -> Result<(usize, Option<uuid::Uuid>), ApiError> {
    let limit = limit.unwrap_or(DEFAULT_PAGE);
    if !(1..=MAX_PAGE).contains(&limit) {
        return Err(ApiError::Validation(vec![FieldError::new(
            "/limit".into(),
            format!("limit must be an integer in 1..={MAX_PAGE}; got {limit}"),
        )]));
    }
    let cursor = match cursor {
        None => None,
        Some(text) => Some(uuid::Uuid::parse_str(text).map_err(|_| {
            ApiError::Validation(vec![FieldError::new(
                "/cursor".into(),
                format!("{text:?} is not a cursor: pass the next_cursor of a previous page"),
            )])
        })?),
    };
    Ok((limit, cursor))
}

/// What a listing's `limit` parameter accepts, for [`QueryParams::expects`].
pub fn page_expects(name: &str) -> Option<String> {
    (name == "limit").then(|| format!("an integer in 1..={MAX_PAGE}"))
}

pub fn parse_job_id(text: &str) -> Result<JobId, ApiError> {
    JobId::parse_str(text).map_err(|_| {
        ApiError::InvalidParameter(FieldError::new(
            "/id".into(),
            format!("{text:?} is not a simulation id (a UUID such as 0190b2f4-8c1e-7cc0-a2b5-7f3e1d9c4a10)"),
        ))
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

    impl QueryParams for Q {
        fn expects(name: &str) -> Option<String> {
            (name == "limit").then(|| "an integer in 1..=100".into())
        }
    }

    #[test]
    fn query_errors_name_the_parameter() {
        // A value that does not parse is a 422 like one out of range, with what the parameter accepts.
        for query in ["limit=abc", "limit=-1"] {
            let p = parse_query::<Q>(query).unwrap_err().problem();
            assert_eq!((p.status, p.errors[0].pointer.as_str()), (422, "/limit"), "{query}");
            assert!(p.errors[0].message.contains("1..=100"), "{query}: {}", p.errors[0].message);
        }
        // An unknown or repeated parameter is a 400 naming it.
        let p = parse_query::<Q>("limt=3").unwrap_err().problem();
        assert_eq!((p.status, p.errors[0].pointer.as_str()), (400, "/limt"));
        for (query, name) in [("limit=1&limit=2", "/limit"), ("kind=fft&limit=3&kind=fft", "/kind")] {
            let p = parse_query::<Q>(query).unwrap_err().problem();
            assert_eq!((p.status, p.errors[0].pointer.as_str()), (400, name), "{query}");
        }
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
