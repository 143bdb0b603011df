//! Number formatting for the text formats we write, and what a number
//! read from them may be.

/// A number a file may hold: finite, and not subnormal (a subnormal is a
/// damaged or machine-made value, never a measurement).
pub fn plain(v: f64) -> bool {
    v.is_finite() && (v == 0.0 || v.is_normal())
}

/// Formats an `f64` so that it reads back bit-identically and is a float in
/// TOML 1.0 and in both YAML 1.1 and 1.2 (a `.` in the mantissa, a sign on
/// the exponent): `2000.0`, `1.85e-5`, `1.0e+21`.
pub fn fmt_f64(x: f64) -> String {
    if !x.is_finite() {
        // Never written by validated types; kept readable for diagnostics.
        return format!("{x}");
    }
    let s = format!("{x:?}");
    match s.find('e') {
        None => s,
        Some(pos) => {
            let (mantissa, exponent) = s.split_at(pos);
            let exponent = &exponent[1..];
            let mantissa = if mantissa.contains('.') {
                mantissa.to_string()
            } else {
                format!("{mantissa}.0")
            };
            let exponent = if exponent.starts_with('-') {
                exponent.to_string()
            } else {
                format!("+{exponent}")
            };
            format!("{mantissa}e{exponent}")
        }
    }
}

/// Formats a slice of floats as a flow list `[a, b, c]`.
pub fn fmt_list(xs: &[f64]) -> String {
    let items: Vec<String> = xs.iter().map(|&x| fmt_f64(x)).collect();
    format!("[{}]", items.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_round_trip_and_keep_a_point() {
        for x in [
            0.0, -0.0, 1.0, 2000.0, 0.13, 1.85e-5, 2.0e-5, 1e21, -3.5e-300, 123456.789,
        ] {
            let s = fmt_f64(x);
            assert!(s.contains('.'), "{s}");
            let back: f64 = s.parse().unwrap();
            assert_eq!(back.to_bits(), x.to_bits(), "{s}");
        }
        assert_eq!(fmt_f64(1e21), "1.0e+21");
        assert_eq!(fmt_f64(1.85e-5), "1.85e-5");
    }
}
