//! The one error type of the file formats: every rejection names the file,
//! the item (a lamp by index and id) where there is one, and the field.

use std::fmt;
use std::path::{Path, PathBuf};

/// Where in an input a problem was found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Origin {
    /// The file (or a label such as `<string>` for in-memory input).
    pub file: PathBuf,
    /// The item inside the file, e.g. `lamp #3 (id 7)`; empty for top-level fields.
    pub item: String,
}

impl Origin {
    /// An origin for a whole file.
    pub fn file(file: impl AsRef<Path>) -> Self {
        Self {
            file: file.as_ref().to_path_buf(),
            item: String::new(),
        }
    }

    /// The same file, narrowed to one item.
    pub fn item(&self, item: impl Into<String>) -> Self {
        Self {
            file: self.file.clone(),
            item: item.into(),
        }
    }
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if !self.item.is_empty() {
            write!(f, ": {}", self.item)?;
        }
        Ok(())
    }
}

/// A file that could not be read, parsed or validated.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    /// The file could not be read or written.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML / YAML / JSON (the parser's message has the line).
    #[error("{origin}: {message}")]
    Syntax {
        /// Where.
        origin: Origin,
        /// The parser's message.
        message: String,
    },
    /// A field is missing, of the wrong type, or out of range.
    #[error("{origin}: field `{field}`: {message}")]
    Field {
        /// Where.
        origin: Origin,
        /// The field's name (dotted for nested fields).
        field: String,
        /// What is wrong with it.
        message: String,
    },
}

impl FormatError {
    /// A field error.
    pub fn field(origin: &Origin, field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::Field {
            origin: origin.clone(),
            field: field.into(),
            message: message.into(),
        }
    }

    /// The field named by this error, if it is a field error.
    pub fn field_name(&self) -> Option<&str> {
        match self {
            Self::Field { field, .. } => Some(field),
            _ => None,
        }
    }

    pub(crate) fn io(file: &Path, source: std::io::Error) -> Self {
        Self::Io {
            file: file.to_path_buf(),
            source,
        }
    }
}

/// Reads a whole text file, naming it on failure.
pub(crate) fn read_text(path: &Path) -> Result<String, FormatError> {
    std::fs::read_to_string(path).map_err(|e| FormatError::io(path, e))
}

/// Writes a whole text file, naming it on failure.
pub(crate) fn write_text(path: &Path, text: &str) -> Result<(), FormatError> {
    std::fs::write(path, text).map_err(|e| FormatError::io(path, e))
}
