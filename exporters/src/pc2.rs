//! PC2 point caches (3ds Max, Blender, Marvelous Designer): little-endian, a 32-byte header
//! `"POINTCACHE2\0"`, version 1, vertex count, start frame, sample rate, sample count, then
//! `samples × vertices × 3` floats.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use crate::atomic::{patch_at, AtomicFile};
use crate::{
    check_frame, decode_frames, write_f32s, BodyTrack, CacheHeader, CacheWriter, ExportError,
    Placement, Sample,
};

const MAGIC: &[u8; 12] = b"POINTCACHE2\0";
const HEADER: usize = 32;

/// A PC2 cache written frame by frame. Until `finish`, only the temporary file exists.
pub struct Pc2Writer {
    file: AtomicFile,
    vertices: usize,
    samples: u32,
    placement: Placement,
    placed: Vec<[f32; 3]>,
}

impl Pc2Writer {
    /// A PC2 at `path`: the header's `start` is the first sample's frame number, its `step` the
    /// frames between samples.
    pub fn create(path: &Path, header: &CacheHeader) -> Result<Self, ExportError> {
        let mut file = AtomicFile::create(path)?;
        let mut head = Vec::with_capacity(HEADER);
        head.extend_from_slice(MAGIC);
        head.extend_from_slice(&1i32.to_le_bytes());
        head.extend_from_slice(&(header.vertices as i32).to_le_bytes());
        head.extend_from_slice(&(header.start as f32).to_le_bytes());
        head.extend_from_slice(&(header.step as f32).to_le_bytes());
        head.extend_from_slice(&0i32.to_le_bytes());
        file.write_all(&head)?;
        Ok(Pc2Writer {
            file,
            vertices: header.vertices,
            samples: 0,
            placement: header.placement,
            placed: Vec::new(),
        })
    }
}

impl CacheWriter for Pc2Writer {
    fn files(&self) -> Vec<PathBuf> {
        vec![self.file.path().to_path_buf()]
    }

    fn write_frame(&mut self, _: Sample, positions: &[[f32; 3]]) -> Result<(), ExportError> {
        check_frame(self.file.path(), positions, self.vertices)?;
        let positions = self.placement.apply(positions, &mut self.placed);
        self.file.fill(|w| write_f32s(w, positions, false))?;
        self.samples += 1;
        Ok(())
    }

    /// Writes the sample count into the header and renames the file into place.
    fn finish(self: Box<Self>, _: &[BodyTrack]) -> Result<(), ExportError> {
        let samples = self.samples as i32;
        self.file
            .commit_with(|f| patch_at(f, 28, &samples.to_le_bytes()))
    }
}

/// A PC2 cache read back.
#[derive(Clone, Debug, PartialEq)]
pub struct Pc2 {
    pub vertices: usize,
    pub start: f32,
    pub sample_rate: f32,
    pub frames: Vec<Vec<[f32; 3]>>,
}

pub fn read(path: &Path) -> Result<Pc2, ExportError> {
    let mut bytes = Vec::new();
    File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| ExportError::io(path, e))?;
    parse(path, &bytes)
}

/// A PC2 file's bytes (`path` names it in errors).
pub fn parse(path: &Path, bytes: &[u8]) -> Result<Pc2, ExportError> {
    if bytes.len() < HEADER || &bytes[..12] != MAGIC {
        return Err(ExportError::format(
            path,
            "not a PC2 file (no POINTCACHE2 header)",
        ));
    }
    let int = |o: usize| i32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let float = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let (vertices, samples) = (int(16), int(28));
    if vertices < 0 || samples < 0 {
        return Err(ExportError::format(
            path,
            format!("negative vertex ({vertices}) or sample ({samples}) count"),
        ));
    }
    if vertices == 0 && samples > 0 {
        // Nothing bounds the sample count by the file's length then.
        return Err(ExportError::format(
            path,
            format!("{samples} samples of 0 vertices: not a cache"),
        ));
    }
    let (vertices, samples) = (vertices as usize, samples as usize);
    // In u128: the header's counts (up to 2³¹ each) multiply past any 64-bit integer.
    let need = HEADER as u128 + vertices as u128 * samples as u128 * 12;
    if bytes.len() as u128 != need {
        return Err(ExportError::format(
            path,
            format!("{} bytes, but {vertices} vertices × {samples} samples need {need} (truncated or wrong endianness?)", bytes.len()),
        ));
    }
    let frames = decode_frames(bytes, HEADER, samples, vertices, false);
    Ok(Pc2 {
        vertices,
        start: float(20),
        sample_rate: float(24),
        frames,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_truncation() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.pc2");
        crate::cache::tests::write_two_frames(crate::Format::Pc2, &path);
        let c = read(&path).unwrap();
        assert_eq!((c.vertices, c.frames.len()), (2, 2));
        assert_eq!(c.frames[1][1], [3.0, 4.5, 5.0]);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 4]).unwrap();
        assert!(read(&path).unwrap_err().to_string().contains("truncated"));
    }
}
