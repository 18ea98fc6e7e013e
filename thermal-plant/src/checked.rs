//! Numbers checked where they are deserialised: `#[serde(deserialize_with = …)]` helpers that
//! refuse a value outside its range with the value and the range, so a configuration file's
//! error comes with its line and column from the TOML parser and never reaches the code that
//! would use it (a NaN reward weight would train the learner on NaN; a width of 10⁸ would
//! ask libtorch for petabytes).

use serde::Deserialize;
use serde::de::{Deserializer, Error};

/// A finite number.
pub fn finite<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    let v = f64::deserialize(d)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(D::Error::custom(format!(
            "{v} is not allowed: must be a finite number"
        )))
    }
}

/// A finite number ≥ 0.
pub fn non_negative<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    let v = f64::deserialize(d)?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(D::Error::custom(format!(
            "{v} is not allowed: must be a finite number >= 0"
        )))
    }
}

/// A finite number > 0.
pub fn positive<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    let v = f64::deserialize(d)?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(D::Error::custom(format!(
            "{v} is not allowed: must be a finite number > 0"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Deserialize)]
    struct T {
        #[serde(default, deserialize_with = "finite")]
        a: f64,
        #[serde(default, deserialize_with = "non_negative")]
        b: f64,
        #[serde(default, deserialize_with = "positive")]
        c: f64,
    }

    #[test]
    fn each_range_refuses_what_lies_outside_it_with_the_value() {
        let ok: T = toml::from_str("a = -3.5\nb = 0.0\nc = 1e-9").unwrap();
        assert_eq!((ok.a, ok.b, ok.c), (-3.5, 0.0, 1e-9));
        for (text, want) in [
            ("a = nan", "NaN is not allowed: must be a finite number"),
            ("a = inf", "inf is not allowed"),
            (
                "b = -1.0",
                "-1 is not allowed: must be a finite number >= 0",
            ),
            ("c = 0.0", "0 is not allowed: must be a finite number > 0"),
            ("c = nan", "NaN is not allowed: must be a finite number > 0"),
        ] {
            let e = toml::from_str::<T>(text).unwrap_err().to_string();
            assert!(e.contains(want), "{text}: {e}");
        }
    }
}
