//! # Python values to TOML values
//!
//! `Scenario.set(key, value)` takes Python values: `bool`, `int`, `float`,
//! `str`, sequences and mappings of them (and numpy scalars and arrays,
//! through `tolist()`), converted here into the TOML values the key-path
//! setter of `skein sweep` takes.

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

/// `value` as a TOML value; `key` names it in the error.
pub fn to_toml(value: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    if value.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(value.extract()?));
    }
    if value.is_instance_of::<PyInt>() {
        return match value.extract::<i64>() {
            Ok(i) => Ok(toml::Value::Integer(i)),
            Err(_) => {
                Err(PyTypeError::new_err(format!("{key}: found the integer {value}, expected one in the 64-bit range")))
            }
        };
    }
    if value.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(value.extract()?));
    }
    if value.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(value.extract()?));
    }
    if let Ok(d) = value.cast::<PyDict>() {
        let mut table = toml::Table::new();
        for (k, v) in d.iter() {
            let name: String = k
                .extract()
                .map_err(|_| PyTypeError::new_err(format!("{key}: table keys must be strings, found {k}")))?;
            let item = to_toml(&v, &format!("{key}.{name}"))?;
            table.insert(name, item);
        }
        return Ok(toml::Value::Table(table));
    }
    if value.is_instance_of::<PyList>() || value.is_instance_of::<PyTuple>() {
        let items: Vec<toml::Value> = value
            .try_iter()?
            .enumerate()
            .map(|(k, v)| to_toml(&v?, &format!("{key}[{k}]")))
            .collect::<PyResult<_>>()?;
        return Ok(toml::Value::Array(items));
    }
    // numpy scalars and arrays: their Python equivalents.
    if value.hasattr("tolist")? {
        let plain = value.call_method0("tolist")?;
        if !plain.is(value) {
            return to_toml(&plain, key);
        }
    }
    Err(PyTypeError::new_err(format!(
        "{key}: found a value of type {}, expected bool, int, float, str, or a list or dict of them",
        value.get_type().name()?
    )))
}
