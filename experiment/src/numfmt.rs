//! Numbers in CSV output: exact (they parse back to the same f64) and with at least 9
//! significant digits, so a reader never mistakes a short number for a rounded one.

use std::io::{self, Write};

/// Writes `x` in its shortest round-trip form when that has 9 or more significant digits,
/// otherwise with 9 (trailing zeros added; the value is unchanged). Zero is written `0`. A NaN
/// or an infinity is refused (`InvalidData`): output never turns one into a number.
pub fn write_f64(out: &mut (impl Write + ?Sized), x: f64) -> io::Result<()> {
    if !x.is_finite() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{x} is not a finite number"),
        ));
    }
    if x == 0.0 {
        return out.write_all(if x.is_sign_negative() { b"-0" } else { b"0" });
    }
    let mut buf = ryu::Buffer::new();
    let s = buf.format_finite(x);
    if significant_digits(s) >= 9 {
        out.write_all(s.as_bytes())
    } else {
        write!(out, "{x:.8e}")
    }
}

/// Digits of the mantissa after any leading zeros ("0.00123" has 3, "1.0" has 2).
fn significant_digits(s: &str) -> usize {
    let mantissa = s.split(['e', 'E']).next().unwrap_or(s);
    mantissa
        .bytes()
        .filter(u8::is_ascii_digit)
        .skip_while(|&b| b == b'0')
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fmt(x: f64) -> String {
        let mut v = Vec::new();
        write_f64(&mut v, x).unwrap();
        String::from_utf8(v).unwrap()
    }

    #[test]
    fn exact_and_nine_digits() {
        for x in [
            0.5,
            -0.25,
            1.0,
            3.0e-7,
            0.123456789012,
            -1.0 / 3.0,
            12345.678,
            1e300,
            f64::MIN_POSITIVE,
        ] {
            let s = fmt(x);
            assert_eq!(s.parse::<f64>().unwrap(), x, "{s} round-trips");
            let mantissa = s.split('e').next().unwrap();
            let digits = mantissa
                .chars()
                .filter(char::is_ascii_digit)
                .collect::<String>();
            assert!(
                digits.trim_start_matches('0').len() >= 9,
                "{s} has at least 9 significant digits"
            );
        }
        assert_eq!(fmt(0.5), "5.00000000e-1");
        assert_eq!(fmt(0.0), "0");
    }

    #[test]
    fn a_non_finite_value_is_refused_not_written() {
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut v = Vec::new();
            let e = write_f64(&mut v, x).unwrap_err();
            assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
            assert!(v.is_empty(), "nothing written for {x}");
        }
    }
}
