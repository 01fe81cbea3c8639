//! Config files as the user wrote them: a `--config` JSON file is parsed, laid over
//! the defaults (or a preset) and decoded, and an error points into the user's own
//! file — its path, line, column and the field's path (`star_cameras.sigma_sky_arcsec`)
//! — never into the merged document, which the user has not seen.
//!
//! The merged value is decoded from a [`serde_json::Value`] (no text positions), with
//! [`serde_path_to_error`] tracking the field; [`locate`] then finds that field in the
//! file's text by a small scan that follows the path key by key.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::error::{Error, Result};

/// A config document and where it came from (a file, or text given directly).
#[derive(Clone, Debug)]
pub struct ConfigText {
    /// The file, if the text was read from one.
    pub path: Option<PathBuf>,
    /// The document as written.
    pub text: String,
}

impl ConfigText {
    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Ok(ConfigText {
            path: Some(path.to_path_buf()),
            text,
        })
    }

    /// Text given directly (no file).
    pub fn inline(text: &str) -> Self {
        ConfigText {
            path: None,
            text: text.to_string(),
        }
    }

    /// The document as a JSON value; a syntax error names the line and column.
    pub fn parse(&self) -> Result<Value> {
        serde_json::from_str(&self.text).map_err(|e| {
            let (line, column) = (e.line(), e.column());
            self.error(
                line,
                column,
                "",
                format!("not JSON: {}", without_position(&e)),
            )
        })
    }

    /// The document decoded straight into `T` (no defaults beneath it but `T`'s own).
    pub fn decode<T: DeserializeOwned>(&self) -> Result<T> {
        let mut de = serde_json::Deserializer::from_str(&self.text);
        serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let field = e.path().to_string();
            let inner = e.into_inner();
            let (line, column) = (inner.line(), inner.column());
            self.error(line, column, &field, without_position(&inner))
        })
    }

    /// `merged` (this document laid over defaults) decoded into `T`; an error names the
    /// field and where this document sets it (or its nearest enclosing section).
    pub fn decode_merged<T: DeserializeOwned>(&self, merged: Value) -> Result<T> {
        serde_path_to_error::deserialize(merged).map_err(|e| {
            let segments = segments(e.path());
            let field = e.path().to_string();
            let (line, column) = locate(&self.text, &segments);
            self.error(line, column, &field, without_position(&e.into_inner()))
        })
    }

    /// The error for `field` at `line`:`column` of this document.
    fn error(&self, line: usize, column: usize, field: &str, reason: String) -> Error {
        let field = if field == "." { "" } else { field };
        match &self.path {
            Some(path) => Error::ConfigFile {
                path: path.clone(),
                line,
                column,
                field: field.to_string(),
                reason,
            },
            None => Error::Config {
                field: if field.is_empty() {
                    "(config)".into()
                } else {
                    field.to_string()
                },
                reason: format!("{reason} (line {line} column {column})"),
            },
        }
    }
}

/// A serde_json error's message without its own " at line L column C" (which, for a
/// merged document, points at text the user never wrote).
fn without_position(e: &serde_json::Error) -> String {
    let text = e.to_string();
    let suffix = format!(" at line {} column {}", e.line(), e.column());
    text.strip_suffix(&suffix).unwrap_or(&text).to_string()
}

/// One step of a field's path.
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    /// An object's member.
    Key(String),
    /// An array's element.
    Index(usize),
}

/// The steps of a tracked path (an enum's variant is a key in JSON's external tagging).
fn segments(path: &serde_path_to_error::Path) -> Vec<Step> {
    use serde_path_to_error::Segment;
    let mut steps = Vec::new();
    for segment in path.iter() {
        match segment {
            Segment::Seq { index } => steps.push(Step::Index(*index)),
            Segment::Map { key } => steps.push(Step::Key(key.clone())),
            Segment::Enum { variant } => steps.push(Step::Key(variant.clone())),
            Segment::Unknown => break,
        }
    }
    steps
}

/// Line and column (1-based, as serde_json counts) in `text` of the value at `path`, or
/// of the deepest part of it that `text` holds (the document's start if none).
pub fn locate(text: &str, path: &[Step]) -> (usize, usize) {
    let bytes = text.as_bytes();
    let mut at = skip_ws(bytes, 0);
    for step in path {
        match find_child(text, at, step) {
            Some(child) => at = child,
            None => break,
        }
    }
    line_column(text, at)
}

/// The 1-based line and column of byte `offset`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

fn skip_ws(bytes: &[u8], mut i: usize) -> usize {
    while i < bytes.len() && bytes[i].is_ascii_whitespace() {
        i += 1;
    }
    i
}

/// The end (one past the closing quote) of the string starting at `i`.
fn string_end(bytes: &[u8], mut i: usize) -> Option<usize> {
    i += 1;
    while i < bytes.len() {
        match bytes[i] {
            b'\\' => i += 2,
            b'"' => return Some(i + 1),
            _ => i += 1,
        }
    }
    None
}

/// The end of the value starting at `i`.
fn value_end(bytes: &[u8], i: usize) -> Option<usize> {
    match bytes.get(i)? {
        b'"' => string_end(bytes, i),
        b'{' | b'[' => {
            let mut depth = 0usize;
            let mut j = i;
            while j < bytes.len() {
                match bytes[j] {
                    b'"' => {
                        j = string_end(bytes, j)?;
                        continue;
                    }
                    b'{' | b'[' => depth += 1,
                    b'}' | b']' => {
                        depth -= 1;
                        if depth == 0 {
                            return Some(j + 1);
                        }
                    }
                    _ => {}
                }
                j += 1;
            }
            None
        }
        _ => {
            let mut j = i;
            while j < bytes.len() && !matches!(bytes[j], b',' | b'}' | b']') {
                j += 1;
            }
            Some(j)
        }
    }
}

/// The start of the member or element `step` of the container starting at `at`.
fn find_child(text: &str, at: usize, step: &Step) -> Option<usize> {
    let bytes = text.as_bytes();
    let open = *bytes.get(at)?;
    let mut i = skip_ws(bytes, at + 1);
    let mut index = 0usize;
    loop {
        if matches!(bytes.get(i)?, b'}' | b']') {
            return None;
        }
        let value_at = match (open, step) {
            (b'{', Step::Key(key)) => {
                let key_end = string_end(bytes, i)?;
                let name: String = serde_json::from_str(&text[i..key_end]).ok()?;
                let colon = skip_ws(bytes, key_end);
                if bytes.get(colon) != Some(&b':') {
                    return None;
                }
                let value_at = skip_ws(bytes, colon + 1);
                if name == *key {
                    return Some(value_at);
                }
                value_at
            }
            (b'[', Step::Index(wanted)) => {
                if index == *wanted {
                    return Some(i);
                }
                i
            }
            _ => return None,
        };
        index += 1;
        i = skip_ws(bytes, value_end(bytes, value_at)?);
        match bytes.get(i)? {
            b',' => i = skip_ws(bytes, i + 1),
            _ => return None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "{\n  \"a\": {\"b\": [1, {\"c\": \"x\"}]},\n  \"d\\\"e\": 2\n}\n";

    #[test]
    fn a_path_is_found_key_by_key() {
        let key = |k: &str| Step::Key(k.into());
        assert_eq!(locate(TEXT, &[]), (1, 1));
        assert_eq!(locate(TEXT, &[key("a")]), (2, 8));
        assert_eq!(
            locate(TEXT, &[key("a"), key("b"), Step::Index(1), key("c")]),
            (2, 24)
        );
        assert_eq!(locate(TEXT, &[key("d\"e")]), (3, 11));
        // Not in the text: the deepest part that is.
        assert_eq!(locate(TEXT, &[key("a"), key("zz")]), (2, 8));
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        c: f64,
    }

    #[derive(Debug, serde::Deserialize)]
    #[allow(dead_code)]
    struct Outer {
        a: Inner,
        b: u32,
    }

    #[test]
    fn a_type_error_in_a_merged_document_points_into_the_file() {
        let config = ConfigText {
            path: Some("user.json".into()),
            text: "{\n  \"a\": {\n    \"c\": \"fast\"\n  }\n}".into(),
        };
        let mut merged = serde_json::json!({"b": 3, "a": {"c": 1.0}});
        merged["a"]["c"] = config.parse().expect("json")["a"]["c"].clone();
        let e = config
            .decode_merged::<Outer>(merged)
            .expect_err("a string is no f64")
            .to_string();
        assert!(
            e.starts_with("user.json: line 3 column 10: config field `a.c`: invalid type"),
            "{e}"
        );
        let broken = ConfigText {
            path: Some("user.json".into()),
            text: "{\"a\": {\"c\": 1.0,}}".into(),
        };
        let e = broken.parse().expect_err("trailing comma").to_string();
        assert!(
            e.starts_with("user.json: line 1 column 17: not JSON"),
            "{e}"
        );
    }
}
