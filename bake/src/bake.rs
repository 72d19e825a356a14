//! Baking: step a loaded scene frame by frame and write the caches as it goes.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use weft_core::{FrameStats, Vec3, World};
use weft_exporters::{
    in_file_order, in_file_order_into, obj, BodyShape, BodyTrack, CacheHeader, CacheWriter, Format,
    Sample,
};

use crate::checkpoint;
use crate::scene::LoadedScene;
use crate::summary::{self, Summary};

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
    world
        .add_bodies(&loaded.bodies)
        .expect("scene meshes are checked to have triangles when the scene is built");
    for (k, c) in loaded.cloths.iter().enumerate() {
        for (body, particles) in &c.attached {
            let particles: Vec<usize> = particles.iter().map(|&p| p as usize).collect();
            world
                .attach(k, &particles, *body)
                .expect("attachments are checked when the scene is built");
        }
        for (collider, particles) in &c.bound {
            let particles: Vec<usize> = particles.iter().map(|&p| p as usize).collect();
            world
                .bind(k, &particles, *collider)
                .expect("bindings are checked when the scene is built");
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

/// Rigid bodies' tracks in weft's frame (the writers place them): each body's shape and its
/// pose at every frame written.
fn body_tracks(
    loaded: &LoadedScene,
    poses: &[Vec<(Vec3, nalgebra::UnitQuaternion<f64>)>],
) -> Vec<BodyTrack> {
    loaded
        .bodies
        .iter()
        .enumerate()
        .map(|(k, b)| {
            use weft_core::ColliderShape as S;
            let f = |x: f64| x as f32;
            let shape = match &b.shape {
                S::Box { half_extents: e } => BodyShape::Box {
                    half_extents: [f(e.x), f(e.y), f(e.z)],
                },
                S::Sphere { radius } => BodyShape::Sphere { radius: f(*radius) },
                S::Cylinder {
                    radius,
                    half_height,
                } => BodyShape::Cylinder {
                    radius: f(*radius),
                    half_height: f(*half_height),
                },
                S::Capsule {
                    radius,
                    half_height,
                } => BodyShape::Capsule {
                    radius: f(*radius),
                    half_height: f(*half_height),
                },
                S::Plane { .. } | S::Mesh { .. } => BodyShape::Sphere { radius: 0.0 },
            };
            let (translations, rotations) = poses
                .iter()
                .map(|frame| {
                    let (x, q) = frame[k];
                    ([f(x.x), f(x.y), f(x.z)], [f(q.i), f(q.j), f(q.k), f(q.w)])
                })
                .unzip();
            BodyTrack {
                name: b.name.clone(),
                shape,
                translations,
                rotations,
            }
        })
        .collect()
}

/// What every cache of cloth `c` is opened with.
fn header<'a>(loaded: &'a LoadedScene, c: &'a crate::scene::LoadedCloth) -> CacheHeader<'a> {
    let scene = &loaded.scene;
    CacheHeader {
        name: &c.name,
        vertices: c.imported.file_to_sim.len(),
        faces: Some(&c.imported.file_faces),
        weld: Some(&c.imported.file_to_sim),
        fps: scene.fps,
        start: 0.0,
        step: 1.0,
        samples: scene.frames + 1,
        placement: scene.output.placement(),
        obj: c.imported.obj_layout.as_ref(),
        gltf: c.imported.gltf_layout.as_ref(),
    }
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

/// Writes frame `frame` of every cloth to its writers, through `in_file` (one buffer reused for
/// every cloth and frame). A writer whose write fails is dropped (it leaves nothing behind) and
/// the error returned; the others keep what they hold.
fn write_frame(
    loaded: &LoadedScene,
    writers: &mut [Vec<Box<dyn CacheWriter>>],
    positions: &[&[Vec3]],
    sample: Sample,
    in_file: &mut Vec<[f32; 3]>,
) -> Result<()> {
    for ((c, cloth_writers), x) in loaded.cloths.iter().zip(writers).zip(positions) {
        in_file_order_into(x, &c.imported.file_to_sim, in_file);
        for k in 0..cloth_writers.len() {
            if let Err(e) = cloth_writers[k].write_frame(sample, in_file) {
                drop(cloth_writers.remove(k));
                return Err(e.into());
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
    summary::clear(out);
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
    let placement = loaded.scene.output.placement();
    let mut files = Vec::new();
    let mut writers = Vec::new();
    for c in &loaded.cloths {
        let rest = in_file_order(&c.model.rest_positions, &c.imported.file_to_sim);
        let path = out.join(format!("{}_rest.obj", c.name));
        obj::write(
            &path,
            placement.apply(&rest, &mut Vec::new()),
            &c.imported.file_faces,
            &format!("weft rest mesh of cloth `{}`", c.name),
        )?;
        files.push(path);
        let opened = weft_exporters::open(&loaded.scene.output.formats, out, &header(loaded, c))?;
        files.extend(opened.iter().flat_map(|w| w.files()));
        writers.push(opened);
    }
    let dt = 1.0 / loaded.scene.fps;
    let sample = |frame: usize| Sample {
        frame,
        time: (frame as f64 * dt) as f32,
    };
    let mut in_file = Vec::new();
    let rest: Vec<&[Vec3]> = loaded
        .cloths
        .iter()
        .map(|c| &c.model.rest_positions[..])
        .collect();
    write_frame(loaded, &mut writers, &rest, sample(0), &mut in_file)?;
    let frames = loaded.scene.frames;
    let mut result = Ok(());
    let (mut peak_strain, mut final_max_speed) = (0.0f64, 0.0);
    let mut first = 1;
    // The last frame simulated and written.
    let mut last_frame = 0;
    if let Some(r) = resumed {
        // The frames before the checkpoint, from the journal: the same input, so the same files.
        (first, peak_strain, final_max_speed) = (r.frame + 1, r.peak_strain, r.final_max_speed);
        let mut replay = r.replay;
        for frame in 1..=r.frame {
            let written = replay.next_frame().and_then(|f| {
                let f = f.expect("the journal holds every frame to the checkpoint");
                let positions: Vec<&[Vec3]> = f.positions.iter().map(|p| &p[..]).collect();
                write_frame(
                    loaded,
                    &mut writers,
                    &positions,
                    sample(frame),
                    &mut in_file,
                )?;
                Ok(f.poses)
            });
            match written {
                Ok(poses) => {
                    last_frame = frame;
                    if !poses.is_empty() {
                        body_poses.push(poses);
                    }
                }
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
            &mut writers,
            &positions,
            sample(frame),
            &mut in_file,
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
        last_frame = frame;
        on_frame(frame, &stats);
    }
    let bodies = body_tracks(loaded, &body_poses);
    // Every cache still open is completed, whatever stopped the bake; the first error is kept.
    for writer in writers.into_iter().flatten() {
        checkpoint::fault_point("finish");
        if let Err(e) = writer.finish(&bodies) {
            if result.is_ok() {
                result = Err(e.into());
            }
        }
    }
    let fps = loaded.scene.fps;
    if loaded.scene.output.formats.contains(&Format::Usd) && !bodies.is_empty() {
        let path = out.join("bodies.usda");
        weft_exporters::usd::write_bodies(&path, &bodies, fps, &placement)?;
        files.push(path);
    }
    if world.bodies.is_some() {
        let path = out.join("bodies.json");
        weft_exporters::bodies::write_json(&path, &bodies, fps, &placement)?;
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
    let written = Summary {
        protocol: crate::protocol::VERSION,
        status: match result {
            Ok(()) => summary::Status::Complete,
            Err(_) => summary::Status::Failed,
        },
        error: result.as_ref().err().map(|e| format!("{e:#}")),
        frames,
        last_frame,
        simulation_s,
        wall_s: started.elapsed().as_secs_f64(),
        peak_strain,
        final_max_speed,
        cloths: summary::cloths(loaded, &world),
    };
    if let Err(e) = summary::write(out, &written) {
        result = result.and(Err(e));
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
