//! Wavefront OBJ: the rest mesh, and one OBJ per frame (positions and faces, in the file's own
//! vertex order, so a frame lines up with the user's mesh vertex for vertex).

use std::io::Write;
use std::path::{Path, PathBuf};

use weft_importers::ObjLayout;

use crate::{
    check_frame, write_atomically, BodyTrack, CacheHeader, CacheWriter, ExportError, Placement,
    Sample,
};

/// An OBJ sequence: frame k of cloth `NAME` is `DIR/NAME_000k.obj`, each file written whole.
/// Textured, a frame is written as the input OBJ was (texture coordinates, groups, materials,
/// normals recomputed); plain, positions and faces only.
pub struct ObjSequenceWriter {
    dir: PathBuf,
    stem: String,
    vertices: usize,
    faces: Vec<Vec<u32>>,
    layout: Option<ObjLayout>,
    placement: Placement,
    placed: Vec<[f32; 3]>,
}

impl ObjSequenceWriter {
    /// A sequence in the folder `dir` (made here), its frames named after the header's name.
    pub fn create(dir: &Path, header: &CacheHeader, textured: bool) -> Result<Self, ExportError> {
        let faces = header.faces_for(dir, "an OBJ sequence")?.to_vec();
        std::fs::create_dir_all(dir).map_err(|e| ExportError::io(dir, e))?;
        Ok(ObjSequenceWriter {
            dir: dir.to_path_buf(),
            stem: header.name.to_string(),
            vertices: header.vertices,
            faces,
            layout: header.obj.filter(|_| textured).cloned(),
            placement: header.placement,
            placed: Vec::new(),
        })
    }
}

impl CacheWriter for ObjSequenceWriter {
    fn files(&self) -> Vec<PathBuf> {
        vec![self.dir.clone()]
    }

    fn write_frame(&mut self, sample: Sample, positions: &[[f32; 3]]) -> Result<(), ExportError> {
        let path = self.dir.join(frame_name(&self.stem, sample.frame));
        check_frame(&path, positions, self.vertices)?;
        let positions = self.placement.apply(positions, &mut self.placed);
        let comment = format!("frame {}", sample.frame);
        match &self.layout {
            Some(l) => write_textured(
                &path,
                positions,
                &self.faces,
                &ObjExtras {
                    texcoords: &l.texcoords,
                    face_texcoords: &l.face_texcoords,
                    normals: true,
                    statements: &l.statements,
                },
                &comment,
            ),
            None => write(&path, positions, &self.faces, &comment),
        }
    }

    /// Every frame is already a whole file.
    fn finish(self: Box<Self>, _: &[BodyTrack]) -> Result<(), ExportError> {
        Ok(())
    }
}

/// Writes `positions` (file order) and `faces` (0-based indices into them) as an OBJ.
pub fn write(
    path: &Path,
    positions: &[[f32; 3]],
    faces: &[Vec<u32>],
    comment: &str,
) -> Result<(), ExportError> {
    check_frame(path, positions, positions.len())?;
    write_atomically(path, |w| {
        writeln!(w, "# {comment}")?;
        for p in positions {
            writeln!(w, "v {} {} {}", p[0], p[1], p[2])?;
        }
        for f in faces {
            write!(w, "f")?;
            for i in f {
                write!(w, " {}", i + 1)?;
            }
            writeln!(w)?;
        }
        Ok(())
    })
}

/// The file name of frame `frame` in an OBJ sequence: `stem_0007.obj`.
pub fn frame_name(stem: &str, frame: usize) -> String {
    format!("{stem}_{frame:04}.obj")
}

/// What a textured OBJ frame carries besides positions, taken from the input OBJ.
#[derive(Clone, Copy, Debug)]
pub struct ObjExtras<'a> {
    pub texcoords: &'a [[f64; 2]],
    /// The texture coordinate of each face corner, if it had one.
    pub face_texcoords: &'a [Vec<Option<u32>>],
    /// Whether to write normals (recomputed from the frame, one per vertex).
    pub normals: bool,
    /// `mtllib`, `usemtl`, `g`, `o`, `s` lines, each after this many faces.
    pub statements: &'a [(usize, String)],
}

/// Area-weighted vertex normals of `faces` at `positions` (Newell's polygon normal).
pub fn vertex_normals(positions: &[[f32; 3]], faces: &[Vec<u32>]) -> Vec<[f32; 3]> {
    welded_vertex_normals(positions, faces, None)
}

/// Vertex normals where the vertices that `weld` maps to one particle (the copies a package
/// splits along a UV seam) share one normal, so the seam does not show in the shading.
pub fn welded_vertex_normals(
    positions: &[[f32; 3]],
    faces: &[Vec<u32>],
    weld: Option<&[u32]>,
) -> Vec<[f32; 3]> {
    let slot = |i: u32| weld.map_or(i as usize, |w| w[i as usize] as usize);
    let slots = weld.map_or(positions.len(), |w| {
        w.iter().map(|&s| s as usize + 1).max().unwrap_or(0)
    });
    let mut n = vec![[0.0f64; 3]; slots];
    for f in faces {
        let mut face = [0.0f64; 3];
        for k in 0..f.len() {
            let a = positions[f[k] as usize].map(|c| c as f64);
            let b = positions[f[(k + 1) % f.len()] as usize].map(|c| c as f64);
            face[0] += (a[1] - b[1]) * (a[2] + b[2]);
            face[1] += (a[2] - b[2]) * (a[0] + b[0]);
            face[2] += (a[0] - b[0]) * (a[1] + b[1]);
        }
        for &i in f {
            for c in 0..3 {
                n[slot(i)][c] += face[c];
            }
        }
    }
    (0..positions.len() as u32)
        .map(|i| {
            let v = n[slot(i)];
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if l > 0.0 {
                [(v[0] / l) as f32, (v[1] / l) as f32, (v[2] / l) as f32]
            } else {
                [0.0, 1.0, 0.0]
            }
        })
        .collect()
}

/// Writes a frame as the input OBJ was: its material library, groups and materials where they
/// were, its texture coordinates, and normals recomputed for this frame.
pub fn write_textured(
    path: &Path,
    positions: &[[f32; 3]],
    faces: &[Vec<u32>],
    extras: &ObjExtras,
    comment: &str,
) -> Result<(), ExportError> {
    check_frame(path, positions, positions.len())?;
    let normals = extras.normals.then(|| vertex_normals(positions, faces));
    write_atomically(path, |w| {
        writeln!(w, "# {comment}")?;
        for (_, s) in extras
            .statements
            .iter()
            .filter(|s| s.1.starts_with("mtllib"))
        {
            writeln!(w, "{s}")?;
        }
        for p in positions {
            writeln!(w, "v {} {} {}", p[0], p[1], p[2])?;
        }
        for t in extras.texcoords {
            writeln!(w, "vt {} {}", t[0], t[1])?;
        }
        if let Some(n) = &normals {
            for v in n {
                writeln!(w, "vn {} {} {}", v[0], v[1], v[2])?;
            }
        }
        let mut statements = extras
            .statements
            .iter()
            .filter(|s| !s.1.starts_with("mtllib"))
            .peekable();
        for (k, f) in faces.iter().enumerate() {
            while let Some((_, s)) = statements.next_if(|s| s.0 <= k) {
                writeln!(w, "{s}")?;
            }
            write!(w, "f")?;
            for (c, &v) in f.iter().enumerate() {
                let t = extras
                    .face_texcoords
                    .get(k)
                    .and_then(|t| t.get(c).copied().flatten());
                match (t, normals.is_some()) {
                    (Some(t), true) => write!(w, " {}/{}/{}", v + 1, t + 1, v + 1)?,
                    (Some(t), false) => write!(w, " {}/{}", v + 1, t + 1)?,
                    (None, true) => write!(w, " {}//{}", v + 1, v + 1)?,
                    (None, false) => write!(w, " {}", v + 1)?,
                }
            }
            writeln!(w)?;
        }
        for (_, s) in statements {
            writeln!(w, "{s}")?;
        }
        Ok(())
    })
}
