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
    /// curvature loop): a rate-independent friction moment that opposes any change of a fold,
    /// and holds a fold that less than it would change (`elements::fold_friction`). It is the
    /// fabric's own internal friction (yarns rubbing) and what lets folds settle.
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
    /// How the cloth resists stretch and shear in its plane (see `Membrane`).
    #[serde(default, skip_serializing_if = "Membrane::is_default")]
    pub membrane: Membrane,
    /// The tension–strain law of stretch (linear by default).
    #[serde(default, skip_serializing_if = "StretchLaw::is_linear")]
    pub stretch_law: StretchLaw,
    /// Strain at which the quintic law's tension equals the linear one's (`stretch` × strain);
    /// below it the quintic is softer, above it much stiffer. Only with `stretch_law = "quintic"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quintic_strain: Option<f64>,
    /// Measured bending moment against curvature, M(K), for curvature along the warp, in place
    /// of the linear `bending` (Kawabata KES-FB2, the loading half of the loop).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bending_curve: Option<BendingCurve>,
    /// M(K) for curvature along the weft, where it differs from the warp's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bending_curve_weft: Option<BendingCurve>,
    /// Measured shear force per length against shear angle, F(φ), in place of the linear
    /// `shear` (Kawabata KES-FB1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shear_curve: Option<ShearCurve>,
    /// Measured tension per width against strain, T(ε), along the warp, in place of `stretch`'s
    /// law (a strip test with free sides: engineering strain, N/m). With the triangle membrane.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stretch_curve: Option<StretchCurve>,
    /// T(ε) along the weft, where it differs from the warp's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stretch_curve_weft: Option<StretchCurve>,
}

/// The in-plane discretisation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Membrane {
    /// Per triangle, the warp and weft stretch conditions |w_u| − 1, |w_v| − 1 and the shear
    /// condition w_u·w_v (Baraff–Witkin): stretch along warp and weft and shear are independent,
    /// as in a woven fabric, on any mesh. The default: a drape does not depend on the mesh's
    /// resolution (cotton on the drapemeter: 55.5 % at 19 rings, 54.2 % at 31), and a measured
    /// shear curve means what it says.
    #[default]
    Triangles,
    /// A spring per edge (Stadler's 2005 particle model). The edges also carry shear, so a sheet
    /// shears with about 3/8 of its stretch stiffness besides `shear`: for cotton 15 times its
    /// measured shear rigidity. A coarse mesh then locks (it cannot fold without shearing) and
    /// drapes too stiffly: cotton on the drapemeter gives 63.5 % at 19 rings, 55.0 % at 41.
    EdgeSprings,
}

impl Membrane {
    fn is_default(&self) -> bool {
        *self == Membrane::Triangles
    }
}

/// Tension per width against strain.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StretchLaw {
    /// T = E ε.
    #[default]
    Linear,
    /// Stadler's (2005) near-inextensible law (Formulas 4, 5, 14): T = E ε₀ (ε/ε₀)⁴ in tension, and in
    /// compression the repelling T = −E ε₀ (|ε|/ε₀)⁴ (5 + 4ε) / (5 (1 + ε)²), which grows
    /// without bound as an edge shrinks to nothing. ε₀ is `quintic_strain`.
    Quintic,
}

impl StretchLaw {
    fn is_linear(&self) -> bool {
        *self == StretchLaw::Linear
    }
}

/// A measured bending curve: points (curvature 1/m, moment per width N·m/m) from the origin, or
/// the odd polynomial M = c₁ K + c₂ K|K| + c₃ K³ + … (coefficients in SI units).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BendingCurve {
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub curvature: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub moment: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub polynomial: Vec<f64>,
}

/// A measured shear curve: points (shear angle in degrees, force per length N/m) from the
/// origin, or the odd polynomial F = c₁ φ + c₂ φ|φ| + … with φ in radians.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShearCurve {
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub angle: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub force: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub polynomial: Vec<f64>,
}

/// A measured tensile curve: points (engineering strain, tension per width N/m) from the origin,
/// or the odd polynomial T = c₁ ε + c₂ ε|ε| + … (N/m). Compression mirrors tension.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StretchCurve {
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub strain: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tension: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub polynomial: Vec<f64>,
}

impl StretchCurve {
    pub fn curve(&self) -> Result<Curve, String> {
        Curve::new(&self.strain, &self.tension, &self.polynomial)
    }
}

/// A response curve y(x) for x ≥ 0, extended oddly (y(−x) = −y(x)): piecewise linear through
/// points that start at the origin (the last segment's slope beyond them), or a polynomial
/// Σ cₖ x^k (k from 1) in |x|. Monotone non-decreasing, so the energy it stands for is convex.
#[derive(Clone, Debug, PartialEq)]
pub enum Curve {
    Points { x: Vec<f64>, y: Vec<f64> },
    Polynomial(Vec<f64>),
}

impl Curve {
    /// From points or coefficients; the message says what is wrong.
    pub fn new(x: &[f64], y: &[f64], polynomial: &[f64]) -> Result<Curve, String> {
        let curve = match (x.is_empty() && y.is_empty(), polynomial.is_empty()) {
            (false, true) => {
                if x.len() != y.len() || x.len() < 2 {
                    return Err(format!(
                        "needs as many values as points, at least two ({} and {})",
                        x.len(),
                        y.len()
                    ));
                }
                if x[0] != 0.0 || y[0] != 0.0 {
                    return Err("must start at the origin (0, 0)".into());
                }
                // (Written so that NaN fails too.)
                if x.windows(2)
                    .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
                {
                    return Err("points must be in increasing order".into());
                }
                Curve::Points {
                    x: x.to_vec(),
                    y: y.to_vec(),
                }
            }
            (true, false) => Curve::Polynomial(polynomial.to_vec()),
            (true, true) => return Err("has neither points nor a polynomial".into()),
            (false, false) => return Err("has both points and a polynomial".into()),
        };
        if !x.iter().chain(y).chain(polynomial).all(|v| v.is_finite()) {
            return Err("has a value that is not a finite number".into());
        }
        // Non-decreasing: checked at the points, or sampled for a polynomial.
        let top = x.last().copied().unwrap_or(1.0);
        for k in 0..=200 {
            let (_, slope) = curve.eval(top * k as f64 / 200.0);
            if slope < 0.0 {
                return Err("must not fall (a falling curve has no stable rest state)".into());
            }
        }
        if curve.eval(top).0 <= 0.0 {
            return Err("must rise above zero".into());
        }
        Ok(curve)
    }

    /// y(x) and y′(x).
    #[inline]
    pub fn eval(&self, x: f64) -> (f64, f64) {
        let (s, a) = (x.signum(), x.abs());
        match self {
            Curve::Points { x: px, y: py } => {
                // The segment [x_k, x_k+1] holding a (the last one beyond the points).
                let k = (px[1..].partition_point(|&p| p < a)).min(px.len() - 2);
                let slope = (py[k + 1] - py[k]) / (px[k + 1] - px[k]);
                (s * (py[k] + slope * (a - px[k])), slope)
            }
            Curve::Polynomial(c) => {
                let (mut y, mut dy, mut p) = (0.0, 0.0, 1.0);
                for (k, ck) in c.iter().enumerate() {
                    dy += ck * (k + 1) as f64 * p;
                    p *= a;
                    y += ck * p;
                }
                (s * y, dy)
            }
        }
    }

    /// ∫₀ˣ y dx (even in x): the energy density the curve stands for.
    pub fn integral(&self, x: f64) -> f64 {
        let a = x.abs();
        match self {
            Curve::Points { x: px, y: py } => {
                let mut e = 0.0;
                for k in 0..px.len() - 1 {
                    let hi = if k == px.len() - 2 {
                        a
                    } else {
                        a.min(px[k + 1])
                    };
                    if hi <= px[k] {
                        break;
                    }
                    let slope = (py[k + 1] - py[k]) / (px[k + 1] - px[k]);
                    let d = hi - px[k];
                    e += py[k] * d + 0.5 * slope * d * d;
                }
                e
            }
            Curve::Polynomial(c) => c
                .iter()
                .enumerate()
                .map(|(k, ck)| ck * a.powi(k as i32 + 2) / (k + 2) as f64)
                .sum(),
        }
    }

    /// The slope at the origin (the linear constant the curve starts with).
    pub fn initial_slope(&self) -> f64 {
        self.eval(0.0).1
    }

    /// The x ≥ 0 at which the curve reaches `y` ≥ 0 (the first, where it holds level).
    pub fn inverse(&self, y: f64) -> f64 {
        let y = y.max(0.0);
        match self {
            Curve::Points { x: px, y: py } => {
                let k = py[1..].partition_point(|&p| p < y).min(px.len() - 2);
                let slope = (py[k + 1] - py[k]) / (px[k + 1] - px[k]);
                if slope > 0.0 {
                    px[k] + (y - py[k]) / slope
                } else {
                    px[k]
                }
            }
            Curve::Polynomial(_) => {
                let mut hi = 1.0;
                while self.eval(hi).0 < y && hi < 1e12 {
                    hi *= 2.0;
                }
                let mut lo = 0.0;
                for _ in 0..100 {
                    let mid = 0.5 * (lo + hi);
                    if self.eval(mid).0 < y {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                0.5 * (lo + hi)
            }
        }
    }

    /// The steepest slope for |x| up to `x` (for step-size bounds).
    pub fn max_slope(&self, x: f64) -> f64 {
        match self {
            Curve::Points { x: px, .. } => px
                .iter()
                .filter(|&&p| p < x)
                .map(|&p| self.eval(p).1)
                .fold(self.eval(x).1, f64::max),
            Curve::Polynomial(_) => (0..=100)
                .map(|k| self.eval(x * k as f64 / 100.0).1)
                .fold(0.0, f64::max),
        }
    }
}

impl BendingCurve {
    pub fn curve(&self) -> Result<Curve, String> {
        Curve::new(&self.curvature, &self.moment, &self.polynomial)
    }
}

impl ShearCurve {
    /// The curve in radians.
    pub fn curve(&self) -> Result<Curve, String> {
        let radians: Vec<f64> = self.angle.iter().map(|a| a.to_radians()).collect();
        Curve::new(&radians, &self.force, &self.polynomial)
    }
}

/// The stretch law as a dimensionless τ(ε) with T = E τ(ε), and τ′(ε).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Tension {
    #[default]
    Linear,
    Quintic {
        strain: f64,
    },
}

impl Tension {
    #[inline]
    pub fn eval(&self, e: f64) -> (f64, f64) {
        match *self {
            Tension::Linear => (e, 1.0),
            Tension::Quintic { strain } => {
                let s3 = strain * strain * strain;
                if e >= 0.0 {
                    (e.powi(4) / s3, 4.0 * e.powi(3) / s3)
                } else {
                    // u = −ε: τ = −u⁴ (5 + 4ε) / (5 ε₀³ (1 + ε)²).
                    let u = -e;
                    let q = (1.0 + e).max(1e-6);
                    let g = u.powi(4) * (5.0 + 4.0 * e) / (q * q);
                    let dg = -4.0 * u.powi(3) * (5.0 + 4.0 * e) / (q * q)
                        + 4.0 * u.powi(4) / (q * q)
                        - 2.0 * u.powi(4) * (5.0 + 4.0 * e) / (q * q * q);
                    (-g / (5.0 * s3), -dg / (5.0 * s3))
                }
            }
        }
    }

    /// ∫₀^ε τ dε.
    pub fn energy(&self, e: f64) -> f64 {
        match *self {
            Tension::Linear => 0.5 * e * e,
            Tension::Quintic { strain } => {
                let s3 = strain * strain * strain;
                if e >= 0.0 {
                    e.powi(5) / (5.0 * s3)
                } else {
                    (-e).powi(5) / (5.0 * s3 * (1.0 + e).max(1e-6))
                }
            }
        }
    }
}

/// Warp and weft curves where either is given: a missing weft curve is the warp's (or the weft's
/// linear constant, where given), a missing warp curve the warp's linear constant.
fn curve_pair(
    warp: Option<Result<Curve, String>>,
    weft: Option<Result<Curve, String>>,
    warp_linear: f64,
    weft_linear: Option<f64>,
) -> Result<Option<(Curve, Curve)>, String> {
    let linear = |e: f64| Curve::Points {
        x: vec![0.0, 1.0],
        y: vec![0.0, e],
    };
    Ok(match (warp.transpose()?, weft.transpose()?) {
        (None, None) => None,
        (Some(w), None) => {
            let weft = weft_linear.map_or_else(|| w.clone(), linear);
            Some((w, weft))
        }
        (None, Some(f)) => Some((linear(warp_linear), f)),
        (Some(w), Some(f)) => Some((w, f)),
    })
}

/// ε₀ of the quintic law where a material does not give one.
pub const DEFAULT_QUINTIC_STRAIN: f64 = 0.01;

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
            membrane: Membrane::Triangles,
            stretch_law: StretchLaw::Linear,
            quintic_strain: None,
            bending_curve: None,
            bending_curve_weft: None,
            shear_curve: None,
            stretch_curve: None,
            stretch_curve_weft: None,
        }
    }

    /// Peirce's bending length c = (B / w)^(1/3) of the softer direction, m, with w = ρ g the
    /// weight per area: the length scale of the fabric's folds (infinite without gravity).
    pub fn bending_length(&self, gravity: f64) -> f64 {
        let b = self.bending.min(self.bending_weft.unwrap_or(self.bending));
        (b / (self.density * gravity)).cbrt()
    }

    /// The stretch law with its parameter.
    pub fn tension(&self) -> Tension {
        match self.stretch_law {
            StretchLaw::Linear => Tension::Linear,
            StretchLaw::Quintic => Tension::Quintic {
                strain: self.quintic_strain.unwrap_or(DEFAULT_QUINTIC_STRAIN),
            },
        }
    }

    /// The warp's and weft's bending curves, if the material has any (a missing one is the
    /// other's, or the linear rigidity as a one-segment curve).
    pub fn bending_curves(&self) -> Result<Option<(Curve, Curve)>, String> {
        curve_pair(
            self.bending_curve.as_ref().map(|c| c.curve()),
            self.bending_curve_weft.as_ref().map(|c| c.curve()),
            self.bending,
            self.bending_weft,
        )
    }

    /// The warp's and weft's tensile curves, likewise.
    pub fn stretch_curves(&self) -> Result<Option<(Curve, Curve)>, String> {
        curve_pair(
            self.stretch_curve.as_ref().map(|c| c.curve()),
            self.stretch_curve_weft.as_ref().map(|c| c.curve()),
            self.stretch,
            self.stretch_weft,
        )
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
        if let Some(e) = self.quintic_strain {
            if !(e.is_finite() && e > 0.0 && e < 1.0) {
                return Err(format!(
                    "material `quintic_strain` = {e} is out of range (must be between 0 and 1)"
                ));
            }
            if self.stretch_law != StretchLaw::Quintic {
                return Err(
                    "material `quintic_strain` is given but `stretch_law` is not \"quintic\""
                        .into(),
                );
            }
        }
        for (name, curve) in [
            (
                "bending_curve",
                self.bending_curve.as_ref().map(|c| c.curve()),
            ),
            (
                "bending_curve_weft",
                self.bending_curve_weft.as_ref().map(|c| c.curve()),
            ),
            ("shear_curve", self.shear_curve.as_ref().map(|c| c.curve())),
            (
                "stretch_curve",
                self.stretch_curve.as_ref().map(|c| c.curve()),
            ),
            (
                "stretch_curve_weft",
                self.stretch_curve_weft.as_ref().map(|c| c.curve()),
            ),
        ] {
            if let Some(Err(why)) = curve {
                return Err(format!("material `{name}` {why}"));
            }
        }
        if self.stretch_curve.is_some() || self.stretch_curve_weft.is_some() {
            if self.membrane != Membrane::Triangles {
                return Err("material `stretch_curve` needs `membrane = \"triangles\"` (edge springs take the linear or quintic law)".into());
            }
            if self.stretch_law != StretchLaw::Linear {
                return Err(
                    "material `stretch_curve` replaces `stretch_law`; give one or the other".into(),
                );
            }
        }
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

#[cfg(test)]
mod tests {
    use super::Curve;

    /// Piecewise-linear curves, worked by hand: (0, 0), (1, 2), (3, 3). Fails if interpolation
    /// picks the wrong segment, the extrapolation beyond the last point loses its slope, the odd
    /// extension loses its sign, or the integral (the energy) misses a segment.
    #[test]
    fn a_point_curve_interpolates_extrapolates_and_integrates() {
        let c = Curve::new(&[0.0, 1.0, 3.0], &[0.0, 2.0, 3.0], &[]).unwrap();
        assert_eq!(c.eval(0.5), (1.0, 2.0));
        assert_eq!(c.eval(1.0), (2.0, 2.0));
        assert_eq!(c.eval(2.0), (2.5, 0.5));
        // Beyond the last point: the last segment's slope.
        assert_eq!(c.eval(5.0), (4.0, 0.5));
        // Odd: y(−x) = −y(x), the slope even.
        assert_eq!(c.eval(-2.0), (-2.5, 0.5));
        // ∫₀² y = ∫₀¹ 2x + ∫₁² (2 + (x − 1)/2) = 1 + 2.25.
        assert!((c.integral(2.0) - 3.25).abs() < 1e-15);
        assert!((c.integral(-2.0) - 3.25).abs() < 1e-15);
        // ∫₀⁵ = 1 + (2·4 + ½·0.5·4²): the last segment carries on to 5.
        assert!((c.integral(5.0) - 13.0).abs() < 1e-12);
    }

    /// y = 2x + 3x² (in |x|, odd): y(2) = 16, y′(2) = 14, ∫₀² = 4 + 8.
    #[test]
    fn a_polynomial_curve_evaluates_with_its_derivative() {
        let c = Curve::new(&[], &[], &[2.0, 3.0]).unwrap();
        assert_eq!(c.eval(2.0), (16.0, 14.0));
        assert_eq!(c.eval(-2.0), (-16.0, 14.0));
        assert!((c.integral(2.0) - 12.0).abs() < 1e-12);
        // The integral's derivative is the curve.
        let h = 1e-6;
        let fd = (c.integral(0.7 + h) - c.integral(0.7 - h)) / (2.0 * h);
        assert!((fd - c.eval(0.7).0).abs() < 1e-8);
    }

    /// Every refusal names what is wrong.
    #[test]
    fn bad_curves_are_refused_with_a_reason() {
        let refused = |x: &[f64], y: &[f64], p: &[f64]| Curve::new(x, y, p).unwrap_err();
        assert!(refused(&[0.0, 1.0], &[0.0], &[]).contains("as many values"));
        assert!(refused(&[0.0], &[0.0], &[]).contains("at least two"));
        assert!(refused(&[0.1, 1.0], &[0.0, 1.0], &[]).contains("origin"));
        assert!(refused(&[0.0, 2.0, 1.0], &[0.0, 1.0, 2.0], &[]).contains("increasing"));
        assert!(refused(&[0.0, 1.0, 2.0], &[0.0, 2.0, 1.0], &[]).contains("must not fall"));
        assert!(refused(&[], &[], &[1.0, -5.0]).contains("must not fall"));
        assert!(refused(&[0.0, 1.0], &[0.0, 0.0], &[]).contains("rise above zero"));
        assert!(refused(&[0.0, 1.0], &[0.0, f64::NAN], &[]).contains("finite"));
        assert!(refused(&[], &[], &[]).contains("neither"));
        assert!(refused(&[0.0, 1.0], &[0.0, 1.0], &[1.0]).contains("both"));
    }
}
