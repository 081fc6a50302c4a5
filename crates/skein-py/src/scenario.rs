//! # `Scenario`: a scenario file, validated
//!
//! A [`Scenario`] holds the text of a scenario file (TOML, format v1,
//! `docs/keys.md`) that passed `skein validate`'s checks, where it came from
//! (a path, `preset NAME` or a string) and the typed scenario. Edits take
//! the key paths of `skein sweep --param` (`gains.a`, `comm.intra.rate`,
//! `alliances.0.offset`) and are validated as a file is; every problem
//! raises `ScenarioError` with its [`Diagnostic`]s.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use skein_scenario::keypath::{check_key_path, display_key_path, parse_key_path, set_path};
use skein_scenario::{BuiltModel, Severity, ValidateOptions, presets as builtin, validate};

use crate::ScenarioError;
use crate::convert::to_toml;

/// One problem of a scenario: severity, file, key path, 1-based line and
/// column (None where the text gives none), message, what was found and
/// what is expected (the two halves of the message), and a "did you mean".
#[pyclass(frozen, get_all, module = "skein_swarm")]
#[derive(Clone)]
pub struct Diagnostic {
    /// `"error"` or `"warning"`.
    pub severity: &'static str,
    /// The file, `preset NAME` or `<string>`.
    pub file: String,
    /// Key path (`potential.d_a`, `agents[3].position`), `""` for the file.
    pub key: String,
    /// 1-based line of the value.
    pub line: Option<usize>,
    /// 1-based column of the value.
    pub column: Option<usize>,
    /// What was found and what is expected.
    pub message: String,
    /// The message's `found …` part.
    pub found: Option<String>,
    /// The message's `expected …` part.
    pub expected: Option<String>,
    /// The likely intended spelling.
    pub suggestion: Option<String>,
    text: String,
}

impl From<&skein_scenario::Diagnostic> for Diagnostic {
    fn from(d: &skein_scenario::Diagnostic) -> Self {
        Self {
            severity: match d.severity {
                Severity::Error => "error",
                Severity::Warning => "warning",
            },
            file: d.file.clone(),
            key: d.key.clone(),
            line: d.line(),
            column: d.column(),
            message: d.message.clone(),
            found: d.found().map(str::to_string),
            expected: d.expected().map(str::to_string),
            suggestion: d.suggestion.clone(),
            text: d.to_string(),
        }
    }
}

#[pymethods]
impl Diagnostic {
    fn __repr__(&self) -> String {
        format!(
            "Diagnostic(severity={:?}, key={:?}, line={}, found={}, expected={})",
            self.severity,
            self.key,
            self.line.map_or("None".into(), |l| l.to_string()),
            self.found.as_ref().map_or("None".into(), |f| format!("{f:?}")),
            self.expected.as_ref().map_or("None".into(), |e| format!("{e:?}")),
        )
    }

    fn __str__(&self) -> String {
        self.text.clone()
    }
}

/// `ScenarioError` carrying the listed diagnostics of `e`, with one line per
/// error (and `and N more errors` beyond the listed ones) as its message.
pub fn scenario_error(py: Python<'_>, e: &skein_scenario::ScenarioError) -> PyErr {
    let err = ScenarioError::new_err(e.to_string());
    let list: Vec<Diagnostic> = e.diagnostics.iter().map(Diagnostic::from).collect();
    if let Err(e) = list.into_pyobject(py).and_then(|l| err.value(py).setattr("diagnostics", l)) {
        return e;
    }
    err
}

/// The validated scenario of `text` with `seed` (None: the file's), and its model.
pub fn validated(
    py: Python<'_>,
    text: &str,
    origin: &str,
    seed: Option<u64>,
) -> PyResult<(skein_scenario::Scenario, Vec<skein_scenario::Diagnostic>, BuiltModel)> {
    // Nothing is written to disk, so the output-size guard does not apply.
    let opts = ValidateOptions { strict: false, allow_large: true, seed };
    let v = py.detach(|| validate(text, origin, &opts));
    match v.into_result() {
        Ok(ok) => Ok((ok.scenario, ok.diagnostics, ok.built)),
        Err(e) => Err(scenario_error(py, &e)),
    }
}

/// A scenario: the text of a scenario file that passed validation, where it
/// came from, and its typed form. Make one with `Scenario.from_toml(path)`,
/// `Scenario.from_str(text)` or `Scenario.preset(name)`; edit with
/// `with_(**{"gains.a": 5.0})` (a new scenario) or `set("gains.a", 5.0)`
/// (in place), key paths as in `skein sweep --param`. Invalid input raises
/// `ScenarioError` (a `ValueError`) whose `diagnostics` name each key.
#[pyclass(module = "skein_swarm")]
pub struct Scenario {
    pub(crate) text: String,
    pub(crate) origin: String,
    pub(crate) parsed: skein_scenario::Scenario,
    warnings: Vec<skein_scenario::Diagnostic>,
}

impl Scenario {
    /// Validates `text` from `origin`.
    pub fn load(py: Python<'_>, text: String, origin: String) -> PyResult<Self> {
        let (parsed, warnings, _) = validated(py, &text, &origin, None)?;
        Ok(Self { text, origin, parsed, warnings })
    }

    /// The scenario with `key` set to `value` (validated as a file is).
    fn edited(&self, py: Python<'_>, edits: &[(String, Bound<'_, PyAny>)]) -> PyResult<Self> {
        let mut table: toml::Table =
            toml::from_str(&self.text).map_err(|e| PyValueError::new_err(format!("{}: {e}", self.origin)))?;
        let mut labels = Vec::new();
        for (key, value) in edits {
            let path = parse_key_path(key).and_then(|p| check_key_path(&p).map(|()| p)).map_err(|m| {
                scenario_error(
                    py,
                    &skein_scenario::ScenarioError::one(skein_scenario::Diagnostic::error(&self.origin, key, m)),
                )
            })?;
            let shown = display_key_path(&path);
            let value = to_toml(value, &shown)?;
            labels.push(format!("{shown} = {value}"));
            set_path(&mut table, &path, value).map_err(|m| {
                scenario_error(
                    py,
                    &skein_scenario::ScenarioError::one(skein_scenario::Diagnostic::error(&self.origin, &shown, m)),
                )
            })?;
        }
        let text = toml::to_string(&table).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let label = format!("{} with {}", self.origin, labels.join(", "));
        let opts = ValidateOptions { strict: false, allow_large: true, seed: None };
        let v = py.detach(|| validate(&text, &label, &opts));
        // Lines and columns would point into the edited text, which no one sees.
        let strip = |d: &skein_scenario::Diagnostic| skein_scenario::Diagnostic {
            position: None,
            source_line: None,
            ..d.clone()
        };
        match v.into_result() {
            Ok(ok) => Ok(Self {
                text,
                origin: self.origin.clone(),
                parsed: ok.scenario,
                warnings: ok.diagnostics.iter().map(strip).collect(),
            }),
            Err(e) => Err(scenario_error(
                py,
                &skein_scenario::ScenarioError { diagnostics: e.diagnostics.iter().map(strip).collect(), ..e },
            )),
        }
    }
}

#[pymethods]
impl Scenario {
    /// Reads and validates the scenario file at `path`.
    #[staticmethod]
    fn from_toml(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        let origin = path.display().to_string();
        let text =
            skein_scenario::syntax::decode(std::fs::read(&path)?, &origin).map_err(|e| scenario_error(py, &e))?;
        Self::load(py, text, origin)
    }

    /// Validates the scenario `text`; `origin` names it in diagnostics.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>".to_string()))]
    fn from_str(py: Python<'_>, text: String, origin: String) -> PyResult<Self> {
        Self::load(py, text, origin)
    }

    /// The built-in scenario `name` (`presets()` lists them), as `skein run --preset NAME`.
    #[staticmethod]
    fn preset(py: Python<'_>, name: &str) -> PyResult<Self> {
        let p = builtin::lookup(name).map_err(|e| PyValueError::new_err(e.to_string()))?;
        Self::load(py, p.toml.to_string(), format!("preset {name}"))
    }

    /// A new scenario with each `key=value` set (key paths as in `skein sweep
    /// --param`; `gains__a=5` is `gains.a`), validated as a file is.
    #[pyo3(signature = (**edits))]
    fn with_(&self, py: Python<'_>, edits: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let edits: Vec<(String, Bound<'_, PyAny>)> = match edits {
            Some(d) => {
                d.iter().map(|(k, v)| Ok((k.extract::<String>()?.replace("__", "."), v))).collect::<PyResult<_>>()?
            }
            None => Vec::new(),
        };
        self.edited(py, &edits)
    }

    /// Sets `key` (a key path, as in `skein sweep --param`) to `value` in
    /// place, validated as a file is; on error the scenario is unchanged.
    fn set(&mut self, py: Python<'_>, key: String, value: Bound<'_, PyAny>) -> PyResult<()> {
        *self = self.edited(py, &[(key, value)])?;
        Ok(())
    }

    /// The scenario's TOML text (as read, or as written after edits).
    fn to_toml(&self) -> String {
        self.text.clone()
    }

    /// Every diagnostic of validating the scenario again (`strict`: the
    /// warnings as errors, as `skein validate --strict`); an empty list when
    /// there is nothing to say.
    #[pyo3(signature = (strict = false))]
    fn validate(&self, py: Python<'_>, strict: bool) -> Vec<Diagnostic> {
        let opts = ValidateOptions { strict, allow_large: true, seed: None };
        let v = py.detach(|| validate(&self.text, &self.origin, &opts));
        v.diagnostics.iter().map(Diagnostic::from).collect()
    }

    /// The warnings found when it was loaded (the connectivity assumption).
    #[getter]
    fn warnings(&self) -> Vec<Diagnostic> {
        self.warnings.iter().map(Diagnostic::from).collect()
    }

    /// Scenario name.
    #[getter]
    fn name(&self) -> String {
        self.parsed.name.clone()
    }

    /// Where it came from: a path, `preset NAME` or `<string>`.
    #[getter]
    fn origin(&self) -> String {
        self.origin.clone()
    }

    /// Dimension, 2 or 3.
    #[getter]
    fn dim(&self) -> usize {
        self.parsed.dim
    }

    /// Seed of the initial state draw.
    #[getter]
    fn seed(&self) -> u64 {
        self.parsed.seed
    }

    /// Number of agents.
    #[getter]
    fn agents(&self) -> usize {
        self.parsed.agent_count()
    }

    /// `sim.t_end`.
    #[getter]
    fn t_end(&self) -> f64 {
        self.parsed.sim.t_end
    }

    /// `sim.output_dt`.
    #[getter]
    fn output_dt(&self) -> f64 {
        self.parsed.sim.output_dt
    }

    /// SHA-256 of the text (lowercase hex), as in `summary.json`.
    #[getter]
    fn sha256(&self) -> String {
        self.parsed.sha256.clone()
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(name={:?}, origin={:?}, dim={}, agents={}, seed={})",
            self.parsed.name,
            self.origin,
            self.parsed.dim,
            self.parsed.agent_count(),
            self.parsed.seed
        )
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.text == other.text
    }

    /// Pickles as its text and origin (for process pools and clusters).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let me = slf.borrow();
        let ctor = py.get_type::<Self>().getattr("from_str")?;
        Ok((ctor, PyTuple::new(py, [me.text.clone(), me.origin.clone()])?))
    }
}

/// The built-in scenarios: name → one-line description.
#[pyfunction]
pub fn presets() -> Vec<(&'static str, &'static str)> {
    builtin::PRESETS.iter().map(|p| (p.name, p.description)).collect()
}
