//! Serde for `f64` that may be infinite (JSON has no infinity): `"inf"`, `"-inf"` as strings.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum Repr {
    Num(f64),
    Text(String),
}

pub(crate) fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        Repr::Num(*v).serialize(s)
    } else if v.is_nan() {
        Repr::Text("nan".into()).serialize(s)
    } else if *v > 0.0 {
        Repr::Text("inf".into()).serialize(s)
    } else {
        Repr::Text("-inf".into()).serialize(s)
    }
}

pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    match Repr::deserialize(d)? {
        Repr::Num(v) => Ok(v),
        Repr::Text(t) => match t.as_str() {
            "inf" => Ok(f64::INFINITY),
            "-inf" => Ok(f64::NEG_INFINITY),
            "nan" => Ok(f64::NAN),
            other => Err(serde::de::Error::custom(format!(
                "expected a number, \"inf\" or \"-inf\", found \"{other}\""
            ))),
        },
    }
}
