//! Paper sizes for sheet calibration ([`crate::solver::sheet::plane_from_sheet`]): the named sheets
//! the CLI's `--size` and the app's sheet menu offer, and the one parser of a size as typed.
//!
//! A size is the sheet's near edge (the one closest to the camera, along the table's x axis) and
//! its side (away from the camera), metres.

use std::num::ParseFloatError;

/// A named paper size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperSize {
    /// The name `--size` takes (`a4`, `letter-portrait`).
    pub name: &'static str,
    /// The name the app shows ("A4, long edge near").
    pub label: &'static str,
    /// The near edge, metres.
    pub width_m: f64,
    /// The side, metres.
    pub depth_m: f64,
}

impl PaperSize {
    /// Near edge and side, metres.
    pub fn size_m(&self) -> (f64, f64) {
        (self.width_m, self.depth_m)
    }
}

/// A4 (297 × 210 mm) with its long edge near: the default sheet.
pub const A4: PaperSize = PaperSize {
    name: "a4",
    label: "A4, long edge near",
    width_m: 0.297,
    depth_m: 0.210,
};

/// Every named size, [`A4`] first.
pub const PAPER_SIZES: [PaperSize; 4] = [
    A4,
    PaperSize {
        name: "a4-portrait",
        label: "A4, short edge near",
        width_m: 0.210,
        depth_m: 0.297,
    },
    PaperSize {
        name: "letter",
        label: "Letter, long edge near",
        width_m: 0.2794,
        depth_m: 0.2159,
    },
    PaperSize {
        name: "letter-portrait",
        label: "Letter, short edge near",
        width_m: 0.2159,
        depth_m: 0.2794,
    },
];

/// Why a typed paper size was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PaperSizeError {
    /// Neither a known name nor `WIDTHxDEPTH`.
    #[error("{text:?}: expected a4, letter, or WIDTHxDEPTH in metres")]
    Unknown {
        /// The text, lower-cased.
        text: String,
    },
    /// One side of `WIDTHxDEPTH` is not a number.
    #[error("{text:?} is not a number")]
    NotANumber {
        /// That side as typed (lower-cased, untrimmed).
        text: String,
        /// The parser's reason.
        source: ParseFloatError,
    },
    /// One side is not a positive, finite length.
    #[error("{value_m} must be > 0")]
    NotPositive {
        /// The side, metres.
        value_m: f64,
    },
}

/// A paper size as typed: a name of [`PAPER_SIZES`] (any case) or `WIDTHxDEPTH` in metres
/// (`0.30x0.20`, `0.30 × 0.20`), the near edge first. Returns the near edge and the side, metres.
///
/// # Errors
/// An unknown name, a side that is not a number, or one that is not > 0 and finite.
pub fn parse_paper_size(text: &str) -> Result<(f64, f64), PaperSizeError> {
    let text = text.to_ascii_lowercase();
    if let Some(p) = PAPER_SIZES.iter().find(|p| p.name == text) {
        return Ok(p.size_m());
    }
    let Some((w, d)) = text.split_once(['x', '×']) else {
        return Err(PaperSizeError::Unknown { text });
    };
    let side = |v: &str| -> Result<f64, PaperSizeError> {
        let x: f64 = v
            .trim()
            .parse()
            .map_err(|source| PaperSizeError::NotANumber {
                text: v.to_owned(),
                source,
            })?;
        if !(x > 0.0 && x.is_finite()) {
            return Err(PaperSizeError::NotPositive { value_m: x });
        }
        Ok(x)
    };
    Ok((side(w)?, side(d)?))
}

/// Read a length typed as `0.58`, `0.58 m`, `58 cm` or `580 mm` (metres without a unit).
///
/// # Errors
/// A message saying what was expected.
pub fn parse_length_m(text: &str) -> Result<f64, String> {
    let t = text.trim().to_ascii_lowercase();
    let (number, scale) = if let Some(n) = t.strip_suffix("mm") {
        (n, 1e-3)
    } else if let Some(n) = t.strip_suffix("cm") {
        (n, 1e-2)
    } else if let Some(n) = t.strip_suffix('m') {
        (n, 1.0)
    } else {
        (t.as_str(), 1.0)
    };
    let number = number.trim().replace(',', ".");
    match number.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v * scale),
        _ => Err(format!(
            "cannot read \"{}\" as a length: type e.g. 0.58 m, 58 cm or 580 mm",
            text.trim()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_custom_sizes_parse() {
        assert_eq!(parse_paper_size("A4").unwrap(), (0.297, 0.210));
        assert_eq!(
            parse_paper_size("letter-portrait").unwrap(),
            (0.2159, 0.2794)
        );
        assert_eq!(parse_paper_size("0.3x0.2").unwrap(), (0.3, 0.2));
        assert_eq!(parse_paper_size("0.30 x 0.20").unwrap(), (0.3, 0.2));
        assert_eq!(parse_paper_size("0.3 × 0.2").unwrap(), (0.3, 0.2));
    }

    #[test]
    fn bad_sizes_say_why() {
        let e = parse_paper_size("A5").unwrap_err();
        assert_eq!(
            e.to_string(),
            "\"a5\": expected a4, letter, or WIDTHxDEPTH in metres"
        );
        let e = parse_paper_size("0.3xabc").unwrap_err();
        assert_eq!(e.to_string(), "\"abc\" is not a number");
        let e = parse_paper_size("0x1").unwrap_err();
        assert_eq!(e.to_string(), "0 must be > 0");
        assert!(matches!(
            parse_paper_size("1xinf"),
            Err(PaperSizeError::NotPositive { .. })
        ));
    }
}
