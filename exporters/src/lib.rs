//! Vertex caches, one module per format holding its writer and its reader (for round trips and
//! `weft convert`): PC2, MDD, Maya cache, USD, glTF, Alembic and OBJ sequences. Every writer implements
//! [`CacheWriter`] and is opened from a [`CacheHeader`] by [`Format::create`] (a bake opens all
//! of a cloth's with [`open`]); writers see only positions per frame, in the vertex order of the
//! user's file, plus the rest mesh's faces; every file is an [`AtomicFile`], renamed into place
//! when complete.

pub mod abc;
pub mod atomic;
pub mod bodies;
pub mod cache;
pub mod gltf;
pub mod mcc;
pub mod mdd;
pub mod obj;
pub mod pc2;
pub mod usd;

use std::io::{self, Write};
use std::path::{Path, PathBuf};

pub use atomic::{temporary_path, write_atomically, AtomicFile};
pub use bodies::{BodyShape, BodyTrack};
pub use cache::{open, CacheHeader, CacheWriter, Format, Placement, Sample, Up};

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

/// Positions of one frame as caches store them: f32, in the file's own vertex order.
/// `file_to_sim[k]` is the simulated particle for the file's vertex `k` (welded seams copy one
/// particle to every split vertex).
pub fn in_file_order(positions: &[weft_core::Vec3], file_to_sim: &[u32]) -> Vec<[f32; 3]> {
    let mut out = Vec::with_capacity(file_to_sim.len());
    in_file_order_into(positions, file_to_sim, &mut out);
    out
}

/// [`in_file_order`] into `out` (cleared first), so a bake reuses one buffer for every frame.
pub fn in_file_order_into(
    positions: &[weft_core::Vec3],
    file_to_sim: &[u32],
    out: &mut Vec<[f32; 3]>,
) {
    out.clear();
    out.extend(file_to_sim.iter().map(|&i| {
        let p = positions[i as usize];
        [p.x as f32, p.y as f32, p.z as f32]
    }));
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

/// Writes points as three f32 each in the given byte order, through a small stack buffer (no
/// allocation per frame).
pub(crate) fn write_f32s(
    w: &mut impl Write,
    values: &[[f32; 3]],
    big_endian: bool,
) -> io::Result<()> {
    let mut buf = [0u8; 12 * 256];
    for chunk in values.chunks(256) {
        for (p, out) in chunk.iter().zip(buf.chunks_exact_mut(12)) {
            for (c, b) in p.iter().zip(out.chunks_exact_mut(4)) {
                b.copy_from_slice(&if big_endian {
                    c.to_be_bytes()
                } else {
                    c.to_le_bytes()
                });
            }
        }
        w.write_all(&buf[..12 * chunk.len()])?;
    }
    Ok(())
}
