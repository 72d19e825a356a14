//! Material presets as data: one TOML file per fabric under `presets/fabrics/`, compiled into
//! the binary so weft runs anywhere, each with a `source` naming where its numbers come from.

use serde::Deserialize;
use weft_core::Material;

/// A named fabric.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    pub name: String,
    pub description: String,
    pub source: String,
    pub material: Material,
}

#[derive(Debug, thiserror::Error)]
pub enum PresetError {
    #[error("unknown preset `{name}`; known presets: {known}")]
    Unknown { name: String, known: String },
    #[error("preset file {file}: {message}")]
    Invalid { file: String, message: String },
}

const BUILT_IN: &[(&str, &str)] = &[
    ("cotton.toml", include_str!("../fabrics/cotton.toml")),
    ("denim.toml", include_str!("../fabrics/denim.toml")),
    ("silk.toml", include_str!("../fabrics/silk.toml")),
];

/// Parses one preset file's text; `file` names it in errors.
pub fn parse(file: &str, text: &str) -> Result<Preset, PresetError> {
    let preset: Preset = toml::from_str(text).map_err(|e| PresetError::Invalid {
        file: file.into(),
        message: e.to_string(),
    })?;
    preset
        .material
        .validate()
        .map_err(|message| PresetError::Invalid {
            file: file.into(),
            message,
        })?;
    Ok(preset)
}

/// All built-in presets, sorted by name.
pub fn built_in() -> Vec<Preset> {
    let mut all: Vec<Preset> = BUILT_IN
        .iter()
        .map(|(f, t)| parse(f, t).expect("built-in presets are valid"))
        .collect();
    all.sort_by(|a, b| a.name.cmp(&b.name));
    all
}

/// The built-in preset of that name.
pub fn get(name: &str) -> Result<Preset, PresetError> {
    let all = built_in();
    all.iter()
        .find(|p| p.name == name)
        .cloned()
        .ok_or_else(|| PresetError::Unknown {
            name: name.into(),
            known: all
                .iter()
                .map(|p| p.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_ins_load_and_unknown_names_list_the_known() {
        assert_eq!(built_in().len(), BUILT_IN.len());
        assert_eq!(get("cotton").unwrap().material, Material::cotton());
        let e = get("velvet").unwrap_err().to_string();
        assert!(e.contains("cotton") && e.contains("velvet"), "{e}");
        let bad = parse("x.toml", "name='x'\ndescription=''\nsource=''\n[material]\ndensity=-1\nstretch=1\nshear=1\nbending=1\ndamping=0\nfriction=0\nthickness=0.001");
        assert!(bad.unwrap_err().to_string().contains("density"));
    }
}
