//! The textile industry's own tests, simulated on a preset: the Peirce / ASTM D1388 cantilever.
//! A strip is pushed over an edge until its tip's chord falls 41.5° below the horizontal; then
//! the bending length is c = l (cos(θ/2) / (8 tan θ))^{1/3} (≈ l/2) and the flexural rigidity
//! G = W c³ (W the weight per area). The overhang is found twice: by simulating the strip
//! (bisection on its length, each length settled), and from the large-deflection elastica of the
//! preset's parameters; the second is what the first must match.

use serde::Serialize;
use weft_core::{Material, SolverSettings};
use weft_presets::Preset;

use crate::references::{elastica_tip_position, settled_tip};

/// The test's angle, degrees.
pub const PEIRCE_ANGLE: f64 = 41.5;

#[derive(Clone, Debug, Serialize)]
pub struct CantileverTest {
    pub preset: String,
    /// Overhang at which the simulated strip's tip reaches the 41.5° line, m.
    pub overhang_m: f64,
    /// The same from the elastica, m.
    pub elastica_overhang_m: f64,
    /// Peirce's bending length from the simulated overhang, m.
    pub bending_length_m: f64,
    /// G = W c³, N·m (per unit width).
    pub flexural_rigidity_nm: f64,
    /// The preset's bending rigidity B, N·m.
    pub preset_bending_nm: f64,
    /// |overhang − elastica overhang| / elastica overhang.
    pub relative_error: f64,
}

/// Peirce's bending length for an overhang `l` at angle `theta` (rad).
pub fn bending_length(l: f64, theta: f64) -> f64 {
    l * ((theta / 2.0).cos() / (8.0 * theta.tan())).cbrt()
}

/// The length at which `angle(length)` reaches `target` (it grows with length), by bisection.
fn find_length(
    mut angle: impl FnMut(f64) -> anyhow::Result<f64>,
    scale: f64,
    target: f64,
) -> anyhow::Result<f64> {
    let (mut lo, mut hi) = (0.2 * scale, 8.0 * scale);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if angle(mid)? < target {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-4 * scale {
            break;
        }
    }
    Ok(0.5 * (lo + hi))
}

/// Runs the cantilever test on `preset` with a strip of `segments` elements.
pub fn cantilever(
    preset: &Preset,
    settings: &SolverSettings,
    segments: usize,
) -> anyhow::Result<CantileverTest> {
    // A static test of the elastic response: no hysteresis, which would hold the strip short.
    let material = Material {
        bending_hysteresis: 0.0,
        ..preset.material.clone()
    };
    let w = material.density * 9.81;
    let b = material.bending;
    if b <= 0.0 {
        anyhow::bail!(
            "preset `{}` has no bending rigidity: it has no cantilever length",
            preset.name
        );
    }
    let theta = PEIRCE_ANGLE.to_radians();
    let scale = (b / w).cbrt();
    let elastica = find_length(
        |l| {
            let (x, y) = elastica_tip_position(l, b, w);
            Ok(y.atan2(x))
        },
        scale,
        theta,
    )?;
    let overhang = find_length(
        |l| {
            let (x, y) = settled_tip(settings, segments, l, &material)?;
            Ok(y.atan2(x))
        },
        scale,
        theta,
    )?;
    let c = bending_length(overhang, theta);
    Ok(CantileverTest {
        preset: preset.name.clone(),
        overhang_m: overhang,
        elastica_overhang_m: elastica,
        bending_length_m: c,
        flexural_rigidity_nm: w * c * c * c,
        preset_bending_nm: b,
        relative_error: (overhang - elastica).abs() / elastica,
    })
}
