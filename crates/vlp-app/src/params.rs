//! ROS 2 parameter files (`--params-file`): the `ros__parameters` of one
//! node, from its own entry and the `/**` wildcard, read with typed
//! getters whose errors name the file and the key. Paths in the file are
//! relative to it. One file may serve several nodes: another node's entry
//! is left alone, and a wildcard key that some other of vlp's nodes knows
//! is left to it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;

/// Why a parameter file, or one of its parameters, cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    /// The file cannot be read.
    #[error("cannot read {}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not YAML of a parameter file.
    #[error("{}: not a ROS 2 parameter file: {message}", file.display())]
    NotParameterFile {
        /// The file.
        file: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A node entry without its `ros__parameters` mapping.
    #[error("{}: `{node}` has no `ros__parameters:` mapping", file.display())]
    NoParameters {
        /// The file.
        file: PathBuf,
        /// The entry.
        node: String,
    },
    /// A key the node does not know.
    #[error("{}: unknown parameter `{key}` for {node} (known: {})", file.display(), known.join(", "))]
    Unknown {
        /// The file.
        file: PathBuf,
        /// The key.
        key: String,
        /// The node's full name.
        node: String,
        /// The keys it knows.
        known: Vec<String>,
    },
    /// A value of the wrong kind.
    #[error("{file}: parameter `{key}` is {value}, not {expected}")]
    WrongType {
        /// The file, as given.
        file: String,
        /// The key.
        key: String,
        /// The value, as written.
        value: String,
        /// What it should be.
        expected: &'static str,
    },
}

/// One node's parameters from a file (none without a file).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NodeParameters {
    values: BTreeMap<String, Value>,
    dir: PathBuf,
    file: String,
}

impl NodeParameters {
    /// The parameters of node `node` in `namespace` from `file`: those
    /// under `/**` (or `**`), then those under the node's name, which win.
    /// A key the node does not know (`known`) is an error in its own entry;
    /// in the wildcard it is left alone if another of vlp's nodes knows it
    /// (`others`: a launch file's one file for all of them).
    pub fn read(
        file: Option<&Path>,
        namespace: &str,
        node: &str,
        known: &[&str],
        others: &[&str],
    ) -> Result<Self, ParamError> {
        let Some(file) = file else {
            return Ok(Self::default());
        };
        let fqn = format!("{}/{node}", namespace.trim_end_matches('/'));
        let text = std::fs::read_to_string(file).map_err(|source| ParamError::Io {
            file: file.to_path_buf(),
            source,
        })?;
        let mut values = BTreeMap::new();
        for (k, (v, wildcard)) in entries(&text, file, &fqn)? {
            if known.contains(&k.as_str()) {
                values.insert(k, v);
            } else if !(wildcard && others.contains(&k.as_str())) {
                return Err(ParamError::Unknown {
                    file: file.to_path_buf(),
                    key: k,
                    node: fqn,
                    known: known.iter().map(|s| (*s).to_owned()).collect(),
                });
            }
        }
        Ok(Self {
            values,
            dir: file.parent().map(Path::to_path_buf).unwrap_or_default(),
            file: file.display().to_string(),
        })
    }

    /// The folder the file's paths are relative to.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The file's name, for messages.
    pub fn file(&self) -> &str {
        &self.file
    }

    fn wrong(&self, key: &str, value: &Value, expected: &'static str) -> ParamError {
        ParamError::WrongType {
            file: self.file.clone(),
            key: key.to_owned(),
            value: value.to_string(),
            expected,
        }
    }

    /// A string.
    pub fn text(&self, key: &str) -> Result<Option<String>, ParamError> {
        match self.values.get(key) {
            None => Ok(None),
            Some(Value::String(v)) => Ok(Some(v.clone())),
            Some(v) => Err(self.wrong(key, v, "a string")),
        }
    }

    /// A number (integer or floating point).
    pub fn number(&self, key: &str) -> Result<Option<f64>, ParamError> {
        match self.values.get(key) {
            None => Ok(None),
            Some(v) => v.as_f64().map(Some).ok_or_else(|| self.wrong(key, v, "a number")),
        }
    }

    /// A whole number, at least 1.
    pub fn count(&self, key: &str, of_what: &'static str) -> Result<Option<u32>, ParamError> {
        match self.number(key)? {
            None => Ok(None),
            Some(v) if v.fract() == 0.0 && v >= 1.0 && v <= f64::from(u32::MAX) => Ok(Some(v as u32)),
            Some(_) => Err(self.wrong(key, &self.values[key], of_what)),
        }
    }

    /// `true` or `false`.
    pub fn flag(&self, key: &str) -> Result<Option<bool>, ParamError> {
        match self.values.get(key) {
            None => Ok(None),
            Some(Value::Bool(b)) => Ok(Some(*b)),
            Some(v) => Err(self.wrong(key, v, "true or false")),
        }
    }

    /// A path, relative to the file.
    pub fn path(&self, key: &str) -> Result<Option<PathBuf>, ParamError> {
        Ok(self.text(key)?.map(|p| self.dir.join(p)))
    }

    /// A path or a list of paths, relative to the file.
    pub fn paths(&self, key: &str) -> Result<Vec<PathBuf>, ParamError> {
        match self.values.get(key) {
            None => Ok(Vec::new()),
            Some(Value::String(p)) => Ok(vec![self.dir.join(p)]),
            Some(Value::Array(a)) => a
                .iter()
                .map(|v| {
                    v.as_str()
                        .map(|p| self.dir.join(p))
                        .ok_or_else(|| self.wrong(key, v, "a path"))
                })
                .collect(),
            Some(v) => Err(self.wrong(key, v, "a path or a list of paths")),
        }
    }

    /// Three finite numbers `[x, y, z]`.
    pub fn three(&self, key: &str) -> Result<Option<[f64; 3]>, ParamError> {
        let Some(v) = self.values.get(key) else {
            return Ok(None);
        };
        let numbers: Option<Vec<f64>> = v.as_array().and_then(|a| a.iter().map(Value::as_f64).collect());
        match numbers.as_deref().and_then(three_finite) {
            Some(xyz) => Ok(Some(xyz)),
            None => Err(self.wrong(key, v, "[x, y, z]")),
        }
    }
}

/// Exactly three finite numbers, as `[x, y, z]` (from a file or a flag).
pub fn three_finite(v: &[f64]) -> Option<[f64; 3]> {
    match v {
        &[x, y, z] if v.iter().all(|c| c.is_finite()) => Some([x, y, z]),
        _ => None,
    }
}

/// The `ros__parameters` of node `fqn` in a parameter file's text: those
/// under `/**` (or `**`) first, then those under the node's name, which
/// win; each with whether it came from the wildcard.
fn entries(text: &str, file: &Path, fqn: &str) -> Result<BTreeMap<String, (Value, bool)>, ParamError> {
    let doc: BTreeMap<String, Value> = serde_saphyr::from_str(text).map_err(|e| ParamError::NotParameterFile {
        file: file.to_path_buf(),
        message: e.to_string(),
    })?;
    let base = fqn.rsplit('/').next().unwrap_or(fqn);
    let mut out = BTreeMap::new();
    for pass in [true, false] {
        for (node, entry) in &doc {
            let wildcard = node == "/**" || node == "**";
            let ours = node == base || node == fqn || node.trim_start_matches('/') == fqn.trim_start_matches('/');
            if (pass && !wildcard) || (!pass && !ours) {
                continue;
            }
            let params =
                entry
                    .get("ros__parameters")
                    .and_then(Value::as_object)
                    .ok_or_else(|| ParamError::NoParameters {
                        file: file.to_path_buf(),
                        node: node.clone(),
                    })?;
            for (k, v) in params {
                out.insert(k.clone(), (v.clone(), pass));
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn read(text: &str, known: &[&str], others: &[&str]) -> Result<NodeParameters, ParamError> {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("p.yaml");
        std::fs::write(&file, text).unwrap();
        NodeParameters::read(Some(&file), "/", "vlp_locator", known, others)
    }

    #[test]
    fn the_node_s_entry_wins_over_the_wildcard() {
        let p = read(
            "/**:\n  ros__parameters:\n    a: 1.0\n    b: x\nvlp_locator:\n  ros__parameters:\n    a: 2.5\n",
            &["a", "b"],
            &[],
        )
        .unwrap();
        assert_eq!(p.number("a").unwrap(), Some(2.5));
        assert_eq!(p.text("b").unwrap().as_deref(), Some("x"));
        assert_eq!(p.number("c").unwrap(), None);
    }

    #[test]
    fn errors_name_the_file_and_the_key() {
        let e = read("vlp_locator:\n  ros__parameters:\n    z: 1\n", &["a"], &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("p.yaml") && e.contains("unknown parameter `z` for /vlp_locator (known: a)"),
            "{e}"
        );
        // A wildcard key another node knows is left to it.
        assert!(read("/**:\n  ros__parameters:\n    fps: 30.0\n", &["a"], &["fps"]).is_ok());
        let p = read("vlp_locator:\n  ros__parameters:\n    a: [1, 2]\n", &["a"], &[]).unwrap();
        let e = p.number("a").unwrap_err().to_string();
        assert!(e.contains("parameter `a` is [1,2], not a number"), "{e}");
        assert!(p.three("a").unwrap_err().to_string().contains("not [x, y, z]"));
        let e = read("vlp_locator:\n  other: 1\n", &["a"], &[]).unwrap_err().to_string();
        assert!(e.contains("has no `ros__parameters:` mapping"), "{e}");
        let e = read(": : :\n", &["a"], &[]).unwrap_err().to_string();
        assert!(e.contains("not a ROS 2 parameter file"), "{e}");
    }

    #[test]
    fn paths_are_relative_to_the_file() {
        let p = read(
            "vlp_locator:\n  ros__parameters:\n    map: m.toml\n    frames: [a, b]\n    n: 3.0\n",
            &["map", "frames", "n"],
            &[],
        )
        .unwrap();
        assert_eq!(p.path("map").unwrap().unwrap(), p.dir().join("m.toml"));
        assert_eq!(p.paths("frames").unwrap(), vec![p.dir().join("a"), p.dir().join("b")]);
        assert_eq!(p.count("n", "a count").unwrap(), Some(3));
    }
}
