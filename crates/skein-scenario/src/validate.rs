//! # Scenario validation
//!
//! Checks a scenario file and reports *every* problem it finds, each as a
//! [`Diagnostic`]: the file, the key path (`potential.d_a`,
//! `agents[3].position`; array indices are 0-based, as in the TOML), the
//! line and column of the value (or of the table that lacks a key), what
//! was found and what is expected.
//!
//! Three passes, each run as far as the previous one allows:
//!
//! 1. **Syntax and schema**, on the spanned TOML tree: syntax errors (all
//!    that the parser recovers from), unknown keys with a "did you mean"
//!    suggestion, missing keys, wrong types, vectors whose length is not
//!    `dim`, `dim` not 2 or 3, numbers that are NaN or infinite, and the
//!    one-key bounds (`σ, k, k_l, a, b, range, t_end, output_dt, rtol, atol,
//!    dt, dwell > 0`, `h ∈ (0,1)`, …).
//! 2. **Consistency**, on the typed [`Scenario`]: `d_safe < d_a < range`,
//!    `output_dt ≤ t_end`, `0 < r_a < r_nb < r_s`, ids exactly `1..N` in
//!    order, `[[agents]]` xor `[swarm]`, boxes with `min ≤ max`, edges
//!    (unknown agents, self-loops, duplicates), alliances (AA a member,
//!    every agent in exactly one, at least one alliance), obstacle rings
//!    `radius ≤ critical < detect`, obstacle kinds and their keys (a circle
//!    in 2-D, a sphere in 3-D, a wall by `from`/`to` in 2-D and by
//!    `point`/`normal` in 3-D, no zero-length wall or zero normal, no radius
//!    on a wall), the leader's mission and its keys (and whether its
//!    waypoints leave room for the turns), `[comm]` (what [`skein_core::comm::Link::problems`]
//!    finds, named at the key the value comes from; a staleness every
//!    message reaches before the next can arrive is a warning), the
//!    estimated output size; then
//!    the initial state drawn from the seed: no two agents within `d_safe`,
//!    no agent inside an obstacle's critical ring.
//! 3. **The model**, only when nothing above failed: [`Scenario::build`]
//!    (the one place that constructs the model; any error it still finds is
//!    reported too) and the connectivity assumption at t0 (the paper's
//!    §4.2, docs/model.md §2–3: every agent has a path to an AA), a warning that
//!    `strict` turns into an error.

use std::collections::{BinaryHeap, HashMap, HashSet};
use std::ops::Range;

use skein_core::{Model, Vector};
use toml::de::{DeTable, DeValue};

pub use crate::scenario::BuiltModel;
use crate::scenario::{Built, InitialState, MAX_AGENTS, MissionKey, Scenario, TopologyModeKey};
use crate::schema::{Bound, Field, Kind, SCENARIO, quoted, suggest, unknown_key};

pub use crate::error::{Diagnostic, Severity};

/// What the caller allows.
#[derive(Debug, Clone, Copy, Default)]
pub struct ValidateOptions {
    /// Treat warnings (the connectivity assumption) as errors.
    pub strict: bool,
    /// Allow an estimated output above [`OUTPUT_LIMIT_BYTES`].
    pub allow_large: bool,
    /// Use this seed instead of the file's (as `skein run --seed` does).
    pub seed: Option<u64>,
}

/// The outcome of [`validate`].
pub struct Validation {
    /// The first [`REPORT_MAX`] problems in file order (those without a
    /// position last).
    pub diagnostics: Vec<Diagnostic>,
    /// Errors found beyond the listed ones.
    pub omitted_errors: usize,
    /// Warnings found beyond the listed ones.
    pub omitted_warnings: usize,
    /// The scenario (seed applied), when there is no error.
    pub scenario: Option<Scenario>,
    /// The model the last pass built, when there is no error: what a run
    /// starts from, so that nothing builds it again.
    pub built: Option<BuiltModel>,
}

/// A scenario that passed validation: itself, its warnings and its model.
pub struct Validated {
    /// The scenario (seed applied).
    pub scenario: Scenario,
    /// The warnings (no errors).
    pub diagnostics: Vec<Diagnostic>,
    /// The model, its initial state and integrator.
    pub built: BuiltModel,
}

impl Validation {
    /// The validated scenario and its model, or every diagnostic as the error.
    pub fn into_result(self) -> Result<Validated, crate::ScenarioError> {
        match (self.scenario, self.built) {
            (Some(scenario), Some(built)) if self.diagnostics.iter().all(|d| d.severity != Severity::Error) => {
                Ok(Validated { scenario, diagnostics: self.diagnostics, built })
            }
            _ => Err(crate::ScenarioError { diagnostics: self.diagnostics, omitted: self.omitted_errors }),
        }
    }
}

impl Validation {
    /// Number of errors, listed or not.
    pub fn errors(&self) -> usize {
        self.diagnostics.iter().filter(|d| d.severity == Severity::Error).count() + self.omitted_errors
    }

    /// Number of warnings, listed or not.
    pub fn warnings(&self) -> usize {
        self.diagnostics.iter().filter(|d| d.severity == Severity::Warning).count() + self.omitted_warnings
    }

    /// Number of problems found but not listed.
    pub fn omitted(&self) -> usize {
        self.omitted_errors + self.omitted_warnings
    }
}

/// At most this many problems are listed, the first in file order; the
/// others are only counted. Each problem costs O(1) beyond its own check,
/// so validation stays linear in the file however many problems it has.
pub const REPORT_MAX: usize = 50;

/// Largest estimated output (`trajectory.csv` + `metrics.csv`) allowed
/// without [`ValidateOptions::allow_large`] (`--allow-large`): 4 GB.
pub const OUTPUT_LIMIT_BYTES: f64 = 4e9;

/// Largest number of output samples, `--allow-large` or not.
const MAX_SAMPLES: f64 = 1e12;

/// Largest proximity-mode swarm whose t0 connectivity is checked (the
/// neighbour sampling by the cell grid is O(N); this bounds its time).
const CONNECTIVITY_MAX_PROXIMITY: usize = 2_000_000;

/// At most this many problems of one kind (pairs too close, agents inside
/// obstacles) are listed one by one; the rest are counted.
const LIST_MAX: usize = 10;

/// Validates the scenario `text` read from `origin`.
pub fn validate(text: &str, origin: &str, opts: &ValidateOptions) -> Validation {
    let root = match crate::syntax::parse(text, origin) {
        Ok(root) => root,
        Err(e) => {
            return Validation {
                diagnostics: e.diagnostics,
                omitted_errors: 0,
                omitted_warnings: 0,
                scenario: None,
                built: None,
            };
        }
    };
    let mut ctx =
        Ctx { origin, text, root: &root, out: Report::default(), dropped: Vec::new(), skip_typed: false, built: None };
    let scenario = ctx.run(opts);
    let built = ctx.built.take();
    let Ctx { out, .. } = ctx;
    let (mut errors, mut warnings) = (out.errors, out.warnings);
    let mut diagnostics = out.into_sorted(text);
    if opts.strict {
        for d in &mut diagnostics {
            d.severity = Severity::Error;
        }
        (errors, warnings) = (errors + warnings, 0);
    }
    let listed = diagnostics.iter().filter(|d| d.severity == Severity::Error).count();
    let ok = errors == 0;
    let scenario = scenario.filter(|_| ok);
    let built = built.filter(|_| ok && scenario.is_some());
    Validation {
        omitted_errors: errors - listed,
        omitted_warnings: warnings - (diagnostics.len() - listed),
        diagnostics,
        scenario,
        built,
    }
}

/// The problems found so far: the [`REPORT_MAX`] first in file order, and
/// how many of each severity there are in all.
#[derive(Default)]
struct Report {
    /// A max-heap on (byte offset, order found): its top is the one to
    /// drop when a problem earlier in the file comes.
    kept: BinaryHeap<Pending>,
    found: usize,
    errors: usize,
    warnings: usize,
    /// The `comm.*` keys with a problem, listed or not.
    comm_keys: HashSet<String>,
}

/// A problem and where it is: the byte offset of its value
/// (`usize::MAX` for none), its line and column found at the end.
struct Pending {
    at: usize,
    seq: usize,
    d: Diagnostic,
}

impl PartialEq for Pending {
    fn eq(&self, other: &Self) -> bool {
        (self.at, self.seq) == (other.at, other.seq)
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Pending {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.at, self.seq).cmp(&(other.at, other.seq))
    }
}

impl Report {
    /// Counts `d` found at byte `at`, and keeps it if it is among the
    /// [`REPORT_MAX`] first.
    fn push(&mut self, at: Option<usize>, d: Diagnostic) {
        if d.key.starts_with("comm.") && !self.comm_keys.contains(&d.key) {
            self.comm_keys.insert(d.key.clone());
        }
        let seq = self.found;
        self.count(d.severity);
        let p = Pending { at: at.unwrap_or(usize::MAX), seq, d };
        if self.kept.len() < REPORT_MAX {
            self.kept.push(p);
        } else if self.kept.peek().is_some_and(|top| p < *top) {
            self.kept.pop();
            self.kept.push(p);
        }
    }

    fn has_errors(&self) -> bool {
        self.errors > 0
    }

    /// Whether a problem at byte `at` would be among the listed ones.
    fn would_list(&self, at: usize) -> bool {
        self.kept.len() < REPORT_MAX || self.kept.peek().is_some_and(|top| at < top.at)
    }

    /// Counts a problem that is not listed.
    fn count(&mut self, severity: Severity) {
        match severity {
            Severity::Error => self.errors += 1,
            Severity::Warning => self.warnings += 1,
        }
        self.found += 1;
    }

    /// The kept problems in file order, their lines and columns read in one
    /// pass over `text`.
    fn into_sorted(self, text: &str) -> Vec<Diagnostic> {
        let kept = self.kept.into_sorted_vec();
        let offsets: Vec<usize> = kept.iter().map(|p| p.at).filter(|&a| a != usize::MAX).collect();
        let mut positions = crate::syntax::line_cols(text, &offsets).into_iter();
        kept.into_iter()
            .map(|Pending { at, mut d, .. }| {
                if at != usize::MAX {
                    let position = positions.next();
                    d.position = d.position.or(position);
                }
                d
            })
            .collect()
    }
}

struct Ctx<'a> {
    origin: &'a str,
    text: &'a str,
    /// The file as a spanned TOML tree: where each key path is.
    root: &'a DeTable<'a>,
    out: Report,
    /// Keys whose values serde cannot take; left out of the typed pass.
    dropped: Vec<String>,
    /// A bad value that cannot be left out: no typed pass.
    skip_typed: bool,
    /// What the last pass built.
    built: Option<BuiltModel>,
}

impl Ctx<'_> {
    /// Leaves `key` out of the typed pass (its error is reported already).
    /// A bad array element takes its whole array with it; for the arrays
    /// whose absence is an error of its own (edges, agents, alliances,
    /// obstacles, waypoints) the typed pass is skipped instead, so that it does not
    /// report a missing array that is there.
    fn drop_key(&mut self, key: &str) {
        let mut k = key;
        while k.ends_with(']')
            && let Some(open) = k.rfind('[')
        {
            k = &k[..open];
        }
        let name = k.rsplit('.').next().unwrap_or(k);
        if k != key && matches!(name, "edges" | "agents" | "alliances" | "obstacles" | "waypoints") {
            self.skip_typed = true;
        } else {
            self.dropped.push(k.to_string());
        }
    }

    /// The file as a TOML table without the [`Ctx::dropped`] keys, as a
    /// [`Scenario`]: serde stops at the first bad value, and the typed pass
    /// should see past the ones already reported.
    fn typed_without_dropped(&self) -> Result<Scenario, toml::de::Error> {
        let mut table: toml::Table = toml::from_str(self.text)?;
        for key in &self.dropped {
            remove_path(&mut table, key);
        }
        toml::Value::Table(table).try_into()
    }

    /// The byte offset of `key`'s value, or of the nearest enclosing key
    /// the file has.
    fn position_of(&self, key: &str) -> Option<usize> {
        let mut k = key;
        loop {
            if let Some(span) = span_of(self.root, k) {
                return Some(span.start);
            }
            let cut = k.rfind(['.', '['])?;
            k = &k[..cut];
        }
    }

    fn push(&mut self, severity: Severity, key: &str, at: Option<usize>, message: String) {
        self.push_suggesting(severity, key, at, message, None);
    }

    /// [`Ctx::push`] with a "did you mean" suggestion.
    fn push_suggesting(
        &mut self,
        severity: Severity,
        key: &str,
        at: Option<usize>,
        message: String,
        hint: Option<String>,
    ) {
        let mut d = Diagnostic::error(self.origin, key, message);
        d.severity = severity;
        d.suggestion = hint;
        self.out.push(at, d);
    }

    fn error(&mut self, key: &str, message: String) {
        let pos = self.position_of(key);
        self.push(Severity::Error, key, pos, message);
    }

    fn warning(&mut self, key: &str, message: String) {
        let pos = self.position_of(key);
        self.push(Severity::Warning, key, pos, message);
    }

    fn has_errors(&self) -> bool {
        self.out.has_errors()
    }

    fn run(&mut self, opts: &ValidateOptions) -> Option<Scenario> {
        let root = self.root;
        let dim = self.check_dim(root);
        self.check_table(root, SCENARIO, "", dim);
        // With the report full, the passes below could only add problems
        // that are not listed, at the cost of a second parse.
        if self.skip_typed || self.out.errors >= REPORT_MAX {
            return None;
        }
        let mut s: Scenario = match self.typed_without_dropped() {
            Ok(s) => s,
            Err(e) => {
                // The schema pass has said why, unless it missed something.
                if !self.has_errors() {
                    let at = e.span().map(|s| s.start);
                    self.push(Severity::Error, "", at, e.message().to_string());
                }
                return None;
            }
        };
        s.origin = self.origin.to_string();
        s.sha256 = crate::scenario::sha256_hex(self.text);
        if let Some(seed) = opts.seed {
            s.seed = seed;
        }
        self.built = match dim {
            Some(2) => self.check_scenario::<2>(&s, opts).map(BuiltModel::D2),
            Some(3) => self.check_scenario::<3>(&s, opts).map(BuiltModel::D3),
            _ => None,
        };
        Some(s)
    }

    fn check_dim(&mut self, root: &DeTable<'_>) -> Option<usize> {
        let (_, v) = root.iter().find(|(k, _)| k.get_ref() == "dim")?;
        match v.get_ref() {
            DeValue::Integer(i) if matches!(i.as_str(), "2" | "3") && i.radix() == 10 => i.as_str().parse().ok(),
            DeValue::Integer(i) => {
                self.error("dim", format!("found {i}, expected 2 or 3"));
                None
            }
            // The schema pass reports the type.
            _ => None,
        }
    }

    // ---- pass 1: the schema -------------------------------------------------

    fn check_table(&mut self, table: &DeTable<'_>, fields: &[Field], path: &str, dim: Option<usize>) {
        for (k, v) in table.iter() {
            let name = k.get_ref().as_ref();
            let key = join(path, name);
            match fields.iter().find(|f| f.name == name) {
                Some(f) => self.check_value(v.get_ref(), &f.kind, &key, dim),
                None => {
                    self.drop_key(&key);
                    let at = k.span().start;
                    // The suggestion is the costly part: only for a problem that is listed.
                    if self.out.would_list(at) {
                        let (message, hint) = unknown_key(name, fields, path);
                        self.push_suggesting(Severity::Error, &key, Some(at), message, hint);
                    } else {
                        self.out.count(Severity::Error);
                    }
                }
            }
        }
        for f in fields.iter().filter(|f| f.required) {
            if !table.iter().any(|(k, _)| k.get_ref() == f.name) {
                let key = join(path, f.name);
                let what = if path.is_empty() { "the file".to_string() } else { format!("[{path}]") };
                let expected = match f.kind {
                    Kind::Table(_) => format!("a [{key}] table"),
                    Kind::Tables(_) => format!("one or more [[{key}]] tables"),
                    _ => f.kind.expected(dim),
                };
                self.error(&key, format!("missing: {what} has no `{}`, expected {expected}", f.name));
            }
        }
    }

    fn type_error(&mut self, key: &str, v: &DeValue<'_>, kind: &Kind, dim: Option<usize>) {
        let found = match v {
            DeValue::String(s) => format!("the string \"{s}\""),
            DeValue::Integer(i) => format!("the integer {i}"),
            DeValue::Float(x) => format!("the float {x}"),
            DeValue::Boolean(b) => format!("the boolean {b}"),
            other => format!("a {}", other.type_str()),
        };
        self.drop_key(key);
        self.error(key, format!("found {found}, expected {}", kind.expected(dim)));
    }

    /// An array whose every item is an `item`, each checked at `key[k]`.
    fn check_items(&mut self, key: &str, v: &DeValue<'_>, kind: &Kind, dim: Option<usize>, item: &Kind) {
        let DeValue::Array(a) = v else { return self.type_error(key, v, kind, dim) };
        for (k, x) in a.iter().enumerate() {
            let ik = format!("{key}[{k}]");
            self.check_value(x.get_ref(), item, &ik, dim);
        }
    }

    fn check_value(&mut self, v: &DeValue<'_>, kind: &Kind, key: &str, dim: Option<usize>) {
        match kind {
            Kind::Int => match v {
                DeValue::Integer(i) if i.as_str().starts_with('-') => {
                    self.drop_key(key);
                    self.error(key, format!("found {i}, expected a whole number ≥ 0"));
                }
                DeValue::Integer(i) if i64::from_str_radix(i.as_str(), i.radix()).is_err() => {
                    self.drop_key(key);
                    self.error(
                        key,
                        format!("found {i}, beyond TOML's 64-bit integers, expected a whole number ≤ {}", i64::MAX),
                    );
                }
                DeValue::Integer(_) => {}
                _ => self.type_error(key, v, kind, dim),
            },
            Kind::Dim => {
                if !matches!(v, DeValue::Integer(_)) {
                    self.type_error(key, v, kind, dim)
                }
            }
            Kind::Num(bound) => {
                if let DeValue::Integer(i) = v
                    && number(v).is_none()
                {
                    self.drop_key(key);
                    return self.error(
                        key,
                        format!(
                            "found {i}, beyond TOML's 64-bit integers, expected a number{}: write it as a float (1e20)",
                            bound.suffix()
                        ),
                    );
                }
                let Some(x) = number(v) else { return self.type_error(key, v, kind, dim) };
                if x == f64::INFINITY && bound.allows_inf() {
                } else if !x.is_finite() {
                    self.error(key, format!("found {x}, expected a finite number{}", bound.suffix()));
                } else if !bound.holds(x) {
                    self.error(key, format!("found {x}, expected a number {}", bound.text()));
                }
            }
            Kind::Choice(options) => {
                let DeValue::String(s) = v else { return self.type_error(key, v, kind, dim) };
                if !options.contains(&s.as_ref()) {
                    let hint = suggest(s, options).map(|s| format!("\"{s}\""));
                    self.drop_key(key);
                    let at = self.position_of(key);
                    let message = format!("found \"{s}\", expected one of {}", quoted(options));
                    self.push_suggesting(Severity::Error, key, at, message, hint);
                }
            }
            Kind::Text => {
                if !matches!(v, DeValue::String(_)) {
                    self.type_error(key, v, kind, dim)
                }
            }
            Kind::Bool => {
                if !matches!(v, DeValue::Boolean(_)) {
                    self.type_error(key, v, kind, dim)
                }
            }
            Kind::Vector => {
                let DeValue::Array(a) = v else { return self.type_error(key, v, kind, dim) };
                if let Some(d) = dim
                    && a.len() != d
                {
                    let numbers = if a.len() == 1 { "number" } else { "numbers" };
                    self.error(key, format!("found {} {numbers}, expected {d} (dim = {d})", a.len()));
                }
                for (k, item) in a.iter().enumerate() {
                    let ik = format!("{key}[{k}]");
                    self.check_value(item.get_ref(), &Kind::Num(Bound::Any), &ik, dim);
                }
            }
            Kind::Triple => {
                let DeValue::Array(a) = v else { return self.type_error(key, v, kind, dim) };
                if a.len() != 3 {
                    let numbers = if a.len() == 1 { "number" } else { "numbers" };
                    self.error(key, format!("found {} {numbers}, expected 3", a.len()));
                }
                for (k, item) in a.iter().enumerate() {
                    let ik = format!("{key}[{k}]");
                    self.check_value(item.get_ref(), &Kind::Num(Bound::NonNegative), &ik, dim);
                }
            }
            Kind::Box => {
                let DeValue::Array(a) = v else { return self.type_error(key, v, kind, dim) };
                if a.len() != 2 {
                    self.drop_key(key);
                    self.error(key, format!("found {} vectors, expected 2: {}", a.len(), kind.expected(dim)));
                }
                for (k, item) in a.iter().enumerate().take(2) {
                    let ik = format!("{key}[{k}]");
                    self.check_value(item.get_ref(), &Kind::Vector, &ik, dim);
                }
            }
            Kind::Points => self.check_items(key, v, kind, dim, &Kind::Vector),
            Kind::Windows => {
                let DeValue::Array(a) = v else { return self.type_error(key, v, kind, dim) };
                for (k, item) in a.iter().enumerate() {
                    let ik = format!("{key}[{k}]");
                    let pair = match item.get_ref() {
                        DeValue::Array(pair) if pair.len() == 2 => pair,
                        other => {
                            self.drop_key(&ik);
                            self.error(
                                &ik,
                                format!("found {}, expected a window [t0, t1] of two times", describe(other)),
                            );
                            continue;
                        }
                    };
                    let times: Vec<Option<f64>> = pair.iter().map(|x| number(x.get_ref())).collect();
                    match (times[0], times[1]) {
                        (Some(t0), Some(t1)) if t0.is_finite() && t1.is_finite() && 0.0 <= t0 && t0 < t1 => {}
                        (Some(t0), Some(t1)) => {
                            self.drop_key(&ik);
                            self.error(&ik, format!("found [{t0}, {t1}], expected finite times 0 ≤ t0 < t1"));
                        }
                        _ => {
                            self.drop_key(&ik);
                            self.error(
                                &ik,
                                "found a value that is not a number, expected a window [t0, t1] of two times".into(),
                            );
                        }
                    }
                }
            }
            Kind::Ids => self.check_items(key, v, kind, dim, &Kind::Int),
            Kind::Texts => self.check_items(key, v, kind, dim, &Kind::Text),
            Kind::Edges => {
                let DeValue::Array(a) = v else { return self.type_error(key, v, kind, dim) };
                for (k, item) in a.iter().enumerate() {
                    let ik = format!("{key}[{k}]");
                    match item.get_ref() {
                        DeValue::Array(pair) if pair.len() == 2 => {
                            self.check_value(item.get_ref(), &Kind::Ids, &ik, dim);
                        }
                        other => {
                            self.drop_key(&ik);
                            self.error(
                                &ik,
                                format!("found {}, expected an edge [i, j] of two agent ids", describe(other)),
                            )
                        }
                    }
                }
            }
            Kind::Table(fields) => {
                let DeValue::Table(t) = v else { return self.type_error(key, v, kind, dim) };
                self.check_table(t, fields, key, dim);
            }
            Kind::Tables(fields) => {
                let DeValue::Array(a) = v else { return self.type_error(key, v, kind, dim) };
                for (k, item) in a.iter().enumerate() {
                    let ik = format!("{key}[{k}]");
                    match item.get_ref() {
                        DeValue::Table(t) => self.check_table(t, fields, &ik, dim),
                        other => {
                            self.drop_key(&ik);
                            self.error(&ik, format!("found {}, expected a table", describe(other)))
                        }
                    }
                }
            }
        }
    }

    // ---- pass 2: consistency ------------------------------------------------

    fn check_scenario<const D: usize>(&mut self, s: &Scenario, opts: &ValidateOptions) -> Option<Built<D>> {
        for p in s.consistency() {
            self.error(&p.key, p.message);
        }
        self.check_agents(s);
        self.check_leader::<D>(s);
        let n = s.agent_count();
        self.check_topology(s, n);
        self.check_alliances(s, n);
        self.check_obstacles::<D>(s);
        self.check_comm(s);
        let size_ok = self.check_size::<D>(s, n, opts);
        if size_ok && n <= MAX_AGENTS {
            // Errors of its own (vectors, boxes, ids) are reported above.
            if let Ok(init) = s.initial_state::<D>() {
                self.check_initial_state(s, &init);
            }
        }
        // Warnings (a staleness every message reaches) do not stop the build.
        if self.has_errors() {
            return None;
        }
        // ---- pass 3: the model ----
        let built = match s.build::<D>() {
            Ok(b) => b,
            Err(e) => {
                for d in e.diagnostics {
                    let at = self.position_of(&d.key);
                    self.out.push(at, d);
                }
                return None;
            }
        };
        self.check_connectivity(s, &built.model, &built.y0);
        Some(built)
    }

    /// The connectivity assumption at t0 (a warning): the topology sampled
    /// at `y0` on a copy, so that the model handed on is as built.
    fn check_connectivity<const D: usize>(&mut self, s: &Scenario, model: &Model<D>, y0: &[f64]) {
        let n = model.n();
        let proximity = s.topology.mode == TopologyModeKey::Proximity;
        if proximity && n > CONNECTIVITY_MAX_PROXIMITY {
            return self.warning(
                "topology",
                format!(
                    "the connectivity at t0 was not checked: {n} agents in proximity mode (checked up to {CONNECTIVITY_MAX_PROXIMITY})"
                ),
            );
        }
        let mut topology = model.topology.clone();
        let st = &model.structure;
        topology.resample::<D>(&y0[..st.len() * D], |i, j| st.alliance_of(i) == st.alliance_of(j));
        let cut = topology.cut_off_from(|i| st.is_aa(i));
        if !cut.is_empty() {
            let ids = id_list(&cut);
            let chain = if proximity { "neighbours closer than topology.r_nb" } else { "topology.edges" };
            self.warning(
                "topology",
                format!(
                    "the connectivity assumption fails at t0: {} {ids} {} no path to an AA; expected a chain of {chain} from every agent to an AA (paper §4.2, docs/model.md §2–3); --strict makes this an error",
                    if cut.len() == 1 { "agent" } else { "agents" },
                    if cut.len() == 1 { "has" } else { "have" },
                ),
            );
        }
    }

    fn check_agents(&mut self, s: &Scenario) {
        match (&s.swarm, s.agents.is_empty()) {
            (Some(_), false) => {
                self.error("swarm", "found both [[agents]] and [swarm], expected exactly one of them".into())
            }
            (None, true) => self.error(
                "agents",
                "found neither [[agents]] nor [swarm], expected one [[agents]] table per agent or a [swarm] table"
                    .into(),
            ),
            _ => {}
        }
        if let Some(sw) = &s.swarm {
            if sw.count == 0 {
                self.error("swarm.count", "found 0, expected at least 1 agent".into());
            } else if sw.count > MAX_AGENTS {
                self.error("swarm.count", format!("found {}, expected at most {MAX_AGENTS} agents", sw.count));
            }
            self.check_box(&sw.position_box, "swarm.position_box");
            if let Some(b) = &sw.velocity_box {
                self.check_box(b, "swarm.velocity_box");
            }
        }
        let mut first_with: HashMap<usize, usize> = HashMap::new();
        for (k, a) in s.agents.iter().enumerate() {
            let key = format!("agents[{k}].id");
            if let Some(&other) = first_with.get(&a.id) {
                self.error(
                    &key,
                    format!(
                        "found {}, already the id of agents[{other}]; expected {} (ids are 1..N, each once, in order)",
                        a.id,
                        k + 1
                    ),
                );
            } else if a.id != k + 1 {
                self.error(&key, format!("found {}, expected {} (ids are 1..N, each once, in order)", a.id, k + 1));
            }
            first_with.entry(a.id).or_insert(k);
        }
    }

    fn check_box(&mut self, b: &[Vec<f64>; 2], key: &str) {
        for (k, (lo, hi)) in b[0].iter().zip(&b[1]).enumerate() {
            if lo > hi {
                self.error(key, format!("component {k}: found min {lo} > max {hi}, expected min ≤ max"));
            }
        }
    }

    fn check_topology(&mut self, s: &Scenario, n: usize) {
        let t = &s.topology;
        match t.mode {
            TopologyModeKey::Fixed => {
                let Some(edges) = &t.edges else {
                    return self
                        .error("topology.edges", "missing: expected an edge list [[i, j], …] in fixed mode".into());
                };
                let mut seen = HashMap::new();
                for (k, &[i, j]) in edges.iter().enumerate() {
                    let key = format!("topology.edges[{k}]");
                    let mut known = true;
                    for (m, id) in [i, j].into_iter().enumerate() {
                        if id == 0 || id > n {
                            known = false;
                            self.error(
                                &format!("{key}[{m}]"),
                                format!("found agent {id}, which does not exist: expected an id in 1..={n}"),
                            );
                        }
                    }
                    if i == j {
                        self.error(&key, format!("found a self-loop on agent {i}, expected two different agents"));
                    } else if known && let Some(first) = seen.insert([i.min(j), i.max(j)], k) {
                        self.error(
                            &key,
                            format!(
                                "found a duplicate edge {i}-{j} (also topology.edges[{first}]), expected each edge once"
                            ),
                        );
                    }
                }
            }
            TopologyModeKey::Proximity => {
                let mut get = |v: Option<f64>, name: &str| {
                    if v.is_none() {
                        self.error(
                            &format!("topology.{name}"),
                            format!("missing: proximity mode needs topology.{name} > 0"),
                        );
                    }
                    v.filter(|x| x.is_finite())
                };
                let (r_s, r_nb, r_a, _dwell) =
                    (get(t.r_s, "r_s"), get(t.r_nb, "r_nb"), get(t.r_a, "r_a"), get(t.dwell, "dwell"));
                if let (Some(r_a), Some(r_nb)) = (r_a, r_nb)
                    && r_a > 0.0
                    && r_nb <= r_a
                {
                    self.error(
                        "topology.r_nb",
                        format!("found {r_nb}, expected more than topology.r_a = {r_a} (0 < r_a < r_nb < r_s)"),
                    );
                }
                if let (Some(r_nb), Some(r_s)) = (r_nb, r_s)
                    && r_nb > 0.0
                    && r_s <= r_nb
                {
                    self.error(
                        "topology.r_s",
                        format!("found {r_s}, expected more than topology.r_nb = {r_nb} (0 < r_a < r_nb < r_s)"),
                    );
                }
            }
        }
    }

    fn check_alliances(&mut self, s: &Scenario, n: usize) {
        let tiled = s.swarm.as_ref().and_then(|w| w.alliance_size);
        match (tiled, s.alliances.is_empty()) {
            (Some(0), _) => return self.error("swarm.alliance_size", "found 0, expected at least 1".into()),
            (Some(_), true) => return,
            (Some(_), false) => {
                return self
                    .error("alliances", "found [[alliances]] and swarm.alliance_size, expected one of them".into());
            }
            (None, true) => {
                return self.error(
                    "alliances",
                    "found no alliance, expected at least one [[alliances]] table with an AA (or swarm.alliance_size)"
                        .into(),
                );
            }
            (None, false) => {}
        }
        // Beyond MAX_AGENTS (an error of its own) membership is not tracked.
        let tracked = if n <= MAX_AGENTS { n } else { 0 };
        let mut owner: Vec<Option<usize>> = vec![None; tracked];
        for (a, al) in s.alliances.iter().enumerate() {
            let key = format!("alliances[{a}]");
            for (m, &id) in al.members.iter().enumerate() {
                let mk = format!("{key}.members[{m}]");
                if id == 0 || id > n {
                    self.error(&mk, format!("found agent {id}, which does not exist: expected an id in 1..={n}"));
                    continue;
                }
                let Some(slot) = owner.get_mut(id - 1) else { continue };
                match *slot {
                    Some(b) if b == a => self.error(&mk, format!("found agent {id} twice, expected each member once")),
                    Some(b) => self.error(
                        &mk,
                        format!("found agent {id}, already a member of alliances[{b}]: expected each agent in exactly one alliance"),
                    ),
                    None => *slot = Some(a),
                }
            }
            if al.aa == 0 || al.aa > n {
                self.error(
                    &format!("{key}.aa"),
                    format!("found agent {}, which does not exist: expected an id in 1..={n}", al.aa),
                );
            } else if !al.members.contains(&al.aa) {
                self.error(
                    &format!("{key}.aa"),
                    format!("found agent {}, which is not a member: expected one of {key}.members", al.aa),
                );
            }
        }
        let none: Vec<usize> = owner.iter().enumerate().filter(|(_, o)| o.is_none()).map(|(i, _)| i).collect();
        if !none.is_empty() {
            let (what, verb) = if none.len() == 1 { ("agent", "is") } else { ("agents", "are") };
            self.error(
                "alliances",
                format!("{what} {} {verb} in no alliance, expected every agent in exactly one", id_list(&none)),
            );
        }
    }

    fn check_obstacles<const D: usize>(&mut self, s: &Scenario) {
        for (k, o) in s.obstacles.iter().enumerate() {
            let key = format!("obstacles[{k}]");
            for p in o.problems(k, D) {
                self.error(&p.key, p.message);
            }
            if o.critical.is_finite() && o.detect.is_finite() && o.critical >= o.detect {
                self.error(
                    &format!("{key}.critical"),
                    format!("found {}, expected less than {key}.detect = {}", o.critical, o.detect),
                );
            }
            if let Some(r) = o.radius
                && !o.is_wall(D)
                && r.is_finite()
                && o.critical.is_finite()
                && r > o.critical
            {
                self.error(
                    &format!("{key}.critical"),
                    format!("found {}, expected at least {key}.radius = {r}", o.critical),
                );
            }
        }
    }

    /// The mission's keys, then (when they are right) its geometry: an
    /// impossible waypoint path is reported at the waypoint at fault.
    fn check_leader<const D: usize>(&mut self, s: &Scenario) {
        let lead = &s.leader;
        let problems = lead.problems();
        let ok = problems.is_empty();
        for p in problems {
            self.error(&p.key, p.message);
        }
        if let Some(b) = &lead.position_box {
            self.check_box(b, "leader.position_box");
        }
        if !ok || lead.mission_key() == MissionKey::Constant {
            return;
        }
        let built = lead.start::<D>(&mut skein_core::initial::Uniform::new(s.seed)).and_then(|x0| lead.leader::<D>(x0));
        if let Err(p) = built {
            self.error(&p.key, p.message);
        }
    }

    /// The output-size guard; returns whether it passed.
    fn check_size<const D: usize>(&mut self, s: &Scenario, n: usize, opts: &ValidateOptions) -> bool {
        let sim = &s.sim;
        if !(sim.t_end > 0.0 && sim.output_dt > 0.0 && sim.t_end.is_finite()) {
            return false;
        }
        let samples = (sim.t_end / sim.output_dt).floor() + 2.0;
        if samples > MAX_SAMPLES {
            self.error(
                "sim.output_dt",
                format!(
                    "found {samples:.3e} output samples (sim.t_end / sim.output_dt), expected at most {MAX_SAMPLES:e} even with --allow-large"
                ),
            );
            return false;
        }
        // A row is t, id, role and 2D numbers of up to ~20 characters.
        let row = 20.0 * (2 * D) as f64 + 24.0;
        let metrics_row = 20.0 * 9.0;
        let bytes = samples * ((n as f64 + 1.0) * row + metrics_row);
        if bytes > OUTPUT_LIMIT_BYTES && !opts.allow_large {
            self.error(
                "sim.output_dt",
                format!(
                    "found an estimated output of {} ({samples:.3e} samples × {} rows of trajectory.csv), expected at most {}: pass --allow-large to run it anyway, or raise sim.output_dt",
                    human_bytes(bytes),
                    n + 1,
                    human_bytes(OUTPUT_LIMIT_BYTES),
                ),
            );
            return false;
        }
        true
    }

    /// `[comm]`: what the one-key bounds cannot see (a continuous link with
    /// a delay or loss, outage windows out of order, `loss_range` not beyond
    /// `loss_start`, `sensing_rate` without sampled sensing), then a warning
    /// for a tier whose messages all go stale before the next can arrive.
    fn check_comm(&mut self, s: &Scenario) {
        let Some(c) = &s.comm else { return };
        for e in c.problems(s.seed) {
            match e {
                // The schema pass has reported this key already.
                skein_core::ModelError::Comm { key, .. } if self.out.comm_keys.contains(&key) => {}
                skein_core::ModelError::Comm { key, value, expected } => {
                    self.error(&key, format!("found {value}, expected {expected}"))
                }
                e => self.error("comm", e.to_string()),
            }
        }
        let Ok(config) = c.config(s.seed) else { return };
        let mut warned: Vec<String> = Vec::new();
        for tier in skein_core::comm::Tier::ALL {
            let link = config.link(tier);
            let oldest = 1.0 / link.rate + link.latency + link.jitter;
            if !link.is_continuous() && link.staleness <= oldest {
                let key = format!("comm.{}.staleness", tier.name());
                let key = if span_of(self.root, &key).is_some() { key } else { "comm.staleness".to_string() };
                if warned.contains(&key) {
                    continue;
                }
                self.warning(
                    &key,
                    format!(
                        "found {} s on the {} tier, expected more than 1/rate + latency + jitter = {oldest} s: a neighbour is dropped between two messages even without loss",
                        link.staleness,
                        tier.name()
                    ),
                );
                warned.push(key);
            }
        }
    }

    fn check_initial_state<const D: usize>(&mut self, s: &Scenario, init: &InitialState<D>) {
        let x = &init.positions;
        let explicit = s.swarm.is_none();
        let where_ = |i: usize| {
            if explicit { format!("agents[{i}].position") } else { "swarm.position_box".to_string() }
        };
        let d_safe = s.potential.d_safe;
        let close = pairs_within(x, d_safe);
        for &(i, j, d) in close.iter().take(LIST_MAX) {
            self.error(
                &where_(j),
                format!(
                    "agents {} and {} start {d} apart, expected more than potential.d_safe = {d_safe}",
                    i + 1,
                    j + 1
                ),
            );
        }
        if close.len() > LIST_MAX {
            self.error(
                &where_(0),
                format!("and {} more pairs start within potential.d_safe = {d_safe}", close.len() - LIST_MAX),
            );
        }
        let mut inside = 0;
        for (k, o) in s.obstacles.iter().enumerate() {
            // Its own errors are reported above.
            let Ok(obstacle) = o.obstacle::<D>(k) else { continue };
            for (i, xi) in x.iter().enumerate() {
                let d = (obstacle.reference(xi) - xi).norm();
                if d <= o.critical {
                    inside += 1;
                    if inside <= LIST_MAX {
                        let from = if o.is_wall(D) { "the wall" } else { "the centre of" };
                        self.error(
                            &where_(i),
                            format!(
                                "agent {} starts {d} from {from} obstacles[{k}], expected more than its critical radius {}",
                                i + 1,
                                o.critical
                            ),
                        );
                    }
                }
            }
        }
        if inside > LIST_MAX {
            self.error("obstacles", format!("and {} more agents start inside a critical radius", inside - LIST_MAX));
        }
    }
}

/// The pairs `(i, j, d)`, `i < j`, of points at distance `d ≤ r`, sorted,
/// by the core's cell grid (exact duplicates when `r = 0`).
fn pairs_within<const D: usize>(x: &[Vector<D>], r: f64) -> Vec<(usize, usize, f64)> {
    let flat: Vec<f64> = x.iter().flat_map(|p| p.iter().copied()).collect();
    let mut grid = skein_core::neighbors::CellGrid::<D>::new();
    // The grid finds pairs closer than its cut-off; keep those within r.
    skein_core::neighbors::pairs_within(&mut grid, &flat, x.len(), r.max(1e-9) * (1.0 + 1e-12))
        .into_iter()
        .map(|[i, j]| (i as usize, j as usize, (x[i as usize] - x[j as usize]).norm()))
        .filter(|&(_, _, d)| d <= r)
        .collect()
}

/// The byte span of the value at key path `key` (`a.b`, `a[2].b`) of `root`.
fn span_of(root: &DeTable<'_>, key: &str) -> Option<Range<usize>> {
    let mut table = Some(root);
    let mut span = None;
    for part in key.split('.') {
        let (name, mut indices) = match part.find('[') {
            Some(open) => (&part[..open], &part[open..]),
            None => (part, ""),
        };
        let mut v = table?.get(name)?;
        while let Some(rest) = indices.strip_prefix('[') {
            let (index, tail) = rest.split_once(']')?;
            v = v.get_ref().as_array()?.get(index.parse::<usize>().ok()?)?;
            indices = tail;
        }
        if !indices.is_empty() {
            return None;
        }
        span = Some(v.span());
        table = v.get_ref().as_table();
    }
    span
}

/// Removes the value at a key path (`a.b`, `a[2].b`) from `table`; a path
/// that ends in an array element removes the whole array (removing one
/// element would renumber the rest).
fn remove_path(table: &mut toml::Table, path: &str) {
    let (head, rest) = match path.find(['.', '[']) {
        Some(i) => (&path[..i], &path[i..]),
        None => (path, ""),
    };
    if rest.is_empty() || rest.starts_with('[') && !rest[1..].contains(['.', '[']) {
        table.remove(head);
        return;
    }
    let Some(value) = table.get_mut(head) else { return };
    if let Some(tail) = rest.strip_prefix('.') {
        if let toml::Value::Table(t) = value {
            remove_path(t, tail);
        }
    } else if let Some((index, tail)) = rest[1..].split_once(']')
        && let (Ok(index), Some(tail)) = (index.parse::<usize>(), tail.strip_prefix('.'))
        && let toml::Value::Array(a) = value
        && let Some(toml::Value::Table(t)) = a.get_mut(index)
    {
        remove_path(t, tail);
    } else {
        table.remove(head);
    }
}

fn join(path: &str, name: &str) -> String {
    if path.is_empty() { name.to_string() } else { format!("{path}.{name}") }
}

fn number(v: &DeValue<'_>) -> Option<f64> {
    match v {
        DeValue::Float(x) => x.as_str().parse().ok(),
        DeValue::Integer(i) => i64::from_str_radix(i.as_str(), i.radix()).ok().map(|i| i as f64),
        _ => None,
    }
}

fn describe(v: &DeValue<'_>) -> String {
    match v {
        DeValue::Array(a) => format!("an array of {}", a.len()),
        other => format!("a {}", other.type_str()),
    }
}

/// 1-based ids of 0-based agents, as `3, 5, 8` (at most [`LIST_MAX`], then `…`).
fn id_list(agents: &[usize]) -> String {
    let mut s: Vec<String> = agents.iter().take(LIST_MAX).map(|i| (i + 1).to_string()).collect();
    if agents.len() > LIST_MAX {
        s.push(format!("… ({} in all)", agents.len()));
    }
    s.join(", ")
}

fn human_bytes(b: f64) -> String {
    match b {
        b if b >= 1e12 => format!("{:.1} TB", b / 1e12),
        b if b >= 1e9 => format!("{:.1} GB", b / 1e9),
        b if b >= 1e6 => format!("{:.1} MB", b / 1e6),
        b => format!("{b:.0} bytes"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn close_pairs_match_brute_force() {
        let mut u = skein_core::initial::Uniform::new(5);
        let (lo, hi) = (Vector::<2>::new(0.0, 0.0), Vector::<2>::new(10.0, 10.0));
        let x: Vec<Vector<2>> = (0..300).map(|_| u.in_box(&lo, &hi)).collect();
        for r in [0.05, 0.3, 1.0] {
            let mut brute = Vec::new();
            for i in 0..x.len() {
                for j in i + 1..x.len() {
                    let d = (x[i] - x[j]).norm();
                    if d <= r {
                        brute.push((i, j, d));
                    }
                }
            }
            assert!(!brute.is_empty());
            assert_eq!(pairs_within(&x, r), brute, "r = {r}");
        }
        let dup = vec![Vector::<2>::new(1.0, 2.0), Vector::<2>::new(0.0, -0.0), Vector::<2>::new(0.0, 0.0)];
        assert_eq!(pairs_within(&dup, 0.0), vec![(1, 2, 0.0)]);
    }

    #[test]
    fn a_file_with_an_error_on_every_line_lists_the_first_and_counts_all() {
        // 200 000 edges to a missing agent, one per line: two errors each
        // in the consistency pass; 200 000 unknown keys in the schema pass.
        let n = 200_000;
        let edges: String = (0..n).map(|_| "\n  [7, 0],").collect();
        let text = fig4_with("edges = [[1, 2], [1, 3], [1, 4], [2, 4], [3, 4]]", &format!("edges = [{edges}\n]"));
        let v = validate(&text, "f", &ValidateOptions::default());
        assert_eq!(v.diagnostics.len(), REPORT_MAX);
        assert_eq!((v.errors(), v.omitted_errors), (2 * n, 2 * n - REPORT_MAX));
        let first = text.lines().position(|l| l == "  [7, 0],").unwrap() + 1;
        for (k, d) in v.diagnostics.iter().enumerate() {
            assert_eq!(d.key, format!("topology.edges[{}][{}]", k / 2, k % 2));
            assert_eq!(d.position, Some((first + k / 2, if k % 2 == 0 { 4 } else { 7 })));
        }
        let e = v.into_result().err().unwrap();
        assert!(e.to_string().ends_with(&format!("\nand {} more errors", 2 * n - REPORT_MAX)), "{e}");

        let unknown: String = (0..n).map(|k| format!("bogus_{k} = 1\n")).collect();
        let text = fig4_with("[potential]\n", &format!("{unknown}[potential]\n"));
        let v = validate(&text, "f", &ValidateOptions::default());
        assert_eq!((v.diagnostics.len(), v.errors()), (REPORT_MAX, n));
        assert_eq!(v.diagnostics[0].key, "sim.bogus_0");
        assert_eq!(v.diagnostics[0].suggestion, None);
        assert_eq!(v.diagnostics[REPORT_MAX - 1].key, format!("sim.bogus_{}", REPORT_MAX - 1));
    }

    #[test]
    fn a_key_path_finds_its_value_in_the_file() {
        let text = "a = 1\n[t]\nv = [[1, 2], [3, 4]]\n[[s]]\nx = 5\n[[s]]\nx = 6\n";
        let root = crate::syntax::parse(text, "f").unwrap();
        let at = |key: &str| span_of(&root, key).map(|r| &text[r]);
        assert_eq!(at("a"), Some("1"));
        assert_eq!(at("t.v[1]"), Some("[3, 4]"));
        assert_eq!(at("t.v[1][0]"), Some("3"));
        assert_eq!(at("s[1].x"), Some("6"));
        assert_eq!((at("a.b"), at("t.v[2]"), at("t.w"), at("s[0]x"), at("")), (None, None, None, None, None));
    }

    #[test]
    fn removing_a_path_leaves_the_rest() {
        let mut t: toml::Table =
            toml::from_str("a = 1\n[s]\nx = 1\ny = 2\n[[v]]\nid = 1\nq = 3\n[[v]]\nid = 2\n").unwrap();
        remove_path(&mut t, "s.x");
        remove_path(&mut t, "v[0].q");
        remove_path(&mut t, "missing.key");
        let want: toml::Table = toml::from_str("a = 1\n[s]\ny = 2\n[[v]]\nid = 1\n[[v]]\nid = 2\n").unwrap();
        assert_eq!(t, want);
        remove_path(&mut t, "v[1]");
        assert_eq!(t, toml::from_str::<toml::Table>("a = 1\n[s]\ny = 2\n").unwrap());
    }

    /// The paper-fig4 preset with `from` replaced by `to` (once).
    fn fig4_with(from: &str, to: &str) -> String {
        let text = crate::presets::find("paper-fig4").unwrap().toml;
        assert_eq!(text.matches(from).count(), 1, "{from}");
        text.replacen(from, to, 1)
    }

    #[test]
    fn one_small_mistake_is_one_diagnostic_on_its_line() {
        // (mistake, the line it is on, what the message says, the suggestion)
        let cases = [
            (fig4_with("rtol = 1e-6", "rtel = 1e-6"), 19, "unknown key `rtel`", Some("`rtol`")),
            (fig4_with("seed = 8", "seed = 8.5"), 13, "found the float 8.5, expected a whole number", None),
            (fig4_with("[3, 4]]", "[3, 4]"), 44, "array opened here and never closed", None),
            (fig4_with("\"dopri5\"", "\"dopri4\""), 18, "found \"dopri4\", expected one of", Some("\"dopri5\"")),
            (fig4_with("a = 10.0", "a = -10.0"), 32, "found -10, expected a number > 0", None),
            (fig4_with("velocity = [1.0, 1.0]", "velocity = [1.0, 1,0]"), 39, "found 3 numbers, expected 2", None),
        ];
        for (text, line, says, hint) in cases {
            let v = validate(&text, "f.toml", &ValidateOptions::default());
            assert_eq!(v.diagnostics.len(), 1, "{says}: {:#?}", v.diagnostics);
            let d = &v.diagnostics[0];
            assert_eq!((d.severity, d.line()), (Severity::Error, Some(line)), "{d}");
            assert!(d.message.contains(says), "{d}");
            assert_eq!(d.suggestion.as_deref(), hint, "{d}");
            assert!(v.scenario.is_none() && v.built.is_none());
        }
    }

    #[test]
    fn a_syntax_error_is_reported_once_with_its_line_quoted() {
        let text = fig4_with("[3, 4]]", "[3, 4]");
        let v = validate(&text, "f.toml", &ValidateOptions::default());
        let shown = v.diagnostics[0].to_string();
        let want = "error: f.toml:44:9: TOML syntax: found an array opened here and never closed, expected a `]` before line 46\n   |\n44 | edges = [[1, 2], [1, 3], [1, 4], [2, 4], [3, 4]\n   |         ^";
        assert_eq!(shown, want);
        assert_eq!(v.diagnostics.len(), 1);
    }

    #[test]
    fn a_valid_scenario_hands_on_the_model_it_built() {
        let text = crate::presets::find("hierarchy-3d").unwrap().toml;
        let v = validate(text, "preset hierarchy-3d", &ValidateOptions::default()).into_result().unwrap();
        let BuiltModel::D3(built) = v.built else { panic!("a 3-D scenario") };
        let again = v.scenario.build::<3>().unwrap();
        assert_eq!(built.y0, again.y0);
        assert_eq!(built.model.n(), 12);
        assert_eq!(built.model.topology.switches(), again.model.topology.switches());
    }

    #[test]
    fn the_rules_between_keys_are_reported_by_the_validator_and_the_builder_alike() {
        let text = fig4_with("output_dt = 0.01", "output_dt = 60.0");
        let v = validate(&text, "f.toml", &ValidateOptions::default());
        assert_eq!(v.diagnostics.len(), 1);
        assert_eq!(
            v.diagnostics[0].to_string(),
            "error: f.toml:17:13: sim.output_dt: found 60, expected at most sim.t_end = 50"
        );
        let s = Scenario::parse(&text, "f.toml").unwrap();
        let e = s.build::<2>().err().unwrap();
        assert_eq!(e.to_string(), "f.toml: sim.output_dt: found 60, expected at most sim.t_end = 50");
    }
}
