//! The OpenAPI document of the API, generated from the code (the handlers' `#[utoipa::path]`
//! and the schemas of `schema.rs`). `api/openapi.json` holds it; `hiermap openapi` prints it.

use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};
use utoipa::{Modify, OpenApi};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "hiermap",
        description = "HierMAP planning service: tasks in, explained plans out, a shared experience base.\n\n\
Every error is `{\"error\": {\"code\", \"message\", \"details\"?}}` with its status; unknown routes answer 404 \
and known paths 405 for methods they do not take, in the same shape. When the server has an API token \
(`--api-token`), the routes that write (every method but GET, HEAD and OPTIONS) need `Authorization: Bearer <token>`.\n\n\
Browsers' pages cannot drive the server from another site: a server bound to a loopback address answers only to the \
`Host` names localhost, 127.0.0.1 and [::1] with its port (and those of `--allowed-hosts`; a server bound to another \
address answers to any name unless `--allowed-hosts` is given): other names get 421. A write whose `Origin` is not \
the server's own gets 403, and a route that reads a JSON body takes only `Content-Type: application/json` (else 415). \
A 500 answers a generic message and `details.error_id`, the id of the server's log line with the details.",
        license(name = "MIT", identifier = "MIT"),
    ),
    paths(
        super::tasks::create,
        super::plans::list,
        super::plans::get_plan,
        super::plans::delete,
        super::plans::events,
        super::plans::cancel,
        super::feedback::create,
        super::views::map,
        super::views::left_precedents,
        super::precedents::list,
        super::precedents::get_one,
        super::precedents::delete,
        super::precedents::export,
        super::precedents::import,
        super::validate::validate,
        super::meta::health,
        super::meta::metrics,
        super::meta::openapi,
    ),
    components(schemas(crate::engine::plan::Plan)),
    modifiers(&BearerToken),
    tags(
        (name = "tasks", description = "Posting tasks and checking plans"),
        (name = "plans", description = "Plans: read, list, follow, cancel, delete"),
        (name = "experience", description = "The shared experience base: precedents, export, import"),
        (name = "meta", description = "Health, metrics and this document"),
    )
)]
struct ApiDoc;

/// The `bearer` security scheme of the write routes.
struct BearerToken;

impl Modify for BearerToken {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        let components = doc.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(
                Http::builder()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some("The server's `--api-token`, when it has one"))
                    .build(),
            ),
        );
    }
}

/// The document as `/api/openapi.json` serves it (and `api/openapi.json` holds it).
pub fn document() -> serde_json::Value {
    let mut doc = serde_json::to_value(ApiDoc::openapi()).expect("the OpenAPI document serialises");
    fix_links(&mut doc);
    add_plan_links(&mut doc);
    add_guard_answers(&mut doc);
    doc
}

/// The operations outside the request time limit that read no body: the planning routes of
/// `app()` wait on their own bounds.
const UNTIMED: &[&str] = &["plan_events"];

/// The answers every route can give before its handler runs (see `guard.rs`, `authorize`
/// and `extract`): 421 for a foreign `Host`, 405 for a method the path does not take, 400
/// for a body that is not JSON, or a path parameter or a query that cannot be read (where
/// the route says nothing else of 400), 403 for a cross-site write, 401 for a write without the token, 413, 415 and 408
/// for a JSON body over the limit, of another type or read too slowly; 408 too for every
/// route under the request time limit.
fn add_guard_answers(doc: &mut serde_json::Value) {
    let error = |description: &str| {
        serde_json::json!({
            "description": description,
            "content": { "application/json": { "schema": { "$ref": "#/components/schemas/ErrorBody" } } }
        })
    };
    let Some(paths) = doc["paths"].as_object_mut() else {
        return;
    };
    for ops in paths.values_mut().filter_map(|v| v.as_object_mut()) {
        for (method, op) in ops.iter_mut() {
            let takes_body = op.get("requestBody").is_some();
            let timed = !UNTIMED.contains(&op["operationId"].as_str().unwrap_or(""));
            let params_in = |place: &str| {
                op.get("parameters")
                    .and_then(|p| p.as_array())
                    .is_some_and(|p| p.iter().any(|p| p["in"] == place))
            };
            let (has_path_params, has_query_params) = (params_in("path"), params_in("query"));
            let needs_token = op
                .get("security")
                .and_then(|s| s.as_array())
                .is_some_and(|s| s.iter().any(|r| r.get("bearer").is_some()));
            let Some(responses) = op.get_mut("responses").and_then(|r| r.as_object_mut()) else {
                continue;
            };
            let mut add = |code: &str, description: &str| {
                if !responses.contains_key(code) {
                    responses.insert(code.to_string(), error(description));
                }
            };
            add("421", "The `Host` is not a name this server answers to");
            add("405", "The path does not take this method");
            if takes_body && has_path_params {
                add("400", "The body is not JSON, or the path cannot be read");
            }
            if takes_body {
                add("400", "The body is not JSON");
            }
            if has_path_params {
                add("400", "The path cannot be read");
            }
            if has_query_params {
                add("400", "The query cannot be read");
            }
            if !matches!(method.as_str(), "get" | "head" | "options") {
                add(
                    "403",
                    "A write from another site's page (its `Origin` is not this server)",
                );
            }
            if needs_token {
                add("401", "A token is configured and the request lacks it");
            }
            if takes_body || timed {
                add("408", "The request took too long");
            }
            if takes_body {
                add("413", "The body is over the limit");
                add("415", "The body is not `Content-Type: application/json`");
            }
            responses.sort_keys();
        }
    }
}

/// The operations a posted task's answer (201 planned, 202 still going) leads to, each
/// given the plan's `id` from the body.
fn add_plan_links(doc: &mut serde_json::Value) {
    let link = |op: &str| serde_json::json!({ "operationId": op, "parameters": { "id": "$response.body#/id" } });
    let links = serde_json::json!({
        "plan": link("get_plan"),
        "events": link("plan_events"),
        "cancel": link("cancel_plan"),
        "delete": link("delete_plan"),
    });
    for code in ["201", "202"] {
        let answer = format!("/paths/~1api~1tasks/post/responses/{code}");
        if let Some(r) = doc.pointer_mut(&answer).and_then(|r| r.as_object_mut()) {
            r.insert("links".into(), links.clone());
        }
    }
}

/// utoipa 5 writes the fields of a Link object in snake case (`operation_id`); OpenAPI
/// names them in camel case (`operationId`).
fn fix_links(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            if let Some(serde_json::Value::Object(links)) = m.get_mut("links") {
                for link in links.values_mut() {
                    if let serde_json::Value::Object(l) = link {
                        for (from, to) in [
                            ("operation_id", "operationId"),
                            ("operation_ref", "operationRef"),
                            ("request_body", "requestBody"),
                        ] {
                            if let Some(x) = l.shift_remove(from) {
                                l.insert(to.to_string(), x);
                            }
                        }
                    }
                }
            }
            m.values_mut().for_each(fix_links);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(fix_links),
        _ => {}
    }
}

/// The document as committed in `api/openapi.json`: pretty-printed, with a final newline.
pub fn document_text() -> String {
    let mut s = serde_json::to_string_pretty(&document()).expect("the OpenAPI document serialises");
    s.push('\n');
    s
}

/// The document's compact JSON, made once.
pub(crate) fn document_bytes() -> axum::body::Bytes {
    static DOC: std::sync::OnceLock<axum::body::Bytes> = std::sync::OnceLock::new();
    DOC.get_or_init(|| {
        serde_json::to_vec(&document())
            .expect("the OpenAPI document serialises")
            .into()
    })
    .clone()
}
