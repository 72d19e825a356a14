//! Baking: step a loaded scene frame by frame and write the caches as it goes.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use weft_core::{Vec3, World};
use weft_exporters::mdd::MddWriter;
use weft_exporters::pc2::Pc2Writer;
use weft_exporters::usd::UsdWriter;
use weft_exporters::{in_file_order, obj};

use crate::scene::LoadedScene;

/// Builds the world of a loaded scene.
pub fn world(loaded: &LoadedScene) -> World {
    let s = &loaded.scene;
    let mut world = World::new(
        Vec3::from(s.gravity),
        loaded.colliders.clone(),
        s.solver.clone(),
    );
    world.air = s.air;
    for c in &loaded.cloths {
        world.add_cloth(&c.name, c.model.clone());
    }
    world
}

/// Positions as the f32 triples caches store.
pub fn as_f32(x: &[Vec3]) -> Vec<[f32; 3]> {
    x.iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect()
}

/// Positions as the scene's files store them: in the file's vertex order, f32, scaled and turned
/// to the output's up axis.
fn as_written(loaded: &LoadedScene, x: &[Vec3], file_to_sim: &[u32]) -> Vec<[f32; 3]> {
    in_file_order(x, file_to_sim)
        .into_iter()
        .map(|p| loaded.scene.output.place(p))
        .collect()
}

/// Writes frame `frame` of cloth `c` as an OBJ: under `NAME_obj/` as the input OBJ had it
/// (texture coordinates, groups, materials, normals recomputed) and/or under `NAME_obj_plain/`
/// with positions and faces only.
fn write_obj_frames(
    out: &Path,
    c: &crate::scene::LoadedCloth,
    x: &[[f32; 3]],
    frame: usize,
    textured: bool,
    plain: bool,
) -> Result<()> {
    let name = obj::frame_name(&c.name, frame);
    let comment = format!("frame {frame}");
    let faces = &c.imported.file_faces;
    if textured {
        let path = out.join(format!("{}_obj", c.name)).join(&name);
        match &c.imported.obj_layout {
            Some(l) => obj::write_textured(
                &path,
                x,
                faces,
                &obj::ObjExtras {
                    texcoords: &l.texcoords,
                    face_texcoords: &l.face_texcoords,
                    normals: true,
                    statements: &l.statements,
                },
                &comment,
            )?,
            None => obj::write(&path, x, faces, &comment)?,
        }
    }
    if plain {
        obj::write(
            &out.join(format!("{}_obj_plain", c.name)).join(&name),
            x,
            faces,
            &comment,
        )?;
    }
    Ok(())
}

/// What a bake wrote.
pub struct BakeReport {
    pub frames: usize,
    pub files: Vec<PathBuf>,
}

/// Simulates the scene and writes, per cloth, the rest mesh (`NAME_rest.obj`), and the caches the
/// scene's output asks for (`NAME.pc2`, `NAME.mdd`, `NAME.usda`: frame 0 = rest, then one
/// sample per frame; an OBJ per frame under `NAME_obj/`). On instability the frames already simulated stay valid on disk.
pub fn bake(loaded: &LoadedScene, out: &Path, progress: bool) -> Result<BakeReport> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    let formats = &loaded.scene.output.formats;
    let want = |name: &str| formats.iter().any(|f| f == name);
    let (want_pc2, want_mdd, want_obj, want_usd, want_gltf, want_plain) = (
        want("pc2"),
        want("mdd"),
        want("obj"),
        want("usd"),
        want("gltf"),
        want("obj-plain"),
    );
    // glTF needs every frame before it can be written (its JSON sizes the targets).
    let mut gltf_frames: Vec<Vec<Vec<[f32; 3]>>> = Vec::new();
    let mut files = Vec::new();
    let mut pc2 = Vec::new();
    let mut mdd = Vec::new();
    let mut usd = Vec::new();
    for c in &loaded.cloths {
        let output = &loaded.scene.output;
        let rest = as_written(loaded, &c.model.rest_positions, &c.imported.file_to_sim);
        let path = out.join(format!("{}_rest.obj", c.name));
        obj::write(
            &path,
            &rest,
            &c.imported.file_faces,
            &format!("weft rest mesh of cloth `{}`", c.name),
        )?;
        files.push(path);
        if want_pc2 {
            let path = out.join(format!("{}.pc2", c.name));
            let mut w = Pc2Writer::create(&path, rest.len(), 0.0, 1.0)?;
            w.write_frame(&rest)?;
            pc2.push(w);
            files.push(path);
        }
        if want_mdd {
            let path = out.join(format!("{}.mdd", c.name));
            let mut w = MddWriter::create(&path, rest.len())?;
            w.write_frame(0.0, &rest)?;
            mdd.push(w);
            files.push(path);
        }
        if want_usd {
            let path = out.join(format!("{}.usda", c.name));
            let mut w = UsdWriter::create(
                &path,
                &c.name,
                rest.len(),
                &c.imported.file_faces,
                loaded.scene.fps,
                0,
                loaded.scene.frames,
                &output.up,
                1.0 / output.scale,
            )?;
            if let Some(l) = &c.imported.obj_layout {
                w.texture_coordinates(&l.texcoords, &l.face_texcoords);
            }
            w.write_frame(0, &rest)?;
            usd.push(w);
            files.push(path);
        }
        if want_gltf {
            gltf_frames.push(vec![rest.clone()]);
            files.push(out.join(format!("{}.glb", c.name)));
        }
        for (wanted, dir) in [(want_obj, "obj"), (want_plain, "obj_plain")] {
            if wanted {
                let dir = out.join(format!("{}_{dir}", c.name));
                std::fs::create_dir_all(&dir)
                    .with_context(|| format!("cannot create {}", dir.display()))?;
                files.push(dir);
            }
        }
        write_obj_frames(out, c, &rest, 0, want_obj, want_plain)?;
    }
    let mut world = world(loaded);
    let frames = loaded.scene.frames;
    let bar = if progress && std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::new(frames as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:40}] {pos}/{len} frames, {elapsed} (eta {eta})",
            )
            .unwrap()
            .progress_chars("=> "),
        );
        bar.set_prefix("baking");
        bar
    } else {
        indicatif::ProgressBar::hidden()
    };
    let dt = 1.0 / loaded.scene.fps;
    let mut result = Ok(());
    for frame in 1..=frames {
        if let Err(e) = world.step_frame(dt) {
            result = Err(anyhow::Error::new(e)
                .context(format!("frames 0–{} were written and are valid", frame - 1)));
            break;
        }
        for (k, (c, lc)) in world.cloths.iter().zip(&loaded.cloths).enumerate() {
            let x = as_written(loaded, &c.state.positions, &lc.imported.file_to_sim);
            if want_pc2 {
                pc2[k].write_frame(&x)?;
            }
            if want_mdd {
                mdd[k].write_frame((frame as f64 * dt) as f32, &x)?;
            }
            if want_usd {
                usd[k].write_frame(frame, &x)?;
            }
            if want_gltf {
                gltf_frames[k].push(x.clone());
            }
            write_obj_frames(out, lc, &x, frame, want_obj, want_plain)?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    for w in pc2 {
        w.finish()?;
    }
    for w in mdd {
        w.finish()?;
    }
    for w in usd {
        w.finish()?;
    }
    for (frames, c) in gltf_frames.iter().zip(&loaded.cloths) {
        let times: Vec<f32> = (0..frames.len()).map(|k| (k as f64 * dt) as f32).collect();
        weft_exporters::gltf::write(
            &out.join(format!("{}.glb", c.name)),
            &c.name,
            &c.imported.file_faces,
            &times,
            frames,
        )?;
    }
    result.map(|_| BakeReport { frames, files })
}
