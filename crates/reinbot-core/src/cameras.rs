//! Which of a dataset's cameras a network reads: configs, recipes and the command line say it
//! with the same words (`none`, or camera keys; nothing said: every camera).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Which cameras a network reads. Written as a list: `[]` (all), `["none"]`, or keys.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "Vec<String>", into = "Vec<String>")]
pub enum CameraChoice {
    /// Every camera the embodiment has.
    #[default]
    All,
    /// None: the network acts from proprioception and language.
    NoVision,
    /// These, each a dataset key or its last part (`corner` for `observation.images.corner`).
    Keys(Vec<String>),
}

impl TryFrom<Vec<String>> for CameraChoice {
    type Error = String;

    fn try_from(keys: Vec<String>) -> Result<Self, String> {
        let keys: Vec<String> = keys.into_iter().map(|k| k.trim().to_string()).collect();
        if keys.iter().any(String::is_empty) {
            return Err("an empty camera name; expected `none` or camera keys".into());
        }
        match keys.as_slice() {
            [] => Ok(Self::All),
            [only] if only == "none" => Ok(Self::NoVision),
            _ if keys.iter().any(|k| k == "none") => {
                Err("`none` stands alone: no cameras, or the cameras named".into())
            }
            _ => Ok(Self::Keys(keys)),
        }
    }
}

impl From<CameraChoice> for Vec<String> {
    fn from(choice: CameraChoice) -> Self {
        match choice {
            CameraChoice::All => Vec::new(),
            CameraChoice::NoVision => vec!["none".into()],
            CameraChoice::Keys(keys) => keys,
        }
    }
}

impl FromStr for CameraChoice {
    type Err = String;

    /// `none`, or comma-separated camera keys.
    fn from_str(s: &str) -> Result<Self, String> {
        Self::try_from(s.split(',').map(String::from).collect::<Vec<_>>())
    }
}

impl fmt::Display for CameraChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::All => f.write_str("all"),
            Self::NoVision => f.write_str("none"),
            Self::Keys(keys) => f.write_str(&keys.join(", ")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn none_keys_and_nothing_are_the_three_choices_and_none_stands_alone() {
        assert_eq!("none".parse(), Ok(CameraChoice::NoVision));
        assert_eq!(
            "corner, static".parse(),
            Ok(CameraChoice::Keys(vec!["corner".into(), "static".into()]))
        );
        assert_eq!(CameraChoice::try_from(Vec::new()), Ok(CameraChoice::All));
        assert!(
            "none,corner"
                .parse::<CameraChoice>()
                .unwrap_err()
                .contains("stands alone")
        );
        assert!(
            "corner,"
                .parse::<CameraChoice>()
                .unwrap_err()
                .contains("empty")
        );
        // Written as the list configs always held.
        #[derive(Serialize, Deserialize, PartialEq, Debug)]
        struct C {
            cameras: CameraChoice,
        }
        let c: C = serde_json::from_str(r#"{"cameras": ["none"]}"#).unwrap();
        assert_eq!(c.cameras, CameraChoice::NoVision);
        assert_eq!(
            serde_json::to_string(&c).unwrap(),
            r#"{"cameras":["none"]}"#
        );
    }
}
