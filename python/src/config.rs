//! The `config=` argument: a path to a TOML file, or a list of them layered
//! (read as `--config` reads
//! it), a dict of the same schema, or None for the documented defaults.

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::types::PyDict;

use puma_mpc::config::{self, Config, ConfigError, EffectiveConfig};

use crate::convert::{toml_to_py, toml_value, value_error};
use crate::errors::config_error;

/// What errors call a configuration given as a dict.
pub const DICT_ORIGIN: &str = "config dict";

/// A configuration as given, not yet validated.
pub struct ConfigArg {
    /// The parsed configuration.
    pub config: Config,
    /// Where it came from, for errors (`defaults`, the file, `config dict`).
    pub origin: String,
}

/// Reads the `config=` argument.
pub fn config_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<ConfigArg> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(ConfigArg {
            config: Config::default(),
            origin: "defaults".into(),
        });
    };
    if let Ok(dict) = obj.cast::<PyDict>() {
        let value = toml_value(dict.as_any(), "")?;
        let table = match value {
            Some(toml::Value::Table(t)) => t,
            _ => toml::Table::new(),
        };
        let text =
            toml::to_string(&table).map_err(|e| value_error(format!("{DICT_ORIGIN}: {e}")))?;
        let config = config::parse(&text, DICT_ORIGIN).map_err(|e| dict_error(e, &text))?;
        return Ok(ConfigArg {
            config,
            origin: DICT_ORIGIN.into(),
        });
    }
    // A list of paths: layered as repeated `--config` flags are.
    if let Ok(paths) = obj.extract::<Vec<PathBuf>>() {
        let (config, origin) = config::load_layered(&paths).map_err(config_error)?;
        return Ok(ConfigArg { config, origin });
    }
    let path: PathBuf = obj.extract().map_err(|_| {
        value_error(format!(
            "config: expected a path, a dict or None, got a {}",
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default()
        ))
    })?;
    let config = config::load(&path).map_err(config_error)?;
    Ok(ConfigArg {
        config,
        origin: path.display().to_string(),
    })
}

/// A parse error of the TOML written from a dict, told by the dotted key
/// it is at rather than by a line of text the user never saw.
fn dict_error(e: ConfigError, text: &str) -> PyErr {
    match &e {
        ConfigError::Parse { line, reason, .. } => {
            let key = key_at_line(text, *line);
            if key.is_empty() {
                value_error(format!("{DICT_ORIGIN}: {reason}"))
            } else {
                value_error(format!("{DICT_ORIGIN}: `{key}`: {reason}"))
            }
        }
        _ => config_error(e),
    }
}

/// The dotted key that line `line` (1-based) of TOML `text` sets or opens.
fn key_at_line(text: &str, line: usize) -> String {
    let mut table = String::new();
    for (i, l) in text.lines().enumerate() {
        let l = l.trim();
        if l.starts_with('[') {
            table = l.trim_matches(|c| c == '[' || c == ']').trim().to_string();
            if i + 1 == line {
                return table;
            }
        } else if i + 1 == line {
            let key = l.split('=').next().unwrap_or("").trim().trim_matches('"');
            return if table.is_empty() {
                key.to_string()
            } else {
                format!("{table}.{key}")
            };
        }
    }
    table
}

/// The effective configuration of a controller alone (no reference): the
/// duration, which only a run needs, resolved against a reference of one
/// sample.
pub fn controller_config(arg: ConfigArg) -> PyResult<EffectiveConfig> {
    let h = arg.config.run.h;
    config::validate(&arg.config, &arg.origin).map_err(config_error)?;
    EffectiveConfig::new(arg.config, h, &arg.origin).map_err(config_error)
}

/// An effective configuration as a dict (as `config.toml` reads back
/// with `tomllib`: absent optional fields left out, infinite bounds as
/// `inf`).
pub fn config_dict<'py>(py: Python<'py>, c: &EffectiveConfig) -> PyResult<Bound<'py, PyAny>> {
    let value = toml::Value::try_from(c.config())
        .map_err(|e| value_error(format!("the configuration as TOML: {e}")))?;
    toml_to_py(py, &value)
}
