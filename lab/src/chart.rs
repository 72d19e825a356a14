//! `weft chart`: speed against accuracy. Every solver runs a reference scene at a ladder of
//! substep (and iteration) counts; each run gives a wall time and an error against the analytic
//! answer (cantilever, the cantilever with bending hysteresis, catenary) or a converged run
//! (tablecloth: implicit Euler at 64 substeps, on one specimen or an ensemble of them, as its
//! folds are chaotic).
//! The points go to CSV and JSON, and to an SVG and a PNG of error against time, one curve per
//! solver: the lower left is better, and the curve's lower-left edge is what each solver can do.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;
use weft_core::solver::explicit::stable_step;
use weft_core::{metrics, Method, SolverSettings, Vec3};

use crate::bench;
use weft_core::references;

/// The scenes `weft chart` knows.
pub const SCENES: &[&str] = &["tablecloth", "cantilever", "hysteresis", "catenary"];

/// One run of the chart.
#[derive(Clone, Debug, Serialize)]
pub struct ChartPoint {
    pub scene: String,
    pub solver: String,
    pub subdivisions: usize,
    pub substeps: usize,
    pub iterations: usize,
    pub wall_s: f64,
    /// Relative error against the analytic answer, or for the tablecloth the RMS distance of the
    /// final positions from the converged run, m.
    pub error: f64,
    /// Tablecloth only: drape coefficient (the specimens' mean), and its difference from the
    /// converged run's (points).
    pub drape_coefficient: Option<f64>,
    pub drape_error: Option<f64>,
    /// Tablecloth only: specimens run at this setting (each with its own waviness), the
    /// standard deviation of their drape coefficients (points), and the converged runs' mean
    /// coefficient and standard deviation. With one specimen the deviations are absent.
    pub specimens: usize,
    pub drape_spread: Option<f64>,
    pub reference_drape: Option<f64>,
    pub reference_spread: Option<f64>,
    /// Tablecloth with several specimens: the mean RMS distance between the converged runs of
    /// two specimens, m. Fold selection is chaotic, so a position error near it is as close to
    /// "the" converged shape as the scene allows.
    pub position_floor: Option<f64>,
    /// Static references only: the fastest particle's speed at the end, m/s.
    pub final_speed: Option<f64>,
    /// Why the point has no error to draw (such points are not drawn): the run went unstable,
    /// was not run, or a static reference had not come to rest (`references::AT_REST`), so
    /// its error is that of a moving cloth.
    pub unstable: Option<String>,
}

/// The settings each solver is charted at, cheapest first. Explicit Euler starts just above its
/// stability limit for the scene's model (found from `stable_step`). `settling` scenes (the
/// static references) give XPBD the small steps it needs to reach a stiff strip's shape; on
/// the tablecloth, whose cloth is still moving, it climbs in iterations as well.
pub fn ladder(method: Method, stable_substeps: usize, settling: bool) -> Vec<SolverSettings> {
    // Fixed substeps: the ladder charts what a step length costs and gives, so none is halved
    // (`max_halvings`, the default's adaptive step, would move the points along it).
    let with = |substeps: usize, iterations: usize| SolverSettings {
        method,
        substeps,
        iterations,
        max_halvings: 0,
        ..Default::default()
    };
    match method {
        Method::Implicit => [2, 4, 8, 16, 32].map(|s| with(s, 10)).to_vec(),
        Method::QuasiNewton => [(1, 10), (2, 10), (2, 20), (4, 20), (8, 20)]
            .map(|(s, i)| with(s, i))
            .to_vec(),
        // XPBD reaches a stiff strip's static shape only with small steps (one sweep per
        // substep is accurate once h² W″ Σ w|∇C|² ≪ 1), so its ladder climbs in substeps.
        Method::Xpbd if settling => [(16, 10), (64, 4), (256, 1), (1024, 1), (2048, 1)]
            .map(|(s, i)| with(s, i))
            .to_vec(),
        Method::Xpbd => [(8, 10), (16, 10), (32, 10), (64, 20), (128, 20)]
            .map(|(s, i)| with(s, i))
            .to_vec(),
        Method::Vbd => [(4, 10), (8, 10), (16, 20), (32, 20), (64, 20)]
            .map(|(s, i)| with(s, i))
            .to_vec(),
        Method::Rapier => [(1, 4), (2, 4), (4, 4), (8, 8), (16, 8)]
            .map(|(s, i)| with(s, i))
            .to_vec(),
        Method::Explicit => [1.1, 2.0, 4.0]
            .map(|f| with((stable_substeps as f64 * f).ceil() as usize, 1))
            .to_vec(),
    }
}

/// Explicit Euler is not charted where it would need more substeps per frame than this.
pub const EXPLICIT_SUBSTEP_LIMIT: usize = 5000;

/// A point for a solver that was not run, saying why.
fn skipped(
    scene: &str,
    method: Method,
    subdivisions: usize,
    substeps: usize,
    why: String,
) -> ChartPoint {
    ChartPoint {
        scene: scene.into(),
        solver: method.name().into(),
        subdivisions,
        substeps,
        iterations: 1,
        wall_s: f64::NAN,
        error: f64::NAN,
        drape_coefficient: None,
        drape_error: None,
        specimens: 1,
        drape_spread: None,
        reference_drape: None,
        reference_spread: None,
        position_floor: None,
        final_speed: None,
        unstable: Some(why),
    }
}

/// The tablecloth's converged answer: implicit Euler at 64 substeps linearised at x₀ on each
/// specimen (the reference every measured drape since 2026-12-12 is against).
struct Converged {
    /// Each specimen's final positions.
    positions: Vec<Vec<Vec3>>,
    drape: f64,
    spread: Option<f64>,
    position_floor: Option<f64>,
}

/// The specimens charted: with `ensemble` 1 the scene as given (seed 0), else seeds 1..=ensemble.
fn seeds(ensemble: usize) -> Vec<u64> {
    if ensemble <= 1 {
        vec![0]
    } else {
        (1..=ensemble as u64).collect()
    }
}

/// Mean and (sample) standard deviation; no deviation for a single value.
fn mean_and_spread(values: &[f64]) -> (f64, Option<f64>) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let spread = (values.len() > 1)
        .then(|| (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (mean, spread)
}

/// Runs the chart of `scene` at `subdivisions` for `methods`. On the tablecloth, `ensemble`
/// specimens (each with its own waviness) run at every setting, and errors are measured
/// against the same specimen's converged run (1: the flat scene alone).
pub fn run(
    scene: &str,
    methods: &[Method],
    subdivisions: usize,
    ensemble: usize,
) -> Result<Vec<ChartPoint>> {
    let frame_time = 1.0 / 25.0;
    let tablecloth = scene == "tablecloth";
    // The model (for explicit Euler's stable step) and, for the tablecloth, the converged runs.
    let (model, converged) = if tablecloth {
        let (_, mesh) = weft_bake::demo::tablecloth(subdivisions)?;
        let model = weft_core::ClothModel::new(
            &mesh.mesh,
            &weft_presets::get("cotton")?.material,
            &[],
            Default::default(),
        )?;
        let runs = seeds(ensemble)
            .into_iter()
            .map(|seed| {
                bench::tablecloth_specimen(subdivisions, seed, |s| {
                    s.solver.substeps = 64;
                    s.solver.linearise_at = weft_core::Linearisation::Start;
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let drapes: Vec<f64> = runs.iter().map(|(r, _)| r.drape_coefficient).collect();
        let (drape, spread) = mean_and_spread(&drapes);
        let positions: Vec<Vec<Vec3>> = runs.into_iter().map(|(_, x)| x).collect();
        let mut pairs = Vec::new();
        for (i, a) in positions.iter().enumerate() {
            for b in &positions[i + 1..] {
                pairs.push(metrics::rms_distance(a, b));
            }
        }
        let position_floor = (!pairs.is_empty()).then(|| mean_and_spread(&pairs).0);
        let converged = Converged {
            positions,
            drape,
            spread,
            position_floor,
        };
        (model, Some(converged))
    } else if SCENES.contains(&scene) {
        (references::model(scene, subdivisions)?, None)
    } else {
        anyhow::bail!(
            "unknown chart scene `{scene}` (known: {}, presets)",
            SCENES.join(", ")
        );
    };
    let needed = (frame_time / stable_step(&model)).ceil() as usize;
    let mut points = Vec::new();
    for &method in methods {
        if method == Method::Explicit && needed > EXPLICIT_SUBSTEP_LIMIT {
            let why = format!("not run: explicit Euler needs {needed} substeps per frame here");
            points.push(skipped(scene, method, subdivisions, needed, why));
            continue;
        }
        for settings in ladder(method, needed, !tablecloth) {
            let mut point = skipped(
                scene,
                method,
                subdivisions,
                settings.substeps,
                String::new(),
            );
            point.iterations = settings.iterations;
            match &converged {
                Some(c) => {
                    let (mut wall, mut drapes, mut errors) = (0.0, Vec::new(), Vec::new());
                    point.unstable = None;
                    for (seed, reference_x) in seeds(ensemble).into_iter().zip(&c.positions) {
                        let (r, x) = bench::tablecloth_specimen(subdivisions, seed, |s| {
                            s.solver = settings.clone();
                        })?;
                        if r.unstable.is_some() {
                            point.unstable = r.unstable;
                            break;
                        }
                        wall += r.wall_s;
                        drapes.push(r.drape_coefficient);
                        errors.push(metrics::rms_distance(&x, reference_x));
                    }
                    point.specimens = c.positions.len();
                    point.reference_drape = Some(c.drape);
                    point.reference_spread = c.spread;
                    point.position_floor = c.position_floor;
                    if point.unstable.is_none() {
                        let (drape, spread) = mean_and_spread(&drapes);
                        // Wall time is per specimen, the time a user's one bake takes.
                        point.wall_s = wall / drapes.len() as f64;
                        point.error = mean_and_spread(&errors).0;
                        point.drape_coefficient = Some(drape);
                        point.drape_spread = spread;
                        point.drape_error = Some((drape - c.drape).abs());
                    }
                }
                None => match references::run(scene, &settings, subdivisions) {
                    Ok(o) => {
                        point.wall_s = o.wall_s;
                        point.error = o.relative_error;
                        point.final_speed = Some(o.final_speed);
                        point.unstable = (!o.at_rest()).then(|| {
                            format!(
                                "not at rest: still {:.1e} m/s after {} frames",
                                o.final_speed, o.frames
                            )
                        });
                    }
                    Err(e) => point.unstable = Some(format!("{e:#}")),
                },
            }
            points.push(point);
        }
    }
    Ok(points)
}

/// Writes `NAME.csv`, `NAME.json`, `NAME.svg` and `NAME.png` into `dir`; returns their paths.
pub fn write(points: &[ChartPoint], dir: &Path, name: &str) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut csv = String::from(
        "scene,solver,subdivisions,substeps,iterations,wall_s,error,drape_coefficient,drape_error,\
         specimens,drape_spread,reference_drape,reference_spread,position_floor,final_speed,\
         unstable\n",
    );
    let opt = |v: Option<f64>| v.map(|v| v.to_string()).unwrap_or_default();
    for p in points {
        csv += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            p.scene,
            p.solver,
            p.subdivisions,
            p.substeps,
            p.iterations,
            p.wall_s,
            p.error,
            opt(p.drape_coefficient),
            opt(p.drape_error),
            p.specimens,
            opt(p.drape_spread),
            opt(p.reference_drape),
            opt(p.reference_spread),
            opt(p.position_floor),
            opt(p.final_speed),
            p.unstable
                .as_deref()
                .unwrap_or("")
                .replace([',', '\n'], ";")
        );
    }
    let files = [
        dir.join(format!("{name}.csv")),
        dir.join(format!("{name}.json")),
        dir.join(format!("{name}.svg")),
        dir.join(format!("{name}.png")),
    ];
    weft_exporters::write_atomically(&files[0], |w| w.write_all(csv.as_bytes()))?;
    let json = serde_json::to_string_pretty(points)?;
    weft_exporters::write_atomically(&files[1], |w| w.write_all(json.as_bytes()))?;
    let title = format!(
        "{} at N = {}: error against wall time",
        points.first().map(|p| p.scene.as_str()).unwrap_or(name),
        points.first().map(|p| p.subdivisions).unwrap_or(0)
    );
    let plot = ChartPlot {
        points,
        title: &title,
        fonts: fonts_available(),
    };
    save_plot(&plot, (900, 600), &files[2], &files[3])?;
    Ok(files.to_vec())
}

/// A picture drawn the same way on any plotters backend.
pub trait Plot {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static;
}

/// Draws `plot` as an SVG and a PNG of `size` pixels, each under a temporary name renamed into
/// place when complete.
pub fn save_plot(plot: &impl Plot, size: (u32, u32), svg: &Path, png: &Path) -> Result<()> {
    let present = |e: String| anyhow::anyhow!("{e}");
    let tmp = weft_exporters::temporary_path(svg);
    {
        let root = SVGBackend::new(&tmp, size).into_drawing_area();
        plot.draw(&root)?;
        root.present().map_err(|e| present(e.to_string()))?;
    }
    std::fs::rename(&tmp, svg).with_context(|| format!("cannot write {}", svg.display()))?;
    // The PNG encoder picks the format by extension, so the temporary name ends in .png too.
    let tmp = weft_exporters::temporary_path(png).with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        plot.draw(&root)?;
        root.present().map_err(|e| present(e.to_string()))?;
    }
    std::fs::rename(&tmp, png).with_context(|| format!("cannot write {}", png.display()))?;
    Ok(())
}

struct ChartPlot<'a> {
    points: &'a [ChartPoint],
    title: &'a str,
    fonts: bool,
}

impl Plot for ChartPlot<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        draw(root, self.points, self.title, self.fonts)
    }
}

/// Registers a system sans-serif font for the chart's text; without one the chart is drawn
/// without labels.
pub fn fonts_available() -> bool {
    static FONT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *FONT.get_or_init(|| {
        let candidates = [
            "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/TTF/DejaVuSans.ttf",
            "/usr/share/fonts/dejavu/DejaVuSans.ttf",
            "/Library/Fonts/Arial.ttf",
            "C:\\Windows\\Fonts\\arial.ttf",
        ];
        candidates.iter().any(|path| {
            std::fs::read(path).ok().is_some_and(|bytes| {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
            })
        })
    })
}

/// One colour per solver charted (six methods, with room to spare): a palette shorter than the
/// solvers drew two of them alike.
const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(127, 127, 127),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];

/// A log axis's label: three significant digits at most, without trailing zeros after the
/// point (a log axis otherwise prints "90.0100.0" at a decade), and an integer's own zeros kept.
fn axis_label(v: &f64) -> String {
    let decimals = (2.0 - v.abs().log10().floor()).clamp(0.0, 12.0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Where a legend box of `size` (fractions of the plot's width and height) covers the fewest
/// of the drawn points and lines, each series given in the plot's fractions (x right, y up):
/// every place counts the points inside it and the lines sampled between them, and the first of
/// the fewest wins. plotters' own place, the middle of the right side, is where the slowest runs
/// of an error-against-time chart lie.
fn legend_place(series: &[Vec<(f64, f64)>], size: (f64, f64)) -> SeriesLabelPosition {
    use SeriesLabelPosition::*;
    let (w, h) = (size.0.min(1.0), size.1.min(1.0));
    let (left, right, centre) = (0.0, 1.0 - w, 0.5 - 0.5 * w);
    let (top, bottom, middle) = (1.0 - h, 0.0, 0.5 - 0.5 * h);
    let places = [
        (UpperRight, right, top),
        (LowerLeft, left, bottom),
        (UpperLeft, left, top),
        (LowerRight, right, bottom),
        (UpperMiddle, centre, top),
        (LowerMiddle, centre, bottom),
        (MiddleRight, right, middle),
        (MiddleLeft, left, middle),
    ];
    // Each point, and 8 samples along every line between neighbours.
    const SAMPLES: usize = 8;
    let mut samples = Vec::new();
    for line in series {
        for pair in line.windows(2) {
            let ((x0, y0), (x1, y1)) = (pair[0], pair[1]);
            samples.extend((0..SAMPLES).map(|k| {
                let t = k as f64 / SAMPLES as f64;
                (x0 + t * (x1 - x0), y0 + t * (y1 - y0))
            }));
        }
        samples.extend(line.last());
    }
    let covered = |&(_, x, y): &(SeriesLabelPosition, f64, f64)| {
        samples
            .iter()
            .filter(|&&(u, v)| u >= x && u <= x + w && v >= y && v <= y + h)
            .count()
    };
    // `min_by_key` keeps the first of equals: the order above is the order of preference.
    let best = places
        .iter()
        .min_by_key(|p| covered(p))
        .expect("places to put a legend");
    best.0.clone()
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    points: &[ChartPoint],
    title: &str,
    fonts: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("drawing the chart: {e}");
    root.fill(&WHITE).map_err(e)?;
    let drawn: Vec<&ChartPoint> = points
        .iter()
        .filter(|p| p.unstable.is_none() && p.error.is_finite() && p.error > 0.0 && p.wall_s > 0.0)
        .collect();
    let (mut t0, mut t1, mut e0, mut e1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in &drawn {
        t0 = t0.min(p.wall_s);
        t1 = t1.max(p.wall_s);
        e0 = e0.min(p.error);
        e1 = e1.max(p.error);
    }
    if drawn.is_empty() {
        (t0, t1, e0, e1) = (0.01, 1.0, 1e-3, 1.0);
    }
    let floor = points.iter().find_map(|p| p.position_floor);
    if let Some(f) = floor.filter(|f| *f > 0.0) {
        (e0, e1) = (e0.min(f), e1.max(f));
    }
    // A log axis labels only its decades: span at least one.
    e0 = e0.min(e1 / 10.0);
    let mut builder = ChartBuilder::on(root);
    builder.margin(20);
    if fonts {
        builder
            .caption(title, ("sans-serif", 22))
            .x_label_area_size(45)
            .y_label_area_size(70);
    }
    let mut chart = builder
        .build_cartesian_2d(
            (t0 / 1.5..t1 * 1.5).log_scale(),
            (e0 / 1.5..e1 * 1.5).log_scale(),
        )
        .map_err(e)?;
    let mut mesh = chart.configure_mesh();
    if fonts {
        mesh.x_desc("wall time, s")
            .y_desc("error")
            .x_labels(8)
            .y_labels(8)
            .x_label_formatter(&axis_label)
            .y_label_formatter(&axis_label);
    } else {
        mesh.disable_x_axis().disable_y_axis();
    }
    mesh.draw().map_err(e)?;
    let mut solvers: Vec<&str> = drawn.iter().map(|p| p.solver.as_str()).collect();
    solvers.dedup();
    solvers.sort_unstable();
    solvers.dedup();
    // Each series in the plot's fractions (log axes), for `legend_place`.
    let (xs, ys) = ((t0 / 1.5, t1 * 1.5), (e0 / 1.5, e1 * 1.5));
    let fraction = |(t, err): (f64, f64)| {
        (
            (t / xs.0).ln() / (xs.1 / xs.0).ln(),
            (err / ys.0).ln() / (ys.1 / ys.0).ln(),
        )
    };
    let mut placed = Vec::new();
    for (k, solver) in solvers.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        let mut series: Vec<(f64, f64)> = drawn
            .iter()
            .filter(|p| p.solver == *solver)
            .map(|p| (p.wall_s, p.error))
            .collect();
        series.sort_by(|a, b| a.0.total_cmp(&b.0));
        placed.push(series.iter().map(|&p| fraction(p)).collect());
        let line = chart
            .draw_series(LineSeries::new(series.clone(), colour.stroke_width(2)))
            .map_err(e)?;
        if fonts {
            line.label(*solver).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        }
        chart
            .draw_series(series.iter().map(|&p| Circle::new(p, 4, colour.filled())))
            .map_err(e)?;
    }
    if let Some(f) = floor.filter(|f| *f > 0.0) {
        // The specimens' own spread: errors near it are as small as chaos lets them be.
        let grey = RGBColor(120, 120, 120);
        let line = chart
            .draw_series(DashedLineSeries::new(
                vec![(t0 / 1.5, f), (t1 * 1.5, f)],
                6,
                4,
                grey.stroke_width(1),
            ))
            .map_err(e)?;
        if fonts {
            line.label("specimens' spread").legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(1))
            });
        }
    }
    if fonts {
        let spread = floor.filter(|f| *f > 0.0);
        if let Some(f) = spread {
            placed.push(vec![fraction((xs.0, f)), fraction((xs.1, f))]);
        }
        // The legend's box, about: a 20-pixel line and the longest name at 7 pixels a letter,
        // and 20 pixels a row (plotters' default label font), plus its margins.
        let entries = solvers.len() + usize::from(spread.is_some());
        let longest = solvers
            .iter()
            .map(|s| s.len())
            .chain(spread.map(|_| "specimens' spread".len()))
            .max()
            .unwrap_or(0);
        let (pw, ph) = chart.plotting_area().dim_in_pixel();
        let size = (
            (40.0 + 7.0 * longest as f64) / pw.max(1) as f64,
            (10.0 + 20.0 * entries as f64) / ph.max(1) as f64,
        );
        chart
            .configure_series_labels()
            .position(legend_place(&placed, size))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The legend goes where no point or line is: upper right when it is empty (the order of
    /// preference), elsewhere when the slowest, least accurate runs fill it, and over the middle
    /// of the right side (plotters' default, where this chart's slowest runs lie) only when
    /// every other place is covered.
    #[test]
    fn the_legend_goes_where_no_point_or_line_is() {
        let size = (0.3, 0.3);
        // Error falling with time: upper left to lower right.
        let falling = vec![vec![(0.05, 0.95), (0.5, 0.5), (0.95, 0.05)]];
        assert_eq!(
            legend_place(&falling, size),
            SeriesLabelPosition::UpperRight
        );
        // A solver whose slow runs stay inaccurate fills the upper right; the line from
        // (0.05, 0.05) to (0.95, 0.95) crosses the lower left too.
        let rising = vec![vec![(0.05, 0.05), (0.95, 0.95)], vec![(0.9, 0.8)]];
        assert_eq!(legend_place(&rising, size), SeriesLabelPosition::UpperLeft);
        // Points in every corner: the middle of the top is free.
        let corners = vec![
            vec![(0.05, 0.95)],
            vec![(0.95, 0.95)],
            vec![(0.05, 0.05)],
            vec![(0.95, 0.05)],
        ];
        assert_eq!(
            legend_place(&corners, size),
            SeriesLabelPosition::UpperMiddle
        );
        // The middle of the right side is chosen only when every other place is covered.
        let right_free: Vec<Vec<(f64, f64)>> = [
            (0.9, 0.9),
            (0.1, 0.1),
            (0.1, 0.9),
            (0.9, 0.1),
            (0.5, 0.9),
            (0.5, 0.1),
            (0.1, 0.5),
        ]
        .iter()
        .map(|&p| vec![p])
        .collect();
        assert_eq!(
            legend_place(&right_free, size),
            SeriesLabelPosition::MiddleRight
        );
    }

    /// Fails if a decade's label loses its zeros (100 was printed "1", 1000 "1") or a fraction
    /// keeps its trailing zeros.
    #[test]
    fn axis_labels_keep_an_integers_zeros_and_drop_a_fractions() {
        let cases = [
            (100.0, "100"),
            (1000.0, "1000"),
            (10.0, "10"),
            (1.0, "1"),
            (2.5, "2.5"),
            (0.1, "0.1"),
            (0.05, "0.05"),
            (0.0125, "0.0125"),
            (90.0, "90"),
        ];
        for (v, label) in cases {
            assert_eq!(axis_label(&v), label, "{v}");
        }
    }

    /// Every method weft charts gets a colour of its own.
    #[test]
    fn every_solver_has_its_own_colour() {
        assert!(weft_core::Method::ALL.len() <= COLOURS.len());
        for (i, a) in COLOURS.iter().enumerate() {
            assert!(COLOURS[..i].iter().all(|b| b != a), "colour {i} repeats");
        }
    }
}
