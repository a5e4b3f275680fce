//! Reading input files that may be hostile: too large, not a regular file,
//! not UTF-8. Every refusal names the file and, where there is one, the line
//! and column, and says what to do. Nothing here writes anything.

use crate::error::{Error, Result};
use std::io::Read;
use std::path::Path;

/// Read at most `max_bytes` of `path`. A file whose size is known to be
/// larger is refused before anything is read; one whose size is not known
/// up front (a pipe, a device) is refused as soon as it passes the limit.
/// `what` names the kind of file and why its limit is what it is, for the
/// message.
pub fn read_limited(path: &Path, max_bytes: u64, what: &str) -> Result<Vec<u8>> {
    let too_big = |len: Option<u64>| {
        let size = match len {
            Some(n) => format!("{n} bytes"),
            None => "more than that".to_string(),
        };
        Error::input(
            path,
            None,
            format!(
                "the file is too large ({size}): {what} may have at most {max_bytes} bytes; check it is the right file, or split it"
            ),
        )
    };
    let meta = std::fs::metadata(path).map_err(Error::io(path))?;
    if meta.is_dir() {
        return Err(Error::input(
            path,
            None,
            "this is a directory, not a file; give the file's path",
        ));
    }
    if meta.len() > max_bytes {
        return Err(too_big(Some(meta.len())));
    }
    let f = std::fs::File::open(path).map_err(Error::io(path))?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    f.take(max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(Error::io(path))?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_big(None));
    }
    Ok(bytes)
}

/// The UTF-8 byte-order mark, which editors on some systems write; it is skipped.
pub const UTF8_BOM: &[u8] = b"\xEF\xBB\xBF";

/// Decode a whole file as UTF-8 (a leading UTF-8 byte-order mark is
/// skipped), or say, at the line and column, why it is not.
pub fn utf8_text<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a str> {
    let body = bytes.strip_prefix(UTF8_BOM).unwrap_or(bytes);
    if let Some(e) = encoding_problem(body, true) {
        // Report the line of the bad byte and its column within that line.
        let (line, col) = position(&body[..e.offset]);
        return Err(Error::input(path, Some(format!("{line}:{col}")), e.message));
    }
    Ok(std::str::from_utf8(body).expect("checked above"))
}

/// Decode one line of a line-oriented file (`line_no` from 1); the first
/// line may start with a UTF-8 byte-order mark.
pub fn utf8_line<'a>(path: &Path, line_no: usize, bytes: &'a [u8]) -> Result<&'a str> {
    let body = if line_no == 1 {
        bytes.strip_prefix(UTF8_BOM).unwrap_or(bytes)
    } else {
        bytes
    };
    if let Some(e) = encoding_problem(body, line_no == 1) {
        let col = char_count(&body[..e.offset]) + 1;
        return Err(Error::input(
            path,
            Some(format!("{line_no}:{col}")),
            e.message,
        ));
    }
    Ok(std::str::from_utf8(body).expect("checked above"))
}

struct Problem {
    offset: usize,
    message: String,
}

/// Why `bytes` is not UTF-8 text, if it is not. `at_start`: `bytes` begins
/// the file, so a UTF-16 or UTF-32 byte-order mark can be recognised.
fn encoding_problem(bytes: &[u8], at_start: bool) -> Option<Problem> {
    if at_start && (bytes.starts_with(b"\xFF\xFE") || bytes.starts_with(b"\xFE\xFF")) {
        return Some(Problem {
            offset: 0,
            message: "the file is UTF-16 (or UTF-32): it starts with that encoding's byte-order mark, but it must be UTF-8; save it as UTF-8 (e.g. `iconv -f UTF-16 -t UTF-8`)".into(),
        });
    }
    if let Some(k) = bytes.iter().position(|&b| b == 0) {
        // NUL is valid UTF-8, but never in a text file of ours: it is the
        // mark of UTF-16 without a byte-order mark, or of a binary file.
        let valid = std::str::from_utf8(&bytes[..k]).is_ok();
        if valid {
            return Some(Problem {
                offset: k,
                message: "a NUL byte (0x00): the file must be UTF-8 text, and this looks like UTF-16 without a byte-order mark or a binary file; save it as UTF-8".into(),
            });
        }
    }
    match std::str::from_utf8(bytes) {
        Ok(_) => None,
        Err(e) => {
            let k = e.valid_up_to();
            let b = bytes[k];
            let guess = if b >= 0xA0 {
                format!(
                    " (in Latin-1 it would be {:?}: is the file Latin-1 or Windows-1252?)",
                    char::from(b)
                )
            } else {
                String::new()
            };
            Some(Problem {
                offset: k,
                message: format!(
                    "byte 0x{b:02X} is not valid UTF-8{guess}; the file must be UTF-8: save it as UTF-8 (e.g. `iconv -f LATIN1 -t UTF-8`)"
                ),
            })
        }
    }
}

/// 1-based line and (character) column just after `before`, which is valid
/// UTF-8 up to its end.
fn position(before: &[u8]) -> (usize, usize) {
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |k| k + 1);
    (line, char_count(&before[start..]) + 1)
}

fn char_count(valid: &[u8]) -> usize {
    std::str::from_utf8(valid).map_or(valid.len(), |s| s.chars().count())
}

/// Text location of a field path (`axes.phi0`, `axes.phi0[2]`,
/// `materials.soft`, `axes.fields."wall.spacing"`) in a TOML document, for
/// mistakes found after parsing: where the TOML parser saw the key (for a
/// table, its header `[a.b]`; for an array element, the element). Keys are
/// found through the parser's spans, so comments, strings and quoted keys are
/// read as TOML reads them. `None` when the path is not in the document.
pub fn locate(text: &str, field: &str) -> Option<String> {
    use toml::de::{DeTable, DeValue};
    let root = DeTable::parse(text).ok()?;
    let mut table: &DeTable<'_> = root.get_ref();
    let mut at: Option<usize> = None;
    let mut value: Option<&toml::Spanned<DeValue<'_>>> = None;
    for step in path_steps(field)? {
        match step {
            Step::Key(k) => {
                if let Some(v) = value {
                    table = match v.get_ref() {
                        DeValue::Table(t) => t,
                        _ => return None,
                    };
                }
                let (key, v) = table.get_key_value(k.as_str())?;
                at = Some(key.span().start);
                value = Some(v);
            }
            Step::Index(n) => {
                let DeValue::Array(a) = value?.get_ref() else {
                    return None;
                };
                let v = a.get(n)?;
                at = Some(v.span().start);
                value = Some(v);
            }
        }
    }
    let start = at?;
    // A key inside a table's header (`[a.b]`, `[[a]]`): report the header's first `[`.
    let line = text[..start].rfind('\n').map_or(0, |k| k + 1);
    let prefix = &text[line..start];
    let start = match prefix.find('[') {
        Some(k) if prefix[..k].trim().is_empty() && !prefix.contains(']') => line + k,
        _ => start,
    };
    Some(super::line_col(text, start))
}

/// One step of a field path: a key, or an index into an array.
enum Step {
    Key(String),
    Index(usize),
}

/// The steps of a field path: keys split at dots (a key may be quoted, `"a.b"`),
/// each with optional `[n]` indices. `None` when it is not such a path.
fn path_steps(field: &str) -> Option<Vec<Step>> {
    let mut steps = Vec::new();
    let mut rest = field;
    while !rest.is_empty() {
        let (key, after) = if let Some(quoted) = rest.strip_prefix('"') {
            let end = quoted.find('"')?;
            (&quoted[..end], &quoted[end + 1..])
        } else {
            let end = rest.find(['.', '[']).unwrap_or(rest.len());
            (&rest[..end], &rest[end..])
        };
        if key.is_empty() {
            return None;
        }
        steps.push(Step::Key(key.to_string()));
        rest = after;
        while let Some(inner) = rest.strip_prefix('[') {
            let end = inner.find(']')?;
            steps.push(Step::Index(inner[..end].parse().ok()?));
            rest = &inner[end + 1..];
        }
        rest = match rest.strip_prefix('.') {
            Some(r) if !r.is_empty() => r,
            Some(_) => return None,
            None if rest.is_empty() => rest,
            None => return None,
        };
    }
    (!steps.is_empty()).then_some(steps)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(bytes: &[u8]) -> String {
        utf8_text(Path::new("f.toml"), bytes)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn utf8_with_or_without_bom_is_text() {
        let p = Path::new("f.toml");
        assert_eq!(utf8_text(p, b"a = 1\n").unwrap(), "a = 1\n");
        assert_eq!(utf8_text(p, b"\xEF\xBB\xBFa = 1\n").unwrap(), "a = 1\n");
        assert_eq!(utf8_line(p, 1, b"\xEF\xBB\xBF{}").unwrap(), "{}");
    }

    #[test]
    fn wrong_encodings_name_line_and_column() {
        let e = msg(b"\xFF\xFEa\x00");
        assert!(e.starts_with("f.toml:1:1: the file is UTF-16"), "{e}");
        let e = msg(b"a = 1\nname = \"caf\xE9\"\n");
        assert!(
            e.starts_with("f.toml:2:12: byte 0xE9 is not valid UTF-8")
                && e.contains("'é'")
                && e.contains("must be UTF-8"),
            "{e}"
        );
        let e = msg(b"a\x00 \x00=\x00");
        assert!(e.starts_with("f.toml:1:2:") && e.contains("NUL"), "{e}");
        let e = utf8_line(Path::new("g.jsonl"), 3, b"{\"x\": \x80}")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("g.jsonl:3:7: byte 0x80"), "{e}");
    }

    #[test]
    fn locate_finds_keys_and_headers() {
        let t = "name = \"c\"\n[axes]\nseeds = [1]\nphi0 = [0.5]\n[run]\nt_end = 3\n";
        assert_eq!(locate(t, "axes.phi0").as_deref(), Some("4:1"));
        assert_eq!(locate(t, "run").as_deref(), Some("5:1"));
        assert_eq!(locate(t, "name").as_deref(), Some("1:1"));
        assert_eq!(locate(t, "output.deflate"), None);
    }

    /// Regression: the key was found by searching the text, so a comment that named it
    /// came first, and a quoted key was never found.
    #[test]
    fn locate_reads_the_toml_not_the_text() {
        let t = "# phi0 = [0.5, 0.5] duplicates are refused\n[axes] # the axes\nseeds = [1]\n\
                 phi0 = [0.5, 0.6,\n  0.5]\n[wall]\n\"tether.k\" = 3\n[materials.soft]\ntc = 0.1\n";
        assert_eq!(locate(t, "axes.phi0").as_deref(), Some("4:1"));
        assert_eq!(locate(t, "axes.phi0[2]").as_deref(), Some("5:3"));
        assert_eq!(locate(t, "axes").as_deref(), Some("2:1"));
        assert_eq!(locate(t, "wall.\"tether.k\"").as_deref(), Some("7:1"));
        assert_eq!(locate(t, "materials.soft").as_deref(), Some("8:1"));
        assert_eq!(locate(t, "materials.soft.tc").as_deref(), Some("9:1"));
        assert_eq!(locate(t, "materials.hard"), None);
        assert_eq!(locate(t, "axes.phi0[7]"), None);
        assert_eq!(locate(t, "axes..phi0"), None);
        // An inline table's key.
        let t = "[template]\njet = { grains = 300, r_jet = 4.0 }\n";
        assert_eq!(locate(t, "template.jet.r_jet").as_deref(), Some("2:23"));
    }
}
