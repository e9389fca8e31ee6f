//! Config spellings of enum values, taken from their serde names so that no enum lists its
//! names twice.

use serde::Serialize;
use serde::de::DeserializeOwned;

/// The spelling serde gives a unit variant (`DataKind::InstantNgp` → `"instant-ngp"`); other
/// values are written as JSON.
pub fn config_name<T: Serialize>(value: &T) -> String {
    match serde_json::to_value(value) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(e) => format!("<{e}>"),
    }
}

/// The unit variant serde spells `name` (`"instant-ngp"` → `DataKind::InstantNgp`), if any.
pub fn config_value<T: DeserializeOwned>(name: &str) -> Option<T> {
    serde_json::from_value(serde_json::Value::String(name.to_owned())).ok()
}

/// Implements `Display` through [`config_name`].
#[macro_export]
macro_rules! display_as_config_name {
    ($($t:ty),* $(,)?) => {$(
        impl ::std::fmt::Display for $t {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(&$crate::names::config_name(self))
            }
        }
    )*};
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::background::Background;
    use crate::data_kind::DataKind;
    use crate::scene::Split;

    #[test]
    fn names_are_the_serde_spellings() {
        assert_eq!(config_name(&DataKind::InstantNgp), "instant-ngp");
        assert_eq!(DataKind::Llff.to_string(), "llff");
        assert_eq!(config_name(&Background::White), "white");
        assert_eq!(config_name(&Background::Color([0.5, 0.0, 1.0])), r#"{"color":[0.5,0.0,1.0]}"#);
        assert_eq!(config_value::<Split>("val"), Some(Split::Val));
        assert_eq!(config_value::<Split>("Val"), None);
        assert_eq!(Split::Test.to_string(), "test");
    }
}
