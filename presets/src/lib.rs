//! Material presets as data: one TOML file per fabric under `presets/fabrics/`, compiled into
//! the binary so weft runs anywhere, each with a `source` naming where its numbers come from.

use serde::Deserialize;
use weft_core::Material;

pub mod wang2011;
pub use wang2011::Wang2011;

/// A named fabric.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    pub name: String,
    pub description: String,
    pub source: String,
    pub material: Material,
    /// The measured data the material was converted from, where it was (see `wang2011`).
    #[serde(skip)]
    pub wang2011: Option<Wang2011>,
}

/// A preset file that carries Wang et al. (2011)'s data: `[wang2011]` as in ARCSim's file, and
/// `[material]` with only what the data does not hold.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MeasuredFile {
    name: String,
    description: String,
    source: String,
    wang2011: Wang2011,
    material: toml::Table,
}

/// What `[wang2011]` sets, so `[material]` may not.
const MEASURED_KEYS: &[&str] = &[
    "density",
    "stretch",
    "stretch_weft",
    "shear",
    "bending",
    "bending_weft",
    "stretch_curve",
    "stretch_curve_weft",
    "shear_curve",
    "bending_curve",
    "bending_curve_weft",
    "stretch_law",
    "quintic_strain",
    "membrane",
];

#[derive(Debug, thiserror::Error)]
pub enum PresetError {
    #[error("unknown preset `{name}`; known presets: {known}")]
    Unknown { name: String, known: String },
    #[error("preset file {file}: {message}")]
    Invalid { file: String, message: String },
}

const BUILT_IN: &[(&str, &str)] = &[
    ("cotton.toml", include_str!("../fabrics/cotton.toml")),
    (
        "cotton-canvas.toml",
        include_str!("../fabrics/cotton-canvas.toml"),
    ),
    ("denim.toml", include_str!("../fabrics/denim.toml")),
    ("silk.toml", include_str!("../fabrics/silk.toml")),
    ("wool.toml", include_str!("../fabrics/wool.toml")),
    ("linen.toml", include_str!("../fabrics/linen.toml")),
    ("polyester.toml", include_str!("../fabrics/polyester.toml")),
    ("jersey.toml", include_str!("../fabrics/jersey.toml")),
    ("satin.toml", include_str!("../fabrics/satin.toml")),
    ("leather.toml", include_str!("../fabrics/leather.toml")),
    (
        "rubber-sheet.toml",
        include_str!("../fabrics/rubber-sheet.toml"),
    ),
    (
        "wang2011-11oz-black-denim.toml",
        include_str!("../fabrics/wang2011-11oz-black-denim.toml"),
    ),
    (
        "wang2011-camel-ponte-roma.toml",
        include_str!("../fabrics/wang2011-camel-ponte-roma.toml"),
    ),
    (
        "wang2011-gray-interlock.toml",
        include_str!("../fabrics/wang2011-gray-interlock.toml"),
    ),
    (
        "wang2011-ivory-rib-knit.toml",
        include_str!("../fabrics/wang2011-ivory-rib-knit.toml"),
    ),
    (
        "wang2011-navy-sparkle-sweat.toml",
        include_str!("../fabrics/wang2011-navy-sparkle-sweat.toml"),
    ),
    (
        "wang2011-pink-ribbon-brown.toml",
        include_str!("../fabrics/wang2011-pink-ribbon-brown.toml"),
    ),
    (
        "wang2011-royal-target.toml",
        include_str!("../fabrics/wang2011-royal-target.toml"),
    ),
    (
        "wang2011-tango-red-jet-set.toml",
        include_str!("../fabrics/wang2011-tango-red-jet-set.toml"),
    ),
    (
        "wang2011-white-dots-on-blk.toml",
        include_str!("../fabrics/wang2011-white-dots-on-blk.toml"),
    ),
    (
        "wang2011-white-swim-solid.toml",
        include_str!("../fabrics/wang2011-white-swim-solid.toml"),
    ),
];

/// Parses one preset file's text; `file` names it in errors.
pub fn parse(file: &str, text: &str) -> Result<Preset, PresetError> {
    let invalid = |message: String| PresetError::Invalid {
        file: file.into(),
        message,
    };
    let measured = text
        .parse::<toml::Table>()
        .map(|t| t.contains_key("wang2011"))
        .unwrap_or(false);
    let preset: Preset = if measured {
        let f: MeasuredFile = toml::from_str(text).map_err(|e| invalid(e.to_string()))?;
        if let Some(key) = MEASURED_KEYS.iter().find(|k| f.material.contains_key(**k)) {
            return Err(invalid(format!(
                "material `{key}` comes from `[wang2011]`; remove it from `[material]`"
            )));
        }
        // The data's parts over a neutral base, then the file's own keys over those.
        let converted = f.wang2011.material(&Material {
            bending_hysteresis: 0.0,
            ..Material::cotton()
        });
        let mut table = toml::Table::try_from(&converted).map_err(|e| invalid(e.to_string()))?;
        table.extend(f.material);
        let material: Material = table
            .try_into()
            .map_err(|e: toml::de::Error| invalid(format!("[material]: {}", e.message())))?;
        Preset {
            name: f.name,
            description: f.description,
            source: f.source,
            material,
            wang2011: Some(f.wang2011),
        }
    } else {
        toml::from_str(text).map_err(|e| invalid(e.to_string()))?
    };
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
    Library::built_in().get(name)
}

/// The presets a scene can use: the built-in ones, then those of user folders (a user preset of
/// the same name replaces the built-in one).
#[derive(Clone, Debug)]
pub struct Library {
    presets: Vec<Preset>,
}

impl Library {
    pub fn built_in() -> Self {
        Library {
            presets: built_in(),
        }
    }

    /// Adds every `*.toml` preset in `dir`; a bad file is an error that names it.
    pub fn with_folder(mut self, dir: &std::path::Path) -> Result<Self, PresetError> {
        let invalid = |message: String| PresetError::Invalid {
            file: dir.display().to_string(),
            message,
        };
        let entries = std::fs::read_dir(dir).map_err(|e| invalid(e.to_string()))?;
        let mut files: Vec<_> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        files.sort();
        for f in files {
            let text = std::fs::read_to_string(&f).map_err(|e| PresetError::Invalid {
                file: f.display().to_string(),
                message: e.to_string(),
            })?;
            let preset = parse(&f.display().to_string(), &text)?;
            self.presets.retain(|p| p.name != preset.name);
            self.presets.push(preset);
        }
        self.presets.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(self)
    }

    pub fn all(&self) -> &[Preset] {
        &self.presets
    }

    pub fn get(&self, name: &str) -> Result<Preset, PresetError> {
        self.presets
            .iter()
            .find(|p| p.name == name)
            .cloned()
            .ok_or_else(|| PresetError::Unknown {
                name: name.into(),
                known: self
                    .presets
                    .iter()
                    .map(|p| p.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

impl Preset {
    /// The preset's parameters with their units, one per line, then its sources.
    pub fn describe(&self) -> String {
        let m = &self.material;
        let rows = [
            ("density", m.density, "kg/m²"),
            ("stretch", m.stretch, "N/m"),
            ("shear", m.shear, "N/m"),
            ("bending", m.bending, "N·m"),
            ("bending_hysteresis", m.bending_hysteresis, "N·m/m"),
            ("damping", m.damping, "s"),
            ("friction", m.friction, ""),
            ("thickness", m.thickness, "m"),
        ];
        let mut out = format!("{}: {}\n", self.name, self.description);
        for (name, curve) in [
            ("stretch_curve", m.stretch_curve.is_some()),
            ("stretch_curve_weft", m.stretch_curve_weft.is_some()),
            ("shear_curve", m.shear_curve.is_some()),
            ("bending_curve", m.bending_curve.is_some()),
            ("bending_curve_weft", m.bending_curve_weft.is_some()),
        ] {
            if curve {
                out += &format!(
                    "  {name:<19} measured curve (the constants below are its initial slopes)\n"
                );
            }
        }
        for (name, value, unit) in rows {
            out += &format!("  {name:<19} {value:>10.4e} {unit}\n");
        }
        for (name, value, unit) in [
            ("stretch_weft", m.stretch_weft, "N/m"),
            ("bending_weft", m.bending_weft, "N·m"),
        ] {
            if let Some(value) = value {
                out += &format!("  {name:<19} {value:>10.4e} {unit}\n");
            }
        }
        if m.grain_angle != 0.0 {
            out += &format!("  {:<19} {:>10.1} °\n", "grain_angle", m.grain_angle);
        }
        if let Some(data) = &self.wang2011 {
            for note in data.notes() {
                out += &format!("  data: {note}\n");
            }
        }
        out + &format!("  source: {}", self.source)
    }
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

    /// The presets re-based on a measured fabric hold its linear constants, taken where a drape
    /// works the curves (each file's `source` says how): tension's secant at 1 % strain,
    /// Kawabata's shear G (the mean slope over 0.5–5°), and the bending rigidity that stores the
    /// curve's energy at 30 m⁻¹, 2 W(κ)/κ². Recomputed here from the measured curves, so the
    /// files cannot drift from the data (they carry three significant digits).
    #[test]
    fn re_based_presets_are_their_measured_fabrics_linearised() {
        for (estimated, measured) in [
            ("denim", "wang2011-11oz-black-denim"),
            ("polyester", "wang2011-white-dots-on-blk"),
            ("jersey", "wang2011-gray-interlock"),
        ] {
            let (e, m) = (
                get(estimated).unwrap().material,
                get(measured).unwrap().material,
            );
            assert!(
                e.stretch_curve.is_none() && e.bending_curve.is_none() && e.shear_curve.is_none()
            );
            let (warp, weft) = m.stretch_curves().unwrap().unwrap();
            let shear = m.shear_curve.as_ref().unwrap().curve().unwrap();
            let (bend_warp, bend_weft) = m.bending_curves().unwrap().unwrap();
            let secant = |c: &weft_core::material::Curve| c.eval(0.01).0 / 0.01;
            let (lo, hi) = (0.5_f64.to_radians(), 5.0_f64.to_radians());
            let kawabata_g = (shear.eval(hi).0 - shear.eval(lo).0) / (hi - lo);
            let energy_rigidity = |c: &weft_core::material::Curve| 2.0 * c.integral(30.0) / 900.0;
            for (what, file, data) in [
                ("density", e.density, m.density),
                ("stretch", e.stretch, secant(&warp)),
                ("stretch_weft", e.stretch_weft.unwrap(), secant(&weft)),
                ("shear", e.shear, kawabata_g),
                ("bending", e.bending, energy_rigidity(&bend_warp)),
                (
                    "bending_weft",
                    e.bending_weft.unwrap(),
                    energy_rigidity(&bend_weft),
                ),
            ] {
                assert!(
                    (file / data - 1.0).abs() < 5e-3,
                    "{estimated} {what}: {file} in the file, {data} from {measured}"
                );
            }
            // What the data does not hold is the measured preset's, which took it from here.
            assert_eq!(
                (e.bending_hysteresis, e.damping, e.friction),
                (m.bending_hysteresis, m.damping, m.friction)
            );
        }
    }
}
