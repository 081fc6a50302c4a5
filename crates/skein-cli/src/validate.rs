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
//!    §4.2, MODEL.md §1–2: every agent has a path to an AA), a warning that
//!    `strict` turns into an error.

use std::collections::HashMap;
use std::fmt;
use std::ops::Range;

use skein_core::Vector;
use toml::de::{DeTable, DeValue};

use crate::scenario::{InitialState, MAX_AGENTS, Scenario};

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
}

impl fmt::Display for Diagnostic {
    /// `error: FILE:LINE:COL: KEY: MESSAGE`, leaving out what is unknown.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sev = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        write!(f, "{sev}: {}", self.file)?;
        if let Some((line, col)) = self.position {
            write!(f, ":{line}:{col}")?;
        }
        if !self.key.is_empty() {
            write!(f, ": {}", self.key)?;
        }
        write!(f, ": {}", self.message)
    }
}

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
#[derive(Debug)]
pub struct Validation {
    /// Every problem found, in file order.
    pub diagnostics: Vec<Diagnostic>,
    /// The scenario (seed applied), when there is no error.
    pub scenario: Option<Scenario>,
}

impl Validation {
    /// Number of errors.
    pub fn errors(&self) -> usize {
        self.diagnostics.iter().filter(|d| d.severity == Severity::Error).count()
    }

    /// Number of warnings.
    pub fn warnings(&self) -> usize {
        self.diagnostics.len() - self.errors()
    }
}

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
    let mut ctx = Ctx { origin, text, spans: HashMap::new(), out: Vec::new(), dropped: Vec::new(), skip_typed: false };
    let scenario = ctx.run(opts);
    let Ctx { mut out, .. } = ctx;
    if opts.strict {
        for d in &mut out {
            d.severity = Severity::Error;
        }
    }
    // File order; the problems without a position last.
    out.sort_by_key(|d| d.position.unwrap_or((usize::MAX, usize::MAX)));
    let ok = !out.iter().any(|d| d.severity == Severity::Error);
    Validation { diagnostics: out, scenario: scenario.filter(|_| ok) }
}

struct Ctx<'a> {
    origin: &'a str,
    text: &'a str,
    /// Key path → byte span of its value (or table header).
    spans: HashMap<String, Range<usize>>,
    out: Vec<Diagnostic>,
    /// Keys whose values serde cannot take; left out of the typed pass.
    dropped: Vec<String>,
    /// A bad value that cannot be left out: no typed pass.
    skip_typed: bool,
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

    fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        let before = &self.text.as_bytes()[..offset];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let start = before.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1);
        let col = String::from_utf8_lossy(&before[start..]).chars().count() + 1;
        (line, col)
    }

    /// The position of `key`, or of the nearest enclosing key the file has.
    fn position_of(&self, key: &str) -> Option<(usize, usize)> {
        let mut k = key;
        loop {
            if let Some(span) = self.spans.get(k) {
                return Some(self.line_col(span.start));
            }
            let cut = k.rfind(['.', '['])?;
            k = &k[..cut];
        }
    }

    fn push(&mut self, severity: Severity, key: &str, position: Option<(usize, usize)>, message: String) {
        self.out.push(Diagnostic { severity, file: self.origin.to_string(), key: key.to_string(), position, message });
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
        self.out.iter().any(|d| d.severity == Severity::Error)
    }

    fn run(&mut self, opts: &ValidateOptions) -> Option<Scenario> {
        let (root, syntax) = DeTable::parse_recoverable(self.text);
        if !syntax.is_empty() {
            for e in syntax {
                let pos = e.span().map(|s| self.line_col(s.start));
                self.push(Severity::Error, "", pos, format!("TOML syntax: {}", e.message()));
            }
            return None;
        }
        let root = root.into_inner();
        let dim = self.check_dim(&root);
        self.check_table(&root, SCENARIO, "", dim);
        if self.skip_typed {
            return None;
        }
        let mut s: Scenario = match self.typed_without_dropped() {
            Ok(s) => s,
            Err(e) => {
                // The schema pass has said why, unless it missed something.
                if !self.has_errors() {
                    let pos = e.span().map(|s| self.line_col(s.start));
                    self.push(Severity::Error, "", pos, e.message().to_string());
                }
                return None;
            }
        };
        s.origin = self.origin.to_string();
        s.sha256 = crate::scenario::sha256_hex(self.text);
        if let Some(seed) = opts.seed {
            s.seed = seed;
        }
        match dim {
            Some(2) => self.check_scenario::<2>(&s, opts),
            Some(3) => self.check_scenario::<3>(&s, opts),
            _ => {}
        }
        Some(s)
    }

    fn check_dim(&mut self, root: &DeTable<'_>) -> Option<usize> {
        let (_, v) = root.iter().find(|(k, _)| k.get_ref() == "dim")?;
        match v.get_ref() {
            DeValue::Integer(i) if matches!(i.as_str(), "2" | "3") && i.radix() == 10 => i.as_str().parse().ok(),
            DeValue::Integer(i) => {
                self.spans.insert("dim".into(), v.span());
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
            self.spans.insert(key.clone(), v.span());
            match fields.iter().find(|f| f.name == name) {
                Some(f) => self.check_value(v.get_ref(), &f.kind, &key, dim),
                None => {
                    let pos = Some(self.line_col(k.span().start));
                    self.drop_key(&key);
                    self.push(Severity::Error, &key, pos, unknown_key(name, fields, path));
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
            self.spans.insert(ik.clone(), x.span());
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
                DeValue::Integer(_) => {}
                _ => self.type_error(key, v, kind, dim),
            },
            Kind::Dim => {
                if !matches!(v, DeValue::Integer(_)) {
                    self.type_error(key, v, kind, dim)
                }
            }
            Kind::Num(bound) => {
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
                    let hint = suggest(s, options).map(|s| format!("; did you mean \"{s}\"?")).unwrap_or_default();
                    self.drop_key(key);
                    self.error(key, format!("found \"{s}\", expected one of {}{hint}", quoted(options)));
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
                    self.spans.insert(ik.clone(), item.span());
                    self.check_value(item.get_ref(), &Kind::Num(Bound::Any), &ik, dim);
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
                    self.spans.insert(ik.clone(), item.span());
                    self.check_value(item.get_ref(), &Kind::Vector, &ik, dim);
                }
            }
            Kind::Points => self.check_items(key, v, kind, dim, &Kind::Vector),
            Kind::Windows => {
                let DeValue::Array(a) = v else { return self.type_error(key, v, kind, dim) };
                for (k, item) in a.iter().enumerate() {
                    let ik = format!("{key}[{k}]");
                    self.spans.insert(ik.clone(), item.span());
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
            Kind::Edges => {
                let DeValue::Array(a) = v else { return self.type_error(key, v, kind, dim) };
                for (k, item) in a.iter().enumerate() {
                    let ik = format!("{key}[{k}]");
                    self.spans.insert(ik.clone(), item.span());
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
                    self.spans.insert(ik.clone(), item.span());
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

    fn check_scenario<const D: usize>(&mut self, s: &Scenario, opts: &ValidateOptions) {
        let before = self.out.len();
        self.check_sim_and_potential(s);
        self.check_agents(s);
        self.check_leader::<D>(s);
        let n = s.agent_count();
        self.check_topology(s, n);
        self.check_alliances(s, n);
        self.check_obstacles::<D>(s);
        self.check_output(s);
        self.check_comm(s);
        let size_ok = self.check_size::<D>(s, n, opts);
        if size_ok && n <= MAX_AGENTS {
            // Errors of its own (vectors, boxes, ids) are reported above.
            if let Ok(init) = s.initial_state::<D>() {
                self.check_initial_state(s, &init);
            }
        }
        if self.out.len() > before || self.has_errors() {
            return;
        }
        // ---- pass 3: the model ----
        let built = match s.build::<D>() {
            Ok(b) => b,
            Err(e) => {
                let msg = format!("{e:#}");
                let msg = msg.strip_prefix(&format!("{}: ", s.origin)).unwrap_or(&msg).to_string();
                return self.error("", msg);
            }
        };
        let mut model = built.model;
        let n = model.n();
        let proximity = s.topology.mode == crate::scenario::TopologyModeKey::Proximity;
        if proximity && n > CONNECTIVITY_MAX_PROXIMITY {
            return self.warning(
                "topology",
                format!(
                    "the connectivity at t0 was not checked: {n} agents in proximity mode (checked up to {CONNECTIVITY_MAX_PROXIMITY})"
                ),
            );
        }
        model.resample_topology(&built.y0);
        let cut = model.topology.cut_off_from(|i| model.structure.is_aa(i));
        if !cut.is_empty() {
            let ids = id_list(&cut);
            let chain = if proximity { "neighbours closer than topology.r_nb" } else { "topology.edges" };
            self.warning(
                "topology",
                format!(
                    "the connectivity assumption fails at t0: {} {ids} {} no path to an AA; expected a chain of {chain} from every agent to an AA (paper §4.2, MODEL.md §1–2); --strict makes this an error",
                    if cut.len() == 1 { "agent" } else { "agents" },
                    if cut.len() == 1 { "has" } else { "have" },
                ),
            );
        }
    }

    fn check_sim_and_potential(&mut self, s: &Scenario) {
        let sim = &s.sim;
        if sim.t_end > 0.0 && sim.output_dt > sim.t_end {
            self.error("sim.output_dt", format!("found {}, expected at most sim.t_end = {}", sim.output_dt, sim.t_end));
        }
        let p = &s.potential;
        if p.d_safe.is_finite() && p.d_a.is_finite() && p.d_safe >= p.d_a {
            self.error("potential.d_safe", format!("found {}, expected less than potential.d_a = {}", p.d_safe, p.d_a));
        }
        if p.d_a.is_finite() && p.range.is_finite() && p.d_a >= p.range {
            self.error("potential.d_a", format!("found {}, expected less than potential.range = {}", p.d_a, p.range));
        }
        // The bump must start beyond the collision cap: h ‖range‖_σ > r_0 + ε (r_1 − r_0).
        let ordered = 0.0 <= p.d_safe && p.d_safe < p.d_a && p.d_a < p.range && p.range.is_finite();
        if ordered && p.sigma > 0.0 && p.sigma.is_finite() && p.collision_cap > 0.0 && p.collision_cap < 1.0 {
            let norm = |x: f64| skein_core::sigma::sigma_norm_of_length(x, p.sigma);
            let (r0, r1, r2) = (norm(p.d_safe), norm(p.d_a), norm(p.range));
            let cap = r0 + p.collision_cap * (r1 - r0);
            if p.h > 0.0 && p.h < 1.0 && p.h * r2 <= cap {
                self.error(
                    "potential.h",
                    format!(
                        "found {}, expected more than {:.4}: the bump must start beyond the collision cap, h·‖range‖_σ > ‖d_safe‖_σ + collision_cap·(‖d_a‖_σ − ‖d_safe‖_σ) = {cap:.4}",
                        p.h,
                        cap / r2
                    ),
                );
            }
        }
    }

    fn check_output(&mut self, s: &Scenario) {
        if s.output.row_group_rows == 0 {
            self.error("output.row_group_rows", "found 0, expected a whole number ≥ 1".into());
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
            crate::scenario::TopologyModeKey::Fixed => {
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
            crate::scenario::TopologyModeKey::Proximity => {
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
        if !ok || lead.mission_key() == crate::scenario::MissionKey::Constant {
            return;
        }
        let built = lead.start::<D>(&mut skein_core::initial::Uniform::new(s.seed)).and_then(|x0| lead.leader::<D>(x0));
        if let Err(e) = built {
            match e.downcast_ref::<crate::scenario::KeyProblem>() {
                Some(p) => self.error(&p.key.clone(), p.message.clone()),
                None => self.error("leader", format!("{e:#}")),
            }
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
                skein_core::ModelError::Comm { key, .. } if self.out.iter().any(|d| d.key == key) => {}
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
                let key = if self.spans.contains_key(&key) { key } else { "comm.staleness".to_string() };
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

/// "found an unknown key `name`, expected one of … in [path]; did you mean …?"
fn unknown_key(name: &str, fields: &[Field], path: &str) -> String {
    let names: Vec<&str> = fields.iter().map(|f| f.name).collect();
    let hint = suggest(name, &names).map(|s| format!("; did you mean `{s}`?")).unwrap_or_default();
    let within = if path.is_empty() { "at the top level".to_string() } else { format!("in [{path}]") };
    format!("found an unknown key `{name}`, expected one of {} {within}{hint}", names.join(", "))
}

// ---- key paths (`skein sweep --param`) ---------------------------------------

/// One step of a key path: a key of a table or an index into an array.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PathSegment {
    /// A key of a table.
    Key(String),
    /// An element of an array (0-based).
    Index(usize),
}

/// Parses a key path: keys separated by dots, an array index as a number
/// (`alliances.0.offset`) or in brackets as the diagnostics write it
/// (`alliances[0].offset`).
pub fn parse_key_path(path: &str) -> Result<Vec<PathSegment>, String> {
    let dotted = path.replace('[', ".").replace(']', "");
    if path.trim().is_empty() {
        return Err("found an empty key path, expected a key such as gains.a".into());
    }
    dotted
        .split('.')
        .map(|part| match part {
            "" => Err(format!("found an empty key in {path:?}, expected keys separated by single dots")),
            p if p.bytes().all(|b| b.is_ascii_digit()) => {
                p.parse().map(PathSegment::Index).map_err(|_| format!("found the index {p} in {path:?}, too large"))
            }
            p => Ok(PathSegment::Key(p.to_string())),
        })
        .collect()
}

/// A key path as the diagnostics write it: `alliances[0].offset`.
pub fn display_key_path(path: &[PathSegment]) -> String {
    let mut s = String::new();
    for seg in path {
        match seg {
            PathSegment::Key(k) if s.is_empty() => s.push_str(k),
            PathSegment::Key(k) => {
                s.push('.');
                s.push_str(k);
            }
            PathSegment::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// Where a key path stands in the schema.
#[derive(Clone, Copy)]
enum Node {
    Table(&'static [Field]),
    Tables(&'static [Field]),
    Leaf(&'static Kind),
}

/// Checks a key path against the scenario schema of the validator: every
/// key must be one the file format knows at that place (a missing optional
/// key is fine), every index must be into an array. The value it will hold
/// is checked later, by [`validate`] on the edited scenario.
pub fn check_key_path(path: &[PathSegment]) -> Result<(), String> {
    const NUMBER: Kind = Kind::Num(Bound::Any);
    const INT: Kind = Kind::Int;
    const VECTOR: Kind = Kind::Vector;
    const IDS: Kind = Kind::Ids;
    let node = |kind: &'static Kind| match kind {
        Kind::Table(f) => Node::Table(f),
        Kind::Tables(f) => Node::Tables(f),
        k => Node::Leaf(k),
    };
    let mut at = Node::Table(SCENARIO);
    for (k, seg) in path.iter().enumerate() {
        let here = display_key_path(&path[..k]);
        at = match (at, seg) {
            (Node::Table(fields), PathSegment::Key(name)) => match fields.iter().find(|f| f.name == name) {
                Some(f) => node(&f.kind),
                None => return Err(unknown_key(name, fields, &here)),
            },
            (Node::Tables(fields), PathSegment::Index(_)) => Node::Table(fields),
            (Node::Leaf(Kind::Vector), PathSegment::Index(_)) => Node::Leaf(&NUMBER),
            (Node::Leaf(Kind::Box), PathSegment::Index(_)) => Node::Leaf(&VECTOR),
            (Node::Leaf(Kind::Ids), PathSegment::Index(_)) => Node::Leaf(&INT),
            (Node::Leaf(Kind::Edges), PathSegment::Index(_)) => Node::Leaf(&IDS),
            (at, seg) => {
                let holds = match at {
                    Node::Table(_) => "a table".to_string(),
                    Node::Tables(_) => "an array of tables".to_string(),
                    Node::Leaf(kind) => kind.expected(None),
                };
                let found = match seg {
                    PathSegment::Key(name) => format!("the key `{name}`"),
                    PathSegment::Index(i) => format!("the index {i}"),
                };
                if k == 0 {
                    return Err(format!("found {found} at the top level, expected a key"));
                }
                let expected = match at {
                    Node::Table(_) => "a key of it",
                    Node::Tables(_) => "an index into it",
                    Node::Leaf(_) => "the path to end there",
                };
                return Err(format!("found {found} after `{here}`, which holds {holds}, expected {expected}"));
            }
        };
    }
    Ok(())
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

fn quoted(options: &[&str]) -> String {
    options.iter().map(|o| format!("\"{o}\"")).collect::<Vec<_>>().join(", ")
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

/// The closest of `options` to `word` by edit distance (Damerau–Levenshtein),
/// if it is close enough to be a typo: at most 1 edit for words of up to 4
/// characters, else at most a third of the word.
fn suggest<'o>(word: &str, options: &[&'o str]) -> Option<&'o str> {
    let limit = (word.chars().count() / 3).max(1);
    options
        .iter()
        .map(|o| (strsim::damerau_levenshtein(word, o), *o))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, o)| o)
}

// ---- the schema -----------------------------------------------------------

/// One-key bounds on a number.
#[derive(Debug, Clone, Copy)]
enum Bound {
    Any,
    Positive,
    NonNegative,
    /// In the open interval (0, 1).
    Open01,
    /// In the closed interval [0, 1].
    Unit,
    /// `> 0`, and `inf` is allowed.
    PositiveOrInf,
}

impl Bound {
    fn holds(self, x: f64) -> bool {
        match self {
            Bound::Any => true,
            Bound::Positive => x > 0.0,
            Bound::NonNegative => x >= 0.0,
            Bound::Open01 => x > 0.0 && x < 1.0,
            Bound::Unit => (0.0..=1.0).contains(&x),
            Bound::PositiveOrInf => x > 0.0,
        }
    }

    fn allows_inf(self) -> bool {
        matches!(self, Bound::PositiveOrInf)
    }

    /// [`Bound::text`] after a space, or nothing.
    fn suffix(self) -> String {
        if let Bound::Any = self { String::new() } else { format!(" {}", self.text()) }
    }

    fn text(self) -> &'static str {
        match self {
            Bound::Any => "",
            Bound::Positive => "> 0",
            Bound::NonNegative => "≥ 0",
            Bound::Open01 => "in (0, 1)",
            Bound::Unit => "in [0, 1]",
            Bound::PositiveOrInf => "> 0 (or inf)",
        }
    }
}

/// What a key holds.
#[derive(Clone, Copy)]
enum Kind {
    /// A whole number ≥ 0.
    Int,
    /// `dim`: 2 or 3 (the value is checked by `check_dim`, the type here).
    Dim,
    /// A number (integer or float), finite, within a bound.
    Num(Bound),
    /// One of the strings.
    Choice(&'static [&'static str]),
    /// Any string.
    Text,
    /// `true` or `false`.
    Bool,
    /// `dim` numbers.
    Vector,
    /// `[[min…], [max…]]`.
    Box,
    /// `[[…], [… ], …]`: points of `dim` numbers each.
    Points,
    /// Time windows `[[t0, t1], …]`.
    Windows,
    /// Agent ids.
    Ids,
    /// `[[i, j], …]`.
    Edges,
    /// A table.
    Table(&'static [Field]),
    /// An array of tables.
    Tables(&'static [Field]),
}

impl Kind {
    fn expected(&self, dim: Option<usize>) -> String {
        let d = dim.map_or_else(|| "dim".to_string(), |d| d.to_string());
        match self {
            Kind::Int => "a whole number ≥ 0".into(),
            Kind::Dim => "2 or 3".into(),
            Kind::Num(Bound::Any) => "a number".into(),
            Kind::Num(b) => format!("a number {}", b.text()),
            Kind::Choice(o) => format!("one of {}", quoted(o)),
            Kind::Text => "a string".into(),
            Kind::Bool => "true or false".into(),
            Kind::Vector => format!("an array of {d} numbers"),
            Kind::Box => format!("a box [[min…], [max…]] of two arrays of {d} numbers"),
            Kind::Points => format!("an array of points, each an array of {d} numbers"),
            Kind::Windows => "an array of windows [[t0, t1], …]".into(),
            Kind::Ids => "an array of agent ids".into(),
            Kind::Edges => "an array of edges [[i, j], …]".into(),
            Kind::Table(_) => "a table".into(),
            Kind::Tables(_) => "an array of tables".into(),
        }
    }
}

#[derive(Clone, Copy)]
struct Field {
    name: &'static str,
    kind: Kind,
    required: bool,
}

const fn req(name: &'static str, kind: Kind) -> Field {
    Field { name, kind, required: true }
}

const fn opt(name: &'static str, kind: Kind) -> Field {
    Field { name, kind, required: false }
}

const POS: Kind = Kind::Num(Bound::Positive);

const SIM: &[Field] = &[
    req("t_end", POS),
    req("output_dt", POS),
    opt("integrator", Kind::Choice(&["dopri5", "rk4", "semi-implicit-euler"])),
    opt("rtol", POS),
    opt("atol", POS),
    opt("dt", POS),
    opt("neighbor_search", Kind::Choice(&["auto", "verlet", "grid", "all-pairs"])),
    opt("verlet_skin", POS),
];

const POTENTIAL: &[Field] = &[
    opt("k", POS),
    opt("sigma", POS),
    opt("h", Kind::Num(Bound::Open01)),
    opt("d_safe", Kind::Num(Bound::NonNegative)),
    opt("d_a", POS),
    opt("range", POS),
    opt("between_alliances", Kind::Choice(&["repulsive", "full"])),
    opt("collision_cap", Kind::Num(Bound::Open01)),
    opt("k_obstacle", POS),
    opt("obstacle_model", Kind::Choice(&["rings", "literal"])),
];

const GAINS: &[Field] =
    &[opt("a", POS), opt("b", POS), opt("k_l", POS), opt("leader_potential", Kind::Choice(&["sigma", "quadratic"]))];

const LEADER: &[Field] = &[
    opt("mission", Kind::Choice(&["constant", "waypoints", "circle", "lemniscate"])),
    opt("position", Kind::Vector),
    opt("position_box", Kind::Box),
    opt("velocity", Kind::Vector),
    opt("acceleration", Kind::Vector),
    opt("waypoints", Kind::Points),
    opt("speed", POS),
    opt("max_acceleration", POS),
    opt("center", Kind::Vector),
    opt("radius", POS),
    opt("direction", Kind::Choice(&["counterclockwise", "clockwise"])),
    opt("start_angle", Kind::Num(Bound::Any)),
    opt("size", POS),
    opt("period", POS),
];

const TOPOLOGY: &[Field] = &[
    req("mode", Kind::Choice(&["fixed", "proximity"])),
    opt("edges", Kind::Edges),
    opt("r_s", POS),
    opt("r_nb", POS),
    opt("r_a", POS),
    opt("dwell", POS),
    opt("within_alliance", Kind::Bool),
    opt("crossings", Kind::Choice(&["locate", "step-end"])),
];

const SHAPES: &[&str] = &["lattice", "line", "column", "wedge", "diamond", "circle", "custom"];

const ALLIANCE: &[Field] = &[
    req("aa", Kind::Int),
    req("members", Kind::Ids),
    opt("offset", Kind::Vector),
    opt("shape", Kind::Choice(SHAPES)),
    opt("spacing", POS),
    opt("wedge_angle", POS),
    opt("slots", Kind::Points),
];

const AGENT: &[Field] = &[
    req("id", Kind::Int),
    req("position", Kind::Vector),
    opt("velocity", Kind::Vector),
    opt("max_speed", POS),
    opt("max_acceleration", POS),
];

const FORMATION: &[Field] = &[
    opt("k_shape", POS),
    opt("frame", Kind::Choice(&["world", "heading"])),
    opt("takeover", Kind::Choice(&["nearest-anchor", "highest-degree"])),
    opt("takeover_delay", Kind::Num(Bound::NonNegative)),
];

const LIMITS: &[Field] = &[opt("max_speed", POS), opt("max_acceleration", POS), opt("speed_band", POS)];

const EVENT: &[Field] = &[
    req("t", Kind::Num(Bound::NonNegative)),
    opt("fail", Kind::Ids),
    opt("d_a", POS),
    opt("alliance", Kind::Int),
    opt("shape", Kind::Choice(SHAPES)),
    opt("spacing", POS),
    opt("wedge_angle", POS),
    opt("slots", Kind::Points),
    opt("offset", Kind::Vector),
    opt("leader", Kind::Table(LEADER)),
];

const SWARM: &[Field] = &[
    req("count", Kind::Int),
    req("position_box", Kind::Box),
    opt("velocity_box", Kind::Box),
    opt("min_spacing", POS),
    opt("alliance_size", Kind::Int),
];

const OUTPUT: &[Field] = &[
    opt("trajectory", Kind::Bool),
    opt("trajectory_agents", Kind::Int),
    opt("format", Kind::Choice(&["csv", "parquet", "both"])),
    opt("row_group_rows", Kind::Int),
];

const ANALYSIS: &[Field] = &[opt("settle_tolerance", POS), opt("aa_settle_tolerance", POS)];

const OBSTACLE: &[Field] = &[
    opt("kind", Kind::Choice(&["point", "circle", "sphere", "wall"])),
    opt("center", Kind::Vector),
    opt("radius", Kind::Num(Bound::NonNegative)),
    req("detect", POS),
    req("critical", Kind::Num(Bound::NonNegative)),
    opt("from", Kind::Vector),
    opt("to", Kind::Vector),
    opt("point", Kind::Vector),
    opt("normal", Kind::Vector),
];

const INF_OK: Kind = Kind::Num(Bound::PositiveOrInf);

const COMM_LINK: &[Field] = &[
    opt("rate", INF_OK),
    opt("latency", Kind::Num(Bound::NonNegative)),
    opt("jitter", Kind::Num(Bound::NonNegative)),
    opt("loss", Kind::Num(Bound::Unit)),
    opt("loss_start", Kind::Num(Bound::NonNegative)),
    opt("loss_range", INF_OK),
    opt("staleness", INF_OK),
    opt("outages", Kind::Windows),
];

/// `a` then `b` as one table, at compile time (`N` = both lengths).
const fn concat<const N: usize>(a: &[Field], b: &[Field]) -> [Field; N] {
    assert!(a.len() + b.len() == N);
    let mut out = [opt("", Kind::Int); N];
    let mut k = 0;
    while k < N {
        out[k] = if k < a.len() { a[k] } else { b[k - a.len()] };
        k += 1;
    }
    out
}

/// `[comm]`'s own keys; beside them, every [`COMM_LINK`] key as the tiers' default.
const COMM_OWN: &[Field] = &[
    opt("hold", Kind::Choice(&["zoh", "extrapolate"])),
    opt("sensing", Kind::Choice(&["exact", "sampled"])),
    opt("sensing_rate", POS),
    opt("phase", Kind::Choice(&["random", "aligned"])),
    opt("leader", Kind::Table(COMM_LINK)),
    opt("intra", Kind::Table(COMM_LINK)),
    opt("inter", Kind::Table(COMM_LINK)),
];

const COMM: &[Field] = &concat::<{ COMM_LINK.len() + COMM_OWN.len() }>(COMM_LINK, COMM_OWN);

const SCENARIO: &[Field] = &[
    req("name", Kind::Text),
    req("dim", Kind::Dim),
    opt("seed", Kind::Int),
    req("sim", Kind::Table(SIM)),
    opt("potential", Kind::Table(POTENTIAL)),
    opt("gains", Kind::Table(GAINS)),
    req("leader", Kind::Table(LEADER)),
    req("topology", Kind::Table(TOPOLOGY)),
    opt("alliances", Kind::Tables(ALLIANCE)),
    opt("agents", Kind::Tables(AGENT)),
    opt("swarm", Kind::Table(SWARM)),
    opt("obstacles", Kind::Tables(OBSTACLE)),
    opt("output", Kind::Table(OUTPUT)),
    opt("analysis", Kind::Table(ANALYSIS)),
    opt("formation", Kind::Table(FORMATION)),
    opt("limits", Kind::Table(LIMITS)),
    opt("events", Kind::Tables(EVENT)),
    opt("comm", Kind::Table(COMM)),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suggestions_are_typos_only() {
        assert_eq!(suggest("d_saf", &["d_safe", "d_a", "range"]), Some("d_safe"));
        assert_eq!(suggest("rangee", &["d_safe", "d_a", "range"]), Some("range"));
        assert_eq!(suggest("substeps", &["t_end", "dt", "rtol"]), None);
        assert_eq!(suggest("dopri", &["dopri5", "rk4"]), Some("dopri5"));
    }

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

    #[test]
    fn key_paths_follow_the_schema() {
        let check = |p: &str| check_key_path(&parse_key_path(p).unwrap());
        for good in [
            "gains.a",
            "potential.d_a",
            "seed",
            "topology.dwell",
            "alliances.0.offset",
            "alliances[0].offset.1",
            "analysis.settle_tolerance",
            "swarm.position_box.1.0",
            "topology.edges.2.1",
        ] {
            assert_eq!(check(good), Ok(()), "{good}");
        }
        assert_eq!(
            check("gains.aa").unwrap_err(),
            "found an unknown key `aa`, expected one of a, b, k_l, leader_potential in [gains]; did you mean `a`?"
        );
        assert!(check("sede").unwrap_err().contains("at the top level; did you mean `seed`?"));
        assert!(check("alliances[1].ofset").unwrap_err().contains("in [alliances[1]]; did you mean `offset`?"));
        assert_eq!(
            check("gains.a.b").unwrap_err(),
            "found the key `b` after `gains.a`, which holds a number > 0, expected the path to end there"
        );
        assert_eq!(
            check("gains.0").unwrap_err(),
            "found the index 0 after `gains`, which holds a table, expected a key of it"
        );
        assert_eq!(
            check("alliances.aa").unwrap_err(),
            "found the key `aa` after `alliances`, which holds an array of tables, expected an index into it"
        );
        assert_eq!(check("0").unwrap_err(), "found the index 0 at the top level, expected a key");
        assert!(parse_key_path("gains..a").unwrap_err().contains("empty key"));
        assert!(parse_key_path(" ").unwrap_err().contains("empty key path"));
        assert_eq!(display_key_path(&parse_key_path("alliances.0.offset").unwrap()), "alliances[0].offset");
    }

    #[test]
    fn line_and_column_are_one_based() {
        let text = "a = 1\nbb = 2\n";
        let ctx =
            Ctx { origin: "f", text, spans: HashMap::new(), out: Vec::new(), dropped: Vec::new(), skip_typed: false };
        assert_eq!(ctx.line_col(0), (1, 1));
        assert_eq!(ctx.line_col(6), (2, 1));
        assert_eq!(ctx.line_col(11), (2, 6));
    }
}
