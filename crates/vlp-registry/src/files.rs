//! The installer's input files besides the map: declared hazards (TOML),
//! lamp positions to plan tones for (text), and a plant's signing key
//! (hex). Each error names the file, and the entry or line.

use std::path::{Path, PathBuf};

use crate::check::Hazard;

/// Why an input file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file cannot be read.
    #[error("cannot read {what}{}", file.display())]
    Read {
        /// The file.
        file: PathBuf,
        /// What it was to be, for the message (`"the key file "`, or
        /// nothing).
        what: &'static str,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file is not TOML.
    #[error("{}: not TOML", file.display())]
    Toml {
        /// The file.
        file: PathBuf,
        /// Why.
        #[source]
        source: toml::de::Error,
    },
    /// Something in the file is missing or wrong; `place` names the file
    /// and the entry or line.
    #[error("{place}: {why}")]
    Invalid {
        /// The file, and the entry or line.
        place: String,
        /// What is wrong.
        why: String,
    },
}

fn read(path: &Path, what: &'static str) -> Result<String, FileError> {
    std::fs::read_to_string(path).map_err(|source| FileError::Read {
        file: path.to_path_buf(),
        what,
        source,
    })
}

fn invalid(place: impl Into<String>, why: impl Into<String>) -> FileError {
    FileError::Invalid {
        place: place.into(),
        why: why.into(),
    }
}

/// The `[[hazard]]` entries of a hazards file: each a `name`, a `position
/// = [x, y]` and a `radius`, metres.
pub fn read_hazards(path: &Path) -> Result<Vec<Hazard>, FileError> {
    let text = read(path, "")?;
    let table: toml::Table = text.parse().map_err(|source| FileError::Toml {
        file: path.to_path_buf(),
        source,
    })?;
    let Some(items) = table.get("hazard").and_then(|h| h.as_array()) else {
        return Err(invalid(path.display().to_string(), "no `[[hazard]]` entries"));
    };
    // TOML writes whole metres as integers.
    let number = |v: &toml::Value| v.as_float().or(v.as_integer().map(|i| i as f64));
    items
        .iter()
        .enumerate()
        .map(|(i, item)| {
            let here = format!("{}: hazard #{i}", path.display());
            let name = item
                .get("name")
                .and_then(|v| v.as_str())
                .ok_or_else(|| invalid(&here, "`name` (text) is missing"))?;
            let position: Vec<f64> = item
                .get("position")
                .and_then(|v| v.as_array())
                .map(|a| a.iter().filter_map(number).collect())
                .unwrap_or_default();
            let [x, y] = position[..] else {
                return Err(invalid(
                    format!("{here} (`{name}`)"),
                    "`position` must be [x, y] in metres",
                ));
            };
            let radius = item
                .get("radius")
                .and_then(number)
                .ok_or_else(|| invalid(format!("{here} (`{name}`)"), "`radius` (metres) is missing"))?;
            if !(radius.is_finite() && radius > 0.0 && x.is_finite() && y.is_finite()) {
                return Err(invalid(
                    format!("{here} (`{name}`)"),
                    "`position` and a positive `radius` must be finite metres",
                ));
            }
            Ok(Hazard {
                name: name.to_string(),
                position: [x, y],
                radius_m: radius,
            })
        })
        .collect()
}

/// Lamp positions, one `x, y, z` a line in metres (commas, spaces or tabs
/// between; `#` starts a comment).
pub fn read_positions(path: &Path) -> Result<Vec<[f64; 3]>, FileError> {
    let text = read(path, "")?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let here = || format!("{}: line {}", path.display(), i + 1);
        let v: Vec<f64> = line
            .split([',', ' ', '\t'])
            .filter(|p| !p.is_empty())
            .map(str::parse::<f64>)
            .collect::<Result<_, _>>()
            .map_err(|_| invalid(here(), format!("not numbers: `{line}`")))?;
        match v[..] {
            [x, y, z] if v.iter().all(|c| c.is_finite()) => out.push([x, y, z]),
            _ => return Err(invalid(here(), format!("give x, y, z in metres: `{line}`"))),
        }
    }
    if out.is_empty() {
        return Err(invalid(path.display().to_string(), "no positions"));
    }
    Ok(out)
}

/// A plant's signing key: 64 hex digits (32 bytes).
pub fn read_key(path: &Path) -> Result<[u8; 32], FileError> {
    let text = read(path, "the key file ")?;
    crate::send::from_hex(text.trim())
        .and_then(|bytes| <[u8; 32]>::try_from(bytes).ok())
        .ok_or_else(|| {
            invalid(
                path.display().to_string(),
                "a key is 64 hex digits (32 bytes); make one with `vlp lamps key`",
            )
        })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn file(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f");
        std::fs::write(&path, text).unwrap();
        (dir, path)
    }

    #[test]
    fn hazards_are_read_and_each_bad_entry_is_named() {
        let (_d, p) = file("[[hazard]]\nname = \"stairs\"\nposition = [1, 2.5]\nradius = 1\n");
        let h = read_hazards(&p).unwrap();
        assert_eq!(
            (h[0].name.as_str(), h[0].position, h[0].radius_m),
            ("stairs", [1.0, 2.5], 1.0)
        );
        let (_d, p) = file("[[hazard]]\nname = \"pit\"\nposition = [1]\nradius = 1\n");
        let err = read_hazards(&p).unwrap_err().to_string();
        assert!(
            err.ends_with("hazard #0 (`pit`): `position` must be [x, y] in metres"),
            "{err}"
        );
        let (_d, p) = file("x = 1\n");
        assert!(
            read_hazards(&p)
                .unwrap_err()
                .to_string()
                .ends_with(": no `[[hazard]]` entries")
        );
    }

    #[test]
    fn positions_are_read_and_a_bad_line_is_named() {
        let (_d, p) = file("# x y z\n1, 2, 3\n4 5 6 # a comment\n");
        assert_eq!(read_positions(&p).unwrap(), vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        let (_d, p) = file("1, 2\n");
        let err = read_positions(&p).unwrap_err().to_string();
        assert!(err.ends_with(": line 1: give x, y, z in metres: `1, 2`"), "{err}");
        let (_d, p) = file("1, two, 3\n");
        assert!(
            read_positions(&p)
                .unwrap_err()
                .to_string()
                .contains("line 1: not numbers")
        );
    }

    #[test]
    fn a_key_is_64_hex_digits() {
        let (_d, p) = file(&format!("{}\n", "ab".repeat(32)));
        assert_eq!(read_key(&p).unwrap(), [0xab; 32]);
        for bad in ["ab".repeat(31), "ab".repeat(33), format!("{}zz", "ab".repeat(31))] {
            let (_d, p) = file(&bad);
            assert!(read_key(&p).unwrap_err().to_string().contains("a key is 64 hex digits"));
        }
        let err = read_key(Path::new("/nonexistent/key")).unwrap_err().to_string();
        assert_eq!(err, "cannot read the key file /nonexistent/key");
    }
}
