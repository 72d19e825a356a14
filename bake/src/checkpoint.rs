//! Checkpoints and `--resume`: a bake that is killed, preempted or stopped by a full disk goes on
//! from its last checkpoint, and its caches come out bit-identical to an uninterrupted bake's.
//!
//! Beside the caches, in `OUT/.weft-resume/`:
//! - `frames.bin`, the journal: every frame's positions as simulated (f64) and the bodies' poses,
//!   appended as the frame is written. A resumed bake feeds frames 1..=K from it to fresh
//!   writers, so every format (glTF, which is written only at the end, as well as the streamed
//!   ones) receives exactly the input it had, without the writers knowing about resuming.
//! - `checkpoint.bin`, the world at frame K (postcard): cloth positions and velocities, the
//!   solvers' warm starts, the colliders' motion, the rapier world, the wind's time, and the
//!   bake's running peaks. It is written atomically after the journal is flushed to disk, so it
//!   never names frames the journal does not hold.
//!
//! A checkpoint records weft's version and a fingerprint of the scene (its settings, every mesh,
//! collider and body); one that does not match is refused. A finished bake removes the folder.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use weft_core::world::WorldCheckpoint;
use weft_core::{Vec3, World};

use crate::scene::LoadedScene;

/// The folder, inside a bake's output folder.
pub const FOLDER: &str = ".weft-resume";
/// The checkpoint's file, in `FOLDER`.
const CHECKPOINT: &str = "checkpoint.bin";

/// Whether a bake into `out` left a checkpoint that `--resume` goes on from.
pub fn waiting(out: &Path) -> bool {
    out.join(FOLDER).join(CHECKPOINT).exists()
}
/// Bumped when the checkpoint's layout changes.
const LAYOUT: u32 = 2;

/// When a bake writes checkpoints.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Every {
    /// Never (no journal either: such a bake cannot be resumed).
    Never,
    /// Every this many frames.
    Frames(usize),
    /// Once this many seconds of wall time have passed since the last one.
    Seconds(f64),
}

/// How a bake checkpoints and whether it resumes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    pub every: Every,
    pub resume: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            every: Every::Seconds(30.0),
            resume: false,
        }
    }
}

#[derive(Serialize, Deserialize)]
struct Checkpoint {
    layout: u32,
    weft_version: String,
    fingerprint: u64,
    frame: usize,
    peak_strain: f64,
    final_max_speed: f64,
    world: WorldCheckpoint,
}

/// What a resumed bake starts from.
pub struct Resumed {
    pub frame: usize,
    pub peak_strain: f64,
    pub final_max_speed: f64,
    /// Frames 1..=frame, to be written again.
    pub replay: Replay,
}

/// One frame as the journal holds it.
pub struct JournalFrame {
    pub positions: Vec<Vec<Vec3>>,
    pub poses: Vec<(Vec3, nalgebra::UnitQuaternion<f64>)>,
}

/// FNV-1a, 64 bits (Fowler, Noll & Vo): a stable fingerprint, the same in every build.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 = (self.0 ^ x as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn f64s(&mut self, v: impl IntoIterator<Item = f64>) {
        for x in v {
            self.bytes(&x.to_le_bytes());
        }
    }
}

/// The scene as simulated: its settings after every override, every cloth's mesh and model,
/// every collider and body.
fn fingerprint(loaded: &LoadedScene) -> u64 {
    let mut h = Fnv::new();
    h.bytes(
        serde_json::to_string(&loaded.scene)
            .unwrap_or_default()
            .as_bytes(),
    );
    for c in &loaded.cloths {
        h.bytes(c.name.as_bytes());
        h.f64s(c.model.rest_positions.iter().flat_map(|p| [p.x, p.y, p.z]));
        h.f64s(c.model.lumped_mass.iter().copied());
        for t in &c.model.triangles {
            h.bytes(&t.map(|i| i.to_le_bytes()).concat());
        }
        h.bytes(&c.model.pinned.iter().map(|&p| p as u8).collect::<Vec<_>>());
        h.bytes(format!("{:?} {:?}", c.attached, c.bound).as_bytes());
    }
    for c in &loaded.colliders {
        h.bytes(format!("{} {:?} {:?} {:?}", c.name, c.shape, c.track, c.animation()).as_bytes());
    }
    h.bytes(format!("{:?}", loaded.bodies).as_bytes());
    h.0
}

/// The journal and checkpoint of one bake.
pub struct Journal {
    folder: PathBuf,
    writer: Option<BufWriter<File>>,
    fingerprint: u64,
    every: Every,
    last: std::time::Instant,
    last_frame: usize,
    /// One frame's record, reused.
    scratch: Vec<u8>,
    /// Checkpoints written, and the wall time they took, s.
    pub written: usize,
    pub seconds: f64,
}

fn fault(stage: &str, frame: usize) {
    // Fault injection for the resume tests: `WEFT_FAULT=stage:frame` aborts the process (as a
    // kill would: no destructor, no cleanup) at that point.
    if let Ok(f) = std::env::var("WEFT_FAULT") {
        if f == format!("{stage}:{frame}") {
            std::process::abort();
        }
    }
}

/// Aborts if `WEFT_FAULT` names this stage (frame 0: any).
pub fn fault_point(stage: &str) {
    fault(stage, 0);
}

impl Journal {
    /// Opens the bake's journal in `out`: with `resume`, the checkpoint there is read and
    /// checked, and the journal's frames up to it are returned (to be written again); otherwise
    /// (or where there is none) a new journal. `None` when the options write no checkpoints.
    pub fn open(
        loaded: &LoadedScene,
        out: &Path,
        options: &Options,
        world: &mut World,
    ) -> Result<(Option<Journal>, Option<Resumed>)> {
        let folder = out.join(FOLDER);
        let fingerprint = fingerprint(loaded);
        let bodies = world.bodies.as_ref().map_or(0, |b| b.len());
        let counts: Vec<usize> = world
            .cloths
            .iter()
            .map(|c| c.state.positions.len())
            .collect();
        let record = counts.iter().sum::<usize>() * 24 + bodies * 56;
        let mut resumed = None;
        let journal_path = folder.join("frames.bin");
        // A world whose solver cannot be restored gets no journal (and cannot resume).
        let unrestorable = match options.every {
            Every::Never => None,
            _ => world.resumable().err(),
        };
        if let (true, Some(e)) = (options.resume, &unrestorable) {
            bail!("--resume: {e}; bake without --resume");
        }
        if options.resume {
            remove_stale_temporaries(out)?;
            let path = folder.join(CHECKPOINT);
            match std::fs::read(&path) {
                Ok(bytes) => {
                    let cp: Checkpoint = postcard::from_bytes(&bytes).map_err(|e| {
                        anyhow::anyhow!(
                            "{}: not a checkpoint this weft can read ({e}); bake without --resume to start over",
                            path.display()
                        )
                    })?;
                    if cp.layout != LAYOUT || cp.weft_version != env!("CARGO_PKG_VERSION") {
                        bail!(
                            "{}: the checkpoint is from weft {} and this is weft {}; bake without --resume to start over",
                            path.display(),
                            cp.weft_version,
                            env!("CARGO_PKG_VERSION")
                        );
                    }
                    if cp.fingerprint != fingerprint {
                        bail!(
                            "{}: the checkpoint is of another scene (its settings, meshes, colliders or bodies differ, or the command line's overrides do); bake without --resume to start over",
                            path.display()
                        );
                    }
                    let frames = Replay::open(&journal_path, record, cp.frame, &counts, bodies)?;
                    let frame = cp.frame;
                    world
                        .restore(cp.world)
                        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                    resumed = Some(Resumed {
                        frame,
                        peak_strain: cp.peak_strain,
                        final_max_speed: cp.final_max_speed,
                        replay: frames,
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    eprintln!(
                        "weft: no checkpoint in {}: baking from frame 0",
                        folder.display()
                    );
                }
                Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
            }
        }
        if options.every == Every::Never {
            return Ok((None, resumed));
        }
        if let Some(e) = unrestorable {
            eprintln!("weft: no checkpoints for this bake: {e}");
            return Ok((None, resumed));
        }
        std::fs::create_dir_all(&folder)
            .with_context(|| format!("cannot create {}", folder.display()))?;
        if resumed.is_none() {
            // A new bake: an older bake's checkpoint here is not this one's.
            let old = folder.join(CHECKPOINT);
            if old.exists() {
                std::fs::remove_file(&old)
                    .with_context(|| format!("cannot remove {}", old.display()))?;
            }
        }
        let frames = resumed.as_ref().map_or(0, |r| r.frame);
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&journal_path)
            .with_context(|| format!("cannot open {}", journal_path.display()))?;
        file.set_len((frames * record) as u64)
            .with_context(|| format!("cannot write {}", journal_path.display()))?;
        let mut writer = BufWriter::new(file);
        writer.seek(SeekFrom::End(0))?;
        Ok((
            Some(Journal {
                folder,
                writer: Some(writer),
                fingerprint,
                every: options.every,
                last: std::time::Instant::now(),
                last_frame: frames,
                scratch: Vec::with_capacity(record),
                written: 0,
                seconds: 0.0,
            }),
            resumed,
        ))
    }

    /// Appends frame `frame` (just written to the caches), and checkpoints the world after it
    /// where the options say so.
    pub fn frame(
        &mut self,
        world: &World,
        frame: usize,
        poses: &[(Vec3, nalgebra::UnitQuaternion<f64>)],
        peak_strain: f64,
        final_max_speed: f64,
    ) -> Result<()> {
        let path = self.folder.join("frames.bin");
        let w = self.writer.as_mut().expect("journal open");
        let bytes = &mut self.scratch;
        bytes.clear();
        for c in &world.cloths {
            for p in &c.state.positions {
                for k in 0..3 {
                    bytes.extend_from_slice(&p[k].to_le_bytes());
                }
            }
        }
        for (x, q) in poses {
            for v in [x.x, x.y, x.z, q.i, q.j, q.k, q.w] {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        w.write_all(bytes)
            .with_context(|| format!("cannot write {}", path.display()))?;
        fault("frame", frame);
        let due = match self.every {
            Every::Never => false,
            Every::Frames(k) => k > 0 && frame - self.last_frame >= k,
            Every::Seconds(s) => self.last.elapsed().as_secs_f64() >= s,
        };
        if due {
            self.checkpoint(world, frame, peak_strain, final_max_speed)?;
        }
        Ok(())
    }

    fn checkpoint(
        &mut self,
        world: &World,
        frame: usize,
        peak_strain: f64,
        final_max_speed: f64,
    ) -> Result<()> {
        let started = std::time::Instant::now();
        let journal = self.folder.join("frames.bin");
        let w = self.writer.as_mut().expect("journal open");
        w.flush()
            .and_then(|_| w.get_ref().sync_data())
            .with_context(|| format!("cannot write {}", journal.display()))?;
        let cp = Checkpoint {
            layout: LAYOUT,
            weft_version: env!("CARGO_PKG_VERSION").to_string(),
            fingerprint: self.fingerprint,
            frame,
            peak_strain,
            final_max_speed,
            world: world.checkpoint().map_err(anyhow::Error::msg)?,
        };
        let bytes = postcard::to_stdvec(&cp).context("cannot encode the checkpoint")?;
        let path = self.folder.join(CHECKPOINT);
        weft_exporters::write_atomically(&path, |w| {
            w.write_all(&bytes[..bytes.len() / 2])?;
            w.flush()?;
            fault("checkpoint", frame);
            w.write_all(&bytes[bytes.len() / 2..])
        })?;
        self.last = std::time::Instant::now();
        self.last_frame = frame;
        self.written += 1;
        self.seconds += started.elapsed().as_secs_f64();
        Ok(())
    }

    /// Whether a checkpoint is on disk for this bake (one written, or the one it resumed from).
    pub fn has_checkpoint(&self) -> bool {
        self.last_frame > 0
    }

    /// The bake is complete: the journal and checkpoint go.
    pub fn finish(mut self) {
        drop(self.writer.take());
        let _ = std::fs::remove_dir_all(&self.folder);
    }
}

/// The journal's frames 1..=K, read one at a time (a long bake's would not fit in memory).
pub struct Replay {
    file: std::io::BufReader<File>,
    path: PathBuf,
    buf: Vec<u8>,
    counts: Vec<usize>,
    bodies: usize,
    left: usize,
}

impl Replay {
    /// Frames 1..=frames of the journal at `path`, checked to be there.
    fn open(
        path: &Path,
        record: usize,
        frames: usize,
        counts: &[usize],
        bodies: usize,
    ) -> Result<Replay> {
        let file = File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
        let len = file.metadata()?.len() as usize;
        if len < frames * record {
            bail!(
                "{}: the journal holds {} frames where the checkpoint needs {frames}; bake without --resume to start over",
                path.display(),
                len / record.max(1)
            );
        }
        Ok(Replay {
            file: std::io::BufReader::new(file),
            path: path.to_path_buf(),
            buf: vec![0u8; record],
            counts: counts.to_vec(),
            bodies,
            left: frames,
        })
    }

    /// The next frame, or `None` after the checkpoint's.
    pub fn next_frame(&mut self) -> Result<Option<JournalFrame>> {
        if self.left == 0 {
            return Ok(None);
        }
        self.left -= 1;
        self.file
            .read_exact(&mut self.buf)
            .with_context(|| format!("cannot read {}", self.path.display()))?;
        let mut values = self
            .buf
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()));
        let mut next = || values.next().unwrap();
        let positions = self
            .counts
            .iter()
            .map(|&n| (0..n).map(|_| Vec3::new(next(), next(), next())).collect())
            .collect();
        let poses = (0..self.bodies)
            .map(|_| {
                let x = Vec3::new(next(), next(), next());
                let (i, j, k, w) = (next(), next(), next(), next());
                let q =
                    nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(w, i, j, k));
                (x, q)
            })
            .collect();
        Ok(Some(JournalFrame { positions, poses }))
    }
}

/// Removes the temporary files (`NAME.PID[.PART].tmp`) a killed bake left in `out` and its OBJ folders.
fn remove_stale_temporaries(out: &Path) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(out) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            remove_stale_temporaries(&path)?;
            continue;
        }
        let name = entry.file_name().to_string_lossy().into_owned();
        // `NAME.PID.tmp`, or a writer's side file `NAME.PID.PART.tmp`.
        let stale = name.strip_suffix(".tmp").is_some_and(|stem| {
            stem.split('.')
                .skip(1)
                .any(|part| !part.is_empty() && part.bytes().all(|b| b.is_ascii_digit()))
        });
        if stale {
            std::fs::remove_file(&path)
                .with_context(|| format!("cannot remove {}", path.display()))?;
        }
    }
    Ok(())
}
