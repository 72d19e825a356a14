//! USD stages in the text form (`.usda`), for any package with a USD reader (Houdini, Maya,
//! Blender, Omniverse, usdview): one `Mesh` per cloth with its topology and its `points` sampled
//! at every frame's time code; the stage says `timeCodesPerSecond` (the bake's fps),
//! `metersPerUnit = 1` and `upAxis = "Y"`. Written as frames come, under a temporary name that is
//! renamed into place by `finish`.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::atomic::{patch_at, AtomicFile};
use crate::{check_frame, BodyTrack, CacheHeader, CacheWriter, ExportError, Placement, Sample};

/// Characters kept for `endTimeCode`'s value (any `usize`, padded with spaces).
const END_WIDTH: usize = 20;

pub struct UsdWriter {
    file: AtomicFile,
    vertices: usize,
    /// Where the header's `endTimeCode` value starts (padded to `END_WIDTH`, rewritten by
    /// `finish`), and the last frame written.
    end_offset: u64,
    last_time_code: Option<usize>,
    /// `primvars:st` lines, written after the points.
    texture: Option<String>,
    /// Per-frame normals, streamed to a side file and appended after the points.
    normals: Normals,
    placement: Placement,
    placed: Vec<[f32; 3]>,
}

/// The faces, the weld map (copies along a seam share a normal) and the side file.
struct Normals {
    faces: Vec<Vec<u32>>,
    weld: Option<Vec<u32>>,
    file: AtomicFile,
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
    /// Starts a stage holding the mesh named after the header, with its faces, its time codes
    /// at its fps over its frame range, and its up axis and `metersPerUnit` (1 / scale). Normals
    /// are recomputed every frame (area-weighted, shared by the copies the weld maps to one
    /// particle) as time-sampled `normals`; an input OBJ's texture coordinates become
    /// face-varying `primvars:st`.
    pub fn create(path: &Path, header: &CacheHeader) -> Result<Self, ExportError> {
        let faces = header.faces_for(path, "a USD stage")?;
        let (start, end) = header.frame_range();
        let (fps, placement) = (header.fps, header.placement);
        let up = placement.up.usd();
        let meters_per_unit = 1.0 / placement.scale;
        let mut file = AtomicFile::create(path)?;
        let prim = prim_name(header.name);
        let text = format!(
            "#usda 1.0\n(\n    defaultPrim = \"{prim}\"\n    metersPerUnit = {meters_per_unit}\n    upAxis = \"{up}\"\n    timeCodesPerSecond = {fps}\n    framesPerSecond = {fps}\n    startTimeCode = {start}\n    endTimeCode = {end:<END_WIDTH$}\n    doc = \"baked by weft\"\n)\n\ndef Xform \"{prim}\"\n{{\n    def Mesh \"cloth\"\n    {{\n        int[] faceVertexCounts = [{}]\n        int[] faceVertexIndices = [{}]\n        uniform token subdivisionScheme = \"none\"\n        uniform token orientation = \"rightHanded\"\n        point3f[] points.timeSamples = {{\n",
            list(faces.iter().map(|f| f.len())),
            list(faces.iter().flatten()),
        );
        file.write_all(text.as_bytes())?;
        let end_offset = text
            .find("endTimeCode = ")
            .expect("the header names its end")
            + "endTimeCode = ".len();
        let normals = Normals {
            faces: faces.to_vec(),
            weld: header.weld.map(|w| w.to_vec()),
            file: AtomicFile::side(path, "normals")?,
        };
        Ok(UsdWriter {
            file,
            vertices: header.vertices,
            end_offset: end_offset as u64,
            last_time_code: None,
            texture: header
                .obj
                .and_then(|l| texture_coordinates(&l.texcoords, &l.face_texcoords)),
            normals,
            placement,
            placed: Vec::new(),
        })
    }
}

/// Texture coordinates as `primvars:st`, face-varying (one index per face corner, in face
/// order), so UV seams survive; none unless every corner has one.
fn texture_coordinates(texcoords: &[[f64; 2]], corners: &[Vec<Option<u32>>]) -> Option<String> {
    let indices = corners
        .iter()
        .flatten()
        .copied()
        .collect::<Option<Vec<u32>>>()?;
    if indices.is_empty() || indices.iter().any(|&i| i as usize >= texcoords.len()) {
        return None;
    }
    Some(format!(
        "        texCoord2f[] primvars:st = [{}] (\n            interpolation = \"faceVarying\"\n        )\n        int[] primvars:st:indices = [{}]\n",
        list(texcoords.iter().map(|t| format!("({}, {})", t[0] as f32, t[1] as f32))),
        list(indices.iter())
    ))
}

impl CacheWriter for UsdWriter {
    fn files(&self) -> Vec<PathBuf> {
        vec![self.file.path().to_path_buf()]
    }

    /// Adds the points at time code `sample.frame`.
    fn write_frame(&mut self, sample: Sample, positions: &[[f32; 3]]) -> Result<(), ExportError> {
        check_frame(self.file.path(), positions, self.vertices)?;
        let positions = self.placement.apply(positions, &mut self.placed);
        let time_code = sample.frame;
        let points = list(
            positions
                .iter()
                .map(|p| format!("({}, {}, {})", p[0], p[1], p[2])),
        );
        self.file
            .write_all(format!("            {time_code}: [{points}],\n").as_bytes())?;
        self.last_time_code = Some(time_code);
        let n = &mut self.normals;
        let normals = crate::obj::welded_vertex_normals(positions, &n.faces, n.weld.as_deref());
        let text = list(
            normals
                .iter()
                .map(|p| format!("({}, {}, {})", p[0], p[1], p[2])),
        );
        n.file
            .write_all(format!("            {time_code}: [{text}],\n").as_bytes())?;
        Ok(())
    }

    /// Closes the stage and renames it into place. Its `endTimeCode` becomes the last frame
    /// written: a bake that stopped early (unstable) claims no frame it does not hold.
    fn finish(self: Box<Self>, _: &[BodyTrack]) -> Result<(), ExportError> {
        let UsdWriter {
            mut file,
            texture,
            mut normals,
            end_offset,
            last_time_code,
            ..
        } = *self;
        normals.file.flush()?;
        let side = normals.file.temporary().to_path_buf();
        file.fill(|w| {
            w.write_all(b"        }\n")?;
            w.write_all(
                b"        normal3f[] normals (\n            interpolation = \"vertex\"\n        )\n        normal3f[] normals.timeSamples = {\n",
            )?;
            std::io::copy(&mut std::io::BufReader::new(File::open(&side)?), w)?;
            w.write_all(b"        }\n")?;
            if let Some(t) = &texture {
                w.write_all(t.as_bytes())?;
            }
            w.write_all(b"    }\n}\n")
        })?;
        file.commit_with(|f| match last_time_code {
            Some(end) => patch_at(f, end_offset, format!("{end:<END_WIDTH$}").as_bytes()),
            None => Ok(()),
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
/// `Cube`, `Sphere`, `Cylinder` or `Capsule` of the body's size (axis Y). `bodies` are in weft's
/// frame; the stage is in `placement`'s.
pub fn write_bodies(
    path: &Path,
    bodies: &[BodyTrack],
    fps: f64,
    placement: &Placement,
) -> Result<(), ExportError> {
    use std::fmt::Write as _;
    let bodies: Vec<BodyTrack> = bodies.iter().map(|b| b.placed(placement)).collect();
    let (up, meters_per_unit) = (placement.up.usd(), 1.0 / placement.scale);
    let frames = bodies.first().map_or(0, |b| b.translations.len());
    let mut text = format!(
        "#usda 1.0\n(\n    defaultPrim = \"bodies\"\n    metersPerUnit = {meters_per_unit}\n    upAxis = \"{up}\"\n    timeCodesPerSecond = {fps}\n    framesPerSecond = {fps}\n    startTimeCode = 0\n    endTimeCode = {}\n    doc = \"rigid bodies baked by weft\"\n)\n\ndef Xform \"bodies\"\n{{\n",
        frames.saturating_sub(1)
    );
    for b in &bodies {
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
        let header = CacheHeader {
            faces: Some(&faces),
            samples: 2,
            ..CacheHeader::new("my cloth", 3, 25.0)
        };
        let mut w = crate::Format::Usd.create(&path, &header).unwrap();
        let s = crate::cache::tests::sample;
        let a = [
            [0.1f32, 1.0 / 3.0, -2.5e-7],
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        w.write_frame(s(0), &a).unwrap();
        w.write_frame(s(1), &[[0.5, 0.5, 0.5]; 3]).unwrap();
        assert!(w.write_frame(s(2), &[[f32::NAN, 0.0, 0.0]; 3]).is_err());
        w.finish(&[]).unwrap();
        let s = read_points(&path).unwrap();
        assert_eq!(s, vec![(0, a.to_vec()), (1, vec![[0.5; 3]; 3])]);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.contains("def Xform \"my_cloth\"") && text.contains("timeCodesPerSecond = 25")
        );
        assert!(text.contains("normal3f[] normals.timeSamples") && !text.contains("NaN"));
    }
}
