//! The OpenAPI 3.1 description of the REST API, served at `GET /openapi.json`.

use serde_json::{json, Value};

fn error_response(description: &str) -> Value {
    json!({
        "description": description,
        "content": { "application/json": { "schema": { "$ref": "#/components/schemas/Error" } } }
    })
}

/// The document.
pub fn document() -> Value {
    let admin = json!([{ "bearer": [] }]);
    json!({
        "openapi": "3.1.0",
        "info": {
            "title": "keygrasp REST API",
            "version": env!("CARGO_PKG_VERSION"),
            "description": "Task models and exemplars of the keygrasp grasp planner. Sessions, frames and plans are on gRPC (keygrasp.v1.GraspPlanner)."
        },
        "components": {
            "securitySchemes": { "bearer": { "type": "http", "scheme": "bearer" } },
            "schemas": {
                "Error": {
                    "type": "object",
                    "required": ["error", "message"],
                    "properties": {
                        "error": { "type": "string", "description": "class: not_found, invalid_argument, payload_too_large, unauthenticated, permission_denied, ..." },
                        "message": { "type": "string" }
                    }
                },
                "Point": { "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3, "description": "metres, world frame" },
                "Exemplar": {
                    "type": "object",
                    "required": ["class", "task", "keypoints", "grasp_points"],
                    "properties": {
                        "id": { "type": "string", "description": "ignored on upload: the server derives it from the content" },
                        "class": { "type": "string" },
                        "task": { "type": "string" },
                        "keypoints": { "type": "object", "additionalProperties": { "$ref": "#/components/schemas/Point" } },
                        "grasp_points": { "type": "array", "items": { "$ref": "#/components/schemas/Point" } },
                        "surface_points": { "type": ["array", "null"], "items": { "$ref": "#/components/schemas/Point" } }
                    }
                },
                "ModelInfo": {
                    "type": "object",
                    "properties": {
                        "class": { "type": "string" }, "task": { "type": "string" },
                        "model_id": { "type": "string" }, "version": { "type": "integer" },
                        "exemplar_ids": { "type": "array", "items": { "type": "string" } }
                    }
                }
            }
        },
        "paths": {
            "/healthz": { "get": { "summary": "Liveness", "responses": { "200": { "description": "alive" } } } },
            "/readyz": { "get": { "summary": "Readiness: models loaded", "responses": { "200": { "description": "ready" }, "503": error_response("not ready") } } },
            "/metrics": { "get": { "summary": "Prometheus metrics (text format 0.0.4)", "responses": { "200": { "description": "metrics" } } } },
            "/": { "get": { "summary": "Dashboard (HTML)", "responses": { "200": { "description": "page" } } } },
            "/v1/models": { "get": { "summary": "Every (class, task) model", "responses": {
                "200": { "description": "models", "content": { "application/json": { "schema": { "type": "object", "properties": { "models": { "type": "array", "items": { "$ref": "#/components/schemas/ModelInfo" } } } } } } } } } },
            "/v1/models/{class}/{task}": { "get": {
                "summary": "One model",
                "parameters": [
                    { "name": "class", "in": "path", "required": true, "schema": { "type": "string" } },
                    { "name": "task", "in": "path", "required": true, "schema": { "type": "string" } }
                ],
                "responses": { "200": { "description": "model", "content": { "application/json": { "schema": { "$ref": "#/components/schemas/ModelInfo" } } } }, "404": error_response("unknown class or task") } } },
            "/v1/exemplars": { "post": {
                "summary": "Upload an exemplar; the (class, task) model is retrained and swapped in",
                "security": admin,
                "requestBody": { "required": true, "content": { "application/json": { "schema": { "$ref": "#/components/schemas/Exemplar" } } } },
                "responses": {
                    "201": { "description": "stored and retrained", "content": { "application/json": { "schema": { "type": "object", "properties": { "id": { "type": "string" }, "model_id": { "type": "string" }, "version": { "type": "integer" } } } } } },
                    "400": error_response("malformed JSON or an invalid exemplar"),
                    "401": error_response("no bearer token"),
                    "403": error_response("wrong token, or admin disabled"),
                    "413": error_response("body too large")
                } } },
            "/v1/exemplars/{id}": {
                "get": { "summary": "One stored exemplar",
                    "parameters": [ { "name": "id", "in": "path", "required": true, "schema": { "type": "string" } } ],
                    "responses": { "200": { "description": "exemplar", "content": { "application/json": { "schema": { "$ref": "#/components/schemas/Exemplar" } } } }, "404": error_response("unknown id") } },
                "delete": { "summary": "Delete an exemplar; its model is retrained",
                    "security": admin,
                    "parameters": [ { "name": "id", "in": "path", "required": true, "schema": { "type": "string" } } ],
                    "responses": { "200": { "description": "deleted" }, "401": error_response("no bearer token"), "403": error_response("wrong token"), "404": error_response("unknown id") } }
            }
        }
    })
}
