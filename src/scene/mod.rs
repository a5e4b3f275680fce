//! The serde types of a job (scene, material, integrator, intervals), the
//! grain-list file format, and turning them into a [`crate::dem::system::System`].

pub mod build;
pub mod grainlist;
pub mod job;
pub mod schema;

use crate::error::{Error, Result};
use std::path::Path;

/// `line:column` (1-based) of a byte offset in `text`.
pub fn line_col(text: &str, offset: usize) -> String {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    format!("{line}:{col}")
}

/// Deserialize a TOML document, reporting the dotted field path and the
/// line and column of a mistake.
pub fn parse_toml<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T> {
    let de = toml::de::Deserializer::parse(text).map_err(|e| toml_error(path, text, &e, ""))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        let field = if field == "." { String::new() } else { field };
        toml_error(path, text, e.inner(), &field)
    })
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

/// Read a whole text file, refusing files that are too large or not UTF-8.
pub fn read_text(path: &Path, max_bytes: u64) -> Result<String> {
    let meta = std::fs::metadata(path).map_err(Error::io(path))?;
    if meta.len() > max_bytes {
        return Err(Error::input(
            path,
            None,
            format!(
                "file is {} bytes, more than the {} bytes this kind of file may have; is it the right file?",
                meta.len(),
                max_bytes
            ),
        ));
    }
    let bytes = std::fs::read(path).map_err(Error::io(path))?;
    String::from_utf8(bytes).map_err(|e| {
        let off = e.utf8_error().valid_up_to();
        let text = String::from_utf8_lossy(&e.as_bytes()[..off]).into_owned();
        Error::input(
            path,
            Some(line_col(&text, off)),
            "not valid UTF-8 text; save the file as UTF-8",
        )
    })
}
