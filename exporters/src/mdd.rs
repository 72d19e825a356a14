//! MDD point caches (LightWave's format; read by Blender, Houdini, Cinema 4D and Maya plug-ins):
//! big-endian, `i32` frame count, `i32` vertex count, one `f32` time (s) per frame, then
//! `frames × vertices × 3` floats. Some older writers store one extra, uncounted frame (the rest
//! pose) before the counted ones; the reader accepts and drops it.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use crate::{check_frame, decode_frames, temporary_path, write_f32s, ExportError};

/// An MDD cache written frame by frame: positions go to a temporary body file (the header needs
/// the frame count and the times come before all positions); `finish` assembles the file.
pub struct MddWriter {
    path: PathBuf,
    body_path: PathBuf,
    body: BufWriter<File>,
    vertices: usize,
    times: Vec<f32>,
}

impl MddWriter {
    pub fn create(path: &Path, vertices: usize) -> Result<Self, ExportError> {
        let mut body_path = temporary_path(path);
        body_path.set_extension("body.tmp");
        let body = BufWriter::new(File::create(&body_path).map_err(|e| ExportError::io(path, e))?);
        Ok(MddWriter {
            path: path.to_path_buf(),
            body_path,
            body,
            vertices,
            times: Vec::new(),
        })
    }

    /// Appends the frame at `time` seconds.
    pub fn write_frame(&mut self, time: f32, positions: &[[f32; 3]]) -> Result<(), ExportError> {
        check_frame(&self.path, positions, self.vertices)?;
        write_f32s(&mut self.body, positions, true).map_err(|e| ExportError::io(&self.path, e))?;
        self.times.push(time);
        Ok(())
    }

    /// Gives up the file (after an error elsewhere): its temporary body is removed, nothing
    /// appears under its name.
    pub fn abandon(self) {
        drop(self.body);
        let _ = std::fs::remove_file(&self.body_path);
    }

    /// Writes header, times and positions to a temporary file and renames it into place.
    pub fn finish(self) -> Result<(), ExportError> {
        let MddWriter {
            path,
            body_path,
            body,
            vertices,
            times,
        } = self;
        let tmp = temporary_path(&path);
        let done = (|| {
            drop(body.into_inner().map_err(|e| e.into_error())?);
            let mut out = BufWriter::new(File::create(&tmp)?);
            out.write_all(&(times.len() as i32).to_be_bytes())?;
            out.write_all(&(vertices as i32).to_be_bytes())?;
            for t in &times {
                out.write_all(&t.to_be_bytes())?;
            }
            std::io::copy(&mut BufReader::new(File::open(&body_path)?), &mut out)?;
            out.into_inner().map_err(|e| e.into_error())?.sync_all()?;
            std::fs::rename(&tmp, &path)
        })();
        let _ = std::fs::remove_file(&body_path);
        done.map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            ExportError::io(&path, e)
        })
    }
}

/// An MDD cache read back.
#[derive(Clone, Debug, PartialEq)]
pub struct Mdd {
    pub vertices: usize,
    /// Time of each frame, s.
    pub times: Vec<f32>,
    pub frames: Vec<Vec<[f32; 3]>>,
    /// Whether the file held an extra uncounted rest frame (dropped from `frames`).
    pub had_rest_frame: bool,
}

pub fn read(path: &Path) -> Result<Mdd, ExportError> {
    let mut bytes = Vec::new();
    File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| ExportError::io(path, e))?;
    parse(path, &bytes)
}

/// An MDD file's bytes (`path` names it in errors).
pub fn parse(path: &Path, bytes: &[u8]) -> Result<Mdd, ExportError> {
    if bytes.len() < 8 {
        return Err(ExportError::format(
            path,
            "too short for an MDD header (8 bytes)",
        ));
    }
    let be = |o: usize| i32::from_be_bytes(bytes[o..o + 4].try_into().unwrap());
    let le = |o: usize| i32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    // In i128: the header's counts (up to 2³¹ each) multiply past any 64-bit integer.
    let size = |frames: i128, vertices: i128, extra: i128| {
        8 + frames * 4 + (frames + extra) * vertices * 12
    };
    let length = bytes.len() as i128;
    let (frames, vertices) = (be(0) as i128, be(4) as i128);
    let had_rest_frame = if frames >= 0 && vertices >= 0 && size(frames, vertices, 0) == length {
        false
    } else if frames >= 0 && vertices >= 0 && size(frames, vertices, 1) == length {
        true
    } else {
        let (f, v) = (le(0) as i128, le(4) as i128);
        let little = f >= 0 && v >= 0 && (size(f, v, 0) == length || size(f, v, 1) == length);
        return Err(ExportError::format(
            path,
            if little {
                format!("the header reads as little-endian ({f} frames, {v} vertices): MDD is big-endian; this cache was written with the wrong byte order")
            } else {
                format!("{} bytes do not fit the header's {frames} frames × {vertices} vertices (truncated?)", bytes.len())
            },
        ));
    };
    let (frames, vertices) = (frames as usize, vertices as usize);
    let float = |o: usize| f32::from_be_bytes(bytes[o..o + 4].try_into().unwrap());
    let times = (0..frames).map(|f| float(8 + f * 4)).collect();
    let first = 8 + frames * 4 + if had_rest_frame { vertices * 12 } else { 0 };
    let frames = decode_frames(bytes, first, frames, vertices, true);
    Ok(Mdd {
        vertices,
        times,
        frames,
        had_rest_frame,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_rest_frame_endianness_and_truncation() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.mdd");
        let mut w = MddWriter::create(&path, 2).unwrap();
        w.write_frame(0.0, &[[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]])
            .unwrap();
        w.write_frame(0.04, &[[1.0, 1.0, 2.0], [3.0, 4.5, 5.0]])
            .unwrap();
        assert!(w
            .write_frame(0.08, &[[f32::NAN, 0.0, 0.0], [0.0; 3]])
            .is_err());
        assert!(!path.exists());
        w.finish().unwrap();
        let c = read(&path).unwrap();
        assert_eq!(
            (c.vertices, c.times.clone(), c.had_rest_frame),
            (2, vec![0.0, 0.04], false)
        );
        assert_eq!(c.frames[1][1], [3.0, 4.5, 5.0]);
        // An old writer's extra rest frame, before the counted ones.
        let bytes = std::fs::read(&path).unwrap();
        let mut with_rest = bytes[..16].to_vec();
        with_rest.extend_from_slice(&bytes[16..40]);
        with_rest.extend_from_slice(&bytes[16..]);
        std::fs::write(&path, &with_rest).unwrap();
        let c = read(&path).unwrap();
        assert!(c.had_rest_frame && c.frames.len() == 2 && c.frames[1][1] == [3.0, 4.5, 5.0]);
        // Little-endian header.
        let mut little = bytes.clone();
        little[..4].copy_from_slice(&2i32.to_le_bytes());
        little[4..8].copy_from_slice(&2i32.to_le_bytes());
        std::fs::write(&path, &little).unwrap();
        assert!(read(&path)
            .unwrap_err()
            .to_string()
            .contains("little-endian"));
        std::fs::write(&path, &bytes[..bytes.len() - 4]).unwrap();
        assert!(read(&path).unwrap_err().to_string().contains("truncated"));
    }
}
