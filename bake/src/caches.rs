//! Caches as one thing, whatever the file: what `weft inspect` prints and `weft convert` moves
//! from one format to another (PC2, MDD, Maya cache, USD, glTF and Alembic both ways, and out to
//! an OBJ sequence).

use std::path::Path;

use anyhow::{bail, Context, Result};
use weft_exporters::{mcc, mdd, pc2, CacheHeader, Format, Sample};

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

/// Reads a cache (PC2, MDD, Maya cache, USD, glTF, Alembic: its first mesh; a folder: an OBJ
/// per frame). PC2, USD and OBJ sequences count frames, so `fps` turns them into times.
pub fn read(path: &Path, fps: f64) -> Result<Cache> {
    if path.is_dir() {
        return read_obj_sequence(path, fps);
    }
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
        "abc" => {
            let mut meshes = weft_exporters::abc::read_meshes(path)?;
            if meshes.is_empty() {
                bail!("{}: the archive holds no PolyMesh", path.display());
            }
            // The first mesh (a bake writes one a cloth).
            let m = meshes.swap_remove(0);
            Cache {
                vertices: m.samples.first().map_or(0, |f| f.len()),
                times: m.times.iter().map(|&t| t as f32).collect(),
                frames: m.samples,
            }
        }
        "glb" => {
            let (times, frames) = weft_exporters::gltf::read_morph_animation(path)?;
            Cache {
                vertices: frames.first().map_or(0, |f| f.len()),
                times,
                frames,
            }
        }
        other => bail!(
            "{}: not a cache weft reads (`.{other}`; known: .pc2, .mdd, .xml (Maya cache), .usda, .glb, .abc)",
            path.display()
        ),
    })
}

/// A folder of OBJ frames (weft's `NAME_obj/NAME_NNNN.obj`, or any package's sequence): every
/// `.obj` in it in name order, one frame each at `fps` from 0 s, its vertices in the file's
/// order. Every frame must have the first one's vertex count.
fn read_obj_sequence(dir: &Path, fps: f64) -> Result<Cache> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read the folder {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| extension(p) == "obj")
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("{}: a folder with no .obj frames", dir.display());
    }
    let mut frames = Vec::with_capacity(files.len());
    for f in &files {
        let m = weft_importers::load_nodes_as(f, &[], weft_importers::Role::Collider)?;
        let frame: Vec<[f32; 3]> = m
            .file_to_sim
            .iter()
            .map(|&s| {
                let p = m.mesh.positions[s as usize];
                [p.x as f32, p.y as f32, p.z as f32]
            })
            .collect();
        if let Some(first) = frames.first().map(|f: &Vec<[f32; 3]>| f.len()) {
            if frame.len() != first {
                bail!(
                    "{}: {} vertices, but the sequence's first frame has {first}",
                    f.display(),
                    frame.len()
                );
            }
        }
        frames.push(frame);
    }
    Ok(Cache {
        vertices: frames[0].len(),
        times: (0..frames.len()).map(|k| (k as f64 / fps) as f32).collect(),
        frames,
    })
}

/// Writes `cache` as PC2 (`.pc2`; start frame and sample rate from its times at `fps`), MDD
/// (`.mdd`), a Maya cache (`.xml`) or, given the rest mesh's faces, a USD stage (`.usda`), a GLB
/// (`.glb`) or an OBJ per frame into a folder (a path without extension).
pub fn write(path: &Path, cache: &Cache, fps: f64, faces: Option<&[Vec<u32>]>) -> Result<()> {
    let Some(format) = Format::of_path(path) else {
        bail!(
            "{}: cannot write `.{}` (known: .pc2, .mdd, .xml (Maya cache), .usda, .glb, .abc, or a folder for an OBJ sequence)",
            path.display(),
            extension(path)
        );
    };
    if format.needs_faces() && faces.is_none() {
        bail!(
            "{}: {} needs the rest mesh's faces: pass --rest MESH",
            path.display(),
            match format {
                Format::Usd => "a USD stage",
                Format::Gltf => "a glTF file",
                Format::Abc => "an Alembic archive",
                _ => "an OBJ sequence",
            }
        );
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create the folder {}", parent.display()))?;
    }
    let name = path.file_stem().and_then(|n| n.to_str()).unwrap_or("cloth");
    // Times are f32: a frame number within 1e-4 of a whole one is that one.
    let whole = |x: f64| {
        if (x - x.round()).abs() < 1e-4 {
            x.round()
        } else {
            x
        }
    };
    let frame_of = |t: f32| whole(t as f64 * fps);
    let header = CacheHeader {
        faces,
        start: cache.times.first().map_or(0.0, |t| frame_of(*t)),
        step: match &cache.times[..] {
            [a, b, ..] => whole((b - a) as f64 * fps),
            _ => 1.0,
        },
        samples: cache.frames.len(),
        ..CacheHeader::new(name, cache.vertices, fps)
    };
    let mut w = format.create(path, &header)?;
    for (t, f) in cache.times.iter().zip(&cache.frames) {
        let sample = Sample {
            frame: frame_of(*t).round().max(0.0) as usize,
            time: *t,
        };
        w.write_frame(sample, f)?;
    }
    w.finish(&[])?;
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
    if path.is_dir() {
        return describe_cache(path, fps);
    }
    match extension(path).as_str() {
        "glb" if read(path, fps).is_ok_and(|c| c.frames.len() > 1) => describe_cache(path, fps),
        "pc2" | "mdd" | "usda" | "xml" | "abc" => describe_cache(path, fps),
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
            "abc" => "Alembic".to_string(),
            _ if path.is_dir() => "OBJ sequence".to_string(),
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
