//! USD stages in the text form (`.usda`), for any package with a USD reader (Houdini, Maya,
//! Blender, Omniverse, usdview): one `Mesh` per cloth with its topology and its `points` sampled
//! at every frame's time code; the stage says `timeCodesPerSecond` (the bake's fps),
//! `metersPerUnit = 1` and `upAxis = "Y"`. Written as frames come, under a temporary name that is
//! renamed into place by `finish`.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::{check_frame, temporary_path, ExportError};

/// Characters kept for `endTimeCode`'s value (any `usize`, padded with spaces).
const END_WIDTH: usize = 20;

pub struct UsdWriter {
    path: PathBuf,
    tmp: PathBuf,
    file: BufWriter<File>,
    vertices: usize,
    /// Where the header's `endTimeCode` value starts (padded to `END_WIDTH`, rewritten by
    /// `finish`), and the last frame written.
    end_offset: u64,
    last_time_code: Option<usize>,
    frames: usize,
    /// `primvars:st` lines, written after the points.
    texture: Option<String>,
    /// Per-frame normals, streamed to a side file and appended after the points: the faces, the
    /// weld map (copies along a seam share a normal), the file and its path.
    normals: Option<Normals>,
}

struct Normals {
    faces: Vec<Vec<u32>>,
    weld: Vec<u32>,
    path: PathBuf,
    file: BufWriter<File>,
}

/// A valid USD prim name from `name` (letters, digits and `_`, not starting with a digit).
pub fn prim_name(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if s.is_empty() || s.starts_with(|c: char| c.is_ascii_digit()) {
        s.insert(0, '_');
    }
    s
}

fn list<T: std::fmt::Display>(items: impl Iterator<Item = T>) -> String {
    items.map(|x| x.to_string()).collect::<Vec<_>>().join(", ")
}

impl UsdWriter {
    /// Starts a stage holding the mesh `name` with `faces` (polygons of file vertex indices) over
    /// `vertices` points, its time codes at `fps` from `start` to `end`, with up axis `up` ("y"
    /// or "z") and `meters_per_unit`.
    #[allow(clippy::too_many_arguments)]
    pub fn create(
        path: &Path,
        name: &str,
        vertices: usize,
        faces: &[Vec<u32>],
        fps: f64,
        start: usize,
        end: usize,
        up: &str,
        meters_per_unit: f64,
    ) -> Result<Self, ExportError> {
        let up = if up.eq_ignore_ascii_case("z") {
            "Z"
        } else {
            "Y"
        };
        let tmp = temporary_path(path);
        let mut file = BufWriter::new(File::create(&tmp).map_err(|e| ExportError::io(path, e))?);
        let prim = prim_name(name);
        let header = format!(
            "#usda 1.0\n(\n    defaultPrim = \"{prim}\"\n    metersPerUnit = {meters_per_unit}\n    upAxis = \"{up}\"\n    timeCodesPerSecond = {fps}\n    framesPerSecond = {fps}\n    startTimeCode = {start}\n    endTimeCode = {end:<END_WIDTH$}\n    doc = \"baked by weft\"\n)\n\ndef Xform \"{prim}\"\n{{\n    def Mesh \"cloth\"\n    {{\n        int[] faceVertexCounts = [{}]\n        int[] faceVertexIndices = [{}]\n        uniform token subdivisionScheme = \"none\"\n        uniform token orientation = \"rightHanded\"\n        point3f[] points.timeSamples = {{\n",
            list(faces.iter().map(|f| f.len())),
            list(faces.iter().flatten()),
        );
        file.write_all(header.as_bytes())
            .map_err(|e| ExportError::io(path, e))?;
        let end_offset = header
            .find("endTimeCode = ")
            .expect("the header names its end")
            + "endTimeCode = ".len();
        Ok(UsdWriter {
            path: path.to_path_buf(),
            tmp,
            file,
            vertices,
            end_offset: end_offset as u64,
            last_time_code: None,
            frames: 0,
            texture: None,
            normals: None,
        })
    }

    /// Also writes vertex normals, recomputed every frame (area-weighted, shared by the copies
    /// `weld` maps to one particle), as time-sampled `normals`.
    pub fn with_normals(&mut self, faces: &[Vec<u32>], weld: &[u32]) -> Result<(), ExportError> {
        let mut path = self.tmp.clone();
        path.set_extension("normals.tmp");
        let file = BufWriter::new(File::create(&path).map_err(|e| ExportError::io(&self.path, e))?);
        self.normals = Some(Normals {
            faces: faces.to_vec(),
            weld: weld.to_vec(),
            path,
            file,
        });
        Ok(())
    }

    /// Adds texture coordinates as `primvars:st`, face-varying (one index per face corner, in
    /// face order), so UV seams survive. Ignored unless every corner has one.
    pub fn texture_coordinates(&mut self, texcoords: &[[f64; 2]], corners: &[Vec<Option<u32>>]) {
        let Some(indices) = corners
            .iter()
            .flatten()
            .copied()
            .collect::<Option<Vec<u32>>>()
        else {
            return;
        };
        if indices.is_empty() || indices.iter().any(|&i| i as usize >= texcoords.len()) {
            return;
        }
        self.texture = Some(format!(
            "        texCoord2f[] primvars:st = [{}] (\n            interpolation = \"faceVarying\"\n        )\n        int[] primvars:st:indices = [{}]\n",
            list(texcoords.iter().map(|t| format!("({}, {})", t[0] as f32, t[1] as f32))),
            list(indices.iter())
        ));
    }

    /// Adds the points at `time_code` (a frame number).
    pub fn write_frame(
        &mut self,
        time_code: usize,
        positions: &[[f32; 3]],
    ) -> Result<(), ExportError> {
        check_frame(&self.path, positions, self.vertices)?;
        let points = list(
            positions
                .iter()
                .map(|p| format!("({}, {}, {})", p[0], p[1], p[2])),
        );
        writeln!(self.file, "            {time_code}: [{points}],")
            .map_err(|e| ExportError::io(&self.path, e))?;
        self.last_time_code = Some(time_code);
        if let Some(n) = &mut self.normals {
            let normals = crate::obj::welded_vertex_normals(positions, &n.faces, Some(&n.weld));
            let text = list(
                normals
                    .iter()
                    .map(|p| format!("({}, {}, {})", p[0], p[1], p[2])),
            );
            writeln!(n.file, "            {time_code}: [{text}],")
                .map_err(|e| ExportError::io(&self.path, e))?;
        }
        self.frames += 1;
        Ok(())
    }

    /// Gives up the stage (after an error elsewhere): its temporary files are removed, nothing
    /// appears under its name.
    pub fn abandon(self) {
        drop(self.file);
        let _ = std::fs::remove_file(&self.tmp);
        if let Some(n) = self.normals {
            drop(n.file);
            let _ = std::fs::remove_file(&n.path);
        }
    }

    /// Closes the stage and renames it into place. Its `endTimeCode` becomes the last frame
    /// written: a bake that stopped early (unstable) claims no frame it does not hold.
    pub fn finish(self) -> Result<(), ExportError> {
        let UsdWriter {
            path,
            tmp,
            mut file,
            texture,
            normals,
            end_offset,
            last_time_code,
            ..
        } = self;
        let side = normals.as_ref().map(|n| n.path.clone());
        let done = (|| {
            file.write_all(b"        }\n")?;
            if let Some(n) = normals {
                drop(n.file.into_inner().map_err(|e| e.into_error())?);
                file.write_all(
                    b"        normal3f[] normals (\n            interpolation = \"vertex\"\n        )\n        normal3f[] normals.timeSamples = {\n",
                )?;
                std::io::copy(
                    &mut std::io::BufReader::new(File::open(&n.path)?),
                    &mut file,
                )?;
                file.write_all(b"        }\n")?;
            }
            if let Some(t) = &texture {
                file.write_all(t.as_bytes())?;
            }
            file.write_all(b"    }\n}\n")?;
            let mut file = file.into_inner().map_err(|e| e.into_error())?;
            if let Some(end) = last_time_code {
                file.seek(SeekFrom::Start(end_offset))?;
                file.write_all(format!("{end:<END_WIDTH$}").as_bytes())?;
            }
            file.sync_all()?;
            std::fs::rename(&tmp, &path)
        })();
        if let Some(side) = side {
            let _ = std::fs::remove_file(side);
        }
        done.map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            ExportError::io(&path, e)
        })
    }
}

/// The time-sampled points of a stage written by `UsdWriter` (weft's own reader, for round
/// trips; real USD readers are checked in CI): (time code, points) per sample.
pub fn read_points(path: &Path) -> Result<PointSamples, ExportError> {
    let text = std::fs::read_to_string(path).map_err(|e| ExportError::io(path, e))?;
    parse_points(path, &text)
}

/// (time code, points) per time sample.
pub type PointSamples = Vec<(usize, Vec<[f32; 3]>)>;

/// `read_points` on a stage's text (`path` names it in errors).
pub fn parse_points(path: &Path, text: &str) -> Result<PointSamples, ExportError> {
    let start = text
        .find("points.timeSamples = {")
        .ok_or_else(|| ExportError::format(path, "no time-sampled points"))?;
    let mut out = Vec::new();
    for line in text[start..].lines().skip(1) {
        let line = line.trim();
        if line == "}" {
            return Ok(out);
        }
        let (code, rest) = line
            .split_once(": [")
            .ok_or_else(|| ExportError::format(path, format!("unexpected line `{line}`")))?;
        let code: usize = code
            .parse()
            .map_err(|_| ExportError::format(path, format!("bad time code `{code}`")))?;
        let body = rest.trim_end_matches("],");
        let mut points = Vec::new();
        for p in body.split("), (") {
            let p = p.trim_matches(|c| c == '(' || c == ')');
            let c: Vec<f32> = p
                .split(", ")
                .map(|v| {
                    v.parse()
                        .map_err(|_| ExportError::format(path, format!("bad number `{v}`")))
                })
                .collect::<Result<_, _>>()?;
            if c.len() != 3 {
                return Err(ExportError::format(
                    path,
                    format!("a point of {} numbers", c.len()),
                ));
            }
            points.push([c[0], c[1], c[2]]);
        }
        out.push((code, points));
    }
    Err(ExportError::format(
        path,
        "the points' time samples are not closed (truncated?)",
    ))
}

/// Writes rigid bodies as a stage of their own (`bodies.usda`): an `Xform` per body with its
/// `xformOp:translate` and `xformOp:orient` sampled at every frame's time code (from 0), holding a
/// `Cube`, `Sphere`, `Cylinder` or `Capsule` of the body's size (axis Y).
pub fn write_bodies(
    path: &Path,
    bodies: &[crate::BodyTrack],
    fps: f64,
    up: &str,
    meters_per_unit: f64,
) -> Result<(), ExportError> {
    use std::fmt::Write as _;
    let up = if up.eq_ignore_ascii_case("z") {
        "Z"
    } else {
        "Y"
    };
    let frames = bodies.first().map_or(0, |b| b.translations.len());
    let mut text = format!(
        "#usda 1.0\n(\n    defaultPrim = \"bodies\"\n    metersPerUnit = {meters_per_unit}\n    upAxis = \"{up}\"\n    timeCodesPerSecond = {fps}\n    framesPerSecond = {fps}\n    startTimeCode = 0\n    endTimeCode = {}\n    doc = \"rigid bodies baked by weft\"\n)\n\ndef Xform \"bodies\"\n{{\n",
        frames.saturating_sub(1)
    );
    for b in bodies {
        if b.translations.len() != frames || b.rotations.len() != frames {
            return Err(ExportError::format(
                path,
                format!("body `{}`: frames of different counts", b.name),
            ));
        }
        if b.translations
            .iter()
            .flatten()
            .chain(b.rotations.iter().flatten())
            .any(|c| !c.is_finite())
        {
            return Err(ExportError::format(
                path,
                format!("body `{}`: refusing to write a non-finite pose", b.name),
            ));
        }
        let _ = writeln!(text, "    def Xform \"{}\"\n    {{", prim_name(&b.name));
        let _ = writeln!(text, "        float3 xformOp:translate.timeSamples = {{");
        for (k, t) in b.translations.iter().enumerate() {
            let _ = writeln!(
                text,
                "            {k}: ({:?}, {:?}, {:?}),",
                t[0], t[1], t[2]
            );
        }
        let _ = writeln!(
            text,
            "        }}\n        quatf xformOp:orient.timeSamples = {{"
        );
        for (k, q) in b.rotations.iter().enumerate() {
            // USD writes the real part first.
            let _ = writeln!(
                text,
                "            {k}: ({:?}, {:?}, {:?}, {:?}),",
                q[3], q[0], q[1], q[2]
            );
        }
        let _ = writeln!(text, "        }}\n        uniform token[] xformOpOrder = [\"xformOp:translate\", \"xformOp:orient\"]");
        let shape = match b.shape {
            crate::BodyShape::Box { half_extents: e } => format!(
                "def Cube \"shape\"\n        {{\n            double size = 1\n            float3 xformOp:scale = ({:?}, {:?}, {:?})\n            uniform token[] xformOpOrder = [\"xformOp:scale\"]\n        }}",
                2.0 * e[0], 2.0 * e[1], 2.0 * e[2]
            ),
            crate::BodyShape::Sphere { radius } => format!(
                "def Sphere \"shape\"\n        {{\n            double radius = {radius:?}\n        }}"
            ),
            crate::BodyShape::Cylinder { radius, half_height } => format!(
                "def Cylinder \"shape\"\n        {{\n            uniform token axis = \"Y\"\n            double height = {:?}\n            double radius = {radius:?}\n        }}",
                2.0 * half_height
            ),
            crate::BodyShape::Capsule { radius, half_height } => format!(
                "def Capsule \"shape\"\n        {{\n            uniform token axis = \"Y\"\n            double height = {:?}\n            double radius = {radius:?}\n        }}",
                2.0 * half_height
            ),
        };
        let _ = writeln!(text, "        {shape}\n    }}");
    }
    text.push_str("}\n");
    crate::write_atomically(path, |w| w.write_all(text.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_exact_in_float32() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.usda");
        let faces = vec![vec![0, 1, 2]];
        let mut w = UsdWriter::create(&path, "my cloth", 3, &faces, 25.0, 0, 1, "y", 1.0).unwrap();
        let a = [
            [0.1f32, 1.0 / 3.0, -2.5e-7],
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        w.write_frame(0, &a).unwrap();
        w.write_frame(1, &[[0.5, 0.5, 0.5]; 3]).unwrap();
        assert!(w.write_frame(2, &[[f32::NAN, 0.0, 0.0]; 3]).is_err());
        w.finish().unwrap();
        let s = read_points(&path).unwrap();
        assert_eq!(s, vec![(0, a.to_vec()), (1, vec![[0.5; 3]; 3])]);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.contains("def Xform \"my_cloth\"") && text.contains("timeCodesPerSecond = 25")
        );
    }
}
