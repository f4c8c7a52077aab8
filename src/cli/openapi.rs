//! `spall openapi`: print the OpenAPI 3.1 document (the committed api/openapi.json is this output).

use std::process::ExitCode;

/// Arguments of `spall openapi`.
#[derive(Debug, Default, clap::Args)]
pub struct OpenapiArgs {}

/// Runs `spall openapi`.
pub fn run(_args: OpenapiArgs) -> ExitCode {
    super::print_out(&crate::service::openapi_json_text())
}
