//! OpenAPI links from the operations that create a resource to the operations on it, so that a
//! client generator (and a stateful fuzzer) knows that the `id` of a `202` is the `{id}` of the
//! `GET`s and the `DELETE` that follow.

use utoipa::openapi::{OpenApi, RefOr, link::Link};

/// From each creating operation (method, path, status) to the operations that take its `id`.
const LINKS: [(&str, &str, &[&str]); 2] = [
    (
        "/v1/simulations",
        "202",
        &["get_simulation", "get_series", "get_events", "get_spectrum", "get_plot", "delete_simulation"],
    ),
    ("/v1/campaigns", "202", &["get_campaign", "get_manifest", "get_dataset", "get_trend", "delete_campaign"]),
];

/// Adds the links of [`LINKS`] to the `POST` responses of `doc`.
pub fn document_links(doc: &mut OpenApi) {
    for (path, status, targets) in LINKS {
        let response = doc
            .paths
            .paths
            .get_mut(path)
            .and_then(|item| item.post.as_mut())
            .and_then(|operation| operation.responses.responses.get_mut(status));
        let Some(RefOr::T(response)) = response else { continue };
        for &target in targets {
            let link = Link::builder()
                .operation_id(target)
                .parameter("id", "$response.body#/id")
                .description(format!("`{target}` of the resource this response created"))
                .build();
            response.links.insert(target.to_owned(), RefOr::T(link));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_link_names_an_operation_of_the_document_that_takes_an_id() {
        let doc = super::super::openapi();
        let spec = serde_json::to_value(&doc).unwrap();
        let mut operations = std::collections::HashMap::new();
        for (path, item) in spec["paths"].as_object().unwrap() {
            for operation in item.as_object().unwrap().values() {
                if let Some(id) = operation["operationId"].as_str() {
                    operations.insert(id.to_owned(), (path.clone(), operation.clone()));
                }
            }
        }
        let mut count = 0;
        for (path, status, targets) in LINKS {
            let links = &spec["paths"][path]["post"]["responses"][status]["links"];
            assert_eq!(links.as_object().map(|l| l.len()), Some(targets.len()), "{path} {status}: {links}");
            for (name, link) in links.as_object().unwrap() {
                let id = link["operationId"].as_str().unwrap();
                let (target_path, operation) =
                    operations.get(id).unwrap_or_else(|| panic!("{name}: no operation {id}"));
                assert!(target_path.contains("{id}"), "{id} at {target_path} takes no id");
                let takes_id =
                    operation["parameters"].as_array().unwrap().iter().any(|p| p["name"] == "id" && p["in"] == "path");
                assert!(takes_id, "{id} has no path parameter `id`");
                assert_eq!(link["parameters"]["id"], "$response.body#/id");
                count += 1;
            }
            // The creating response's body has the id the links read.
            let schema =
                &spec["paths"][path]["post"]["responses"][status]["content"]["application/json"]["schema"]["$ref"];
            let name = schema.as_str().unwrap().rsplit('/').next().unwrap();
            let required = spec["components"]["schemas"][name]["required"].as_array().unwrap();
            assert!(required.iter().any(|r| r == "id"), "{name} must require `id`");
        }
        assert_eq!(count, 11);
    }
}
