//! Physical material parameters of a cloth, per unit area or width.

use serde::{Deserialize, Serialize};

/// A fabric in SI units. The model turns these into per-element constants from rest lengths and
/// areas (see `model`), so the same material behaves the same at any mesh resolution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Areal density, kg/m².
    pub density: f64,
    /// Stretch stiffness of a strip pulled along its length with free sides (what a fabric
    /// tensile test measures: force per width per strain), N/m.
    pub stretch: f64,
    /// In-plane shear stiffness, N/m.
    pub shear: f64,
    /// Bending rigidity per unit width, N·m (moment per width per curvature).
    pub bending: f64,
    /// Bending hysteresis per unit width, N·m/m (Kawabata's HB, half the width of the moment–
    /// curvature loop): a rate-independent friction moment that opposes any change of a fold.
    /// It is the fabric's own internal friction (yarns rubbing) and what lets folds settle.
    #[serde(default)]
    pub bending_hysteresis: f64,
    /// Stiffness-proportional (Rayleigh) damping of the fabric's internal friction, s:
    /// damping force = −damping · K · v. It does not slow rigid motion, so free fall stays free.
    pub damping: f64,
    /// Coulomb friction coefficient against colliders.
    pub friction: f64,
    /// Distance the cloth keeps off collider surfaces, m.
    pub thickness: f64,
    /// Stretch stiffness along the weft, N/m, where it differs from the warp's (`stretch` is then
    /// the warp's). Between them an edge at angle θ to the warp gets E_warp cos²θ + E_weft sin²θ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stretch_weft: Option<f64>,
    /// Bending rigidity for curvature along the weft, N·m, where it differs from the warp's
    /// (`bending`, curvature along the warp: a fold line across the warp yarns).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bending_weft: Option<f64>,
    /// How the cloth is cut: the warp's angle to the mesh's U direction, degrees (0: straight
    /// grain along U; 45: bias cut). Without UVs, U is the world X axis projected on the cloth.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub grain_angle: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Material {
    /// A plain cotton shirting: the reference scene's fabric.
    pub fn cotton() -> Self {
        Material {
            density: 0.15,
            stretch: 2000.0,
            shear: 50.0,
            bending: 5.0e-6,
            bending_hysteresis: 1.0e-4,
            damping: 2.0e-3,
            friction: 0.8,
            thickness: 2.0e-3,
            stretch_weft: None,
            bending_weft: None,
            grain_angle: 0.0,
        }
    }

    /// Stretch stiffness (uniaxial, N/m) along a direction at angle θ to the warp, from cos θ.
    pub fn stretch_at(&self, cos: f64) -> f64 {
        let c2 = cos * cos;
        self.stretch * c2 + self.stretch_weft.unwrap_or(self.stretch) * (1.0 - c2)
    }

    /// Bending rigidity (N·m) for curvature along a direction at angle φ to the warp, from cos φ.
    pub fn bending_at(&self, cos: f64) -> f64 {
        let c2 = cos * cos;
        self.bending * c2 + self.bending_weft.unwrap_or(self.bending) * (1.0 - c2)
    }

    /// Refuses parameters no fabric has; the message names the parameter and its unit.
    pub fn validate(&self) -> Result<(), String> {
        let weft_stretch = self.stretch_weft.unwrap_or(self.stretch);
        let weft_bending = self.bending_weft.unwrap_or(self.bending);
        let checks: [(&str, f64, &str, bool); 11] = [
            ("density", self.density, "kg/m²", self.density > 0.0),
            ("stretch", self.stretch, "N/m", self.stretch > 0.0),
            ("shear", self.shear, "N/m", self.shear >= 0.0),
            ("bending", self.bending, "N·m", self.bending >= 0.0),
            (
                "bending_hysteresis",
                self.bending_hysteresis,
                "N·m/m",
                self.bending_hysteresis >= 0.0,
            ),
            ("damping", self.damping, "s", self.damping >= 0.0),
            ("friction", self.friction, "", self.friction >= 0.0),
            ("thickness", self.thickness, "m", self.thickness > 0.0),
            ("stretch_weft", weft_stretch, "N/m", weft_stretch > 0.0),
            ("bending_weft", weft_bending, "N·m", weft_bending >= 0.0),
            ("grain_angle", self.grain_angle, "°", true),
        ];
        for (name, value, unit, ok) in checks {
            if !value.is_finite() || !ok {
                let need = if matches!(name, "density" | "stretch" | "thickness" | "stretch_weft") {
                    "> 0"
                } else {
                    ">= 0"
                };
                return Err(format!("material `{name}` = {value} {unit} is out of range (must be finite and {need})"));
            }
        }
        Ok(())
    }
}
