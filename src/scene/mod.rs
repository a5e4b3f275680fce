//! The serde types of a job (scene, material, integrator, intervals), the
//! grain-list file format, and turning them into a [`crate::dem::system::System`].

pub mod build;
pub mod grainlist;
pub mod input;
pub mod job;

use crate::error::{Error, Result};
use std::path::Path;

/// Most grains a scene may hold (a jet or a grain list): 256 times the source's
/// 8000-grain jet, far more than one core steps in a day.
pub const MAX_GRAINS: usize = 1 << 21;

/// `line:column` (1-based) of a byte offset in `text`.
pub fn line_col(text: &str, offset: usize) -> String {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    format!("{line}:{col}")
}

/// Deserialize a TOML document, reporting the dotted field path and the
/// line and column of a mistake. A `nan` or `inf` anywhere is refused with
/// its field and place: no setting of a job or campaign may be infinite.
pub fn parse_toml<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T> {
    let root = toml::de::DeTable::parse(text).map_err(|e| toml_error(path, text, &e, ""))?;
    let mut bad = None;
    for (k, v) in root.get_ref().iter() {
        non_finite(k.get_ref(), v, &mut bad);
    }
    if let Some((start, field, value)) = bad {
        return Err(Error::input(
            path,
            Some(line_col(text, start)),
            format!("field `{field}`: `{value}` is not a finite number; give a finite value"),
        ));
    }
    let de = toml::de::Deserializer::from(root);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        let field = if field == "." { String::new() } else { field };
        toml_error(path, text, e.inner(), &field)
    })
}

/// The first (in the text) float of `v` that is NaN or infinite, as
/// `(offset, dotted field, written value)`.
fn non_finite(
    field: &str,
    v: &toml::Spanned<toml::de::DeValue<'_>>,
    first: &mut Option<(usize, String, String)>,
) {
    use toml::de::DeValue;
    match v.get_ref() {
        DeValue::Float(f) => {
            let s = f.as_str();
            let finite = s.parse::<f64>().map(f64::is_finite).unwrap_or(false);
            let start = v.span().start;
            if !finite && first.as_ref().is_none_or(|b| start < b.0) {
                *first = Some((start, field.to_string(), s.to_string()));
            }
        }
        DeValue::Array(a) => {
            for (k, x) in a.into_iter().enumerate() {
                non_finite(&format!("{field}[{k}]"), x, first);
            }
        }
        DeValue::Table(t) => {
            for (k, x) in t.iter() {
                non_finite(&format!("{field}.{}", k.get_ref()), x, first);
            }
        }
        _ => {}
    }
}

fn toml_error(path: &Path, text: &str, e: &toml::de::Error, field: &str) -> Error {
    let location = e.span().map(|s| line_col(text, s.start));
    let message = if field.is_empty() {
        e.message().trim().to_string()
    } else {
        format!("field `{field}`: {}", e.message().trim())
    };
    Error::input(path, location, message)
}

/// Read a whole text file of at most `max_bytes` (`what` says what kind of
/// file it is and why that is its limit), refusing anything else than UTF-8.
pub fn read_text(path: &Path, max_bytes: u64, what: &str) -> Result<String> {
    let bytes = input::read_limited(path, max_bytes, what)?;
    input::utf8_text(path, &bytes).map(str::to_owned)
}
