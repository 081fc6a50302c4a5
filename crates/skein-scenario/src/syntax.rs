//! # TOML syntax errors
//!
//! A syntax error is reported once, as the first error the TOML parser
//! finds, and nothing after it: the parser's recovery guesses, and what it
//! reports after the first mistake is mostly the mistake again. The message
//! quotes the line and puts a caret under the column.
//!
//! An array or inline table left open (`x = [1, 2` and no `]`) is only
//! noticed by the parser lines later, where the next key cannot be an
//! element; the error then points at the `[` (or `{`) that was never closed.

use toml::de::DeTable;

use crate::error::{Diagnostic, ScenarioError};

/// 1-based line and column (in characters) of byte `offset` of `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = floor_char_boundary(text, offset.min(text.len()));
    let before = &text[..offset];
    let line = before.bytes().filter(|&b| b == b'\n').count() + 1;
    let start = before.rfind('\n').map_or(0, |p| p + 1);
    (line, before[start..].chars().count() + 1)
}

/// 1-based line and column (in characters) of each of the byte `offsets`
/// of `text`, in one pass when they ascend: O(text + Σ column) for any
/// count.
pub fn line_cols(text: &str, offsets: &[usize]) -> Vec<(usize, usize)> {
    let (mut line, mut line_start, mut scanned) = (1, 0, 0);
    offsets
        .iter()
        .map(|&offset| {
            let offset = floor_char_boundary(text, offset.min(text.len()));
            if offset < scanned {
                return line_col(text, offset);
            }
            for (k, &b) in text.as_bytes()[scanned..offset].iter().enumerate() {
                if b == b'\n' {
                    line += 1;
                    line_start = scanned + k + 1;
                }
            }
            scanned = offset;
            (line, text[line_start..offset].chars().count() + 1)
        })
        .collect()
}

/// The largest char boundary of `text` at or below `offset`.
fn floor_char_boundary(text: &str, mut offset: usize) -> usize {
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    offset
}

/// The bytes of a scenario file as text: UTF-8 (a leading byte-order mark
/// is dropped), or an error naming the file, the byte offset and line of
/// the first byte that is not, and the fix.
pub fn decode(bytes: Vec<u8>, origin: &str) -> Result<String, ScenarioError> {
    let utf16 = match bytes.get(..2) {
        Some([0xFF, 0xFE]) => Some("UTF-16 little-endian (it starts with the bytes FF FE)"),
        Some([0xFE, 0xFF]) => Some("UTF-16 big-endian (it starts with the bytes FE FF)"),
        _ => None,
    };
    if let Some(what) = utf16 {
        let mut d = Diagnostic::error(
            origin,
            "",
            format!("found a file in {what}, expected UTF-8: save the scenario as UTF-8"),
        );
        d.position = Some((1, 1));
        return Err(ScenarioError::one(d));
    }
    let body = bytes.strip_prefix(b"\xEF\xBB\xBF").map_or(0, |_| 3);
    match String::from_utf8(bytes) {
        Ok(mut text) => {
            text.drain(..body);
            Ok(text)
        }
        Err(e) => {
            let bytes = e.as_bytes();
            let at = e.utf8_error().valid_up_to();
            let line = bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1;
            let line_start = bytes[..at].iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1);
            // The valid prefix of the line gives the column in characters.
            let column = std::str::from_utf8(&bytes[line_start..at]).map_or(1, |s| s.chars().count() + 1);
            let mut d = Diagnostic::error(
                origin,
                "",
                format!(
                    "found the byte 0x{:02X} at byte offset {at} (line {line}), which is not UTF-8, expected a UTF-8 text file",
                    bytes[at]
                ),
            );
            d.position = Some((line, column));
            Err(ScenarioError::one(d))
        }
    }
}

/// `text` read from `origin` as a spanned TOML tree, or its first syntax
/// error.
pub fn parse<'i>(text: &'i str, origin: &str) -> Result<DeTable<'i>, ScenarioError> {
    let (root, errors) = DeTable::parse_recoverable(text);
    match errors.first() {
        None => Ok(root.into_inner()),
        Some(e) => Err(ScenarioError::one(syntax_error(text, origin, e))),
    }
}

/// The first syntax error of `text` read from `origin`, if it has one.
pub fn first_error(text: &str, origin: &str) -> Option<Diagnostic> {
    parse(text, origin).err().and_then(|e| e.diagnostics.into_iter().next())
}

/// The diagnostic of syntax error `e` of `text`.
fn syntax_error(text: &str, origin: &str, e: &toml::de::Error) -> Diagnostic {
    let at = e.span().map_or(text.len(), |s| s.start);
    let (offset, message) = match unclosed(text, at) {
        Some((open, bracket)) if line_col(text, open).0 < line_col(text, at).0 => {
            let (what, close) = if bracket == b'[' { ("array", ']') } else { ("inline table", '}') };
            let (line, _) = line_col(text, at);
            (
                open,
                format!(
                    "TOML syntax: found an {what} opened here and never closed, expected a `{close}` before line {line}"
                ),
            )
        }
        _ => (at, format!("TOML syntax: {}", e.message().trim_end())),
    };
    let position = line_col(text, offset);
    let line = text.lines().nth(position.0 - 1).unwrap_or("").to_string();
    let mut d = Diagnostic::error(origin, "", message);
    d.position = Some(position);
    d.source_line = Some(line);
    d
}

/// The outermost array or inline table still open at byte `at` of `text`
/// (its offset and its bracket), skipping strings, comments and table
/// headers.
fn unclosed(text: &str, at: usize) -> Option<(usize, u8)> {
    let bytes = &text.as_bytes()[..at.min(text.len())];
    let mut open: Vec<(usize, u8)> = Vec::new();
    let mut line_start = true;
    let mut k = 0;
    while k < bytes.len() {
        let b = bytes[k];
        match b {
            b'\n' => line_start = true,
            b' ' | b'\t' | b'\r' => {}
            b'#' => {
                while k < bytes.len() && bytes[k] != b'\n' {
                    k += 1;
                }
                continue;
            }
            b'"' | b'\'' => {
                let triple = bytes[k..].starts_with(&[b, b, b]);
                let len = if triple { 3 } else { 1 };
                k += len;
                while k < bytes.len() {
                    if bytes[k] == b'\\' && b == b'"' {
                        k += 2;
                        continue;
                    }
                    if !triple && bytes[k] == b'\n' {
                        break;
                    }
                    if bytes[k..].starts_with(&[b; 3][..len]) {
                        k += len;
                        break;
                    }
                    k += 1;
                }
                line_start = false;
                continue;
            }
            b'[' if line_start && open.is_empty() => {
                // A table header: `[name]` or `[[name]]`, to the end of its line.
                while k < bytes.len() && bytes[k] != b'\n' {
                    k += 1;
                }
                continue;
            }
            b'[' | b'{' => {
                open.push((k, b));
                line_start = false;
            }
            b']' | b'}' => {
                open.pop();
                line_start = false;
            }
            _ => line_start = false,
        }
        k += 1;
    }
    open.first().copied()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_that_is_not_utf8_is_named_with_its_offset_and_line() {
        let latin1 = b"name = \"x\"\n# caf\xE9\n".to_vec();
        let d = decode(latin1, "s.toml").unwrap_err().diagnostics.remove(0);
        assert_eq!(d.position, Some((2, 6)));
        assert!(d.message.contains("byte 0xE9 at byte offset 16 (line 2)"), "{}", d.message);
        let utf16: Vec<u8> =
            [0xFF, 0xFE].into_iter().chain("dim = 2".encode_utf16().flat_map(u16::to_le_bytes)).collect();
        let d = decode(utf16, "s.toml").unwrap_err().diagnostics.remove(0);
        assert!(d.to_string().starts_with("error: s.toml:1:1: found a file in UTF-16 little-endian"), "{d}");
        assert_eq!(decode(b"\xEF\xBB\xBFdim = 2".to_vec(), "s.toml").unwrap(), "dim = 2");
    }

    #[test]
    fn line_cols_agree_with_line_col_in_any_order() {
        let text = "a = 1\nbé = [1,\n  2]\n\nlast";
        let offsets: Vec<usize> = (0..=text.len()).collect();
        let one_by_one: Vec<_> = offsets.iter().map(|&o| line_col(text, o)).collect();
        assert_eq!(line_cols(text, &offsets), one_by_one);
        let backwards: Vec<usize> = offsets.iter().rev().copied().collect();
        let expected: Vec<_> = one_by_one.iter().rev().copied().collect();
        assert_eq!(line_cols(text, &backwards), expected);
        assert_eq!(line_col(text, text.find("2]").unwrap()), (3, 3));
    }

    #[test]
    fn line_and_column_are_one_based() {
        let text = "a = 1\nbb = 2\n";
        assert_eq!(line_col(text, 0), (1, 1));
        assert_eq!(line_col(text, 6), (2, 1));
        assert_eq!(line_col(text, 11), (2, 6));
        assert_eq!(line_col("é = 1", 2), (1, 2));
    }

    #[test]
    fn an_unclosed_array_points_at_its_bracket() {
        let text = "name = \"x\"\n[sim]\nt = [1.0, 2.0\ndt = 0.1\n[gains]\na = 1\n";
        let d = first_error(text, "f.toml").unwrap();
        assert_eq!(d.position, Some((3, 5)));
        assert_eq!(d.source_line.as_deref(), Some("t = [1.0, 2.0"));
        assert!(d.message.contains("array opened here and never closed"), "{}", d.message);
    }

    #[test]
    fn brackets_in_strings_comments_and_headers_are_not_arrays() {
        let text = "s = \"[\" # [\n[[agents]]\nt = '''\n[\n'''\nx = [1,\n 2]\ny = = 1\n";
        let d = first_error(text, "f").unwrap();
        assert_eq!(d.line(), Some(8), "{d}");
        assert!(unclosed(text, text.len()).is_none());
    }

    #[test]
    fn a_mistake_on_one_line_is_reported_there_once() {
        let d = first_error("a = 1\nb = = 2\nc = = 3\n", "f").unwrap();
        assert_eq!(d.line(), Some(2));
        assert!(first_error("a = 1\n", "f").is_none());
    }
}
