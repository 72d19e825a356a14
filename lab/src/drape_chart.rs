//! `weft chart presets`: where each fabric sits. Every preset goes on the Cusick drapemeter
//! (`textile::cusick`, its specimens averaged) and is drawn as its drape coefficient against its
//! bending length (Peirce's c = (B / ρ g)^⅓, warp and weft), so a user sees which presets are
//! stiff or limp for their weight, and how far the measured curves lie from the linear presets.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;
use weft_core::SolverSettings;
use weft_presets::Preset;

use crate::chart::{fonts_available, save_plot, Plot};
use crate::textile;

/// One preset on the drapemeter.
#[derive(Clone, Debug, Serialize)]
pub struct PresetPoint {
    pub preset: String,
    /// Whether it carries measured curves (a `[wang2011]` preset) or linear constants (estimated,
    /// or linearised from a measured fabric: `denim`, `polyester`, `jersey`).
    pub measured: bool,
    /// Areal density, kg/m².
    pub density: f64,
    /// Peirce's bending length along warp and weft from the small-curvature rigidities, m.
    pub bending_length_warp_m: f64,
    pub bending_length_weft_m: f64,
    /// The specimens' mean drape coefficient and their standard deviation, %.
    pub drape_coefficient: f64,
    pub drape_spread: f64,
    pub specimens: usize,
    /// Nodes (folds) of the first specimen.
    pub nodes: usize,
    pub wall_s: f64,
}

/// Runs the drapemeter on each preset (`rings` rings, `specimens` specimens each).
pub fn run(presets: &[Preset], rings: usize, specimens: usize) -> Result<Vec<PresetPoint>> {
    let g = 9.81;
    presets
        .iter()
        .map(|p| {
            let start = std::time::Instant::now();
            let (r, _, _) = textile::cusick(p, &SolverSettings::default(), rings, specimens)
                .with_context(|| format!("the drapemeter on `{}`", p.name))?;
            let c = &r.specimen_coefficients;
            let mean = c.iter().sum::<f64>() / c.len() as f64;
            let spread = if c.len() > 1 {
                (c.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (c.len() - 1) as f64).sqrt()
            } else {
                0.0
            };
            let m = &p.material;
            let length = |b: f64| (b / (m.density * g)).cbrt();
            Ok(PresetPoint {
                preset: p.name.clone(),
                measured: p.wang2011.is_some(),
                density: m.density,
                bending_length_warp_m: length(m.bending),
                bending_length_weft_m: length(m.bending_weft.unwrap_or(m.bending)),
                drape_coefficient: r.drape_coefficient,
                drape_spread: spread,
                specimens: c.len(),
                nodes: r.nodes,
                wall_s: start.elapsed().as_secs_f64(),
            })
        })
        .collect()
}

/// Writes `presets.csv`, `.json`, `.svg` and `.png` into `dir`.
pub fn write(points: &[PresetPoint], dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut csv = String::from(
        "preset,measured,density,bending_length_warp_m,bending_length_weft_m,\
         drape_coefficient,drape_spread,specimens,nodes,wall_s\n",
    );
    for p in points {
        csv += &format!(
            "{},{},{},{},{},{},{},{},{},{}\n",
            p.preset,
            p.measured,
            p.density,
            p.bending_length_warp_m,
            p.bending_length_weft_m,
            p.drape_coefficient,
            p.drape_spread,
            p.specimens,
            p.nodes,
            p.wall_s
        );
    }
    let files = ["csv", "json", "svg", "png"].map(|e| dir.join(format!("presets.{e}")));
    weft_exporters::write_atomically(&files[0], |w| w.write_all(csv.as_bytes()))?;
    let json = serde_json::to_string_pretty(points)?;
    weft_exporters::write_atomically(&files[1], |w| w.write_all(json.as_bytes()))?;
    let plot = DrapePlot {
        points,
        fonts: fonts_available(),
    };
    save_plot(&plot, (900, 650), &files[2], &files[3])?;
    Ok(files.to_vec())
}

struct DrapePlot<'a> {
    points: &'a [PresetPoint],
    fonts: bool,
}

impl Plot for DrapePlot<'_> {
    /// Drape coefficient against bending length: a bar from the weft's length to the warp's at
    /// the drape, its specimens' spread as a vertical bar; linear presets blue, measured curves red.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("drawing the chart: {e}");
        root.fill(&WHITE).map_err(e)?;
        let cm = |m: f64| 100.0 * m;
        let (mut x0, mut x1) = (f64::MAX, f64::MIN);
        for p in self.points {
            for l in [p.bending_length_warp_m, p.bending_length_weft_m] {
                x0 = x0.min(cm(l));
                x1 = x1.max(cm(l));
            }
        }
        if self.points.is_empty() {
            (x0, x1) = (0.5, 5.0);
        }
        let mut builder = ChartBuilder::on(root);
        builder.margin(20);
        if self.fonts {
            builder
                .caption(
                    "Cusick drape against bending length, every preset",
                    ("sans-serif", 22),
                )
                .x_label_area_size(45)
                .y_label_area_size(60);
        }
        let mut chart = builder
            .build_cartesian_2d((x0 * 0.8..x1 * 1.25).log_scale(), 0.0..100.0)
            .map_err(e)?;
        let mut mesh = chart.configure_mesh();
        if self.fonts {
            mesh.x_desc("bending length (B / ρg)^⅓, cm (bar: weft to warp)")
                .y_desc("drape coefficient, %")
                .x_label_formatter(&|v| format!("{v:.1}"));
        } else {
            mesh.disable_x_axis().disable_y_axis();
        }
        mesh.draw().map_err(e)?;
        let mut labels = Vec::new();
        for (measured, colour, name) in [
            (false, RGBColor(31, 119, 180), "linear constants"),
            (
                true,
                RGBColor(214, 39, 40),
                "measured curves (Wang et al. 2011)",
            ),
        ] {
            let these: Vec<&PresetPoint> = self
                .points
                .iter()
                .filter(|p| p.measured == measured)
                .collect();
            let centre = |p: &PresetPoint| {
                (cm(p.bending_length_warp_m) * cm(p.bending_length_weft_m)).sqrt()
            };
            let dots = chart
                .draw_series(
                    these
                        .iter()
                        .map(|p| Circle::new((centre(p), p.drape_coefficient), 5, colour.filled())),
                )
                .map_err(e)?;
            if self.fonts {
                dots.label(name)
                    .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.filled()));
            }
            for p in &these {
                let y = p.drape_coefficient;
                let (a, b) = (cm(p.bending_length_weft_m), cm(p.bending_length_warp_m));
                chart
                    .draw_series(LineSeries::new([(a, y), (b, y)], colour.stroke_width(2)))
                    .map_err(e)?;
                let x = centre(p);
                chart
                    .draw_series(LineSeries::new(
                        [(x, y - p.drape_spread), (x, y + p.drape_spread)],
                        colour.stroke_width(2),
                    ))
                    .map_err(e)?;
                let label = p.preset.trim_start_matches("wang2011-").to_string();
                labels.push((label, chart.backend_coord(&(x, y)), colour));
            }
        }
        // Each label where it overlaps no other label and no dot: beside its dot, above or below,
        // right or left (a re-based preset sits on its measured source). Top to bottom.
        if self.fonts {
            labels.sort_by_key(|(_, (_, y), _)| *y);
            // Every dot is in the way of every label.
            let mut placed: Vec<(i32, i32, i32, i32)> = labels
                .iter()
                .map(|(_, (x, y), _)| (x - 6, y - 6, x + 6, y + 6))
                .collect();
            for (label, (px, py), colour) in labels {
                let (w, h) = (7 * label.chars().count() as i32, 14);
                let candidates: Vec<(i32, i32)> = [-18, 4, -32, 18, -46, 32, -60, 46]
                    .into_iter()
                    .flat_map(|dy| [(8, dy), (-8 - w, dy)])
                    .collect();
                let boxed = |(dx, dy): (i32, i32)| (px + dx, py + dy, px + dx + w, py + dy + h);
                let free = |b: &(i32, i32, i32, i32)| {
                    placed
                        .iter()
                        .all(|p| b.2 <= p.0 || p.2 <= b.0 || b.3 <= p.1 || p.3 <= b.1)
                };
                let offset = candidates
                    .iter()
                    .copied()
                    .find(|&c| free(&boxed(c)))
                    .unwrap_or(candidates[0]);
                placed.push(boxed(offset));
                root.draw(&Text::new(
                    label,
                    (px + offset.0, py + offset.1),
                    ("sans-serif", 13).into_font().color(&colour),
                ))
                .map_err(e)?;
            }
        }
        if self.fonts {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(e)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The four files are written, the CSV has a row per preset with its values, and the
    /// picture is drawn (with or without fonts) from points made up here.
    #[test]
    fn the_chart_writes_its_table_and_picture() {
        let dir = tempfile::tempdir().unwrap();
        let point = |name: &str, measured: bool, drape: f64| PresetPoint {
            preset: name.into(),
            measured,
            density: 0.2,
            bending_length_warp_m: 0.02,
            bending_length_weft_m: 0.015,
            drape_coefficient: drape,
            drape_spread: 1.5,
            specimens: 3,
            nodes: 6,
            wall_s: 1.0,
        };
        let points = [
            point("cotton", false, 55.0),
            point("wang2011-x", true, 70.0),
        ];
        let files = write(&points, dir.path()).unwrap();
        assert_eq!(files.len(), 4);
        let csv = std::fs::read_to_string(&files[0]).unwrap();
        assert_eq!(csv.lines().count(), 3, "{csv}");
        assert!(
            csv.contains("wang2011-x,true,0.2,0.02,0.015,70,1.5,3,6,1"),
            "{csv}"
        );
        let svg = std::fs::read_to_string(&files[2]).unwrap();
        assert!(svg.contains("<svg") && svg.contains("circle"), "{svg}");
        assert!(std::fs::metadata(&files[3]).unwrap().len() > 1000);
    }
}
