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

/// Text location of a dotted key path (`axes.phi0`, `materials.soft`) in a
/// TOML document, best effort, for mistakes found after parsing: the table
/// header `[a.b]` itself, or the key `b = …` after the header `[a]` (or at
/// the top, for a key of the root table).
pub fn locate(text: &str, dotted: &str) -> Option<String> {
    if dotted.is_empty() {
        return None;
    }
    if let Some(i) = text.find(&format!("[{dotted}]")) {
        return Some(super::line_col(text, i));
    }
    let (header, last) = dotted.rsplit_once('.').unwrap_or(("", dotted));
    let start = if header.is_empty() {
        0
    } else {
        match text.find(&format!("[{header}]")) {
            Some(i) => i,
            // A section written inline (`[a]` then `b = { c = … }`): find its parent.
            None => return locate(text, header),
        }
    };
    text[start..]
        .match_indices(last)
        .map(|(i, _)| start + i)
        .find(|&i| {
            let before = text[..i].chars().last();
            matches!(before, None | Some('\n' | ' ' | '{' | ','))
                && text[i + last.len()..].trim_start().starts_with('=')
        })
        .map(|i| super::line_col(text, i))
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
}
