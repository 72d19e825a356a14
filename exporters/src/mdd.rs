//! MDD point caches (LightWave's format; read by Blender, Houdini, Cinema 4D and Maya plug-ins):
//! big-endian, `i32` frame count, `i32` vertex count, one `f32` time (s) per frame, then
//! `frames × vertices × 3` floats. Some older writers store one extra, uncounted frame (the rest
//! pose) before the counted ones; the reader accepts and drops it.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use crate::atomic::AtomicFile;
use crate::{
    check_frame, decode_frames, write_f32s, BodyTrack, CacheHeader, CacheWriter, ExportError,
    Placement, Sample,
};

/// An MDD cache written frame by frame: positions go to a side file (the header needs the frame
/// count and the times come before all positions); `finish` assembles the file.
pub struct MddWriter {
    body: AtomicFile,
    vertices: usize,
    times: Vec<f32>,
    placement: Placement,
    placed: Vec<[f32; 3]>,
}

impl MddWriter {
    pub fn create(path: &Path, header: &CacheHeader) -> Result<Self, ExportError> {
        Ok(MddWriter {
            body: AtomicFile::side(path, "body")?,
            vertices: header.vertices,
            times: Vec::new(),
            placement: header.placement,
            placed: Vec::new(),
        })
    }
}

impl CacheWriter for MddWriter {
    fn files(&self) -> Vec<PathBuf> {
        vec![self.body.path().to_path_buf()]
    }

    /// Appends the frame at `sample.time` seconds.
    fn write_frame(&mut self, sample: Sample, positions: &[[f32; 3]]) -> Result<(), ExportError> {
        check_frame(self.body.path(), positions, self.vertices)?;
        let positions = self.placement.apply(positions, &mut self.placed);
        self.body.fill(|w| write_f32s(w, positions, true))?;
        self.times.push(sample.time);
        Ok(())
    }

    /// Writes header, times and positions to the file and renames it into place.
    fn finish(mut self: Box<Self>, _: &[BodyTrack]) -> Result<(), ExportError> {
        self.body.flush()?;
        let mut out = AtomicFile::create(self.body.path())?;
        let (times, vertices) = (&self.times, self.vertices);
        let body = self.body.temporary();
        out.fill(|w| {
            use std::io::Write;
            w.write_all(&(times.len() as i32).to_be_bytes())?;
            w.write_all(&(vertices as i32).to_be_bytes())?;
            for t in times {
                w.write_all(&t.to_be_bytes())?;
            }
            std::io::copy(&mut BufReader::new(File::open(body)?), w)?;
            Ok(())
        })?;
        out.commit()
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
        crate::cache::tests::write_two_frames(crate::Format::Mdd, &path);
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
