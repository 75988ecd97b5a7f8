//! The OpenAPI 3.1 document, generated from the route table the router is
//! built from, plus hand-written schemas of the bodies.

use crate::http::ROUTES;
use serde_json::{json, Map, Value};

pub fn document() -> Value {
    let mut paths = Map::new();
    for route in ROUTES {
        let mut parameters: Vec<Value> = route
            .path
            .split('/')
            .filter_map(|seg| seg.strip_prefix('{').and_then(|s| s.strip_suffix('}')))
            .map(|name| json!({ "name": name, "in": "path", "required": true, "schema": { "type": "string" } }))
            .collect();
        parameters.extend(route.query.iter().map(|(name, description)| {
            json!({ "name": name, "in": "query", "required": false, "description": description, "schema": { "type": "string" } })
        }));
        let mut responses = Map::new();
        for (status, description, body) in route.responses {
            let mut response = json!({ "description": description });
            if body.contains('/') {
                response["content"] = json!({ *body: { "schema": { "type": "string" } } });
            } else if !body.is_empty() {
                response["content"] = json!({ "application/json": { "schema": { "$ref": format!("#/components/schemas/{body}") } } });
            }
            responses.insert(status.to_string(), response);
        }
        let mut operation = json!({
            "summary": route.summary,
            "operationId": operation_id(route.method, route.path),
            "parameters": parameters,
            "responses": responses,
        });
        if let Some(schema) = route.request {
            operation["requestBody"] = json!({
                "required": true,
                "content": { "application/json": { "schema": { "$ref": format!("#/components/schemas/{schema}") } } },
            });
        }
        if route.auth {
            operation["security"] = json!([{ "workerToken": [] }]);
        }
        let entry = paths
            .entry(route.path.to_string())
            .or_insert_with(|| json!({}));
        entry[route.method] = operation;
    }
    json!({
        "openapi": "3.1.0",
        "info": {
            "title": "Ignition reachability service",
            "version": env!("CARGO_PKG_VERSION"),
            "description": "Submit ignition-point reachability jobs, follow their progress, download hulls, points and certificates; workers pull tasks over the work protocol.",
        },
        "paths": paths,
        "components": {
            "securitySchemes": { "workerToken": { "type": "http", "scheme": "bearer" } },
            "schemas": schemas(),
        },
    })
}

fn operation_id(method: &str, path: &str) -> String {
    let mut id = method.to_string();
    for seg in path.split('/').filter(|s| !s.is_empty() && *s != "v1") {
        let seg = seg.trim_start_matches('{').trim_end_matches('}');
        id.push('_');
        id.push_str(&seg.replace(['-', '.'], "_"));
    }
    id
}

fn schemas() -> Value {
    let point =
        json!({ "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3 });
    json!({
        "CreateJob": {
            "type": "object", "additionalProperties": false, "required": ["scenario"],
            "properties": {
                "scenario": {
                    "description": "A scenario object (the scenario file's keys), or {\"bundled\": NAME}.",
                    "oneOf": [
                        { "type": "object", "required": ["bundled"], "properties": { "bundled": { "type": "string" } }, "additionalProperties": false },
                        { "type": "object" }
                    ]
                },
                "settings": {
                    "type": "object", "additionalProperties": false,
                    "properties": {
                        "iterations": { "type": "integer", "minimum": 1, "description": "tasks the job runs, the initial min-fuel solve included (default 100)" },
                        "sampler": { "type": "string", "enum": ["random", "facet"], "description": "default facet" },
                        "seed": { "type": "integer", "minimum": 0, "description": "default 0" },
                        "max_attempts": { "type": "integer", "minimum": 1, "maximum": 100, "description": "claims per task before it is dead (default: server max_attempts)" }
                    }
                }
            }
        },
        "Created": { "type": "object", "properties": { "id": { "type": "string" }, "links": { "type": "object" } } },
        "Status": { "type": "object", "properties": { "status": { "type": "string" } } },
        "Error": {
            "type": "object", "required": ["error", "message"],
            "properties": {
                "error": { "type": "string", "description": "machine-readable code" },
                "message": { "type": "string" },
                "fields": { "type": "array", "items": { "type": "object", "properties": {
                    "field": { "type": "string" }, "value": { "type": "string" }, "reason": { "type": "string" } } } },
                "applied": { "type": "boolean" },
                "reason": { "type": "string" }
            }
        },
        "Job": {
            "type": "object",
            "properties": {
                "id": { "type": "string" },
                "status": { "type": "string", "enum": ["queued", "running", "done", "failed", "cancelled"] },
                "message": { "type": ["string", "null"] },
                "scenario": { "type": "object", "properties": { "hash": { "type": "string" }, "name": { "type": "string" } } },
                "settings": { "type": "object" },
                "progress": { "type": "object", "properties": {
                    "target": { "type": "integer" }, "done": { "type": "integer" }, "created": { "type": "integer" },
                    "accepted": { "type": "integer" }, "rejected": { "type": "object", "additionalProperties": { "type": "integer" } },
                    "rejected_total": { "type": "integer" }, "dead": { "type": "integer" },
                    "queued": { "type": "integer" }, "in_flight": { "type": "integer" }, "fraction": { "type": "number" } } },
                "volume": { "type": "number" },
                "gap": { "type": ["number", "null"] },
                "created_at": { "type": "string", "format": "date-time" },
                "started_at": { "type": ["string", "null"], "format": "date-time" },
                "finished_at": { "type": ["string", "null"], "format": "date-time" },
                "updated_at": { "type": "string", "format": "date-time" },
                "eta_seconds": { "type": ["number", "null"] },
                "eta": { "type": ["string", "null"], "format": "date-time" }
            }
        },
        "JobPage": { "type": "object", "properties": {
            "items": { "type": "array", "items": { "$ref": "#/components/schemas/Job" } },
            "total": { "type": "integer" }, "offset": { "type": "integer" }, "limit": { "type": "integer" } } },
        "Hull": { "type": "object", "properties": {
            "points": { "type": "integer" }, "volume": { "type": "number" }, "gap": { "type": ["number", "null"] },
            "vertices": { "type": "array", "items": { "type": "object", "properties": { "pid": { "type": "integer" }, "point": point } } },
            "facets": { "type": "array", "items": { "type": "array", "items": { "type": "integer" }, "description": "pids of a facet's corners, outward by the right-hand rule" } },
            "summary": { "type": "object" } } },
        "PointPage": { "type": "object", "properties": {
            "items": { "type": "array", "items": { "type": "object", "properties": {
                "pid": { "type": "integer" }, "task_id": { "type": "integer" }, "point": point,
                "on_hull": { "type": "boolean" }, "warm_point": { "type": ["integer", "null"] },
                "created_at": { "type": "string", "format": "date-time" } } } },
            "total": { "type": "integer" }, "offset": { "type": "integer" }, "limit": { "type": "integer" } } },
        "VolumeHistory": { "type": "object", "properties": { "items": { "type": "array", "items": { "type": "object", "properties": {
            "pid": { "type": "integer" }, "tasks_finished": { "type": "integer" }, "volume": { "type": "number" },
            "gap": { "type": ["number", "null"] }, "at": { "type": "string", "format": "date-time" } } } } } },
        "Trajectory": { "type": "object", "description": "ignition-trajectory/1 (spec section 7)",
            "required": ["format", "nodes", "tau_a", "tau_p", "x0", "t", "states", "thrust", "fins", "ignition_point"] },
        "Scenario": { "type": "object", "description": "the scenario document as stored" },
        "ClaimRequest": { "type": "object", "additionalProperties": false, "required": ["worker_id", "capacity"],
            "properties": {
                "worker_id": { "type": "string" },
                "capacity": { "type": "integer", "minimum": 1, "description": "tasks the worker can start now" },
                "threads": { "type": "integer", "minimum": 1, "description": "all threads of the worker (sizes the queue)" },
                "wait_ms": { "type": "integer", "minimum": 0, "description": "long-poll wait when no task is queued" } } },
        "ClaimResponse": { "type": "object", "properties": {
            "lease_seconds": { "type": "integer" },
            "tasks": { "type": "array", "items": { "type": "object", "properties": {
                "task_id": { "type": "integer" }, "job_id": { "type": "string" }, "attempt": { "type": "integer" },
                "attempt_token": { "type": "string" }, "lease_deadline": { "type": "string", "format": "date-time" },
                "lease_seconds": { "type": "integer" }, "scenario_hash": { "type": "string" },
                "task": { "type": "object", "description": "ExpansionTask: spec (initial | ray | support), warm_start trajectory, warm_point pid" } } } } } },
        "AttemptRequest": { "type": "object", "additionalProperties": false, "required": ["attempt_token"],
            "properties": { "attempt_token": { "type": "string" } } },
        "HeartbeatResponse": { "type": "object", "properties": {
            "cancelled": { "type": "boolean" }, "lease_deadline": { "type": "string", "format": "date-time" } } },
        "ResultRequest": { "type": "object", "additionalProperties": false, "required": ["attempt_token", "result"],
            "properties": {
                "attempt_token": { "type": "string" },
                "result": { "type": "object", "required": ["outcome", "stats"], "properties": {
                    "outcome": { "type": "string", "enum": ["accepted", "not_converged", "defect_too_large", "landing_miss", "numerical_failure"] },
                    "ignition_point": { "oneOf": [point, { "type": "null" }] },
                    "trajectory": { "oneOf": [{ "$ref": "#/components/schemas/Trajectory" }, { "type": "null" }] },
                    "support_value": { "type": ["number", "null"] },
                    "stats": { "type": "object" },
                    "message": { "type": ["string", "null"] } } } } },
        "ResultResponse": { "type": "object", "properties": {
            "applied": { "type": "boolean" }, "reason": { "type": "string" },
            "point_id": { "type": "integer" }, "job_status": { "type": "string" } } }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn document_describes_every_route_and_schema_it_names() {
        let doc = document();
        for route in ROUTES {
            let op = &doc["paths"][route.path][route.method];
            assert!(op.is_object(), "{} {} missing", route.method, route.path);
        }
        let text = doc.to_string();
        let schemas = doc["components"]["schemas"].as_object().unwrap();
        for piece in text.split("#/components/schemas/").skip(1) {
            let name: String = piece.chars().take_while(|c| c.is_alphanumeric()).collect();
            assert!(
                schemas.contains_key(&name),
                "schema {name} referenced but not defined"
            );
        }
    }
}
