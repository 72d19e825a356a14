//! The wedge's report: one table of the variants (CSV and Markdown: the values varied, state,
//! drape coefficient, peak strain, final speed, times) and a contact sheet (PNG and SVG): each
//! variant's last frame seen from above and from the side, all at one scale, labelled with its
//! values, so variants are compared by looking.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use plotters::prelude::*;
use weft_bake::scene::{Scene, ShapeSpec};
use weft_exporters::Up;

use crate::status::{self, State, TaskStatus};
use crate::{expand, Manifest, Task};

/// One row of the table.
pub struct Row {
    pub task: Task,
    pub state: State,
    pub drape_percent: Option<f64>,
    pub peak_strain: Option<f64>,
    pub final_max_speed: Option<f64>,
    pub simulation_s: Option<f64>,
    pub wall_s: Option<f64>,
}

pub fn rows(m: &Manifest) -> Result<Vec<Row>> {
    let statuses = status::all(m)?;
    Ok(m.tasks
        .iter()
        .zip(statuses)
        .map(|(t, s)| row(t, s))
        .collect())
}

fn row(task: &Task, s: TaskStatus) -> Row {
    let done = s.summary.as_ref().filter(|_| s.state == State::Complete);
    Row {
        task: task.clone(),
        drape_percent: done.and_then(|d| d.cloths.first()?.drape_percent),
        peak_strain: done.map(|d| d.peak_strain),
        final_max_speed: done.map(|d| d.final_max_speed),
        simulation_s: done.map(|d| d.simulation_s),
        wall_s: s.exit.as_ref().map(|e| e.wall_s).or(done.map(|d| d.wall_s)),
        state: s.state,
    }
}

fn number(x: Option<f64>, digits: usize) -> String {
    x.map_or(String::new(), |x| format!("{x:.digits$}"))
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The table as CSV and as Markdown.
pub fn tables(m: &Manifest, rows: &[Row]) -> (String, String) {
    let keys: Vec<&str> = m.vary.iter().map(|v| v.key.as_str()).collect();
    let head: Vec<String> = ["task"]
        .into_iter()
        .chain(keys.iter().copied())
        .chain([
            "state",
            "drape %",
            "peak strain %",
            "final speed m/s",
            "simulation s",
            "wall s",
        ])
        .map(str::to_string)
        .collect();
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let mut c = vec![r.task.id.clone()];
            c.extend(r.task.values.iter().map(|(_, v)| expand::show(v)));
            c.extend([
                r.state.word(),
                number(r.drape_percent, 1),
                number(r.peak_strain.map(|s| s * 100.0), 2),
                number(r.final_max_speed, 3),
                number(r.simulation_s, 2),
                number(r.wall_s, 2),
            ]);
            c
        })
        .collect();
    let mut csv = String::new();
    for line in std::iter::once(&head).chain(&cells) {
        let fields: Vec<String> = line.iter().map(|f| csv_field(f)).collect();
        let _ = writeln!(csv, "{}", fields.join(","));
    }
    let mut md = format!(
        "Wedge of `{}` ({} variants, {}). Drape: Stadler's (2005) Formula 1 over the scene's cylinder support.\n\n",
        m.scene.display(),
        m.tasks.len(),
        match m.combine {
            expand::Combine::Product => "every combination",
            expand::Combine::Zip => "lists zipped",
        }
    );
    let _ = writeln!(md, "| {} |", head.join(" | "));
    let _ = writeln!(
        md,
        "|{}",
        head.iter()
            .enumerate()
            .map(|(k, _)| if k <= keys.len() { "---|" } else { "---:|" })
            .collect::<String>()
    );
    for c in &cells {
        let escaped: Vec<String> = c.iter().map(|f| f.replace('|', "\\|")).collect();
        let _ = writeln!(md, "| {} |", escaped.join(" | "));
    }
    (csv, md)
}

/// A variant's last frame, in weft's frame (metres, +Y up), with its faces and its scene's
/// upright cylinders (translation, radius, half height).
struct Shape {
    positions: Vec<[f64; 3]>,
    faces: Vec<Vec<u32>>,
    cylinders: Vec<([f64; 3], f64, f64)>,
}

/// The cache formats weft reads back, in the order tried.
fn cache_of(out: &Path, cloth: &str) -> Option<PathBuf> {
    [
        format!("{cloth}.pc2"),
        format!("{cloth}.mdd"),
        format!("{cloth}.xml"),
        format!("{cloth}_obj"),
        format!("{cloth}.usda"),
        format!("{cloth}.glb"),
        format!("{cloth}.abc"),
    ]
    .into_iter()
    .map(|n| out.join(n))
    .find(|p| p.exists())
}

fn last_frame(m: &Manifest, task: &Task) -> Result<Vec<Shape>> {
    let scene_path = m.at(&task.inputs[0]);
    let text = std::fs::read_to_string(&scene_path)
        .with_context(|| format!("cannot read {}", scene_path.display()))?;
    let scene = Scene::parse(&scene_path, &text)?;
    let (up, scale) = (scene.output.up, scene.output.scale);
    // The files' placement undone: Z-up files hold (x, −z, y) × scale.
    let to_weft = |p: [f32; 3]| {
        let [x, y, z] = p.map(|c| c as f64 / scale);
        match up {
            Up::Y => [x, y, z],
            Up::Z => [x, z, -y],
        }
    };
    let cylinders: Vec<_> = scene
        .colliders
        .iter()
        .filter_map(|c| match c.shape {
            ShapeSpec::Cylinder {
                radius,
                half_height,
            } if c.rotation == [0.0; 3] => Some((c.translation, radius, half_height)),
            _ => None,
        })
        .collect();
    let out = m.at(&task.output);
    let mut shapes = Vec::new();
    for cloth in &scene.cloths {
        let rest = out.join(format!("{}_rest.obj", cloth.name));
        let mesh = weft_importers::load(&rest)
            .with_context(|| format!("task {}: its rest mesh", task.id))?;
        let cache = cache_of(&out, &cloth.name).with_context(|| {
            format!(
                "task {}: no cache weft reads back for cloth `{}` in {}",
                task.id,
                cloth.name,
                out.display()
            )
        })?;
        let read = weft_bake::caches::read(&cache, scene.fps)?;
        let frame = read
            .frames
            .last()
            .with_context(|| format!("{}: no frames", cache.display()))?;
        shapes.push(Shape {
            positions: frame.iter().map(|&p| to_weft(p)).collect(),
            faces: mesh.file_faces,
            cylinders: cylinders.clone(),
        });
    }
    Ok(shapes)
}

const CELL: u32 = 300;
/// Room under the views for the label's lines.
const LABEL: u32 = 74;
/// Characters a label line holds.
const LINE: usize = 44;
const FABRIC: (f64, f64, f64) = (70.0, 110.0, 170.0);

/// A view: which world axes go right and up on the page, and which points at the viewer.
#[derive(Clone, Copy)]
struct View {
    right: usize,
    up: usize,
    toward: usize,
    /// −1 where the page's up is the world's −axis (the top view's z grows down the page).
    up_sign: f64,
}

const TOP: View = View {
    right: 0,
    up: 2,
    toward: 1,
    up_sign: -1.0,
};
const FRONT: View = View {
    right: 0,
    up: 1,
    toward: 2,
    up_sign: 1.0,
};

struct Frame {
    /// The world box every variant is drawn in.
    lo: [f64; 3],
    hi: [f64; 3],
    /// Pixels a metre, the same in both views and every cell.
    scale: f64,
}

const MARGIN: f64 = 8.0;

impl Frame {
    fn new(lo: [f64; 3], hi: [f64; 3]) -> Frame {
        let span = (hi[0] - lo[0]).max(hi[2] - lo[2]).max(1e-9);
        Frame {
            lo,
            hi,
            scale: (CELL as f64 - 2.0 * MARGIN) / span,
        }
    }

    /// The side view's height in pixels.
    fn side_height(&self) -> u32 {
        let h = (self.hi[1] - self.lo[1]).max(0.0) * self.scale + 2.0 * MARGIN;
        (h.ceil() as u32).clamp(60, CELL)
    }

    /// Page coordinates of world point `p` in a panel at `origin` of `size` pixels.
    fn place(&self, v: View, p: [f64; 3], origin: (i32, i32), size: (u32, u32)) -> (i32, i32) {
        let s = self.scale;
        let cx = 0.5 * (self.lo[v.right] + self.hi[v.right]);
        let cy = 0.5 * (self.lo[v.up] + self.hi[v.up]);
        let x = origin.0 as f64 + 0.5 * size.0 as f64 + (p[v.right] - cx) * s;
        let y = origin.1 as f64 + 0.5 * size.1 as f64 - v.up_sign * (p[v.up] - cy) * s;
        (x.round() as i32, y.round() as i32)
    }
}

fn draw_view<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    frame: &Frame,
    shapes: &[Shape],
    v: View,
    origin: (i32, i32),
    size: (u32, u32),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let grey = RGBColor(200, 200, 200);
    for shape in shapes.iter().take(1) {
        for &(t, r, hh) in &shape.cylinders {
            if v.toward == 1 {
                let (cx, cy) = frame.place(v, t, origin, size);
                let (ex, _) = frame.place(v, [t[0] + r, t[1], t[2]], origin, size);
                root.draw(&Circle::new(
                    (cx, cy),
                    (ex - cx).unsigned_abs(),
                    grey.filled(),
                ))?;
            } else {
                let a = frame.place(v, [t[0] - r, t[1] + hh, t[2]], origin, size);
                let b = frame.place(v, [t[0] + r, t[1] - hh, t[2]], origin, size);
                root.draw(&Rectangle::new([a, b], grey.filled()))?;
            }
        }
    }
    // Faces far to near (painter's order), shaded by how squarely they face the viewer.
    let mut faces: Vec<(f64, &Shape, &Vec<u32>)> = shapes
        .iter()
        .flat_map(|s| s.faces.iter().map(move |f| (s, f)))
        .map(|(s, f)| {
            let depth = f
                .iter()
                .map(|&i| s.positions[i as usize][v.toward])
                .sum::<f64>()
                / f.len() as f64;
            (depth, s, f)
        })
        .collect();
    faces.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, s, f) in faces {
        let p: Vec<[f64; 3]> = f.iter().map(|&i| s.positions[i as usize]).collect();
        if p.len() < 3 || p.iter().flatten().any(|c| !c.is_finite()) {
            continue;
        }
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let (e1, e2) = (sub(p[1], p[0]), sub(p[2], p[0]));
        let n = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-30);
        let lit = 0.35 + 0.65 * (n[v.toward] / len).abs();
        let colour = RGBColor(
            (FABRIC.0 * lit + 40.0) as u8,
            (FABRIC.1 * lit + 40.0) as u8,
            (FABRIC.2 * lit + 40.0) as u8,
        );
        let points: Vec<(i32, i32)> = p.iter().map(|&q| frame.place(v, q, origin, size)).collect();
        root.draw(&Polygon::new(points, colour.filled()))?;
    }
    Ok(())
}

/// One box around every variant's last frame, so all are drawn at one scale.
fn frame_of(shapes: &[Option<Vec<Shape>>]) -> Frame {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for s in shapes.iter().flatten().flatten() {
        for p in &s.positions {
            for k in 0..3 {
                if p[k].is_finite() {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
    }
    Frame::new(lo, hi)
}

/// The label's lines: the task and its measures, then its values (keys by their last part
/// where that is unambiguous), wrapped at commas.
fn label(row: &Row, keys: &[String]) -> Vec<String> {
    let mut lines = vec![match row.drape_percent {
        Some(d) => format!(
            "{}  drape {d:.1} %  strain {:.1} %",
            row.task.id,
            row.peak_strain.unwrap_or(0.0) * 100.0
        ),
        None => format!("{}  {}", row.task.id, row.state.word()),
    }];
    let mut line = String::new();
    for ((_, v), key) in row.task.values.iter().zip(keys) {
        let item = format!("{key}={}", expand::show(v));
        if !line.is_empty() && line.len() + item.len() + 2 > LINE {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line += ", ";
        }
        line += &item;
    }
    lines.push(line);
    lines
        .into_iter()
        .map(|l| l.chars().take(LINE + 4).collect())
        .collect()
}

/// The keys as labels show them: the last part of each, or the whole key where two share it.
fn short_keys(m: &Manifest) -> Vec<String> {
    let last = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    m.vary
        .iter()
        .map(|v| {
            let short = last(&v.key);
            if m.vary.iter().filter(|w| last(&w.key) == short).count() > 1 {
                v.key.clone()
            } else {
                short
            }
        })
        .collect()
}

fn sheet<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    m: &Manifest,
    rows: &[Row],
    shapes: &[Option<Vec<Shape>>],
    frame: &Frame,
    columns: usize,
    fonts: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let side = frame.side_height();
    let keys = short_keys(m);
    for (k, (row, shape)) in rows.iter().zip(shapes).enumerate() {
        let (cx, cy) = (
            (k % columns) as i32 * CELL as i32,
            (k / columns) as i32 * (CELL + side + LABEL) as i32,
        );
        root.draw(&Rectangle::new(
            [
                (cx + 2, cy + 2),
                (cx + CELL as i32 - 2, cy + (CELL + side + LABEL) as i32 - 2),
            ],
            RGBColor(220, 220, 220).stroke_width(1),
        ))?;
        if let Some(shapes) = shape.as_ref().filter(|_| frame.lo[0].is_finite()) {
            draw_view(&root, frame, shapes, TOP, (cx, cy), (CELL, CELL))?;
            draw_view(
                &root,
                frame,
                shapes,
                FRONT,
                (cx, cy + CELL as i32),
                (CELL, side),
            )?;
        }
        if fonts {
            let style = ("sans-serif", 13).into_font().color(&BLACK);
            for (j, l) in label(row, &keys).into_iter().enumerate().take(3) {
                root.draw(&Text::new(
                    l,
                    (cx + 8, cy + (CELL + side) as i32 + 6 + 20 * j as i32),
                    style.clone(),
                ))?;
            }
        }
    }
    root.present()?;
    Ok(())
}

/// Writes `wedge.csv`, `wedge.md`, `contact-sheet.png` and `contact-sheet.svg` into `dir`;
/// returns the files written.
pub fn write(m: &Manifest, dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let rows = rows(m)?;
    let (csv, md) = tables(m, &rows);
    let mut files = Vec::new();
    for (name, text) in [("wedge.csv", csv), ("wedge.md", md)] {
        let path = dir.join(name);
        weft_exporters::write_atomically(&path, |w| std::io::Write::write_all(w, text.as_bytes()))?;
        files.push(path);
    }
    let shapes: Vec<Option<Vec<Shape>>> = rows
        .iter()
        .map(|r| match r.state {
            State::Complete => match last_frame(m, &r.task) {
                Ok(s) => Some(s),
                Err(e) => {
                    eprintln!("warning: {e:#}");
                    None
                }
            },
            _ => None,
        })
        .collect();
    let columns = (rows.len() as f64).sqrt().ceil().max(1.0) as usize;
    let columns = columns.max(rows.len().div_ceil(4)).min(rows.len().max(1));
    let frame = frame_of(&shapes);
    let side = frame.side_height();
    let size = (
        columns as u32 * CELL,
        rows.len().div_ceil(columns).max(1) as u32 * (CELL + side + LABEL),
    );
    let fonts = weft_lab::chart::fonts_available();
    let png = dir.join("contact-sheet.png");
    let svg = dir.join("contact-sheet.svg");
    // Drawn under temporary names and renamed whole.
    // (the extension stays last: the bitmap backend picks the format by it).
    let tmp = |ext: &str| dir.join(format!("contact-sheet.{}.tmp.{ext}", std::process::id()));
    let (png_tmp, svg_tmp) = (tmp("png"), tmp("svg"));
    sheet(
        BitMapBackend::new(&png_tmp, size).into_drawing_area(),
        m,
        &rows,
        &shapes,
        &frame,
        columns,
        fonts,
    )?;
    sheet(
        SVGBackend::new(&svg_tmp, size).into_drawing_area(),
        m,
        &rows,
        &shapes,
        &frame,
        columns,
        fonts,
    )?;
    for (tmp, path) in [(png_tmp, &png), (svg_tmp, &svg)] {
        std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
        files.push(path.clone());
    }
    Ok(files)
}
