//! `Auto<T>`: a config value that is either the string `"auto"` (derive it from the scene) or a
//! plain `T`.

use serde::de::{self, Deserializer};
use serde::{Deserialize, Serialize, Serializer};

/// `"auto"` or a value.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Auto<T> {
    #[default]
    Auto,
    Value(T),
}

impl<T: Copy> Auto<T> {
    /// The value, or `derive()` for `"auto"`.
    pub fn or_else(self, derive: impl FnOnce() -> T) -> T {
        match self {
            Self::Auto => derive(),
            Self::Value(v) => v,
        }
    }
}

impl<T: Serialize> Serialize for Auto<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Auto => s.serialize_str("auto"),
            Self::Value(v) => v.serialize(s),
        }
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Auto<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw<T> {
            Text(String),
            Value(T),
        }
        match Raw::<T>::deserialize(d).map_err(|_| de::Error::custom("expected \"auto\" or a number"))? {
            Raw::Text(s) if s == "auto" => Ok(Self::Auto),
            Raw::Text(s) => Err(de::Error::custom(format!("expected \"auto\" or a number, found \"{s}\""))),
            Raw::Value(v) => Ok(Self::Value(v)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Serialize, Deserialize, PartialEq)]
    struct T {
        a: Auto<usize>,
    }

    #[test]
    fn auto_or_a_number_round_trips() {
        assert_eq!(toml::from_str::<T>("a = \"auto\"").expect("auto"), T { a: Auto::Auto });
        assert_eq!(toml::from_str::<T>("a = 64").expect("64"), T { a: Auto::Value(64) });
        assert!(toml::from_str::<T>("a = \"big\"").is_err());
        assert_eq!(toml::to_string(&T { a: Auto::Auto }).expect("ser").trim(), "a = \"auto\"");
        assert_eq!(Auto::Value(3).or_else(|| 9), 3);
        assert_eq!(Auto::<usize>::Auto.or_else(|| 9), 9);
    }
}
