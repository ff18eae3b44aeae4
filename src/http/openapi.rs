//! The OpenAPI document of the API, generated from the code (the handlers' `#[utoipa::path]`
//! and the schemas of `schema.rs`). `api/openapi.json` holds it; `hiermap openapi` prints it.

use super::schema;
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};
use utoipa::{Modify, OpenApi};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "hiermap",
        description = "HierMAP planning service: tasks in, explained plans out, a shared experience base.\n\n\
Every error is `{\"error\": {\"code\", \"message\", \"details\"?}}` with its status; unknown routes answer 404 \
and known paths 405 for methods they do not take, in the same shape. When the server has an API token \
(`--api-token`), the routes that write (every method but GET, HEAD and OPTIONS) need `Authorization: Bearer <token>`.",
        license(name = "MIT", identifier = "MIT"),
    ),
    paths(
        super::tasks::create,
        super::plans::list,
        super::plans::get_plan,
        super::plans::delete,
        super::plans::events,
        super::plans::cancel,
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
    components(schemas(schema::EnginePlan)),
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
pub fn document() -> utoipa::openapi::OpenApi {
    ApiDoc::openapi()
}

/// The document as committed in `api/openapi.json`: pretty-printed, with a final newline.
pub fn document_text() -> String {
    let mut s = document().to_pretty_json().expect("the OpenAPI document serialises");
    s.push('\n');
    s
}
