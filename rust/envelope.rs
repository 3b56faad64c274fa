//! The checked JSON files that Python writes (`python/suspension/serialize.py`): an
//! envelope `{"format", "format_version", "package_version", "sha256", <content>}` whose
//! `sha256` is the SHA-256 of the content as Python's `json.dumps(content,
//! sort_keys=True)` writes it. The C library and the FMUs read the rig controller and
//! the plant from such files (docs/fmi.md); a file changed by hand fails the check here
//! as it does in Python, so an FMU never runs a design other than the one exported.
//!
//! The canonical text is rebuilt from the parsed values: keys sorted, `", "` and
//! `": "` separators, ASCII-escaped strings, integers as written and floats as Python's
//! `repr` (the shortest digits that round-trip, fixed notation for decimal exponents
//! in [-4, 16), else `1e-05`-style).

use serde_json::{Map, Value};
use sha2::{Digest, Sha256};
use std::fmt::Write;

use crate::error::{CoreError, CoreResult};

/// Python's `repr(x)` of a finite float.
pub fn py_float(x: f64) -> String {
    let sci = format!("{x:e}"); // shortest round-trip digits: "-1.5e-5", "1e16", "0e0"
    let (mant, exp) = sci.split_once('e').expect("`{:e}` has an exponent");
    let exp: i32 = exp.parse().expect("`{:e}` exponent is an integer");
    let (sign, mant) = mant.strip_prefix('-').map_or(("", mant), |m| ("-", m));
    let digits: String = mant.chars().filter(|c| *c != '.').collect();
    if x == 0.0 {
        return format!("{sign}0.0");
    }
    if (-4..16).contains(&exp) {
        if exp >= 0 {
            let int_len = (exp + 1) as usize;
            if digits.len() <= int_len {
                format!("{sign}{digits}{}.0", "0".repeat(int_len - digits.len()))
            } else {
                format!("{sign}{}.{}", &digits[..int_len], &digits[int_len..])
            }
        } else {
            format!("{sign}0.{}{digits}", "0".repeat((-exp - 1) as usize))
        }
    } else {
        let tail = if digits.len() > 1 { format!(".{}", &digits[1..]) } else { String::new() };
        let esign = if exp < 0 { '-' } else { '+' };
        format!("{sign}{}{tail}e{esign}{:02}", &digits[..1], exp.abs())
    }
}

fn write_str(out: &mut String, s: &str) {
    out.push('"');
    for ch in s.chars() {
        match ch {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            '\u{8}' => out.push_str("\\b"),
            '\u{c}' => out.push_str("\\f"),
            c if (c as u32) < 0x20 || (c as u32) > 0x7e => {
                let mut buf = [0u16; 2];
                for u in c.encode_utf16(&mut buf) {
                    let _ = write!(out, "\\u{u:04x}");
                }
            }
            c => out.push(c),
        }
    }
    out.push('"');
}

/// `json.dumps(value, sort_keys=True)` of Python, for the values a JSON file holds.
pub fn canonical(value: &Value) -> String {
    let mut out = String::new();
    write_value(&mut out, value);
    out
}

fn write_value(out: &mut String, v: &Value) {
    match v {
        Value::Null => out.push_str("null"),
        Value::Bool(b) => out.push_str(if *b { "true" } else { "false" }),
        Value::Number(n) => {
            if n.is_f64() {
                out.push_str(&py_float(n.as_f64().unwrap_or(f64::NAN)));
            } else {
                out.push_str(&n.to_string());
            }
        }
        Value::String(s) => write_str(out, s),
        Value::Array(a) => {
            out.push('[');
            for (i, x) in a.iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                write_value(out, x);
            }
            out.push(']');
        }
        Value::Object(m) => {
            out.push('{');
            let mut keys: Vec<&String> = m.keys().collect();
            keys.sort();
            for (i, k) in keys.into_iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                write_str(out, k);
                out.push_str(": ");
                write_value(out, &m[k]);
            }
            out.push('}');
        }
    }
}

/// The SHA-256 of a text, as lowercase hex.
pub fn sha256_hex(text: &[u8]) -> String {
    let digest = Sha256::digest(text);
    digest.iter().fold(String::with_capacity(64), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// A checked file: its content and its checksum.
#[derive(Clone, Debug, PartialEq)]
pub struct Envelope {
    pub content: Map<String, Value>,
    pub sha256: String,
}

/// Parse `text` as a file of `format` (at most `version`), check its checksum and
/// return the content under `key`. `source` names the file in the errors.
pub fn open(text: &str, format: &str, version: u64, key: &str, source: &str) -> CoreResult<Envelope> {
    let bad = |reason: String| CoreError::invalid(source, "the file", reason);
    let env: Value = serde_json::from_str(text).map_err(|e| bad(format!("is not JSON ({e})")))?;
    let env = env.as_object().ok_or_else(|| bad("is not a JSON object".into()))?;
    let got = env.get("format").and_then(Value::as_str).unwrap_or("");
    if got != format {
        return Err(bad(format!("has format {got:?}, not {format:?}")));
    }
    let v = env.get("format_version").and_then(Value::as_u64).ok_or_else(|| bad("has no format_version".into()))?;
    if v > version {
        return Err(bad(format!("has format version {v}, newer than {version} (upgrade the package)")));
    }
    let content = env.get(key).and_then(Value::as_object).ok_or_else(|| bad(format!("has no {key:?} object")))?;
    let want = env.get("sha256").and_then(Value::as_str).ok_or_else(|| bad("has no sha256".into()))?;
    let have = sha256_hex(canonical(&Value::Object(content.clone())).as_bytes());
    if have != want {
        return Err(bad(format!(
            "was changed after it was written (sha256 {have} of its content, {want} recorded): write it again, or restore the original"
        )));
    }
    Ok(Envelope { content: content.clone(), sha256: have })
}

/// Reading the fields of a content object, each error naming the field's path.
pub struct Fields<'a> {
    pub map: &'a Map<String, Value>,
    pub path: String,
}

impl<'a> Fields<'a> {
    pub fn new(map: &'a Map<String, Value>, path: &str) -> Self {
        Fields { map, path: path.to_string() }
    }

    fn get(&self, name: &str) -> CoreResult<&'a Value> {
        self.map.get(name).ok_or_else(|| CoreError::invalid(format!("{}.{name}", self.path), "nothing", "is missing"))
    }

    /// A sub-object.
    pub fn object(&self, name: &str) -> CoreResult<Fields<'a>> {
        let v = self.get(name)?;
        let m =
            v.as_object().ok_or_else(|| CoreError::invalid(format!("{}.{name}", self.path), v, "must be an object"))?;
        Ok(Fields { map: m, path: format!("{}.{name}", self.path) })
    }

    /// Whether a field is present and not null.
    pub fn has(&self, name: &str) -> bool {
        self.map.get(name).is_some_and(|v| !v.is_null())
    }

    /// A finite number.
    pub fn f64(&self, name: &str) -> CoreResult<f64> {
        let v = self.get(name)?;
        v.as_f64()
            .filter(|x| x.is_finite())
            .ok_or_else(|| CoreError::invalid(format!("{}.{name}", self.path), v, "must be a finite number"))
    }

    /// A non-negative integer.
    pub fn usize(&self, name: &str) -> CoreResult<usize> {
        let v = self.get(name)?;
        v.as_u64()
            .map(|x| x as usize)
            .ok_or_else(|| CoreError::invalid(format!("{}.{name}", self.path), v, "must be a non-negative integer"))
    }

    pub fn bool(&self, name: &str) -> CoreResult<bool> {
        let v = self.get(name)?;
        v.as_bool().ok_or_else(|| CoreError::invalid(format!("{}.{name}", self.path), v, "must be true or false"))
    }

    pub fn str(&self, name: &str) -> CoreResult<&'a str> {
        let v = self.get(name)?;
        v.as_str().ok_or_else(|| CoreError::invalid(format!("{}.{name}", self.path), v, "must be a string"))
    }

    /// A list of strings.
    pub fn strs(&self, name: &str) -> CoreResult<Vec<&'a str>> {
        let v = self.get(name)?;
        let err = || CoreError::invalid(format!("{}.{name}", self.path), v, "must be a list of strings");
        v.as_array().ok_or_else(err)?.iter().map(|x| x.as_str().ok_or_else(err)).collect()
    }

    /// A numeric array, flattened row-major (a vector, or a matrix as a list of rows).
    pub fn floats(&self, name: &str) -> CoreResult<Vec<f64>> {
        let v = self.get(name)?;
        let err = || CoreError::invalid(format!("{}.{name}", self.path), v, "must be an array of finite numbers");
        let mut out = Vec::new();
        for x in v.as_array().ok_or_else(err)? {
            match x {
                Value::Array(row) => {
                    for y in row {
                        out.push(y.as_f64().filter(|f| f.is_finite()).ok_or_else(err)?);
                    }
                }
                _ => out.push(x.as_f64().filter(|f| f.is_finite()).ok_or_else(err)?),
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Python's own `repr` of these floats (CPython 3.11, `python -c "print(repr(x))"`).
    #[test]
    fn floats_as_python_writes_them() {
        let cases = [
            (0.0, "0.0"),
            (-0.0, "-0.0"),
            (1.0, "1.0"),
            (100.0, "100.0"),
            (0.1, "0.1"),
            (1e-4, "0.0001"),
            (1.5e-5, "1.5e-05"),
            (1e-7, "1e-07"),
            (123456789.125, "123456789.125"),
            (1e15, "1000000000000000.0"),
            (1e16, "1e+16"),
            (1.2345678901234568e17, "1.2345678901234568e+17"),
            (-2.3538, "-2.3538"),
            (10342500.0, "10342500.0"),
            (4.515e13, "45150000000000.0"),
            (1.545e9, "1545000000.0"),
            (1.0 / 30.0, "0.03333333333333333"),
            (5e-324, "5e-324"),
            (1.7976931348623157e308, "1.7976931348623157e+308"),
        ];
        for (x, want) in cases {
            assert_eq!(py_float(x), want, "{x:e}");
        }
    }

    /// `json.dumps({"b": [1, 2.5, "x\u00e9"], "a": {"z": True, "y": None}}, sort_keys=True)`.
    #[test]
    fn canonical_text_is_pythons() {
        let v: Value = serde_json::from_str(r#"{"b": [1, 2.5, "x\u00e9"], "a": {"z": true, "y": null}}"#).unwrap();
        assert_eq!(canonical(&v), r#"{"a": {"y": null, "z": true}, "b": [1, 2.5, "x\u00e9"]}"#);
    }

    #[test]
    fn a_changed_file_is_refused() {
        let content = r#"{"k": [1.0, 2.0]}"#;
        let v: Value = serde_json::from_str(content).unwrap();
        let sha = sha256_hex(canonical(&v).as_bytes());
        let text = format!(r#"{{"format": "f", "format_version": 1, "sha256": "{sha}", "c": {content}}}"#);
        assert!(open(&text, "f", 1, "c", "file").is_ok());
        let e = open(&text.replace("2.0", "2.5"), "f", 1, "c", "file").unwrap_err();
        assert!(e.to_string().contains("changed after it was written"), "{e}");
        let e = open(&text, "g", 1, "c", "file").unwrap_err();
        assert!(e.to_string().contains("format"), "{e}");
        let e = open(&text.replace("\"format_version\": 1", "\"format_version\": 2"), "f", 1, "c", "file").unwrap_err();
        assert!(e.to_string().contains("newer"), "{e}");
        assert!(open("{", "f", 1, "c", "file").unwrap_err().to_string().contains("not JSON"));
    }
}
