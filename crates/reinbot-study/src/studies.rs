//! The studies as data: each file in `studies/` names its title, how it runs, where it writes
//! and its rows. The built-in ones are compiled in; any other study file is given by path.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use reinbot_core::Preset;
use reinbot_train::TrainConfig;
use serde::Deserialize;

use crate::{Row, StudyError};

/// The studies shipped in `studies/`, by name.
const BUILT_IN: [(&str, &str); 7] = [
    ("demo", include_str!("../../../studies/demo.toml")),
    ("table1", include_str!("../../../studies/table1.toml")),
    ("table2", include_str!("../../../studies/table2.toml")),
    ("fig3", include_str!("../../../studies/fig3.toml")),
    ("fig5", include_str!("../../../studies/fig5.toml")),
    ("two_mode", include_str!("../../../studies/two_mode.toml")),
    ("detours", include_str!("../../../studies/detours.toml")),
];

/// How a study's rows are run and reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Runner {
    /// Every row trained and evaluated on CALVIN-protocol chains; one table (per seed, pooled).
    Table,
    /// Single tasks on the study's recipe (`two_mode` unless it names one), several seeds, tiny
    /// and proprio + language.
    TwoMode,
    /// Fig. 3's sweep: the table's rows, plus average length and the RTG head's fit per point.
    Sweep,
}

impl Runner {
    /// Its name in a study file.
    pub fn name(self) -> &'static str {
        match self {
            Runner::Table => "table",
            Runner::TwoMode => "two_mode",
            Runner::Sweep => "sweep",
        }
    }
}

/// One study file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    /// Its name: the built-in's, or the file's stem.
    #[serde(skip)]
    pub name: String,
    /// The heading of its table.
    pub title: String,
    pub runner: Runner,
    /// Where it writes unless told otherwise.
    pub out: PathBuf,
    /// The data recipe its runner collects unless told otherwise (the `two_mode` runner's).
    #[serde(default)]
    pub recipe: Option<reinbot_data::collect::RecipeSource>,
    /// Evaluation steps per episode its runner allows unless told otherwise (`two_mode`'s).
    #[serde(default)]
    pub ep_len: Option<u32>,
    /// The reward preset its runner rewards the data with unless told otherwise (`two_mode`'s;
    /// the paper's when unset).
    #[serde(default)]
    pub rewards: Option<reinbot_core::RewardPreset>,
    pub rows: Vec<Row>,
}

impl Study {
    /// The names of the built-in studies.
    pub fn built_in() -> impl Iterator<Item = &'static str> {
        BUILT_IN.iter().map(|(name, _)| *name)
    }

    /// A built-in study by name, or the study file at `reference` (a path ending in `.toml`).
    pub fn load(reference: &str) -> Result<Self, StudyError> {
        if let Some((name, text)) = BUILT_IN.iter().find(|(name, _)| *name == reference) {
            return Self::parse(name, text, &format!("studies/{name}.toml"));
        }
        let path = Path::new(reference);
        if path.extension().is_none_or(|e| e != "toml") {
            return Err(StudyError::Config(format!(
                "no built-in study {reference:?} (built in: {}); a study file's path ends in .toml",
                Self::built_in().collect::<Vec<_>>().join(", ")
            )));
        }
        let text = std::fs::read_to_string(path).map_err(crate::io_error(path))?;
        let name = path
            .file_stem()
            .map_or(reference.into(), |s| s.to_string_lossy().into_owned());
        Self::parse(&name, &text, reference)
    }

    /// Parses and validates a study file's text (`origin` names it in errors).
    pub fn parse(name: &str, text: &str, origin: &str) -> Result<Self, StudyError> {
        let mut study: Study =
            toml::from_str(text).map_err(|e| StudyError::Config(format!("{origin}: {e}")))?;
        study.name = name.into();
        study.validate(origin)?;
        Ok(study)
    }

    /// Rows present, names unique, and every row's changes accepted by a run config (an
    /// option its variant cannot use is refused here, before anything trains).
    fn validate(&self, origin: &str) -> Result<(), StudyError> {
        if self.rows.is_empty() {
            return Err(StudyError::Config(format!("{origin}: `rows`: none given")));
        }
        let mut seen = HashSet::new();
        for row in &self.rows {
            if !seen.insert(row.name.as_str()) {
                return Err(StudyError::Config(format!(
                    "{origin}: two rows are named {:?}",
                    row.name
                )));
            }
            let mut cfg =
                TrainConfig::for_preset(Preset::Tiny, Path::new("data"), Path::new("out"));
            row.train
                .apply(&mut cfg)
                .map_err(|e| StudyError::Config(format!("{origin}: row {:?}: {e}", row.name)))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_built_in_study_loads_and_validates() {
        for name in Study::built_in() {
            let study = Study::load(name).unwrap();
            assert_eq!(study.name, name);
            assert!(!study.rows.is_empty(), "{name}");
        }
        let demo = Study::load("demo").unwrap();
        let names: Vec<&str> = demo.rows.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["ReinboT (dense, full)", crate::rows::BASELINE_ROW]);
        assert_eq!(Study::load("table1").unwrap().rows.len(), 31);
        // A `two_mode` study may name its data, episode length and rewards; `two_mode` does not.
        let detours = Study::load("detours").unwrap();
        assert_eq!(
            detours.recipe,
            Some(reinbot_data::collect::BuiltInRecipe::Detours.into())
        );
        assert_eq!(detours.ep_len, Some(80));
        assert_eq!(
            detours.rewards,
            Some(reinbot_core::RewardPreset::Discounted)
        );
        let two_mode = Study::load("two_mode").unwrap();
        assert_eq!(
            (two_mode.recipe, two_mode.ep_len, two_mode.rewards),
            (None, None, None)
        );
    }

    #[test]
    fn a_bad_study_file_is_refused_with_what_is_wrong() {
        let refused = |text: &str| Study::parse("t", text, "t.toml").unwrap_err().to_string();
        let head = "title = \"t\"\nrunner = \"table\"\nout = \"runs/t\"\n";
        let e = refused(&format!(
            "{head}[[rows]]\nname = \"a\"\ntrain = {{ variant = \"gr1\", expectile = 0.5 }}\n"
        ));
        assert!(
            e.contains("t.toml") && e.contains("row \"a\"") && e.contains("--expectile"),
            "{e}"
        );
        let e = refused(&format!(
            "{head}[[rows]]\nname = \"a\"\n[[rows]]\nname = \"a\"\n"
        ));
        assert!(e.contains("two rows are named \"a\""), "{e}");
        let e = refused(&format!(
            "{head}[[rows]]\nname = \"a\"\ntrain = {{ variant = \"gr2\" }}\n"
        ));
        assert!(e.contains("t.toml") && e.contains("gr2"), "{e}");
        let e = refused("title = \"t\"\nrunner = \"chart\"\nout = \"o\"\nrows = []\n");
        assert!(e.contains("runner"), "{e}");
        let e = refused(&format!("{head}rows = []\n"));
        assert!(e.contains("none given"), "{e}");
        let e = Study::load("tabel1").unwrap_err().to_string();
        assert!(e.contains("table1") && e.contains(".toml"), "{e}");
    }
}
