//! Wavefront OBJ reader.
//!
//! Written here rather than through tobj because tobj renumbers vertices by first use in every
//! load mode, and weft's caches must follow the file's own `v` order. Supports `v`, `vt`, `f`
//! (any polygon, `v`, `v/vt`, `v//vn`, `v/vt/vn`, negative indices), `g`/`o` (vertex groups for
//! pinning); other statements (`vn`, `usemtl`, `mtllib`, `s`, `l`, `p`) are accepted and ignored.

use std::collections::BTreeMap;
use std::path::Path;

use crate::{check_for, weld, ImportError, ImportedMesh, ObjLayout, Role};

pub fn load_as(path: &Path, role: Role) -> Result<ImportedMesh, ImportError> {
    let text = std::fs::read_to_string(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_as(path, &text, role)
}

/// Parses a cloth mesh.
pub fn parse(path: &Path, text: &str) -> Result<ImportedMesh, ImportError> {
    parse_as(path, text, Role::Cloth)
}

pub fn parse_as(path: &Path, text: &str, role: Role) -> Result<ImportedMesh, ImportError> {
    let syntax = |line: usize, message: String| ImportError::Syntax {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut texcoords: Vec<[f64; 2]> = Vec::new();
    let mut faces: Vec<Vec<u32>> = Vec::new();
    let mut face_line: Vec<usize> = Vec::new();
    // uv of each file vertex, from the first face corner that names one.
    let mut vertex_uv: Vec<Option<u32>> = Vec::new();
    let mut groups: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    let mut current: Vec<String> = Vec::new();
    let mut layout = ObjLayout::default();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let content = raw.split('#').next().unwrap_or("").trim();
        let mut it = content.split_whitespace();
        let Some(tag) = it.next() else { continue };
        let args: Vec<&str> = it.collect();
        let numbers = |count: usize| -> Result<Vec<f64>, ImportError> {
            if args.len() < count {
                return Err(syntax(
                    line,
                    format!("`{tag}` needs {count} numbers, found {}", args.len()),
                ));
            }
            args[..count]
                .iter()
                .map(|a| {
                    let v: f64 = a
                        .parse()
                        .map_err(|_| syntax(line, format!("`{a}` is not a number")))?;
                    if v.is_finite() {
                        Ok(v)
                    } else {
                        Err(syntax(line, format!("coordinate `{a}` is not finite")))
                    }
                })
                .collect()
        };
        match tag {
            "v" => {
                let c = numbers(3)?;
                positions.push([c[0], c[1], c[2]]);
                vertex_uv.push(None);
            }
            "vt" => {
                let c = numbers(2)?;
                texcoords.push([c[0], c[1]]);
            }
            "f" => {
                if args.len() < 3 {
                    return Err(syntax(
                        line,
                        format!("a face needs at least 3 vertices, found {}", args.len()),
                    ));
                }
                let mut face = Vec::with_capacity(args.len());
                let mut corners = Vec::with_capacity(args.len());
                for a in &args {
                    let mut parts = a.split('/');
                    let resolve = |s: &str, count: usize, what: &str| -> Result<u32, ImportError> {
                        let i: i64 = s
                            .parse()
                            .map_err(|_| syntax(line, format!("`{a}` is not a {what} index")))?;
                        let k = if i < 0 { count as i64 + i } else { i - 1 };
                        if i == 0 || k < 0 || k >= count as i64 {
                            return Err(syntax(line, format!("{what} index {i} is out of range (the file has {count} so far)")));
                        }
                        Ok(k as u32)
                    };
                    let v = resolve(parts.next().unwrap_or(""), positions.len(), "vertex")?;
                    let mut corner = None;
                    if let Some(t) = parts.next().filter(|t| !t.is_empty()) {
                        let t = resolve(t, texcoords.len(), "texture coordinate")?;
                        vertex_uv[v as usize].get_or_insert(t);
                        corner = Some(t);
                    }
                    if parts.next().is_some_and(|n| !n.is_empty()) {
                        layout.normals = true;
                    }
                    face.push(v);
                    corners.push(corner);
                }
                for g in &current {
                    groups
                        .entry(g.clone())
                        .or_default()
                        .extend_from_slice(&face);
                }
                faces.push(face);
                layout.face_texcoords.push(corners);
                face_line.push(line);
            }
            "g" | "o" => {
                current = args
                    .iter()
                    .map(|s| s.to_string())
                    .filter(|s| s != "default")
                    .collect();
                layout.statements.push((faces.len(), content.to_string()));
            }
            "usemtl" | "mtllib" | "s" => {
                layout.statements.push((faces.len(), content.to_string()));
            }
            "vn" | "vp" | "l" | "p" | "cstype" | "deg" | "curv" | "parm" | "end" => {}
            other => return Err(syntax(line, format!("unknown statement `{other}`"))),
        }
    }
    if faces.is_empty() {
        return Err(syntax(text.lines().count(), "the file has no faces".into()));
    }
    let uvs = if vertex_uv.iter().all(|u| u.is_some()) {
        Some(
            vertex_uv
                .iter()
                .map(|u| texcoords[u.unwrap() as usize])
                .collect(),
        )
    } else {
        None
    };
    let mut imported = weld(&positions, uvs, faces, groups);
    layout.texcoords = texcoords;
    imported.obj_layout = Some(layout);
    check_for(&mut imported, role).map_err(|issue| match issue.triangle() {
        Some(t) => {
            let face = imported.triangle_face[t] as usize;
            ImportError::Face {
                path: path.to_path_buf(),
                face: face + 1,
                line: face_line[face],
                issue,
            }
        }
        None => ImportError::Mesh {
            path: path.to_path_buf(),
            issue,
        },
    })?;
    Ok(imported)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_str(text: &str) -> Result<ImportedMesh, ImportError> {
        parse(Path::new("test.obj"), text)
    }

    #[test]
    fn quads_groups_and_order() {
        let m =
            parse_str("o sheet\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\ng top\nf 1 2 3 4\n").unwrap();
        assert_eq!(m.mesh.triangles.len(), 2);
        assert_eq!(m.file_to_sim, vec![0, 1, 2, 3]);
        assert_eq!(m.mesh.groups["top"], vec![0, 1, 2, 3]);
    }

    #[test]
    fn duplicated_seam_vertices_are_welded_and_mapped_back() {
        let m =
            parse_str("v 0 0 0\nv 1 0 0\nv 1 0 1\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 4 5 3\n").unwrap();
        assert_eq!(m.file_to_sim, vec![0, 1, 2, 1, 3]);
        assert_eq!(m.mesh.positions.len(), 4);
    }

    #[test]
    fn errors_name_file_line_and_element() {
        let e = parse_str("v 0 0 0\nv 1 0 0\nf 1 2 3\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("test.obj:3:") && e.contains("vertex index 3"),
            "{e}"
        );
        let e = parse_str("v 0 0 nan\n").unwrap_err().to_string();
        assert!(e.contains("test.obj:1:") && e.contains("not finite"), "{e}");
        let e = parse_str("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("face 1 (line 4)") && e.contains("degenerate"),
            "{e}"
        );
        let e = parse_str("v 0 0 0\nv 1 0\n").unwrap_err().to_string();
        assert!(
            e.contains("test.obj:2:") && e.contains("needs 3 numbers"),
            "{e}"
        );
        let e =
            parse_str("v 0 0 0\nv 1 0 0\nv 0 0 1\nv 0 1 0\nv 0 -1 0\nf 1 2 3\nf 1 2 4\nf 1 2 5\n")
                .unwrap_err()
                .to_string();
        assert!(
            e.contains("face 3 (line 8)") && e.contains("more than two triangles"),
            "{e}"
        );
        let e = load_as(Path::new("/nonexistent/cloth.obj"), Role::Cloth)
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/cloth.obj"), "{e}");
    }
}
