//! A grasp document as a tree of values with where each was written, read from TOML or
//! from JSON: one tree, so one validation walk ([`super`]) and the same messages for both.

use std::borrow::Cow;
use std::ops::Range;

use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// A value with its byte span in the source text (TOML), or none (JSON: errors name the
/// record's line instead).
#[derive(Debug, Clone, PartialEq)]
pub struct Node<'a> {
    pub value: Value<'a>,
    pub span: Option<Range<usize>>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Value<'a> {
    String(Cow<'a, str>),
    /// A number as written, and its value when it parses (it may not be finite).
    Number {
        raw: Cow<'a, str>,
        value: Option<f64>,
    },
    Boolean(bool),
    Array(Vec<Node<'a>>),
    /// Entries: key, the key's span, value. In key order from TOML (the toml crate's tables
    /// are sorted), in the order written from JSON.
    Table(Vec<Entry<'a>>),
    /// Anything else (a TOML date, a JSON null), by its name for messages.
    Other(&'static str),
}

pub type Entry<'a> = (Cow<'a, str>, Option<Range<usize>>, Node<'a>);

impl<'a> Node<'a> {
    pub fn span(&self) -> Option<Range<usize>> {
        self.span.clone()
    }

    /// The value's type in TOML's words, for "must be …, got …".
    pub fn type_name(&self) -> &'static str {
        match &self.value {
            Value::String(_) => "string",
            Value::Number { raw, .. } => {
                if raw.contains(['.', 'e', 'E']) || raw.contains("inf") || raw.contains("nan") {
                    "float"
                } else {
                    "integer"
                }
            }
            Value::Boolean(_) => "boolean",
            Value::Array(_) => "array",
            Value::Table(_) => "table",
            Value::Other(name) => name,
        }
    }
}

/// A TOML document as a tree. Errors: TOML's message and span. Files in the subset grasp
/// files are written in are read directly ([`super::subset`]); any other, and every file
/// with an error, by the toml crate.
pub fn from_toml(text: &str) -> Result<Node<'_>, (String, Option<Range<usize>>)> {
    match super::subset::read(text) {
        Some(doc) => Ok(doc),
        None => from_toml_crate(text),
    }
}

/// [`from_toml`] by the toml crate alone (entries in key order: its tables are sorted).
pub fn from_toml_crate(text: &str) -> Result<Node<'_>, (String, Option<Range<usize>>)> {
    let doc = DeTable::parse(text).map_err(|e| (e.message().trim().to_string(), e.span()))?;
    Ok(Node {
        span: Some(doc.span()),
        value: Value::Table(toml_table(doc.into_inner())),
    })
}

fn toml_table(t: DeTable<'_>) -> Vec<Entry<'_>> {
    t.into_iter()
        .map(|(k, v)| {
            let span = k.span();
            (k.into_inner(), Some(span), toml_node(v))
        })
        .collect()
}

fn toml_node(v: Spanned<DeValue<'_>>) -> Node<'_> {
    let span = Some(v.span());
    let value = match v.into_inner() {
        DeValue::String(s) => Value::String(s),
        DeValue::Integer(i) => {
            let value = i64::from_str_radix(i.as_str(), i.radix())
                .map(|n| n as f64)
                .ok()
                .or_else(|| {
                    (i.radix() == 10)
                        .then(|| i.as_str().parse::<f64>().ok())
                        .flatten()
                });
            Value::Number {
                raw: Cow::Owned(i.as_str().to_string()),
                value,
            }
        }
        DeValue::Float(f) => Value::Number {
            value: f.as_str().parse::<f64>().ok(),
            raw: Cow::Owned(f.as_str().to_string()),
        },
        DeValue::Boolean(b) => Value::Boolean(b),
        DeValue::Datetime(_) => Value::Other("datetime"),
        DeValue::Array(items) => Value::Array(items.into_iter().map(toml_node).collect()),
        DeValue::Table(t) => Value::Table(toml_table(t)),
    };
    Node { value, span }
}

/// A JSON text (one JSON Lines record) as a tree. Duplicate keys are refused, as TOML
/// refuses them. Errors: serde_json's message and 1-based column.
pub fn from_json(text: &str) -> Result<Node<'_>, (String, Option<usize>)> {
    let mut de = serde_json::Deserializer::from_str(text);
    let node = <Node as serde::Deserialize>::deserialize(&mut de)
        .and_then(|n| de.end().map(|()| n))
        .map_err(|e| {
            let message = e.to_string();
            // serde_json appends " at line L column C"; the record's line is known already.
            let message = match message.rfind(" at line ") {
                Some(at) => message[..at].to_string(),
                None => message,
            };
            (message, (e.column() > 0).then(|| e.column()))
        })?;
    Ok(node)
}

impl<'de: 'a, 'a> serde::Deserialize<'de> for Node<'a> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(NodeVisitor(std::marker::PhantomData))
    }
}

struct NodeVisitor<'a>(std::marker::PhantomData<&'a ()>);

fn node(value: Value<'_>) -> Node<'_> {
    Node { value, span: None }
}

fn number<'a>(x: f64, raw: String) -> Node<'a> {
    node(Value::Number {
        raw: Cow::Owned(raw),
        value: Some(x),
    })
}

impl<'de: 'a, 'a> serde::de::Visitor<'de> for NodeVisitor<'a> {
    type Value = Node<'a>;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_bool<E>(self, b: bool) -> Result<Node<'a>, E> {
        Ok(node(Value::Boolean(b)))
    }

    fn visit_i64<E>(self, n: i64) -> Result<Node<'a>, E> {
        Ok(number(n as f64, n.to_string()))
    }

    fn visit_u64<E>(self, n: u64) -> Result<Node<'a>, E> {
        Ok(number(n as f64, n.to_string()))
    }

    fn visit_f64<E>(self, x: f64) -> Result<Node<'a>, E> {
        Ok(number(x, format!("{x:e}")))
    }

    fn visit_borrowed_str<E>(self, s: &'de str) -> Result<Node<'a>, E> {
        Ok(node(Value::String(Cow::Borrowed(s))))
    }

    fn visit_str<E>(self, s: &str) -> Result<Node<'a>, E> {
        Ok(node(Value::String(Cow::Owned(s.to_string()))))
    }

    fn visit_string<E>(self, s: String) -> Result<Node<'a>, E> {
        Ok(node(Value::String(Cow::Owned(s))))
    }

    fn visit_unit<E>(self) -> Result<Node<'a>, E> {
        Ok(node(Value::Other("null")))
    }

    fn visit_none<E>(self) -> Result<Node<'a>, E> {
        Ok(node(Value::Other("null")))
    }

    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Node<'a>, A::Error> {
        let mut items = Vec::new();
        while let Some(item) = seq.next_element::<Node<'a>>()? {
            items.push(item);
        }
        Ok(node(Value::Array(items)))
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Node<'a>, A::Error> {
        let mut entries: Vec<Entry<'a>> = Vec::new();
        while let Some(key) = map.next_key::<Cow<'de, str>>()? {
            if entries.iter().any(|(k, _, _)| *k == key) {
                return Err(serde::de::Error::custom(format!("duplicate key `{key}`")));
            }
            let value = map.next_value::<Node<'a>>()?;
            entries.push((key, None, value));
        }
        Ok(node(Value::Table(entries)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_and_json_give_the_same_tree_but_spans() {
        let t = from_toml("a = [1, 2.5]\n[b]\nc = \"x\"\nd = true\n").unwrap();
        let j = from_json(r#"{"a": [1, 2.5], "b": {"c": "x", "d": true}}"#).unwrap();
        fn strip(n: &Node) -> String {
            match &n.value {
                Value::Table(e) => e
                    .iter()
                    .map(|(k, _, v)| format!("{k}={}", strip(v)))
                    .collect::<Vec<_>>()
                    .join(","),
                Value::Array(a) => a.iter().map(strip).collect::<Vec<_>>().join(";"),
                Value::Number { value, .. } => format!("{value:?}"),
                other => format!("{other:?}"),
            }
        }
        assert_eq!(strip(&t), strip(&j));
        assert!(t.span.is_some() && j.span.is_none());
    }

    #[test]
    fn json_duplicates_and_syntax_errors() {
        let (m, _) = from_json(r#"{"a": 1, "a": 2}"#).unwrap_err();
        assert!(m.contains("duplicate key `a`"), "{m}");
        let (m, col) = from_json(r#"{"a": }"#).unwrap_err();
        assert!(!m.contains("at line"), "{m}");
        assert_eq!(col, Some(7));
    }
}
