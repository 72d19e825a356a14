//! `weft stability`: where each solver fails. A small sheet, pinned along one edge, swings down
//! from horizontal for 0.4 s; every solver runs it over a grid of stretch stiffness against time
//! step. A run is *exploded* when it goes unstable (non-finite state, strain beyond 100 %, a
//! particle beyond 200 m/s), *inaccurate* when its final positions are more than 5 % of the sheet's
//! size (RMS) from a converged run (implicit Euler at 2048 substeps), else *stable*. The map goes to
//! CSV, JSON, SVG and PNG, with each solver's boundary: the largest stable step for a stiffness.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;
use weft_core::{metrics, Method, SolverSettings};

pub use weft_core::references::{sheet_model, swing, SWING_FRAMES as FRAMES, SWING_SIZE as SIZE};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    Stable,
    Inaccurate,
    Exploded,
}

#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    pub solver: String,
    /// Stretch stiffness, N/m.
    pub stiffness: f64,
    pub substeps: usize,
    /// Time step, s.
    pub step: f64,
    pub verdict: Verdict,
    /// RMS distance of the final positions from the converged run, as a fraction of the size.
    pub error: f64,
}

/// The stiffnesses and substep counts of the map.
pub fn grid() -> (Vec<f64>, Vec<usize>) {
    (
        vec![1e1, 1e2, 1e3, 1e4, 1e5],
        (0..12).map(|k| 1usize << k).collect(),
    )
}

/// Runs the whole map for `methods`.
pub fn run(methods: &[Method]) -> Vec<Cell> {
    let (stiffnesses, substeps) = grid();
    let mut cells = Vec::new();
    for &k in &stiffnesses {
        let model = sheet_model(k, 0.0);
        let reference = swing(
            &model,
            &SolverSettings {
                substeps: 2048,
                max_halvings: 0,
                ..Default::default()
            },
        )
        .expect("the converged run is stable");
        for &method in methods {
            for &s in &substeps {
                // At a fixed step: the map is of where each step length fails, which a halved
                // substep would hide.
                let settings = SolverSettings {
                    method,
                    substeps: s,
                    max_halvings: 0,
                    ..Default::default()
                };
                let (verdict, error) = match swing(&model, &settings) {
                    Err(_) => (Verdict::Exploded, f64::NAN),
                    Ok(x) => {
                        let error = metrics::rms_distance(&x, &reference) / SIZE;
                        let v = if error > 0.05 {
                            Verdict::Inaccurate
                        } else {
                            Verdict::Stable
                        };
                        (v, error)
                    }
                };
                cells.push(Cell {
                    solver: method.name().into(),
                    stiffness: k,
                    substeps: s,
                    step: 1.0 / 25.0 / s as f64,
                    verdict,
                    error,
                });
            }
        }
    }
    cells
}

/// The largest step at which `solver` did not explode, per stiffness (None: it always exploded).
pub fn boundaries(cells: &[Cell], solver: &str) -> Vec<(f64, Option<f64>)> {
    let (stiffnesses, _) = grid();
    stiffnesses
        .iter()
        .map(|&k| {
            let step = cells
                .iter()
                .filter(|c| {
                    c.solver == solver && c.stiffness == k && c.verdict != Verdict::Exploded
                })
                .map(|c| c.step)
                .fold(None, |m: Option<f64>, s| Some(m.map_or(s, |m| m.max(s))));
            (k, step)
        })
        .collect()
}

/// Writes `stability.csv`, `.json`, `.svg` and `.png` into `dir`.
pub fn write(cells: &[Cell], dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let files: Vec<PathBuf> = ["csv", "json", "svg", "png"]
        .iter()
        .map(|e| dir.join(format!("stability.{e}")))
        .collect();
    let mut csv = String::from("solver,stiffness,substeps,step,verdict,error\n");
    for c in cells {
        csv += &format!(
            "{},{},{},{},{:?},{}\n",
            c.solver, c.stiffness, c.substeps, c.step, c.verdict, c.error
        );
    }
    weft_exporters::write_atomically(&files[0], |w| w.write_all(csv.to_lowercase().as_bytes()))?;
    let json = serde_json::to_string_pretty(cells)?;
    weft_exporters::write_atomically(&files[1], |w| w.write_all(json.as_bytes()))?;
    let plot = MapPlot {
        cells,
        fonts: crate::chart::fonts_available(),
    };
    crate::chart::save_plot(&plot, (1000, 700), &files[2], &files[3])?;
    Ok(files)
}

struct MapPlot<'a> {
    cells: &'a [Cell],
    fonts: bool,
}

impl crate::chart::Plot for MapPlot<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        draw(root, self.cells, self.fonts)
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    cells: &[Cell],
    fonts: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("drawing the map: {e}");
    root.fill(&WHITE).map_err(e)?;
    let mut solvers: Vec<&str> = cells.iter().map(|c| c.solver.as_str()).collect();
    solvers.sort_unstable();
    solvers.dedup();
    let columns = solvers.len().clamp(1, 2);
    let rows = solvers.len().div_ceil(columns).max(1);
    let panels = root.split_evenly((rows, columns));
    let (stiffnesses, substeps) = grid();
    for (panel, solver) in panels.iter().zip(&solvers) {
        let mut builder = ChartBuilder::on(panel);
        builder.margin(10);
        if fonts {
            builder
                .caption(
                    format!("{solver}: green stable, amber inaccurate, red exploded"),
                    ("sans-serif", 16),
                )
                .x_label_area_size(35)
                .y_label_area_size(55);
        }
        let (h_lo, h_hi) = (
            0.04 / *substeps.last().unwrap() as f64 / 1.5,
            0.04 / substeps[0] as f64 * 1.5,
        );
        let mut chart = builder
            .build_cartesian_2d(
                (h_lo..h_hi).log_scale(),
                (stiffnesses[0] / 3.0..stiffnesses.last().unwrap() * 3.0).log_scale(),
            )
            .map_err(e)?;
        let mut mesh = chart.configure_mesh();
        if fonts {
            mesh.x_desc("time step, s").y_desc("stretch stiffness, N/m");
        } else {
            mesh.disable_x_axis().disable_y_axis();
        }
        mesh.draw().map_err(e)?;
        let cell_w = 2f64.sqrt();
        let cell_h = 10f64.sqrt();
        chart
            .draw_series(cells.iter().filter(|c| c.solver == *solver).map(|c| {
                let colour = match c.verdict {
                    Verdict::Stable => RGBColor(60, 170, 60),
                    Verdict::Inaccurate => RGBColor(240, 170, 40),
                    Verdict::Exploded => RGBColor(210, 50, 40),
                };
                Rectangle::new(
                    [
                        (c.step / cell_w, c.stiffness / cell_h),
                        (c.step * cell_w, c.stiffness * cell_h),
                    ],
                    colour.filled(),
                )
            }))
            .map_err(e)?;
    }
    Ok(())
}
