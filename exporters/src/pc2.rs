//! PC2 point caches (3ds Max, Blender, Marvelous Designer): little-endian, a 32-byte header
//! `"POINTCACHE2\0"`, version 1, vertex count, start frame, sample rate, sample count, then
//! `samples × vertices × 3` floats.

use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::{check_frame, decode_frames, temporary_path, write_f32s, ExportError};

const MAGIC: &[u8; 12] = b"POINTCACHE2\0";
const HEADER: usize = 32;

/// A PC2 cache written frame by frame. Until `finish`, only the temporary file exists.
pub struct Pc2Writer {
    path: PathBuf,
    tmp: PathBuf,
    file: BufWriter<File>,
    vertices: usize,
    samples: u32,
}

impl Pc2Writer {
    /// `start` is the first sample's frame number, `sample_rate` the frames between samples.
    pub fn create(
        path: &Path,
        vertices: usize,
        start: f32,
        sample_rate: f32,
    ) -> Result<Self, ExportError> {
        let tmp = temporary_path(path);
        let mut file = BufWriter::new(File::create(&tmp).map_err(|e| ExportError::io(path, e))?);
        let mut header = Vec::with_capacity(HEADER);
        header.extend_from_slice(MAGIC);
        header.extend_from_slice(&1i32.to_le_bytes());
        header.extend_from_slice(&(vertices as i32).to_le_bytes());
        header.extend_from_slice(&start.to_le_bytes());
        header.extend_from_slice(&sample_rate.to_le_bytes());
        header.extend_from_slice(&0i32.to_le_bytes());
        file.write_all(&header)
            .map_err(|e| ExportError::io(path, e))?;
        Ok(Pc2Writer {
            path: path.to_path_buf(),
            tmp,
            file,
            vertices,
            samples: 0,
        })
    }

    pub fn write_frame(&mut self, positions: &[[f32; 3]]) -> Result<(), ExportError> {
        check_frame(&self.path, positions, self.vertices)?;
        write_f32s(&mut self.file, positions, false).map_err(|e| ExportError::io(&self.path, e))?;
        self.samples += 1;
        Ok(())
    }

    /// Gives up the file (after an error elsewhere): its temporary file is removed, nothing
    /// appears under its name.
    pub fn abandon(self) {
        drop(self.file);
        let _ = std::fs::remove_file(&self.tmp);
    }

    /// Writes the sample count into the header and renames the file into place.
    pub fn finish(self) -> Result<(), ExportError> {
        let Pc2Writer {
            path,
            tmp,
            file,
            samples,
            ..
        } = self;
        let done = (|| {
            let mut f = file.into_inner().map_err(|e| e.into_error())?;
            f.seek(SeekFrom::Start(28))?;
            f.write_all(&(samples as i32).to_le_bytes())?;
            f.sync_all()?;
            std::fs::rename(&tmp, &path)
        })();
        done.map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            ExportError::io(&path, e)
        })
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
        let mut w = Pc2Writer::create(&path, 2, 0.0, 1.0).unwrap();
        assert!(!path.exists(), "nothing under the final name before finish");
        w.write_frame(&[[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]).unwrap();
        w.write_frame(&[[1.0, 1.0, 2.0], [3.0, 4.5, 5.0]]).unwrap();
        assert!(w.write_frame(&[[f32::NAN, 0.0, 0.0], [0.0; 3]]).is_err());
        w.finish().unwrap();
        let c = read(&path).unwrap();
        assert_eq!((c.vertices, c.frames.len()), (2, 2));
        assert_eq!(c.frames[1][1], [3.0, 4.5, 5.0]);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 4]).unwrap();
        assert!(read(&path).unwrap_err().to_string().contains("truncated"));
    }
}
