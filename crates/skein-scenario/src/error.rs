//! # Diagnostics and errors
//!
//! Every problem of a scenario is a [`Diagnostic`]: the file, the line and
//! column, the key path, what was found, what is expected and, where there
//! is one, a "did you mean" suggestion. A [`ScenarioError`] is the list of
//! them that stopped a scenario from loading or building.
//!
//! Messages follow one convention, `found X, expected Y` (or
//! `missing: …`), so that [`Diagnostic::found`] and [`Diagnostic::expected`]
//! read the two parts back without a second copy of either.

use std::fmt;

/// How serious a [`Diagnostic`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// The scenario cannot run.
    Error,
    /// The scenario runs, but an assumption of the model fails.
    Warning,
}

/// One problem of a scenario file.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    /// Error or warning.
    pub severity: Severity,
    /// The file (or `preset NAME`).
    pub file: String,
    /// Key path, `""` for the file as a whole.
    pub key: String,
    /// 1-based line and column of the value, where the file gives one.
    pub position: Option<(usize, usize)>,
    /// What was found and what is expected.
    pub message: String,
    /// The likely intended spelling (a key in backticks, a string in
    /// quotes), written after the message as `; did you mean …?`.
    pub suggestion: Option<String>,
    /// The offending line of the file, quoted under the message with a
    /// caret under [`Diagnostic::position`]'s column (syntax errors).
    pub source_line: Option<String>,
}

impl Diagnostic {
    /// An error at `key` with no position yet.
    pub fn error(file: &str, key: &str, message: impl Into<String>) -> Self {
        Self {
            severity: Severity::Error,
            file: file.to_string(),
            key: key.to_string(),
            position: None,
            message: message.into(),
            suggestion: None,
            source_line: None,
        }
    }

    /// 1-based line, where the file gives one.
    pub fn line(&self) -> Option<usize> {
        self.position.map(|(line, _)| line)
    }

    /// 1-based column, where the file gives one.
    pub fn column(&self) -> Option<usize> {
        self.position.map(|(_, col)| col)
    }

    /// What was found: the message's `found …` part, before `, expected`.
    pub fn found(&self) -> Option<&str> {
        let rest = self.message.strip_prefix("found ")?;
        Some(rest.split_once(", expected ").map_or(rest, |(found, _)| found))
    }

    /// What is expected: the message's part after `expected `.
    pub fn expected(&self) -> Option<&str> {
        let at = self.message.find("expected ")?;
        Some(&self.message[at + "expected ".len()..])
    }
}

impl fmt::Display for Diagnostic {
    /// `error: FILE:LINE:COL: KEY: MESSAGE[; did you mean …?]`, leaving out
    /// what is unknown, then the quoted line and a caret where there is one.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sev = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        write!(f, "{sev}: ")?;
        self.located(f)?;
        if let (Some(line), Some((number, col))) = (&self.source_line, self.position) {
            let gutter = number.to_string().len();
            let pad: String =
                line.chars().take(col.saturating_sub(1)).map(|c| if c == '\t' { '\t' } else { ' ' }).collect();
            write!(f, "\n{:gutter$} |\n{number} | {line}\n{:gutter$} | {pad}^", "", "")?;
        }
        Ok(())
    }
}

impl Diagnostic {
    /// `FILE:LINE:COL: KEY: MESSAGE[; did you mean …?]`.
    fn located(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some((line, col)) = self.position {
            write!(f, ":{line}:{col}")?;
        }
        if !self.key.is_empty() {
            write!(f, ": {}", self.key)?;
        }
        write!(f, ": {}", self.message)?;
        if let Some(s) = &self.suggestion {
            write!(f, "; did you mean {s}?")?;
        }
        Ok(())
    }
}

/// A scenario that cannot be loaded or built: its errors (and the warnings
/// found with them), in file order.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ScenarioError {
    /// The diagnostics listed (at most [`crate::validate::REPORT_MAX`], the
    /// first in file order); at least one is an error.
    pub diagnostics: Vec<Diagnostic>,
    /// Errors found beyond the listed ones.
    pub omitted: usize,
}

impl ScenarioError {
    /// The error of one diagnostic.
    pub fn one(d: Diagnostic) -> Self {
        Self { diagnostics: vec![d], omitted: 0 }
    }

    /// The error of these diagnostics, all listed.
    pub fn new(diagnostics: Vec<Diagnostic>) -> Self {
        Self { diagnostics, omitted: 0 }
    }

    /// The errors, without the warnings.
    pub fn errors(&self) -> impl Iterator<Item = &Diagnostic> {
        self.diagnostics.iter().filter(|d| d.severity == Severity::Error)
    }
}

impl fmt::Display for ScenarioError {
    /// One `FILE:LINE:COL: KEY: MESSAGE` line per listed error, then
    /// `and N more errors` when some are not listed.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (k, d) in self.errors().enumerate() {
            if k > 0 {
                writeln!(f)?;
            }
            d.located(f)?;
        }
        if self.omitted > 0 {
            let s = if self.omitted == 1 { "" } else { "s" };
            write!(f, "\nand {} more error{s}", self.omitted)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn found_and_expected_are_read_from_the_message() {
        let d = Diagnostic::error("f", "gains.a", "found -1, expected a number > 0");
        assert_eq!((d.found(), d.expected()), (Some("-1"), Some("a number > 0")));
        let m = Diagnostic::error("f", "sim", "missing: the file has no `sim`, expected a [sim] table");
        assert_eq!((m.found(), m.expected()), (None, Some("a [sim] table")));
    }

    #[test]
    fn a_quoted_line_has_a_caret_under_the_column() {
        let mut d = Diagnostic::error("f.toml", "", "TOML syntax: unclosed array");
        d.position = Some((12, 5));
        d.source_line = Some("x = [1, 2".into());
        assert_eq!(d.to_string(), "error: f.toml:12:5: TOML syntax: unclosed array\n   |\n12 | x = [1, 2\n   |     ^");
    }
}
