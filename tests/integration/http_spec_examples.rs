//! Every JSON request example in the committed OpenAPI document is accepted as sent: what the
//! docs page's "Try it out" pre-fills, or a client generated from the spec, must work.

use crate::common::*;

#[tokio::test]
async fn every_request_body_example_in_the_spec_is_accepted() {
    let spec: serde_json::Value =
        serde_json::from_str(include_str!("../../api/openapi.json")).expect("api/openapi.json is JSON");
    let server = start_real(test_config()).await;
    let mut posted = Vec::new();
    for (path, operations) in spec["paths"].as_object().expect("paths") {
        for (method, operation) in operations.as_object().expect("operations") {
            let Some(schema) = operation.pointer("/requestBody/content/application~1json/schema") else { continue };
            let example = match schema.get("$ref").and_then(|r| r.as_str()) {
                Some(reference) => {
                    let pointer = reference.trim_start_matches('#');
                    spec.pointer(pointer).and_then(|s| s.get("example")).cloned()
                }
                None => schema.get("example").cloned(),
            };
            let example = example.unwrap_or_else(|| panic!("{method} {path}: the JSON body has no example"));
            assert_eq!(method, "post", "{path}");
            let response = server
                .client
                .post(server.url(path))
                .header("content-type", "application/json")
                .body(example.to_string())
                .send()
                .await
                .unwrap();
            let status = response.status().as_u16();
            let body: serde_json::Value = response.json().await.unwrap();
            assert!((200..300).contains(&status), "{method} {path}: {status} {body}");
            if path == "/v1/analyses" {
                assert_eq!(body["diagnosis"]["verdict"], "outer_race", "{body}");
            }
            posted.push(path.clone());
        }
    }
    posted.sort();
    assert_eq!(posted, ["/v1/analyses", "/v1/campaigns", "/v1/keys", "/v1/simulations"]);
    server.shutdown().await;
}
