//! Vertex caches and their readers. Exporters see only positions per frame, in the vertex
//! order of the user's file, plus the rest mesh's faces; every file is written under a
//! temporary name and renamed into place when complete.

pub mod gltf;
pub mod mcc;
pub mod mdd;
pub mod obj;
pub mod pc2;
pub mod usd;

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// A rigid body as caches show it: its shape (in its own frame; cylinders and capsules stand
/// along Y) and its pose at every frame of the cache.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyTrack {
    pub name: String,
    pub shape: BodyShape,
    pub translations: Vec<[f32; 3]>,
    /// Unit quaternions (x, y, z, w).
    pub rotations: Vec<[f32; 4]>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BodyShape {
    Box { half_extents: [f32; 3] },
    Sphere { radius: f32 },
    Cylinder { radius: f32, half_height: f32 },
    Capsule { radius: f32, half_height: f32 },
}

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
}

impl ExportError {
    pub fn io(path: &Path, source: io::Error) -> Self {
        ExportError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
    pub fn format(path: &Path, message: impl Into<String>) -> Self {
        ExportError::Format {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// The temporary name a file is written under before it is renamed to `path`.
pub fn temporary_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".{}.tmp", std::process::id()));
    path.with_file_name(name)
}

/// Writes a whole file atomically: `fill` writes to a temporary file, which replaces `path` only
/// once it is complete and flushed.
pub fn write_atomically(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> Result<(), ExportError> {
    let tmp = temporary_path(path);
    let result = (|| {
        let mut w = BufWriter::new(File::create(&tmp)?);
        fill(&mut w)?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        ExportError::io(path, e)
    })
}

/// Positions of one frame as caches store them: f32, in the file's own vertex order.
/// `file_to_sim[k]` is the simulated particle for the file's vertex `k` (welded seams copy one
/// particle to every split vertex).
pub fn in_file_order(positions: &[weft_core::Vec3], file_to_sim: &[u32]) -> Vec<[f32; 3]> {
    file_to_sim
        .iter()
        .map(|&i| {
            let p = positions[i as usize];
            [p.x as f32, p.y as f32, p.z as f32]
        })
        .collect()
}

/// Refuses a frame of the wrong size or with a non-finite position (caches never hold NaN).
pub(crate) fn check_frame(
    path: &Path,
    positions: &[[f32; 3]],
    vertices: usize,
) -> Result<(), ExportError> {
    if positions.len() != vertices {
        return Err(ExportError::format(
            path,
            format!(
                "a frame of {} vertices in a cache of {vertices}",
                positions.len()
            ),
        ));
    }
    match positions
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        Some(bad) => Err(ExportError::format(
            path,
            format!("refusing to write a non-finite position (vertex {bad})"),
        )),
        None => Ok(()),
    }
}

/// `frames × vertices` points of three f32 starting at byte `first`, in the given byte order.
pub(crate) fn decode_frames(
    bytes: &[u8],
    first: usize,
    frames: usize,
    vertices: usize,
    big_endian: bool,
) -> Vec<Vec<[f32; 3]>> {
    let float = |o: usize| {
        let b: [u8; 4] = bytes[o..o + 4].try_into().unwrap();
        if big_endian {
            f32::from_be_bytes(b)
        } else {
            f32::from_le_bytes(b)
        }
    };
    (0..frames)
        .map(|f| {
            (0..vertices)
                .map(|v| {
                    let o = first + (f * vertices + v) * 12;
                    [float(o), float(o + 4), float(o + 8)]
                })
                .collect()
        })
        .collect()
}

pub(crate) fn write_f32s(
    w: &mut impl Write,
    values: &[[f32; 3]],
    big_endian: bool,
) -> io::Result<()> {
    let mut buf = Vec::with_capacity(values.len() * 12);
    for p in values {
        for c in p {
            buf.extend_from_slice(&if big_endian {
                c.to_be_bytes()
            } else {
                c.to_le_bytes()
            });
        }
    }
    w.write_all(&buf)
}
