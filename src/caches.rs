//! Caches as one thing, whatever the file: what `weft inspect` prints and `weft convert` moves
//! from one format to another (PC2 and MDD both ways, and out to an OBJ sequence).

use std::path::Path;

use anyhow::{bail, Context, Result};
use weft_exporters::mcc;
use weft_exporters::mdd::{self, MddWriter};
use weft_exporters::obj;
use weft_exporters::pc2::{self, Pc2Writer};

/// Frames of positions with their times.
#[derive(Clone, Debug, PartialEq)]
pub struct Cache {
    pub vertices: usize,
    /// Time of each frame, s.
    pub times: Vec<f32>,
    pub frames: Vec<Vec<[f32; 3]>>,
}

fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// Reads a PC2 or MDD cache. PC2 stores frame numbers, so `fps` turns them into times.
pub fn read(path: &Path, fps: f64) -> Result<Cache> {
    Ok(match extension(path).as_str() {
        "pc2" => {
            let c = pc2::read(path)?;
            let times = (0..c.frames.len())
                .map(|i| ((c.start as f64 + i as f64 * c.sample_rate as f64) / fps) as f32)
                .collect();
            Cache {
                vertices: c.vertices,
                times,
                frames: c.frames,
            }
        }
        "mdd" => {
            let c = mdd::read(path)?;
            Cache {
                vertices: c.vertices,
                times: c.times,
                frames: c.frames,
            }
        }
        "usda" => {
            let samples = weft_exporters::usd::read_points(path)?;
            Cache {
                vertices: samples.first().map_or(0, |s| s.1.len()),
                times: samples.iter().map(|s| (s.0 as f64 / fps) as f32).collect(),
                frames: samples.into_iter().map(|s| s.1).collect(),
            }
        }
        "xml" => {
            let c = mcc::read(path)?;
            Cache {
                vertices: c.vertices,
                times: c
                    .ticks
                    .iter()
                    .map(|t| (*t as f64 / mcc::TICKS_PER_SECOND) as f32)
                    .collect(),
                frames: c.frames,
            }
        }
        "glb" => {
            let (times, frames) = weft_importers::gltf::read_morph_animation(path)?;
            Cache {
                vertices: frames.first().map_or(0, |f| f.len()),
                times,
                frames,
            }
        }
        other => bail!(
            "{}: not a cache weft reads (`.{other}`; known: .pc2, .mdd, .xml (Maya cache), .usda, .glb)",
            path.display()
        ),
    })
}

/// Writes `cache` as PC2 (`.pc2`; start frame and sample rate from its times at `fps`), MDD
/// (`.mdd`) or, given the rest mesh's faces, a USD stage (`.usda`) or an OBJ per frame into a
/// folder (a path without extension).
pub fn write(path: &Path, cache: &Cache, fps: f64, faces: Option<&[Vec<u32>]>) -> Result<()> {
    match extension(path).as_str() {
        "pc2" => {
            let start = cache.times.first().map_or(0.0, |t| *t as f64 * fps);
            let rate = if cache.times.len() > 1 {
                (cache.times[1] - cache.times[0]) as f64 * fps
            } else {
                1.0
            };
            let mut w = Pc2Writer::create(path, cache.vertices, start as f32, rate as f32)?;
            for f in &cache.frames {
                w.write_frame(f)?;
            }
            w.finish()?;
        }
        "mdd" => {
            let mut w = MddWriter::create(path, cache.vertices)?;
            for (t, f) in cache.times.iter().zip(&cache.frames) {
                w.write_frame(*t, f)?;
            }
            w.finish()?;
        }
        "usda" => {
            let faces =
                faces.context("a USD stage needs the rest mesh's faces: pass --rest MESH")?;
            let name = path.file_stem().and_then(|n| n.to_str()).unwrap_or("cloth");
            let codes: Vec<usize> = cache
                .times
                .iter()
                .map(|t| (*t as f64 * fps).round() as usize)
                .collect();
            let mut w = weft_exporters::usd::UsdWriter::create(
                path,
                name,
                cache.vertices,
                faces,
                fps,
                codes.first().copied().unwrap_or(0),
                codes.last().copied().unwrap_or(0),
                "y",
                1.0,
            )?;
            for (code, f) in codes.iter().zip(&cache.frames) {
                w.write_frame(*code, f)?;
            }
            w.finish()?;
        }
        "xml" => {
            let name = path.file_stem().and_then(|n| n.to_str()).unwrap_or("cloth");
            let start = cache.times.first().map_or(0.0, |t| *t as f64 * fps).round() as i64;
            let mut w = mcc::MayaCacheWriter::create(
                path,
                name,
                cache.vertices,
                fps,
                start,
                cache.frames.len(),
            )?;
            for f in &cache.frames {
                w.write_frame(f)?;
            }
            w.finish()?;
        }
        "glb" => {
            let faces =
                faces.context("a glTF file needs the rest mesh's faces: pass --rest MESH")?;
            let name = path.file_stem().and_then(|n| n.to_str()).unwrap_or("cloth");
            let mesh = weft_exporters::gltf::NewMesh {
                name,
                faces,
                weld: None,
                uvs: None,
            };
            weft_exporters::gltf::write(path, &mesh, &cache.times, &cache.frames, &[])?;
        }
        "" => {
            let faces =
                faces.context("an OBJ sequence needs the rest mesh's faces: pass --rest MESH")?;
            std::fs::create_dir_all(path)
                .with_context(|| format!("cannot create {}", path.display()))?;
            let stem = path.file_name().and_then(|n| n.to_str()).unwrap_or("frame");
            for (k, f) in cache.frames.iter().enumerate() {
                obj::write(
                    &path.join(obj::frame_name(stem, k)),
                    f,
                    faces,
                    &format!("frame {k}"),
                )?;
            }
        }
        other => bail!(
            "{}: cannot write `.{other}` (known: .pc2, .mdd, .xml (Maya cache), .usda, .glb, or a folder for an OBJ sequence)",
            path.display()
        ),
    }
    Ok(())
}

/// Smallest and largest coordinate over every frame.
pub fn bounds(frames: &[Vec<[f32; 3]>]) -> ([f32; 3], [f32; 3]) {
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in frames.iter().flatten() {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// What `weft inspect` says about a cache or a mesh.
pub fn describe(path: &Path, fps: f64) -> Result<String> {
    match extension(path).as_str() {
        "glb" if read(path, fps).is_ok_and(|c| c.frames.len() > 1) => describe_cache(path, fps),
        "pc2" | "mdd" | "usda" | "xml" => describe_cache(path, fps),
        _ => describe_mesh(path),
    }
}

fn describe_cache(path: &Path, fps: f64) -> Result<String> {
    let c = read(path, fps)?;
    let (lo, hi) = bounds(&c.frames);
    let rate = if c.times.len() > 1 {
        format!("{:.3} fps", 1.0 / (c.times[1] - c.times[0]))
    } else {
        "one frame".into()
    };
    Ok(format!(
        "{}: {} cache, {} vertices, {} frames, {:.4} s to {:.4} s ({rate}), bounds {:?} to {:?}",
        path.display(),
        match extension(path).as_str() {
            "xml" => "Maya (MCC/MCX)".to_string(),
            e => e.to_uppercase(),
        },
        c.vertices,
        c.frames.len(),
        c.times.first().copied().unwrap_or(0.0),
        c.times.last().copied().unwrap_or(0.0),
        lo,
        hi
    ))
}

fn describe_mesh(path: &Path) -> Result<String> {
    // Read as a collider (any triangles), then say whether it could be a cloth and why not.
    let m = weft_importers::load_nodes_as(path, &[], weft_importers::Role::Collider)?;
    let t = m.mesh.topology();
    let cloth = if m.dropped_triangles > 0 {
        Err(format!("{} degenerate triangle(s)", m.dropped_triangles))
    } else {
        m.mesh.check().map_err(|e| e.to_string())
    };
    let surface = format!(
        "{} piece(s), {} open edge(s), {} non-manifold edge(s), {} degenerate triangle(s); {}",
        t.pieces,
        t.boundary_edges,
        t.non_manifold_edges,
        m.dropped_triangles,
        match cloth {
            Ok(()) => "can be a cloth or a collider".to_string(),
            Err(why) => format!("a collider only, not a cloth ({why})"),
        }
    );
    let (lo, hi) = m.mesh.bounds();
    let groups: Vec<String> = m
        .mesh
        .groups
        .iter()
        .map(|(name, v)| format!("{name} ({})", v.len()))
        .collect();
    Ok(format!(
        "{}: mesh, {} vertices in the file, {} particles after welding, {} triangles, bounds {:?} to {:?}, groups: {}; {surface}",
        path.display(),
        m.file_to_sim.len(),
        m.mesh.positions.len(),
        m.mesh.triangles.len(),
        lo.as_slice(),
        hi.as_slice(),
        if groups.is_empty() { "none".into() } else { groups.join(", ") }
    ))
}
