//! Scenario documents by content hash: clients store their own vehicle's
//! (its tables inline, as JSON, or as a multipart upload of the scenario
//! file and its four CSV tables) and name it in jobs; workers fetch each
//! once and cache it.

use super::error::{ApiError, ApiResult};
use super::{parse_json, ApiBody, ApiContext};
use crate::jobs;
use axum::extract::multipart::MultipartError;
use axum::extract::{FromRequest, Multipart, Path, Request, State};
use axum::http::header;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use ignition_shared::protocol::{FieldError, ScenarioDocument};
use serde_json::Value;
use std::collections::BTreeMap;

/// The parts of a multipart upload besides `scenario`: the four tables, by
/// their keys under `tables.inline`.
const TABLE_PARTS: [&str; 4] = ["aero_ref", "body_fit", "control_eff", "control_lims"];

/// The form of a multipart upload (documentation of the OpenAPI document;
/// the handler reads the parts as they come).
#[derive(utoipa::ToSchema)]
#[allow(dead_code)]
pub struct ScenarioUpload {
    /// The scenario file (TOML), as `ignition scenario check` reads it. A
    /// `tables.dir` it names is replaced by the four parts below.
    #[schema(format = Binary)]
    scenario: String,
    /// `aero_ref.csv` (all four tables, or none for the embedded ones).
    #[schema(format = Binary)]
    aero_ref: Option<String>,
    /// `body_fit.csv`.
    #[schema(format = Binary)]
    body_fit: Option<String>,
    /// `control_eff.csv`.
    #[schema(format = Binary)]
    control_eff: Option<String>,
    /// `control_lims.csv`.
    #[schema(format = Binary)]
    control_lims: Option<String>,
}

pub async fn show(State(ctx): State<ApiContext>, Path(hash): Path<String>) -> ApiResult<Response> {
    let document: String = sqlx::query_scalar("SELECT document FROM scenarios WHERE hash = ?")
        .bind(&hash)
        .fetch_optional(&ctx.store.reader)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("scenario {hash}")))?;
    Ok((
        [
            (header::CONTENT_TYPE, "application/json"),
            // The hash names the content: it never changes.
            (header::CACHE_CONTROL, "public, max-age=31536000, immutable"),
        ],
        document,
    )
        .into_response())
}

/// Stores a scenario document (validated as a file is: every bad field,
/// and table, row and column of a broken table); 201 when new, 200 when the
/// same scenario was stored already. JSON, or `multipart/form-data`.
pub async fn create(State(ctx): State<ApiContext>, request: Request) -> ApiResult<Response> {
    let multipart = request
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.trim_start().starts_with("multipart/form-data"));
    let document = if multipart {
        let form = Multipart::from_request(request, &ctx)
            .await
            .map_err(|e| ApiError::Malformed(e.body_text()))?;
        uploaded_document(form, ctx.config.body_limit_bytes).await?
    } else {
        let ApiBody(body) = ApiBody::from_request(request, &ctx).await?;
        parse_json(&body)?
    };
    let stored = jobs::store_scenario(&ctx, document).await?;
    let status = if stored.created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    let location = format!("/v1/scenarios/{}", stored.hash);
    Ok((status, [(header::LOCATION, location)], Json(stored)).into_response())
}

fn part_error(e: MultipartError, limit: u64) -> ApiError {
    if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::TooLarge { limit }
    } else {
        ApiError::Malformed(format!("multipart body: {}", e.body_text()))
    }
}

/// The scenario document of a multipart upload: the `scenario` part's TOML
/// with the table parts as its `tables.inline`. Every problem with the
/// parts is reported at once; the scenario itself is then checked as any
/// document is.
async fn uploaded_document(mut form: Multipart, limit: u64) -> ApiResult<ScenarioDocument> {
    let mut errors = Vec::new();
    let mut scenario: Option<String> = None;
    let mut tables = BTreeMap::new();
    while let Some(part) = form.next_field().await.map_err(|e| part_error(e, limit))? {
        let name = part.name().unwrap_or_default().to_string();
        let bytes = part.bytes().await.map_err(|e| part_error(e, limit))?;
        let Ok(text) = String::from_utf8(bytes.to_vec()) else {
            errors.push(FieldError::new(&name, "", "is not UTF-8 text"));
            // Present, if unreadable: not also "missing".
            if name == "scenario" {
                scenario = Some(String::new());
            }
            continue;
        };
        let slot = if name == "scenario" {
            scenario.replace(text).is_some()
        } else if TABLE_PARTS.contains(&name.as_str()) {
            tables.insert(name.clone(), text).is_some()
        } else {
            errors.push(FieldError::new(
                &name,
                "",
                format!(
                    "unknown part: the parts are scenario (the TOML file) and the tables {}",
                    TABLE_PARTS.join(", ")
                ),
            ));
            continue;
        };
        if slot {
            errors.push(FieldError::new(&name, "", "given twice"));
        }
    }
    let mut document = match scenario.as_deref().map(toml::from_str::<Value>) {
        None => {
            errors.push(FieldError::new(
                "scenario",
                "",
                "missing: the scenario file (TOML) is the part named scenario",
            ));
            None
        }
        Some(Err(e)) => {
            errors.push(FieldError::new(
                "scenario",
                "",
                format!("is not valid TOML: {}", e.to_string().trim_end()),
            ));
            None
        }
        Some(Ok(Value::Object(map))) => Some(map),
        Some(Ok(_)) => unreachable!("a TOML document is a table"),
    };
    let missing: Vec<&str> = TABLE_PARTS
        .iter()
        .copied()
        .filter(|t| !tables.contains_key(*t))
        .collect();
    if !tables.is_empty() && !missing.is_empty() {
        errors.push(FieldError::new(
            "tables",
            missing.join(", "),
            "missing: upload all four tables, or none for the embedded ones",
        ));
    }
    if let Some(doc) = document.as_mut() {
        let section = doc
            .entry("tables")
            .or_insert_with(|| Value::Object(Default::default()));
        match section {
            Value::Object(section) if missing.is_empty() => {
                // The uploaded files stand for the directory the file names.
                section.remove("dir");
                section.insert(
                    "inline".into(),
                    Value::Object(
                        tables
                            .into_iter()
                            .map(|(k, v)| (k, Value::String(v)))
                            .collect(),
                    ),
                );
            }
            Value::Object(section) => {
                if let Some(dir) = section.get("dir") {
                    errors.push(FieldError::new(
                        "scenario.tables.dir",
                        dir,
                        format!(
                            "names a directory on your machine: upload its four tables as the parts {}",
                            TABLE_PARTS.join(", ")
                        ),
                    ));
                }
                if section.is_empty() {
                    doc.remove("tables");
                }
            }
            // Not a table: the scenario's own check says so.
            _ => {}
        }
    }
    match document {
        Some(doc) if errors.is_empty() => Ok(ScenarioDocument(doc)),
        _ => Err(ApiError::Invalid(errors)),
    }
}
