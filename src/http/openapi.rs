//! The OpenAPI document of the API, generated from the code.

use utoipa::OpenApi;

#[derive(OpenApi)]
#[openapi(info(
    title = "hiermap",
    description = "HierMAP planning service: tasks in, explained plans out, a shared experience base."
))]
struct ApiDoc;

/// The document as `/api/openapi.json` serves it (and `api/openapi.json` holds it).
pub fn document() -> utoipa::openapi::OpenApi {
    ApiDoc::openapi()
}
