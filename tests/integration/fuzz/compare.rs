//! "Equal when decoded": an output log as its messages topic by topic (log time, publish
//! time, sequence, JSON value), metadata records and attachments; JSON documents with the
//! fields that only say how fast a run was set aside (the list of
//! `tools/compare_runs.py`). Every run uses the same file names in its own directory, so
//! paths and command lines agree by construction.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;

/// Fields that differ between two runs of the same command (`tools/compare_runs.py`).
const TIMING: &[&str] = &[
    "read_s",
    "fit_s",
    "filter_s",
    "write_s",
    "total_s",
    "run_s",
    "load_s",
    "samples_per_s",
    "elapsed_s",
    "command_line",
];

/// `value` without the timing fields; strings holding a JSON document are parsed.
pub fn normalise(value: Value) -> Value {
    match value {
        Value::Object(map) => Value::Object(
            map.into_iter()
                .filter(|(k, _)| !TIMING.contains(&k.as_str()))
                .map(|(k, v)| (k, normalise(v)))
                .collect(),
        ),
        Value::Array(items) => Value::Array(items.into_iter().map(normalise).collect()),
        Value::String(text) if text.starts_with('{') || text.starts_with('[') => {
            match serde_json::from_str::<Value>(&text) {
                Ok(inner) => normalise(inner),
                Err(_) => Value::String(text),
            }
        }
        other => other,
    }
}

/// A JSON document as bytes, normalised.
pub fn json(bytes: &[u8]) -> Result<Value, String> {
    serde_json::from_slice(bytes)
        .map(normalise)
        .map_err(|e| format!("not JSON: {e}"))
}

fn short(value: &Value) -> String {
    let text = value.to_string();
    match text.char_indices().nth(80) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text,
    }
}

/// Where two JSON values first differ ("at .timing.samples: 3 instead of 4"), or
/// `None` when they are equal. Text (a `Value::String` of several lines) is compared by
/// line.
pub fn json_diff(expected: &Value, got: &Value) -> Option<String> {
    fn walk(path: &str, a: &Value, b: &Value) -> Option<String> {
        match (a, b) {
            _ if a == b => None,
            (Value::Object(x), Value::Object(y)) => {
                let keys =
                    |m: &serde_json::Map<String, Value>| m.keys().cloned().collect::<Vec<_>>();
                if keys(x) != keys(y) {
                    return Some(format!(
                        "at {path}: keys {:?} instead of {:?}",
                        keys(y),
                        keys(x)
                    ));
                }
                x.iter()
                    .find_map(|(k, v)| walk(&format!("{path}.{k}"), v, &y[k]))
            }
            (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
                .iter()
                .zip(y)
                .enumerate()
                .find_map(|(i, (v, w))| walk(&format!("{path}[{i}]"), v, w)),
            (Value::String(x), Value::String(y)) if x.contains('\n') || y.contains('\n') => {
                let (mut xs, mut ys) = (x.lines(), y.lines());
                (1..).find_map(|n| match (xs.next(), ys.next()) {
                    (None, None) => Some(format!("at {path}: differs")),
                    (l, m) if l != m => Some(format!(
                        "line {n}: {:?} instead of {:?}",
                        m.unwrap_or_default(),
                        l.unwrap_or_default()
                    )),
                    _ => None,
                })
            }
            _ => Some(format!("at {path}: {} instead of {}", short(b), short(a))),
        }
    }
    walk("", expected, got)
}

/// One message as decoded.
#[derive(Debug)]
struct Msg {
    log_time: u64,
    publish_time: u64,
    sequence: u32,
    data: Vec<u8>,
}

/// An MCAP log as decoded.
#[derive(Debug, Default)]
pub struct Decoded {
    topics: BTreeMap<String, Vec<Msg>>,
    metadata: BTreeMap<String, Value>,
    attachments: BTreeMap<String, (String, Vec<u8>)>,
}

/// Reads `path` whole with the `mcap` crate's streaming reader (CRCs checked).
pub fn decode(path: &Path) -> Result<Decoded, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = Decoded::default();
    for message in mcap::MessageStream::new(&bytes).map_err(|e| e.to_string())? {
        let message = message.map_err(|e| e.to_string())?;
        out.topics
            .entry(message.channel.topic.clone())
            .or_default()
            .push(Msg {
                log_time: message.log_time,
                publish_time: message.publish_time,
                sequence: message.sequence,
                data: message.data.into_owned(),
            });
    }
    for record in mcap::read::LinearReader::new(&bytes).map_err(|e| e.to_string())? {
        match record.map_err(|e| e.to_string())? {
            mcap::records::Record::Metadata(m) => {
                let map = m
                    .metadata
                    .into_iter()
                    .map(|(k, v)| (k, Value::String(v)))
                    .collect();
                out.metadata.insert(m.name, normalise(Value::Object(map)));
            }
            mcap::records::Record::Attachment { header, data, .. } => {
                out.attachments
                    .insert(header.name, (header.media_type, data.into_owned()));
            }
            _ => {}
        }
    }
    Ok(out)
}

fn same_data(a: &[u8], b: &[u8]) -> bool {
    a == b
        || match (
            serde_json::from_slice::<Value>(a),
            serde_json::from_slice::<Value>(b),
        ) {
            (Ok(x), Ok(y)) => normalise(x) == normalise(y),
            _ => false,
        }
}

/// The first difference between two decoded logs, or `None` when they are equal.
pub fn diff(reference: &Decoded, other: &Decoded) -> Option<String> {
    let topics = |d: &Decoded| d.topics.keys().cloned().collect::<Vec<_>>();
    if topics(reference) != topics(other) {
        return Some(format!(
            "topics {:?} instead of {:?}",
            topics(other),
            topics(reference)
        ));
    }
    for (topic, expected) in &reference.topics {
        let got = &other.topics[topic];
        if got.len() != expected.len() {
            return Some(format!(
                "{topic}: {} messages instead of {}",
                got.len(),
                expected.len()
            ));
        }
        let differ = expected
            .iter()
            .zip(got)
            .filter(|(a, b)| {
                (a.log_time, a.publish_time, a.sequence) != (b.log_time, b.publish_time, b.sequence)
                    || !same_data(&a.data, &b.data)
            })
            .count();
        if differ > 0 {
            return Some(format!(
                "{topic}: {differ} of {} messages differ",
                expected.len()
            ));
        }
    }
    if reference.metadata != other.metadata {
        return Some("metadata records differ".into());
    }
    if reference.attachments != other.attachments {
        return Some("attachments differ".into());
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_fields_and_embedded_documents_are_normalised() {
        let a = json(
            br#"{"samples": 3, "timing": {"read_s": 0.1}, "config": "{\"x\": 1, \"total_s\": 2}"}"#,
        );
        let b = json(br#"{"samples": 3, "timing": {"read_s": 0.7}, "config": "{\"x\": 1}"}"#);
        assert_eq!(a, b);
        let c = json(br#"{"samples": 4, "timing": {}, "config": "{\"x\": 1}"}"#);
        assert_ne!(a, c);
        let (a, c) = (a.expect("json"), c.expect("json"));
        assert_eq!(
            json_diff(&a, &c).as_deref(),
            Some("at .samples: 4 instead of 3")
        );
    }

    #[test]
    fn a_changed_message_is_a_difference() {
        let msg = |data: &[u8]| Msg {
            log_time: 1,
            publish_time: 1,
            sequence: 0,
            data: data.to_vec(),
        };
        let log = |data: &[u8]| Decoded {
            topics: [
                ("/gyro/A".to_string(), vec![msg(br#"{"x_rad_s": 1.0}"#)]),
                ("/tf".into(), vec![msg(data)]),
            ]
            .into_iter()
            .collect(),
            ..Decoded::default()
        };
        let reference = log(br#"{"w": 1.0, "x": 0.0}"#);
        assert_eq!(diff(&reference, &log(br#"{"x": 0.0,  "w": 1.0}"#)), None);
        assert_eq!(
            diff(&reference, &log(br#"{"w": 1.0, "x": 1e-300}"#)).as_deref(),
            Some("/tf: 1 of 1 messages differ")
        );
    }
}
