//! What every cache writer shares: the formats, the header a cache is opened with, how positions
//! are placed in the files' units and up axis, and the one trait every writer implements.
//!
//! A writer is opened with a [`CacheHeader`], fed one [`Sample`] at a time in weft's own frame
//! (metres, +Y up, the file's vertex order), and either finished (the file is renamed into place)
//! or dropped (its temporary files are removed, nothing appears under its name).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use weft_importers::{GltfLayout, ObjLayout};

use crate::{abc, gltf, mcc, mdd, obj, pc2, usd, BodyTrack, ExportError};

/// A cache format weft writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Format {
    /// Point cache 2 (`NAME.pc2`): 3ds Max, Blender, Marvelous Designer.
    Pc2,
    /// LightWave's MDD (`NAME.mdd`): Blender, Houdini, Cinema 4D.
    Mdd,
    /// Maya geometry cache (`NAME.xml` with `NAME.mcc`, or `.mcx` past 2 GiB).
    Mcc,
    /// A USD stage in text form (`NAME.usda`).
    Usd,
    /// glTF binary with morph targets (`NAME.glb`; the input glTF itself, animated, when the
    /// cloth came from one).
    Gltf,
    /// Alembic (`NAME.abc`, Ogawa): Maya, Houdini, Blender, Cinema 4D, Unreal; rigid bodies
    /// as animated `Xform`s.
    Abc,
    /// An OBJ per frame (`NAME_obj/`), textured as the input OBJ was.
    Obj,
    /// An OBJ per frame with positions and faces only (`NAME_obj_plain/`).
    ObjPlain,
}

impl Format {
    pub const ALL: [Format; 8] = [
        Format::Pc2,
        Format::Mdd,
        Format::Mcc,
        Format::Usd,
        Format::Gltf,
        Format::Abc,
        Format::Obj,
        Format::ObjPlain,
    ];

    /// The name scene files and `--format` use.
    pub fn name(self) -> &'static str {
        match self {
            Format::Pc2 => "pc2",
            Format::Mdd => "mdd",
            Format::Mcc => "mcc",
            Format::Usd => "usd",
            Format::Gltf => "gltf",
            Format::Abc => "abc",
            Format::Obj => "obj",
            Format::ObjPlain => "obj-plain",
        }
    }

    /// Every format's name, for messages.
    pub fn names() -> String {
        Format::ALL.map(Format::name).join(", ")
    }

    /// Where a bake puts cloth `name`'s cache in `dir` (a folder for an OBJ sequence).
    pub fn path_in(self, dir: &Path, name: &str) -> PathBuf {
        dir.join(match self {
            Format::Pc2 => format!("{name}.pc2"),
            Format::Mdd => format!("{name}.mdd"),
            Format::Mcc => format!("{name}.xml"),
            Format::Usd => format!("{name}.usda"),
            Format::Gltf => format!("{name}.glb"),
            Format::Abc => format!("{name}.abc"),
            Format::Obj => format!("{name}_obj"),
            Format::ObjPlain => format!("{name}_obj_plain"),
        })
    }

    /// The format a path names by its extension (`.pc2`, `.mdd`, `.xml`, `.usda`, `.glb`, `.abc`; no
    /// extension: a folder for a plain OBJ sequence).
    pub fn of_path(path: &Path) -> Option<Format> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        Some(match ext.to_ascii_lowercase().as_str() {
            "pc2" => Format::Pc2,
            "mdd" => Format::Mdd,
            "xml" => Format::Mcc,
            "usda" => Format::Usd,
            "glb" => Format::Gltf,
            "abc" => Format::Abc,
            "" => Format::ObjPlain,
            _ => return None,
        })
    }

    /// Whether the cache holds the mesh's faces (and so needs them in its header).
    pub fn needs_faces(self) -> bool {
        !matches!(self, Format::Pc2 | Format::Mdd | Format::Mcc)
    }

    /// Opens a writer of this format at `path`.
    pub fn create(
        self,
        path: &Path,
        header: &CacheHeader,
    ) -> Result<Box<dyn CacheWriter>, ExportError> {
        Ok(match self {
            Format::Pc2 => Box::new(pc2::Pc2Writer::create(path, header)?),
            Format::Mdd => Box::new(mdd::MddWriter::create(path, header)?),
            Format::Mcc => Box::new(mcc::MayaCacheWriter::create(path, header)?),
            Format::Usd => Box::new(usd::UsdWriter::create(path, header)?),
            Format::Gltf => Box::new(gltf::GltfWriter::create(path, header)?),
            Format::Abc => Box::new(abc::AbcWriter::create(path, header)?),
            Format::Obj => Box::new(obj::ObjSequenceWriter::create(path, header, true)?),
            Format::ObjPlain => Box::new(obj::ObjSequenceWriter::create(path, header, false)?),
        })
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Format::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| format!("unknown format `{s}` (known: {})", Format::names()))
    }
}

/// The up axis of the files written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Up {
    /// weft's own, glTF's, Maya's.
    #[default]
    Y,
    /// Blender's, 3ds Max's, Houdini's option: (x, y, z) becomes (x, −z, y).
    Z,
}

impl std::str::FromStr for Up {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "y" => Ok(Up::Y),
            "z" => Ok(Up::Z),
            s => Err(format!("unknown up axis `{s}` (known: y, z)")),
        }
    }
}

impl Up {
    /// As USD spells it.
    pub fn usd(self) -> &'static str {
        match self {
            Up::Y => "Y",
            Up::Z => "Z",
        }
    }
}

/// How positions go from weft's frame (metres, +Y up) into the files: turned to `up` and
/// multiplied by `scale` (units per metre: 100 for centimetres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    pub up: Up,
    pub scale: f64,
}

impl Default for Placement {
    fn default() -> Self {
        Placement {
            up: Up::Y,
            scale: 1.0,
        }
    }
}

impl Placement {
    /// Whether positions go into the files as they are.
    pub fn is_identity(&self) -> bool {
        self.up == Up::Y && self.scale == 1.0
    }

    /// A position as the files store it.
    pub fn place(&self, p: [f32; 3]) -> [f32; 3] {
        let s = self.scale as f32;
        match self.up {
            Up::Z => [p[0] * s, -p[2] * s, p[1] * s],
            Up::Y => [p[0] * s, p[1] * s, p[2] * s],
        }
    }

    /// `positions` placed, in `buf` (untouched and borrowed where placing changes nothing).
    pub fn apply<'a>(
        &self,
        positions: &'a [[f32; 3]],
        buf: &'a mut Vec<[f32; 3]>,
    ) -> &'a [[f32; 3]] {
        if self.is_identity() {
            return positions;
        }
        buf.clear();
        buf.extend(positions.iter().map(|&p| self.place(p)));
        buf
    }

    /// [`place`](Self::place) as a column-major 4×4 matrix, or `None` where it changes nothing.
    pub fn matrix(&self) -> Option<[f64; 16]> {
        let s = self.scale;
        match self.up {
            Up::Z => Some([
                s, 0.0, 0.0, 0.0, 0.0, 0.0, s, 0.0, 0.0, -s, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0,
            ]),
            Up::Y if s != 1.0 => Some([
                s, 0.0, 0.0, 0.0, 0.0, s, 0.0, 0.0, 0.0, 0.0, s, 0.0, 0.0, 0.0, 0.0, 1.0,
            ]),
            Up::Y => None,
        }
    }

    /// The rotation that takes weft's frame to the files' (Z-up turns the world by +90° about X).
    pub fn turn(&self) -> nalgebra::UnitQuaternion<f64> {
        match self.up {
            Up::Z => nalgebra::UnitQuaternion::from_scaled_axis(
                nalgebra::Vector3::x() * std::f64::consts::FRAC_PI_2,
            ),
            Up::Y => nalgebra::UnitQuaternion::identity(),
        }
    }
}

/// What a cache is opened with.
#[derive(Clone, Copy, Debug)]
pub struct CacheHeader<'a> {
    /// The cloth's name: the Maya channel, the USD prim, the glTF mesh, the OBJ frames' stem.
    pub name: &'a str,
    /// Vertices per sample, in the file's order.
    pub vertices: usize,
    /// The rest mesh's polygons (file vertex indices): USD, glTF and OBJ need them.
    pub faces: Option<&'a [Vec<u32>]>,
    /// For each file vertex the particle it follows: copies along a seam share a normal.
    pub weld: Option<&'a [u32]>,
    pub fps: f64,
    /// The first sample's frame number, and the frames between samples (PC2 stores both; USD and
    /// Maya caches round them to whole frames).
    pub start: f64,
    pub step: f64,
    /// How many samples will come (a Maya cache past 2 GiB is `.mcx`; USD's end time code until
    /// `finish` learns the last).
    pub samples: usize,
    pub placement: Placement,
    /// The input OBJ's texture coordinates, groups and materials (OBJ frames and USD carry them).
    pub obj: Option<&'a ObjLayout>,
    /// The input glTF, which the glTF cache writes back animated.
    pub gltf: Option<&'a GltfLayout>,
}

impl<'a> CacheHeader<'a> {
    /// A cache of `vertices` points for `name` at `fps`, its first sample frame 0, a sample a
    /// frame, in weft's own frame, with nothing else known.
    pub fn new(name: &'a str, vertices: usize, fps: f64) -> Self {
        CacheHeader {
            name,
            vertices,
            faces: None,
            weld: None,
            fps,
            start: 0.0,
            step: 1.0,
            samples: 0,
            placement: Placement::default(),
            obj: None,
            gltf: None,
        }
    }

    /// The rest mesh's faces, or an error naming `path` and the format that needs them.
    pub(crate) fn faces_for(&self, path: &Path, what: &str) -> Result<&'a [Vec<u32>], ExportError> {
        self.faces
            .ok_or_else(|| ExportError::format(path, format!("{what} needs the rest mesh's faces")))
    }

    /// The first and last sample's whole frame numbers.
    pub(crate) fn frame_range(&self) -> (i64, i64) {
        let first = self.start.round() as i64;
        let last = (self.start + self.samples.saturating_sub(1) as f64 * self.step).round() as i64;
        (first, last.max(first))
    }
}

/// One sample of a cache: its frame number at the header's fps and its time, s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub frame: usize,
    pub time: f32,
}

/// A cache written sample by sample. Dropped without `finish`, it leaves nothing behind.
pub trait CacheWriter {
    /// The files (or folder) it writes, in the order a report lists them.
    fn files(&self) -> Vec<PathBuf>;

    /// Adds a sample: `positions` in the file's vertex order, in weft's frame; the writer
    /// places them (up axis, scale). A frame of the wrong size or with a non-finite position
    /// is refused.
    fn write_frame(&mut self, sample: Sample, positions: &[[f32; 3]]) -> Result<(), ExportError>;

    /// Completes the cache and renames it into place. `bodies` are the rigid bodies' tracks in
    /// weft's frame, for the formats that hold a scene (glTF).
    fn finish(self: Box<Self>, bodies: &[BodyTrack]) -> Result<(), ExportError>;
}

/// The writers of `formats` (each once, in [`Format::ALL`]'s order) for one cloth, at the
/// bake's paths in `dir`.
pub fn open(
    formats: &[Format],
    dir: &Path,
    header: &CacheHeader,
) -> Result<Vec<Box<dyn CacheWriter>>, ExportError> {
    Format::ALL
        .into_iter()
        .filter(|f| formats.contains(f))
        .map(|f| f.create(&f.path_in(dir, header.name), header))
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Frame `k` at 25 fps.
    pub(crate) fn sample(k: usize) -> Sample {
        Sample {
            frame: k,
            time: k as f32 / 25.0,
        }
    }

    #[test]
    fn names_parse_back_and_paths_name_their_format() {
        for f in Format::ALL {
            assert_eq!(f.name().parse::<Format>(), Ok(f));
            let path = f.path_in(Path::new("out"), "cloth");
            match f {
                Format::Obj => assert_eq!(path, Path::new("out/cloth_obj")),
                _ => assert_eq!(Format::of_path(&path), Some(f), "{path:?}"),
            }
        }
        assert!("fbx".parse::<Format>().unwrap_err().contains("obj-plain"));
    }

    /// Writes two frames of two points through `format`'s writer (the formats' own round-trip
    /// tests read them back): (0, 1, 2), (3, 4, 5), then (1, 1, 2), (3, 4.5, 5).
    pub(crate) fn write_two_frames(format: Format, path: &Path) {
        let mut w = format
            .create(path, &CacheHeader::new("c", 2, 25.0))
            .unwrap();
        w.write_frame(sample(0), &[[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]])
            .unwrap();
        w.write_frame(sample(1), &[[1.0, 1.0, 2.0], [3.0, 4.5, 5.0]])
            .unwrap();
        assert!(!path.exists(), "nothing under the final name before finish");
        w.finish(&[]).unwrap();
    }

    /// A quad of two triangles, frame `k` lifted by k cm.
    fn quad(k: usize) -> Vec<[f32; 3]> {
        let y = k as f32 * 0.01;
        vec![[0.0, y, 0.0], [1.0, y, 0.0], [1.0, y, 1.0], [0.0, y, 1.0]]
    }

    #[test]
    fn every_writer_leaves_nothing_when_dropped_and_its_files_when_finished() {
        let faces = vec![vec![0, 1, 2, 3]];
        let header = CacheHeader {
            faces: Some(&faces),
            samples: 3,
            ..CacheHeader::new("quad", 4, 25.0)
        };
        let dir = tempfile::tempdir().unwrap();
        let mut writers = open(&Format::ALL, dir.path(), &header).unwrap();
        assert_eq!(writers.len(), Format::ALL.len());
        for w in &mut writers {
            for k in 0..3 {
                w.write_frame(sample(k), &quad(k)).unwrap();
            }
        }
        drop(writers);
        // Only the OBJ sequences' folders and whole frames remain: no temporary, no cache.
        let mut left: Vec<String> = walk(dir.path());
        left.sort();
        assert!(
            left.iter().all(|f| f.ends_with(".obj")) && left.len() == 6,
            "{left:?}"
        );

        let dir = tempfile::tempdir().unwrap();
        let mut writers = open(&Format::ALL, dir.path(), &header).unwrap();
        let files: Vec<PathBuf> = writers.iter().flat_map(|w| w.files()).collect();
        for w in &mut writers {
            for k in 0..3 {
                w.write_frame(sample(k), &quad(k)).unwrap();
            }
            // A wrong size and a NaN are refused, naming the file.
            let e = w
                .write_frame(sample(3), &quad(3)[..3])
                .unwrap_err()
                .to_string();
            assert!(e.contains("quad"), "{e}");
            let mut bad = quad(3);
            bad[2][1] = f32::NAN;
            assert!(w.write_frame(sample(3), &bad).is_err());
        }
        for w in writers {
            w.finish(&[]).unwrap();
        }
        for f in &files {
            assert!(f.exists(), "{f:?}");
        }
        assert!(walk(dir.path()).iter().all(|f| !f.ends_with(".tmp")));
        let pc2 = crate::pc2::read(&dir.path().join("quad.pc2")).unwrap();
        assert_eq!(pc2.frames, (0..3).map(quad).collect::<Vec<_>>());
    }

    /// Every file under `dir`, as paths relative to it.
    fn walk(dir: &Path) -> Vec<String> {
        let mut out = Vec::new();
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p.to_string_lossy().into_owned());
            }
        }
        out
    }

    #[test]
    fn z_up_turns_positions_and_bodies_alike() {
        let p = Placement {
            up: Up::Z,
            scale: 100.0,
        };
        assert_eq!(p.place([1.0, 2.0, 3.0]), [100.0, -300.0, 200.0]);
        let m = p.matrix().unwrap();
        let x = [1.0, 2.0, 3.0];
        let mx: Vec<f64> = (0..3)
            .map(|r| (0..3).map(|c| m[c * 4 + r] * x[c]).sum())
            .collect();
        assert_eq!(mx, vec![100.0, -300.0, 200.0]);
        let turned = p.turn() * nalgebra::Vector3::new(1.0, 2.0, 3.0);
        assert!((turned - nalgebra::Vector3::new(1.0, -3.0, 2.0)).norm() < 1e-12);
        assert!(Placement::default().is_identity() && Placement::default().matrix().is_none());
    }
}
