//! Wavefront OBJ: the rest mesh, and one OBJ per frame (positions and faces, in the file's own
//! vertex order, so a frame lines up with the user's mesh vertex for vertex).

use std::io::Write;
use std::path::Path;

use crate::{write_atomically, ExportError};

/// Writes `positions` (file order) and `faces` (0-based indices into them) as an OBJ.
pub fn write(
    path: &Path,
    positions: &[[f32; 3]],
    faces: &[Vec<u32>],
    comment: &str,
) -> Result<(), ExportError> {
    if let Some(bad) = positions
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return Err(ExportError::format(
            path,
            format!("refusing to write a non-finite position (vertex {bad})"),
        ));
    }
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
