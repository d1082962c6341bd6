//! Numbers in messages as a person writes them: the shortest form that reads back to the same
//! value, with an exponent when that is shorter (`1e308`, `-2.5e-7`, `0.03`), never the 309
//! digits Rust's `{}` prints for 1e308.

/// `x` for a message.
///
/// ```
/// use gait::num::Human;
/// assert_eq!(Human(1e308).to_string(), "1e308");
/// assert_eq!(Human(-2.5e-7).to_string(), "-2.5e-7");
/// assert_eq!(Human(0.03).to_string(), "0.03");
/// assert_eq!(Human(2.0).to_string(), "2");
/// assert_eq!(Human(-0.0).to_string(), "-0");
/// assert_eq!(Human(f64::INFINITY).to_string(), "inf");
/// assert_eq!(Human(f64::NAN).to_string(), "NaN");
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Human(pub f64);

impl std::fmt::Display for Human {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let x = self.0;
        if !x.is_finite() {
            return write!(f, "{x}");
        }
        let mut buf = ryu::Buffer::new();
        let s = buf.format_finite(x);
        // ryu writes 2.0 as "2.0" and 1e308 as "1e308": drop a bare ".0".
        f.write_str(s.strip_suffix(".0").unwrap_or(s))
    }
}

/// `message` with each number of 24 or more digits (a parser's `{}` of a float such as 1e308)
/// written as [`Human`] writes it.
///
/// ```
/// let long = format!("invalid type: floating point `{}`, expected usize", 1e308);
/// assert_eq!(
///     gait::num::humane(&long),
///     "invalid type: floating point `1e308`, expected usize"
/// );
/// assert_eq!(gait::num::humane("line 13, column 5"), "line 13, column 5");
/// ```
pub fn humane(message: &str) -> String {
    let mut out = String::with_capacity(message.len());
    let mut rest = message;
    while let Some(start) = rest.find(|c: char| c.is_ascii_digit()) {
        let len = rest[start..]
            .find(|c: char| !(c.is_ascii_digit() || c == '.'))
            .unwrap_or(rest.len() - start);
        let number = &rest[start..start + len];
        out.push_str(&rest[..start]);
        let digits = number.bytes().filter(u8::is_ascii_digit).count();
        match number.parse::<f64>() {
            Ok(x) if digits >= 24 => out.push_str(&Human(x).to_string()),
            _ => out.push_str(number),
        }
        rest = &rest[start + len..];
    }
    out.push_str(rest);
    out
}
