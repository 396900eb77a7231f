//! The live protocol's messages as `openapi.yaml` describes them (the `Live*` schemas under
//! `components/schemas`, `x-from` the side that sends each) against the code: every message
//! the server can send fits its schema and every schema is one the server sends; every
//! message a device may send is described, and the example each schema gives parses as that
//! message, with no property the schema does not list.
//!
//! As `service_openapi.rs` does for the paths, a line reader takes the block-style schemas
//! apart (no YAML crate in the build); a schema it cannot read fails loudly.

use pednav::live::protocol::{ClientMsg, Position, ServerMsg};
use serde_json::{Value, json};
use std::collections::BTreeSet;

const SPEC: &str = include_str!("../../openapi.yaml");

#[derive(Debug)]
struct Schema {
    name: String,
    from: String,
    kind: String,
    required: Vec<String>,
    /// Each property and the text of its schema (`{ type: number }`, or empty for a block).
    properties: Vec<(String, String)>,
}

fn indent(line: &str) -> usize {
    line.len() - line.trim_start().len()
}

/// `[a, b, c]` as its items.
fn list(text: &str) -> Vec<String> {
    let inner = text
        .trim()
        .strip_prefix('[')
        .and_then(|t| t.strip_suffix(']'))
        .unwrap_or_else(|| panic!("expected a flow list, got {text:?}"));
    inner.split(',').map(|s| s.trim().to_string()).collect()
}

fn live_schemas() -> Vec<Schema> {
    let mut out: Vec<Schema> = Vec::new();
    let (mut in_components, mut in_schemas, mut in_properties) = (false, false, false);
    // Whether the schema being read is a `Live*` one (the lines of others are skipped).
    let mut live = false;
    for line in SPEC.lines() {
        if line.trim().is_empty() || line.trim_start().starts_with('#') {
            continue;
        }
        let (n, text) = (indent(line), line.trim());
        match n {
            0 => {
                in_components = text == "components:";
                in_schemas = false;
            }
            2 if in_components => in_schemas = text == "schemas:",
            4 if in_schemas => {
                in_properties = false;
                let name = text.strip_suffix(':').expect("a schema name");
                live = name.starts_with("Live");
                if live {
                    out.push(Schema {
                        name: name.to_string(),
                        from: String::new(),
                        kind: String::new(),
                        required: Vec::new(),
                        properties: Vec::new(),
                    });
                }
            }
            6 if in_schemas && live => {
                let Some(s) = out.last_mut() else { continue };
                in_properties = text == "properties:";
                if let Some(v) = text.strip_prefix("x-from:") {
                    s.from = v.trim().to_string();
                } else if let Some(v) = text.strip_prefix("required:") {
                    s.required = list(v);
                }
            }
            8 if in_schemas && live && in_properties => {
                let Some(s) = out.last_mut() else { continue };
                let (name, schema) = text.split_once(':').expect("`name: schema`");
                let schema = schema.trim().to_string();
                if name == "type" {
                    s.kind = schema
                        .strip_prefix("{ const:")
                        .and_then(|t| t.strip_suffix('}'))
                        .unwrap_or_else(|| panic!("{}: type is not a const: {text}", s.name))
                        .trim()
                        .to_string();
                }
                s.properties.push((name.to_string(), schema));
            }
            _ => {}
        }
    }
    for s in &out {
        assert!(
            matches!(s.from.as_str(), "device" | "server"),
            "{}: x-from is device or server, got {:?}",
            s.name,
            s.from
        );
        assert!(!s.kind.is_empty(), "{}: no `type: {{ const: … }}`", s.name);
    }
    assert!(
        out.len() >= 10,
        "the reader found the live schemas: {out:?}"
    );
    out
}

/// Does the JSON value have the type the property's schema gives?
fn fits(value: &Value, schema: &str) -> bool {
    let types: Vec<String> = if let Some(t) = schema
        .strip_prefix("{ type: [")
        .and_then(|t| t.split_once(']'))
    {
        t.0.split(',')
            .map(|s| s.trim().trim_matches('"').to_string())
            .collect()
    } else if let Some(t) = schema.strip_prefix("{ type:") {
        vec![
            t.split([',', '}'])
                .next()
                .unwrap_or_default()
                .trim()
                .to_string(),
        ]
    } else if schema.starts_with("{ const:") {
        vec!["string".into()]
    } else {
        panic!("a schema this test does not read: {schema:?}");
    };
    types.iter().any(|t| match t.as_str() {
        "number" => value.is_number(),
        "integer" => value.is_i64() || value.is_u64(),
        "string" => value.is_string(),
        "boolean" => value.is_boolean(),
        "null" => value.is_null(),
        other => panic!("type {other} unknown to this test"),
    })
}

/// One of every message the server sends; the match fails to compile when a message is added,
/// so that it gets a schema.
fn every_server_message() -> Vec<ServerMsg<'static>> {
    let p = Position {
        t: 1.5,
        north: 0.25,
        east: -0.5,
        down: 0.0,
        lat: 51.5,
        lon: -0.12,
        stationary: false,
        steps: 3,
    };
    let all = vec![
        ServerMsg::Started { session_id: "s" },
        ServerMsg::Ack { seq: 4, dropped: 0 },
        ServerMsg::Position(p),
        ServerMsg::Ended { session_id: "s" },
        ServerMsg::Cancelled {
            session_id: "s",
            reason: "cancelled by its device",
        },
        ServerMsg::Resumed {
            session_id: "s",
            last_seq: 4,
        },
        ServerMsg::Error { detail: "why" },
    ];
    for m in &all {
        match m {
            ServerMsg::Started { .. }
            | ServerMsg::Ack { .. }
            | ServerMsg::Position(_)
            | ServerMsg::Ended { .. }
            | ServerMsg::Cancelled { .. }
            | ServerMsg::Resumed { .. }
            | ServerMsg::Error { .. } => {}
        }
    }
    all
}

#[test]
fn every_message_the_server_sends_fits_its_schema() {
    let schemas = live_schemas();
    let mut sent = BTreeSet::new();
    for m in every_server_message() {
        let v: Value = serde_json::from_str(&m.text()).expect("JSON");
        let kind = v["type"].as_str().expect("a type").to_string();
        let s = schemas
            .iter()
            .find(|s| s.from == "server" && s.kind == kind)
            .unwrap_or_else(|| panic!("no server schema for {v}"));
        let obj = v.as_object().expect("an object");
        for r in &s.required {
            assert!(obj.contains_key(r), "{}: {v} has no {r}", s.name);
        }
        for (k, value) in obj {
            let (_, schema) = s
                .properties
                .iter()
                .find(|(p, _)| p == k)
                .unwrap_or_else(|| panic!("{}: {v} has {k}, which it does not list", s.name));
            assert!(
                fits(value, schema),
                "{}: {k} = {value} is not {schema}",
                s.name
            );
        }
        sent.insert(kind);
    }
    let described: BTreeSet<String> = schemas
        .iter()
        .filter(|s| s.from == "server")
        .map(|s| s.kind.clone())
        .collect();
    assert_eq!(described, sent, "server schemas against the messages sent");
}

/// The device's messages the server takes, as its parser names them when refusing another.
fn device_kinds_taken() -> BTreeSet<String> {
    let e = serde_json::from_value::<ClientMsg>(json!({"type": "fly"}))
        .expect_err("no message fly")
        .to_string();
    let expected = e
        .split("expected one of")
        .nth(1)
        .unwrap_or_else(|| panic!("the parser lists its messages: {e}"));
    expected
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

/// An example of a property, from its schema.
fn example(name: &str, schema: &str, kind: &str) -> Value {
    if name == "type" {
        return json!(kind);
    }
    if schema.contains("#/components/schemas/Settings") {
        return json!({"accel_unit": "g", "rotation": "none"});
    }
    if schema.is_empty() || schema.contains("type: array") {
        // The one block schema is `samples`: rows of seven numbers.
        assert_eq!(name, "samples", "a block schema this test does not know");
        return json!([[0.0, 0.0, 0.0, 9.8, 0.0, 0.0, 0.0]]);
    }
    for (t, v) in [
        ("integer", json!(1)),
        ("number", json!(0.5)),
        ("string", json!("s")),
        ("boolean", json!(true)),
    ] {
        if schema.contains(t) {
            return v;
        }
    }
    panic!("no example for {name}: {schema}")
}

fn client_kind(m: &ClientMsg) -> &'static str {
    match m {
        ClientMsg::Start { .. } => "start",
        ClientMsg::Samples { .. } => "samples",
        ClientMsg::End {} => "end",
        ClientMsg::Cancel {} => "cancel",
        ClientMsg::Resume { .. } => "resume",
    }
}

#[test]
fn every_message_a_device_may_send_is_described_and_parses_as_described() {
    let schemas = live_schemas();
    let described: BTreeSet<String> = schemas
        .iter()
        .filter(|s| s.from == "device")
        .map(|s| s.kind.clone())
        .collect();
    assert_eq!(
        described,
        device_kinds_taken(),
        "device schemas against the parser"
    );
    for s in schemas.iter().filter(|s| s.from == "device") {
        // Everything the schema lists, then only what it requires: both parse.
        let full: serde_json::Map<String, Value> = s
            .properties
            .iter()
            .map(|(k, schema)| (k.clone(), example(k, schema, &s.kind)))
            .collect();
        let least: serde_json::Map<String, Value> = full
            .iter()
            .filter(|(k, _)| s.required.contains(k))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        for msg in [&full, &least] {
            let m: ClientMsg = serde_json::from_value(Value::Object(msg.clone()))
                .unwrap_or_else(|e| panic!("{}: {msg:?} does not parse: {e}", s.name));
            assert_eq!(client_kind(&m), s.kind, "{}", s.name);
        }
        // No property but those listed (the schemas say additionalProperties: false).
        let mut extra = full.clone();
        extra.insert("colour".into(), json!("red"));
        assert!(
            serde_json::from_value::<ClientMsg>(Value::Object(extra)).is_err(),
            "{}: a property it does not list is taken",
            s.name
        );
    }
}
