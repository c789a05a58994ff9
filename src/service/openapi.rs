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
            "description": "Task models, exemplars, exemplar proposals, stored outcomes and calibration of the keygrasp grasp planner. Sessions, frames, plans (task sequences, success probabilities) and outcome reports are on gRPC (keygrasp.v1.GraspPlanner)."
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
                "Proposal": {
                    "type": "object",
                    "description": "A real outcome's grasp (held, task met) proposed as an exemplar; nothing changes a model before an admin approves it.",
                    "properties": {
                        "id": { "type": "string" }, "outcome_id": { "type": "string" },
                        "status": { "type": "string", "enum": ["pending", "approved", "rejected"] },
                        "class": { "type": "string" }, "task": { "type": "string" },
                        "score": { "type": "number", "description": "eq. 2 total when planned" },
                        "grasp_points": { "type": "array", "items": { "$ref": "#/components/schemas/Point" } },
                        "keypoints": { "type": "object", "additionalProperties": { "$ref": "#/components/schemas/Point" } },
                        "proposed_unix_s": { "type": "number" },
                        "decided_unix_s": { "type": ["number", "null"] },
                        "exemplar_id": { "type": ["string", "null"], "description": "the stored exemplar, once approved" },
                        "model_version": { "type": ["integer", "null"], "description": "the retrained model's version, once approved" }
                    }
                },
                "Calibrations": {
                    "type": "object",
                    "description": "What stands behind success_probability. On gRPC each Grasp carries the same as CalibrationProvenance: key, method (isotonic, product_of_tasks, none), sim_samples, reported_samples, model_version, outcome (held_and_task_met for task grasps, held for the response's not_task_suitable grasp), calibrated_score and, for a sequence, parts (one per task).",
                    "properties": {
                        "success": { "type": "array", "items": { "type": "object", "properties": {
                            "key": { "type": "string", "description": "class/task" },
                            "outcome": { "type": "string", "enum": ["held_and_task_met"] },
                            "model_version": { "type": "integer" },
                            "sim_samples": { "type": "integer" },
                            "reported_samples": { "type": "integer", "description": "real outcomes of this model version" },
                            "held_out_ece": { "type": ["number", "null"], "description": "10 fixed bins, held-out half" } } } },
                        "hold": { "type": "array", "items": { "type": "object", "properties": {
                            "class": { "type": "string" },
                            "outcome": { "type": "string", "enum": ["held"] },
                            "sim_samples": { "type": "integer" },
                            "reported_samples": { "type": "integer", "description": "real outcomes of every task and version" },
                            "held_out_ece": { "type": ["number", "null"] } } } },
                        "sequence": { "type": "object", "properties": {
                            "method": { "type": "string", "description": "product_of_tasks: the product of each task's calibrated probability, assuming independence" },
                            "own_calibration_from_reports": { "type": "integer", "description": "real reports of a sequence from which its own isotonic fit replaces the product" } } }
                    }
                },
                "OutcomeCounts": {
                    "type": "object",
                    "properties": {
                        "class": { "type": "string" },
                        "task": { "type": "string", "description": "a task, or a sequence's tasks joined by '>'" },
                        "model_id": { "type": "string" }, "model_version": { "type": "integer" },
                        "reported": { "type": "integer", "description": "real outcomes" },
                        "held": { "type": "integer" }, "task_met": { "type": "integer" },
                        "success": { "type": "integer", "description": "held and task met" },
                        "synthetic": { "type": "integer", "description": "made up by tools: counted, never learned from" }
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
            },
            "/v1/proposals": { "get": {
                "summary": "Exemplar proposals from reported successes (ReportOutcome with propose_exemplar)",
                "security": admin,
                "responses": {
                    "200": { "description": "proposals", "content": { "application/json": { "schema": { "type": "object", "properties": { "proposals": { "type": "array", "items": { "$ref": "#/components/schemas/Proposal" } } } } } } },
                    "401": error_response("no bearer token"), "403": error_response("wrong token, or admin disabled") } } },
            "/v1/proposals/{id}/approve": { "post": {
                "summary": "Approve a pending proposal: its exemplar is stored and the model retrained, as an upload is",
                "security": admin,
                "parameters": [ { "name": "id", "in": "path", "required": true, "schema": { "type": "string" } } ],
                "responses": {
                    "200": { "description": "approved; exemplar_id and model_version are set", "content": { "application/json": { "schema": { "$ref": "#/components/schemas/Proposal" } } } },
                    "401": error_response("no bearer token"), "403": error_response("wrong token"),
                    "404": error_response("unknown proposal"), "409": error_response("already approved or rejected") } } },
            "/v1/proposals/{id}/reject": { "post": {
                "summary": "Reject a pending proposal (kept for the record, never used)",
                "security": admin,
                "parameters": [ { "name": "id", "in": "path", "required": true, "schema": { "type": "string" } } ],
                "responses": {
                    "200": { "description": "rejected", "content": { "application/json": { "schema": { "$ref": "#/components/schemas/Proposal" } } } },
                    "401": error_response("no bearer token"), "403": error_response("wrong token"),
                    "404": error_response("unknown proposal"), "409": error_response("already approved or rejected") } } },
            "/v1/outcomes": { "get": {
                "summary": "Durable outcome counts per (class, task, model version), kept across restarts",
                "responses": { "200": { "description": "counts", "content": { "application/json": { "schema": { "type": "object", "properties": { "outcomes": { "type": "array", "items": { "$ref": "#/components/schemas/OutcomeCounts" } } } } } } } } } },
            "/v1/calibration/{class}/{task}/reliability.png": { "get": {
                "summary": "Reliability diagram of the model's success calibration (held-out half of its simulated and reported samples, 10 bins)",
                "parameters": [
                    { "name": "class", "in": "path", "required": true, "schema": { "type": "string" } },
                    { "name": "task", "in": "path", "required": true, "schema": { "type": "string" } }
                ],
                "responses": { "200": { "description": "PNG", "content": { "image/png": {} } }, "404": error_response("unknown model, or too few samples") } } },
            "/v1/hold-calibration/{class}/reliability.png": { "get": {
                "summary": "Reliability diagram of the class's hold calibration (stability score → held; the probability a grasp offered as not task-suitable carries), held-out half, 10 bins",
                "parameters": [
                    { "name": "class", "in": "path", "required": true, "schema": { "type": "string" } }
                ],
                "responses": { "200": { "description": "PNG", "content": { "image/png": {} } }, "404": error_response("too few samples") } } },
            "/v1/calibration": { "get": {
                "summary": "The calibrations behind every grasp's success_probability: success per model (held and task met), hold per class (held), and how sequences are calibrated",
                "responses": { "200": { "description": "calibrations", "content": { "application/json": { "schema": { "$ref": "#/components/schemas/Calibrations" } } } } } } }
        }
    })
}
