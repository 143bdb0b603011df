//! ROS 2 parameters as vlp's nodes declare them: the values, and which may
//! change while a node runs. Plain data, so the nodes' settings are turned
//! into parameters without a middleware; `live` (feature `zenoh`) declares
//! them.

/// A ROS 2 parameter's value.
#[derive(Debug, Clone, PartialEq)]
pub enum Param {
    /// `bool`.
    Bool(bool),
    /// `integer`.
    Integer(i64),
    /// `double`.
    Double(f64),
    /// `string`.
    Text(String),
    /// `double_array`.
    DoubleArray(Vec<f64>),
    /// `string_array`.
    TextArray(Vec<String>),
}

/// A parameter that may be set while its node runs, with the check a new
/// value must pass (its reason is the refusal's).
#[derive(Debug, Clone, Copy)]
pub struct Settable {
    /// The parameter's name.
    pub name: &'static str,
    /// Whether a value is acceptable.
    pub check: fn(&Param) -> Result<(), String>,
}
