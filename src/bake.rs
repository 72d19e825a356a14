//! Baking: step a loaded scene frame by frame and write the caches as it goes.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use weft_core::{FrameStats, Vec3, World};
use weft_exporters::mcc::MayaCacheWriter;
use weft_exporters::mdd::MddWriter;
use weft_exporters::pc2::Pc2Writer;
use weft_exporters::usd::UsdWriter;
use weft_exporters::{in_file_order, obj};

use crate::checkpoint;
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
    for (c, spec) in loaded.cloths.iter().zip(&s.cloths) {
        world.add_cloth(&c.name, c.model.clone());
        if spec.self_collision {
            world.cloths.last_mut().unwrap().self_collision = Some(Default::default());
        }
    }
    world.add_bodies(&loaded.bodies);
    for (k, c) in loaded.cloths.iter().enumerate() {
        for (body, particles) in &c.attached {
            let particles: Vec<usize> = particles.iter().map(|&p| p as usize).collect();
            world
                .attach(k, &particles, *body)
                .expect("attachments are checked when the scene is built");
        }
    }
    world.wind_keys = s
        .wind_keys
        .iter()
        .map(|k| (k.time, Vec3::from(k.velocity)))
        .collect();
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

/// The bodies' tracks for the caches: `placed` in the files' units and up axis (Z-up turns the
/// world by +90° about X: x' = r x, q' = r q, the shape staying in the body's own frame), else in
/// weft's frame.
fn body_tracks(
    loaded: &LoadedScene,
    poses: &[Vec<(Vec3, nalgebra::UnitQuaternion<f64>)>],
    placed: bool,
) -> Vec<weft_exporters::BodyTrack> {
    let output = &loaded.scene.output;
    let s = if placed { output.scale as f32 } else { 1.0 };
    let turn = if placed && output.up == "z" {
        nalgebra::UnitQuaternion::from_scaled_axis(Vec3::x() * std::f64::consts::FRAC_PI_2)
    } else {
        nalgebra::UnitQuaternion::identity()
    };
    loaded
        .bodies
        .iter()
        .enumerate()
        .map(|(k, b)| {
            use weft_core::ColliderShape as S;
            use weft_exporters::BodyShape;
            let shape = match &b.shape {
                S::Box { half_extents: e } => BodyShape::Box {
                    half_extents: [e.x as f32 * s, e.y as f32 * s, e.z as f32 * s],
                },
                S::Sphere { radius } => BodyShape::Sphere {
                    radius: *radius as f32 * s,
                },
                S::Cylinder {
                    radius,
                    half_height,
                } => BodyShape::Cylinder {
                    radius: *radius as f32 * s,
                    half_height: *half_height as f32 * s,
                },
                S::Capsule {
                    radius,
                    half_height,
                } => BodyShape::Capsule {
                    radius: *radius as f32 * s,
                    half_height: *half_height as f32 * s,
                },
                S::Plane { .. } | S::Mesh { .. } => BodyShape::Sphere { radius: 0.0 },
            };
            let (translations, rotations) = poses
                .iter()
                .map(|frame| {
                    let (x, q) = frame[k];
                    let t = if placed {
                        output.place([x.x as f32, x.y as f32, x.z as f32])
                    } else {
                        [x.x as f32, x.y as f32, x.z as f32]
                    };
                    let q = turn * q;
                    (t, [q.i as f32, q.j as f32, q.k as f32, q.w as f32])
                })
                .unzip();
            weft_exporters::BodyTrack {
                name: b.name.clone(),
                shape,
                translations,
                rotations,
            }
        })
        .collect()
}

/// Positions for the glTF cache: placed like every other file's for a new GLB; for a cloth
/// read from a glTF, in that file's own space (the up axis and scale go on a root node).
fn gltf_positions(
    loaded: &LoadedScene,
    c: &crate::scene::LoadedCloth,
    x: &[Vec3],
) -> Vec<[f32; 3]> {
    match c.imported.gltf_layout {
        Some(_) => in_file_order(x, &c.imported.file_to_sim),
        None => as_written(loaded, x, &c.imported.file_to_sim),
    }
}

/// One texture coordinate per vertex (glTF's v-down convention), if every corner of a vertex
/// uses the same one: a glTF vertex has one, and splitting vertices would change the cache's
/// vertex order.
fn vertex_texcoords(
    layout: &weft_importers::ObjLayout,
    vertices: usize,
    faces: &[Vec<u32>],
) -> Option<Vec<[f32; 2]>> {
    let mut of: Vec<Option<u32>> = vec![None; vertices];
    for (face, corners) in faces.iter().zip(&layout.face_texcoords) {
        for (&v, t) in face.iter().zip(corners) {
            let t = (*t)?;
            match of[v as usize] {
                None => of[v as usize] = Some(t),
                Some(u) if layout.texcoords[u as usize] != layout.texcoords[t as usize] => {
                    return None
                }
                _ => {}
            }
        }
    }
    of.into_iter()
        .map(|t| {
            let uv = layout.texcoords[t? as usize];
            Some([uv[0] as f32, 1.0 - uv[1] as f32])
        })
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
    /// Wall time stepping the simulation, s.
    pub simulation_s: f64,
    /// Wall time converting and writing the caches (rest mesh included), s.
    pub writing_s: f64,
    /// Largest edge strain (l/l₀ − 1) of any cloth over the whole bake.
    pub peak_strain: f64,
    /// Largest particle speed at the last frame, m/s (a cloth at rest is near 0).
    pub final_max_speed: f64,
    /// Checkpoints written, and the wall time they took (journal flushes included), s.
    pub checkpoints: usize,
    pub checkpoint_s: f64,
    /// The frame the bake resumed after (0: it started from the rest pose).
    pub resumed_after: usize,
}

/// One cache of one cloth, written frame by frame (frame 0 is the rest pose).
enum Sink {
    Pc2(Pc2Writer),
    Mdd(MddWriter),
    Mcc(MayaCacheWriter),
    Usd(UsdWriter),
    /// An OBJ per frame, each written whole: under `NAME_obj/` (textured) and/or `NAME_obj_plain/`.
    Obj {
        textured: bool,
        plain: bool,
    },
    /// glTF needs every frame before it can be written (its JSON sizes the targets): the frames
    /// in the glTF's own space.
    Gltf(Vec<Vec<[f32; 3]>>),
}

/// What the sinks need at the end: the frame times and the bodies' tracks.
struct Ending<'a> {
    times: &'a [f32],
    placed: &'a [weft_exporters::BodyTrack],
    raw: &'a [weft_exporters::BodyTrack],
}

impl Sink {
    /// The sinks the scene's output asks for, for cloth `c`; their files go to `files`.
    fn open(
        loaded: &LoadedScene,
        c: &crate::scene::LoadedCloth,
        out: &Path,
        files: &mut Vec<PathBuf>,
    ) -> Result<Vec<Sink>> {
        let scene = &loaded.scene;
        let (output, vertices) = (&scene.output, c.imported.file_to_sim.len());
        let want = |name: &str| output.formats.iter().any(|f| f == name);
        let mut sinks = Vec::new();
        if want("pc2") {
            let path = out.join(format!("{}.pc2", c.name));
            sinks.push(Sink::Pc2(Pc2Writer::create(&path, vertices, 0.0, 1.0)?));
            files.push(path);
        }
        if want("mdd") {
            let path = out.join(format!("{}.mdd", c.name));
            sinks.push(Sink::Mdd(MddWriter::create(&path, vertices)?));
            files.push(path);
        }
        if want("mcc") {
            let path = out.join(format!("{}.xml", c.name));
            let w =
                MayaCacheWriter::create(&path, &c.name, vertices, scene.fps, 0, scene.frames + 1)?;
            files.push(path);
            files.push(w.data_path().to_path_buf());
            sinks.push(Sink::Mcc(w));
        }
        if want("usd") {
            let path = out.join(format!("{}.usda", c.name));
            let faces = &c.imported.file_faces;
            let mut w = UsdWriter::create(
                &path,
                &c.name,
                vertices,
                faces,
                scene.fps,
                0,
                scene.frames,
                &output.up,
                1.0 / output.scale,
            )?;
            if let Some(l) = &c.imported.obj_layout {
                w.texture_coordinates(&l.texcoords, &l.face_texcoords);
            }
            w.with_normals(faces, &c.imported.file_to_sim)?;
            sinks.push(Sink::Usd(w));
            files.push(path);
        }
        if want("gltf") {
            sinks.push(Sink::Gltf(Vec::new()));
            files.push(out.join(format!("{}.glb", c.name)));
        }
        let (textured, plain) = (want("obj"), want("obj-plain"));
        for (wanted, dir) in [(textured, "obj"), (plain, "obj_plain")] {
            if wanted {
                let dir = out.join(format!("{}_{dir}", c.name));
                std::fs::create_dir_all(&dir)
                    .with_context(|| format!("cannot create {}", dir.display()))?;
                files.push(dir);
            }
        }
        if textured || plain {
            sinks.push(Sink::Obj { textured, plain });
        }
        Ok(sinks)
    }

    /// Frame `frame` at `time` s: `written` as the files store it, `x` as simulated.
    #[allow(clippy::too_many_arguments)]
    fn frame(
        &mut self,
        loaded: &LoadedScene,
        c: &crate::scene::LoadedCloth,
        out: &Path,
        frame: usize,
        time: f32,
        written: &[[f32; 3]],
        x: &[Vec3],
    ) -> Result<()> {
        match self {
            Sink::Pc2(w) => w.write_frame(written)?,
            Sink::Mdd(w) => w.write_frame(time, written)?,
            Sink::Mcc(w) => w.write_frame(written)?,
            Sink::Usd(w) => w.write_frame(frame, written)?,
            Sink::Obj { textured, plain } => {
                write_obj_frames(out, c, written, frame, *textured, *plain)?
            }
            Sink::Gltf(frames) => frames.push(gltf_positions(loaded, c, x)),
        }
        Ok(())
    }

    /// Completes the cache and renames it into place.
    fn finish(
        self,
        loaded: &LoadedScene,
        c: &crate::scene::LoadedCloth,
        out: &Path,
        end: &Ending,
    ) -> Result<()> {
        match self {
            Sink::Pc2(w) => w.finish()?,
            Sink::Mdd(w) => w.finish()?,
            Sink::Mcc(w) => w.finish()?,
            Sink::Usd(w) => w.finish()?,
            Sink::Obj { .. } => {}
            Sink::Gltf(frames) => {
                let path = out.join(format!("{}.glb", c.name));
                let imported = &c.imported;
                let times = &end.times[..frames.len()];
                match &imported.gltf_layout {
                    Some(layout) => weft_exporters::gltf::write_into(
                        &path,
                        layout,
                        &imported.file_to_sim,
                        &imported.file_faces,
                        times,
                        &frames,
                        end.raw,
                        loaded.scene.output.matrix(),
                    )?,
                    None => {
                        let uvs = imported.obj_layout.as_ref().and_then(|l| {
                            vertex_texcoords(l, imported.file_to_sim.len(), &imported.file_faces)
                        });
                        let mesh = weft_exporters::gltf::NewMesh {
                            name: &c.name,
                            faces: &imported.file_faces,
                            weld: Some(&imported.file_to_sim),
                            uvs: uvs.as_deref(),
                        };
                        weft_exporters::gltf::write(&path, &mesh, times, &frames, end.placed)?
                    }
                }
            }
        }
        Ok(())
    }

    /// Gives the cache up after a write error: no temporary file stays, nothing half-written
    /// appears under its name (OBJ frames already written are whole files and stay).
    fn abandon(self) {
        match self {
            Sink::Pc2(w) => w.abandon(),
            Sink::Mdd(w) => w.abandon(),
            Sink::Mcc(w) => w.abandon(),
            Sink::Usd(w) => w.abandon(),
            Sink::Obj { .. } | Sink::Gltf(_) => {}
        }
    }
}

/// Writes frame `frame` of every cloth to its sinks. A sink whose write fails is abandoned and
/// the error returned; the others keep what they hold.
fn write_frame(
    loaded: &LoadedScene,
    sinks: &mut [Vec<Sink>],
    positions: &[&[Vec3]],
    out: &Path,
    frame: usize,
    time: f32,
) -> Result<()> {
    for ((c, cloth_sinks), x) in loaded.cloths.iter().zip(sinks).zip(positions) {
        let written = as_written(loaded, x, &c.imported.file_to_sim);
        for k in 0..cloth_sinks.len() {
            if let Err(e) = cloth_sinks[k].frame(loaded, c, out, frame, time, &written, x) {
                cloth_sinks.remove(k).abandon();
                return Err(e);
            }
        }
    }
    Ok(())
}

/// Simulates the scene and writes, per cloth, the rest mesh (`NAME_rest.obj`), and the caches the
/// scene's output asks for (`NAME.pc2`, `NAME.mdd`, `NAME.xml` + `.mcc`, `NAME.usda`, `NAME.glb`,
/// OBJ frames: frame 0 = rest, then one sample per frame). `on_frame(frame, stats)` is called
/// after each frame (1..=frames) is written. When the simulation goes unstable or a write fails
/// the bake stops there: every other cache is completed with the frames it holds (valid files),
/// the one that failed leaves nothing behind, and the error says which frames are kept.
pub fn bake(
    loaded: &LoadedScene,
    out: &Path,
    on_frame: impl FnMut(usize, &FrameStats),
) -> Result<BakeReport> {
    bake_with(loaded, out, &checkpoint::Options::default(), on_frame)
}

/// `bake`, checkpointing as `options` say, and with `options.resume` going on from the
/// checkpoint in `out` (see `checkpoint`): the caches are then bit-identical to an uninterrupted
/// bake's. `on_frame` is called for the frames simulated, not for those the journal replays.
pub fn bake_with(
    loaded: &LoadedScene,
    out: &Path,
    options: &checkpoint::Options,
    mut on_frame: impl FnMut(usize, &FrameStats),
) -> Result<BakeReport> {
    let started = std::time::Instant::now();
    let mut simulation = std::time::Duration::ZERO;
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    let mut world = world(loaded);
    // Rigid bodies: their poses per frame (weft's frame), written at the end.
    let poses = |world: &World| {
        world.bodies.as_ref().map_or(Vec::new(), |b| {
            (0..b.len())
                .map(|k| {
                    let (x, r) = b.pose(k);
                    (x, nalgebra::UnitQuaternion::from_scaled_axis(r))
                })
                .collect::<Vec<_>>()
        })
    };
    let mut body_poses: Vec<Vec<(Vec3, nalgebra::UnitQuaternion<f64>)>> = Vec::new();
    if world.bodies.is_some() {
        body_poses.push(poses(&world));
    }
    let (mut journal, resumed) = checkpoint::Journal::open(loaded, out, options, &mut world)?;
    let mut files = Vec::new();
    let mut sinks = Vec::new();
    for c in &loaded.cloths {
        let rest = as_written(loaded, &c.model.rest_positions, &c.imported.file_to_sim);
        let path = out.join(format!("{}_rest.obj", c.name));
        obj::write(
            &path,
            &rest,
            &c.imported.file_faces,
            &format!("weft rest mesh of cloth `{}`", c.name),
        )?;
        files.push(path);
        sinks.push(Sink::open(loaded, c, out, &mut files)?);
    }
    let rest: Vec<&[Vec3]> = loaded
        .cloths
        .iter()
        .map(|c| &c.model.rest_positions[..])
        .collect();
    write_frame(loaded, &mut sinks, &rest, out, 0, 0.0)?;
    let frames = loaded.scene.frames;
    let dt = 1.0 / loaded.scene.fps;
    let mut result = Ok(());
    let (mut peak_strain, mut final_max_speed) = (0.0f64, 0.0);
    let mut first = 1;
    if let Some(r) = resumed {
        // The frames before the checkpoint, from the journal: the same input, so the same files.
        (first, peak_strain, final_max_speed) = (r.frame + 1, r.peak_strain, r.final_max_speed);
        let mut replay = r.replay;
        for frame in 1..=r.frame {
            let time = (frame as f64 * dt) as f32;
            let written = replay.next_frame().and_then(|f| {
                let f = f.expect("the journal holds every frame to the checkpoint");
                let positions: Vec<&[Vec3]> = f.positions.iter().map(|p| &p[..]).collect();
                write_frame(loaded, &mut sinks, &positions, out, frame, time)?;
                Ok(f.poses)
            });
            match written {
                Ok(poses) if !poses.is_empty() => body_poses.push(poses),
                Ok(_) => {}
                Err(e) => {
                    result = Err(e.context(format!("writing frame {frame} again failed")));
                    first = frames + 1;
                    break;
                }
            }
        }
        eprintln!(
            "weft: resumed after frame {} from {}",
            r.frame,
            out.join(checkpoint::FOLDER).display()
        );
    }
    for frame in first..=frames {
        let step = std::time::Instant::now();
        let stepped = world.step_frame(dt);
        simulation += step.elapsed();
        let stats = match stepped {
            Ok(stats) => stats,
            Err(e) => {
                result = Err(anyhow::Error::new(e)
                    .context(format!("frames 0–{} were written and are valid", frame - 1)));
                break;
            }
        };
        peak_strain = peak_strain.max(stats.max_strain);
        final_max_speed = stats.max_speed;
        if world.bodies.is_some() {
            body_poses.push(poses(&world));
        }
        let positions: Vec<&[Vec3]> = world
            .cloths
            .iter()
            .map(|c| &c.state.positions[..])
            .collect();
        if let Err(e) = write_frame(
            loaded,
            &mut sinks,
            &positions,
            out,
            frame,
            (frame as f64 * dt) as f32,
        ) {
            result = Err(e.context(format!(
                "writing frame {frame} failed; the other caches are kept with frames 0–{} (the last may hold frame {frame} too)",
                frame - 1
            )));
            break;
        }
        if let Some(j) = &mut journal {
            let pose = body_poses.last().filter(|_| world.bodies.is_some());
            let pose = pose.map_or(&[][..], |p| &p[..]);
            if let Err(e) = j.frame(&world, frame, pose, peak_strain, final_max_speed) {
                result = Err(e.context(format!("frames 0–{frame} were written and are valid")));
                break;
            }
        }
        on_frame(frame, &stats);
    }
    let placed = body_tracks(loaded, &body_poses, true);
    let raw = body_tracks(loaded, &body_poses, false);
    let times: Vec<f32> = (0..=frames).map(|k| (k as f64 * dt) as f32).collect();
    let end = Ending {
        times: &times,
        placed: &placed,
        raw: &raw,
    };
    // Every cache still open is completed, whatever stopped the bake; the first error is kept.
    for (c, cloth_sinks) in loaded.cloths.iter().zip(sinks) {
        for sink in cloth_sinks {
            checkpoint::fault_point("finish");
            if let Err(e) = sink.finish(loaded, c, out, &end) {
                if result.is_ok() {
                    result = Err(e);
                }
            }
        }
    }
    if loaded.scene.output.formats.iter().any(|f| f == "usd") && !placed.is_empty() {
        let path = out.join("bodies.usda");
        weft_exporters::usd::write_bodies(
            &path,
            &placed,
            loaded.scene.fps,
            &loaded.scene.output.up,
            1.0 / loaded.scene.output.scale,
        )?;
        files.push(path);
    }
    if let Some(b) = &world.bodies {
        let path = out.join("bodies.json");
        let frames_json: Vec<serde_json::Value> = (0..body_poses.len())
            .map(|f| {
                serde_json::json!({
                    "frame": f,
                    "time": f as f64 * dt,
                    "bodies": placed.iter().map(|t| serde_json::json!({
                        "translation": t.translations[f],
                        "rotation_xyzw": t.rotations[f],
                    })).collect::<Vec<_>>(),
                })
            })
            .collect();
        let doc = serde_json::json!({
            "bodies": b.names(&world.colliders),
            "fps": loaded.scene.fps,
            "up": loaded.scene.output.up,
            "units_per_metre": loaded.scene.output.scale,
            "note": "per frame, each body's translation (in the files' units and up axis) and rotation as a unit quaternion (x, y, z, w)",
            "frames": frames_json,
        });
        weft_exporters::write_atomically(&path, |w| {
            serde_json::to_writer_pretty(&mut *w, &doc).map_err(std::io::Error::other)
        })?;
        files.push(path);
    }
    let simulation_s = simulation.as_secs_f64();
    let (checkpoints, checkpoint_s) = journal
        .as_ref()
        .map_or((0, 0.0), |j| (j.written, j.seconds));
    match (result, journal) {
        (Ok(()), Some(j)) => {
            j.finish();
            result = Ok(());
        }
        // Resuming an unstable bake would go unstable again: nothing to keep.
        (Err(e), Some(j)) if e.downcast_ref::<weft_core::Unstable>().is_some() => {
            j.finish();
            result = Err(e);
        }
        (Err(e), Some(j)) if !j.has_checkpoint() => {
            j.finish();
            result = Err(e);
        }
        (Err(e), Some(_)) => {
            result = Err(e.context(format!(
                "the bake can go on from its last checkpoint: run the same `weft bake` again with --resume (it is in {})",
                out.join(checkpoint::FOLDER).display()
            )));
        }
        (r, None) => result = r,
    }
    result.map(|_| BakeReport {
        frames,
        files,
        simulation_s,
        writing_s: started.elapsed().as_secs_f64() - simulation_s,
        peak_strain,
        final_max_speed,
        checkpoints,
        checkpoint_s,
        resumed_after: first - 1,
    })
}
