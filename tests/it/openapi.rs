//! The committed `api/openapi.json` is the document the code generates.

#[test]
fn the_committed_openapi_document_is_the_generated_one() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.json");
    let generated = hiermap::http::openapi::document_text();
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    if committed != generated {
        let line = committed
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .unwrap_or_else(|| committed.lines().count().min(generated.lines().count()));
        panic!(
            "api/openapi.json differs from the document the code generates (first at line {}).\n\
             Regenerate it with:\n\n    cargo run --quiet -- openapi > api/openapi.json\n",
            line + 1
        );
    }
}

#[test]
fn the_document_is_openapi_3_1_with_every_route() {
    let doc: serde_json::Value = serde_json::from_str(&hiermap::http::openapi::document_text()).unwrap();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3.1"));
    let routes = [
        ("post", "/api/tasks"),
        ("get", "/api/plans"),
        ("get", "/api/plans/{id}"),
        ("delete", "/api/plans/{id}"),
        ("get", "/api/plans/{id}/events"),
        ("post", "/api/plans/{id}/cancel"),
        ("post", "/api/plans/{id}/feedback"),
        ("get", "/api/plans/{id}/map"),
        ("get", "/api/plans/{id}/precedents"),
        ("get", "/api/precedents"),
        ("get", "/api/precedents/{id}"),
        ("delete", "/api/precedents/{id}"),
        ("get", "/api/experience/export"),
        ("post", "/api/experience/import"),
        ("post", "/api/validate"),
        ("get", "/api/health"),
        ("get", "/metrics"),
        ("get", "/api/openapi.json"),
    ];
    let mut ids = std::collections::HashSet::new();
    for (method, path) in routes {
        let op = &doc["paths"][path][method];
        assert!(op.is_object(), "{method} {path} is not documented");
        assert!(ids.insert(op["operationId"].as_str().unwrap().to_string()));
        let responses = op["responses"].as_object().unwrap();
        for (status, r) in responses {
            if status.starts_with(['4', '5']) && path != "/api/health" {
                assert_eq!(
                    r["content"]["application/json"]["schema"]["$ref"], "#/components/schemas/ErrorBody",
                    "{method} {path} {status}"
                );
            }
        }
        // Write routes may need the bearer token.
        if method != "get" {
            assert!(responses.contains_key("401"), "{method} {path}");
            assert!(op["security"].to_string().contains("bearer"), "{method} {path}");
        }
    }
    let paths: usize = doc["paths"]
        .as_object()
        .unwrap()
        .values()
        .map(|p| p.as_object().unwrap().len())
        .sum();
    assert_eq!(paths, routes.len(), "a documented route is not in the list above");
}
