//! `weft bench`: the reference scene at several resolutions, simulation only, with the numbers
//! of `docs/tablecloth.md` (drape coefficient, lowest vertex, penetration, strain, speed).

use std::time::Instant;

use serde::Serialize;
use weft_core::metrics;

use weft_bake::{bake, demo};

/// One benchmark run.
#[derive(Clone, Debug, Serialize)]
pub struct BenchResult {
    pub scene: String,
    pub subdivisions: usize,
    pub vertices: usize,
    pub solver: String,
    pub substeps: usize,
    pub threads: usize,
    pub frames: usize,
    pub wall_s: f64,
    pub cpu_s: f64,
    pub ms_per_frame: f64,
    pub linear_iterations: usize,
    /// Stadler's (2005) Formula 1, %.
    pub drape_coefficient: f64,
    pub lowest_vertex_m: f64,
    /// Deepest a particle went into the tabletop over the whole run, m.
    pub max_penetration_m: f64,
    /// Largest stretch strain over the whole run (`metrics::max_strain`: of the warp and weft
    /// with triangles, of the edges with edge springs).
    pub max_strain: f64,
    /// Largest stretch strain in the last frame.
    pub final_strain: f64,
    /// Largest particle speed in the last frame, m/s.
    pub final_max_speed: f64,
    /// Kinetic energy of the cloth, largest over the run and in the last frame, J.
    pub peak_kinetic_energy_j: f64,
    pub final_kinetic_energy_j: f64,
    /// Newton iterations and contacts (particle and edge) summed over the run.
    pub newton_iterations: usize,
    /// Substeps taken again as two halves (`[solver] max_halvings`), and every substep the
    /// solver took, the halved ones' first tries included.
    pub halvings: usize,
    pub solver_substeps: usize,
    /// Linear solves stopped at `[solver] max_iterations` with their residual over ten times
    /// the tolerance (each halves its substep while halvings are left).
    pub truncated_solves: usize,
    /// `None` when stable, else the reason it stopped.
    pub unstable: Option<String>,
}

/// CPU time of this process (all threads), s.
pub fn cpu_seconds() -> f64 {
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage writes into the struct we own.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}

/// Runs the tablecloth at `n` subdivisions; `configure` may change the scene (solver, substeps).
pub fn tablecloth(
    n: usize,
    configure: impl FnOnce(&mut weft_bake::scene::Scene),
) -> anyhow::Result<BenchResult> {
    Ok(tablecloth_with_positions(n, configure)?.0)
}

/// `tablecloth`, also returning the final positions.
pub fn tablecloth_with_positions(
    n: usize,
    configure: impl FnOnce(&mut weft_bake::scene::Scene),
) -> anyhow::Result<(BenchResult, Vec<weft_core::Vec3>)> {
    tablecloth_specimen(n, 0, configure)
}

/// `tablecloth_with_positions` on specimen `seed` (`demo::tablecloth_specimen`).
pub fn tablecloth_specimen(
    n: usize,
    seed: u64,
    configure: impl FnOnce(&mut weft_bake::scene::Scene),
) -> anyhow::Result<(BenchResult, Vec<weft_core::Vec3>)> {
    let (mut scene, mesh) = demo::tablecloth_specimen(n, seed)?;
    configure(&mut scene);
    let loaded = scene.build(vec![mesh])?;
    let mut world = bake::world(&loaded);
    let frames = loaded.scene.frames;
    let dt = 1.0 / loaded.scene.fps;
    let (mut max_penetration, mut max_strain, mut iterations) = (0.0f64, 0.0f64, 0);
    let (mut peak_kinetic, mut newton) = (0.0f64, 0);
    let (mut halvings, mut solver_substeps, mut truncated_solves) = (0, 0, 0);
    let mut unstable = None;
    let (wall0, cpu0) = (Instant::now(), cpu_seconds());
    let mut measure = std::time::Duration::ZERO;
    for _ in 0..frames {
        match world.step_frame(dt) {
            Ok(s) => {
                iterations += s.work.linear_iterations;
                newton += s.work.newton_iterations;
                halvings += s.halvings;
                solver_substeps += s.work.substeps;
                truncated_solves += s.work.truncated_solves;
                max_strain = max_strain.max(s.max_strain);
            }
            Err(e) => {
                unstable = Some(e.to_string());
                break;
            }
        }
        // Penetration is measured each frame but not charged to the simulation's time.
        let t = Instant::now();
        max_penetration = max_penetration.max(metrics::penetration(
            &world.colliders[0],
            &world.cloths[0].state.positions,
        ));
        let c = &world.cloths[0];
        peak_kinetic = peak_kinetic.max(c.state.kinetic_energy(&c.model));
        measure += t.elapsed();
    }
    let wall = (wall0.elapsed() - measure).as_secs_f64();
    let cpu = cpu_seconds() - cpu0 - measure.as_secs_f64();
    let c = &world.cloths[0];
    let x = &c.state.positions;
    let shadow = metrics::shadow_area(&c.model.triangles, x, 0.002);
    let positions = x.clone();
    let result = BenchResult {
        scene: "tablecloth".into(),
        subdivisions: n,
        vertices: c.model.particle_count(),
        solver: loaded.scene.solver.method.name().into(),
        substeps: loaded.scene.solver.substeps,
        threads: rayon::current_num_threads(),
        frames,
        wall_s: wall,
        cpu_s: cpu,
        ms_per_frame: wall * 1000.0 / frames as f64,
        linear_iterations: iterations,
        drape_coefficient: metrics::drape_coefficient(shadow, 0.9, 2.4 * 2.4),
        lowest_vertex_m: metrics::lowest_height(x),
        max_penetration_m: max_penetration,
        max_strain,
        final_strain: metrics::max_strain(&c.model, x).0,
        final_max_speed: c.state.max_speed(),
        peak_kinetic_energy_j: peak_kinetic,
        final_kinetic_energy_j: c.state.kinetic_energy(&c.model),
        newton_iterations: newton,
        halvings,
        solver_substeps,
        truncated_solves,
        unstable,
    };
    Ok((result, positions))
}

/// One cache format written by `weft bench export`.
#[derive(Clone, Debug, Serialize)]
pub struct ExportResult {
    pub format: String,
    pub subdivisions: usize,
    pub vertices: usize,
    pub frames: usize,
    pub bytes: u64,
    pub seconds: f64,
    pub mb_per_s: f64,
    pub bytes_per_frame: f64,
}

fn size_on_disk(path: &std::path::Path) -> u64 {
    if path.is_dir() {
        std::fs::read_dir(path)
            .map(|d| d.flatten().map(|e| size_on_disk(&e.path())).sum())
            .unwrap_or(0)
    } else {
        std::fs::metadata(path).map_or(0, |m| m.len())
    }
}

/// Writes `frames` frames of the tablecloth grid at `n` subdivisions (a travelling wave, no
/// simulation: this times the writers alone) in every cache format under `dir`, and reports
/// size and speed (MB = 10⁶ bytes).
pub fn export(n: usize, frames: usize, dir: &std::path::Path) -> anyhow::Result<Vec<ExportResult>> {
    let (_, imported) = demo::tablecloth(n)?;
    let rest = bake::as_f32(&imported.mesh.positions);
    let fps = 25.0;
    let cache = weft_bake::caches::Cache {
        vertices: rest.len(),
        times: (0..frames).map(|k| (k as f64 / fps) as f32).collect(),
        frames: (0..frames)
            .map(|k| {
                let t = k as f32 / fps as f32;
                rest.iter()
                    .map(|p| [p[0], p[1] + 0.1 * (3.0 * p[0] + 2.0 * t).sin(), p[2]])
                    .collect()
            })
            .collect(),
    };
    std::fs::create_dir_all(dir)?;
    let mut out = Vec::new();
    for (format, name) in [
        ("pc2", "c.pc2"),
        ("mdd", "c.mdd"),
        ("mcc", "c.xml"),
        ("usd", "c.usda"),
        ("gltf", "c.glb"),
        ("abc", "c.abc"),
        ("obj", "c_obj"),
    ] {
        let path = dir.join(name);
        let t = Instant::now();
        weft_bake::caches::write(&path, &cache, fps, Some(&imported.file_faces))?;
        let seconds = t.elapsed().as_secs_f64();
        let mut bytes = size_on_disk(&path);
        if format == "mcc" {
            bytes += size_on_disk(&path.with_extension("mcc"));
        }
        out.push(ExportResult {
            format: format.into(),
            subdivisions: n,
            vertices: rest.len(),
            frames,
            bytes,
            seconds,
            mb_per_s: bytes as f64 / 1e6 / seconds,
            bytes_per_frame: bytes as f64 / frames as f64,
        });
    }
    Ok(out)
}

/// The tablecloth's tabletop as a fixed rapier rigid body instead of a static collider: the
/// same contact, with the two-way coupling running (to time what it costs).
pub fn make_table_rigid(scene: &mut weft_bake::scene::Scene) {
    let top = scene.colliders.remove(0);
    scene.bodies.push(weft_bake::scene::BodySpec {
        name: top.name,
        shape: top.shape,
        translation: top.translation,
        rotation: top.rotation,
        velocity: [0.0; 3],
        angular_velocity: [0.0; 3],
        density: 1000.0,
        friction: top.friction.unwrap_or(0.8),
        restitution: 0.0,
        dynamic: false,
    });
}

/// One demo scene's run: time and work per frame.
#[derive(Clone, Debug, Serialize)]
pub struct SceneResult {
    pub scene: String,
    pub subdivisions: usize,
    pub vertices: usize,
    pub frames: usize,
    pub wall_s: f64,
    pub ms_per_frame: f64,
    /// Particle and edge contacts (and continuous-pass impacts) per frame, summed over substeps.
    pub contacts_per_frame: f64,
    pub rigid_body_steps: usize,
    pub self_collision_pairs_per_frame: f64,
}

/// Runs demo `name` at `n` subdivisions (simulation only).
pub fn scene(
    name: &str,
    n: usize,
    configure: impl FnOnce(&mut weft_bake::scene::Scene),
) -> anyhow::Result<SceneResult> {
    let (mut scene, mesh) = demo::scene_and_mesh(name, n)?;
    configure(&mut scene);
    let loaded = scene.build(vec![mesh])?;
    let mut world = bake::world(&loaded);
    let frames = loaded.scene.frames;
    let dt = 1.0 / loaded.scene.fps;
    let (mut contacts, mut rigid, mut pairs) = (0, 0, 0);
    let t = Instant::now();
    for _ in 0..frames {
        let s = world.step_frame(dt)?;
        contacts += s.work.contacts;
        rigid += s.rigid_body_steps;
        pairs += s.self_collision_pairs;
    }
    let wall = t.elapsed().as_secs_f64();
    Ok(SceneResult {
        scene: name.into(),
        subdivisions: n,
        vertices: world.cloths[0].model.particle_count(),
        frames,
        wall_s: wall,
        ms_per_frame: wall * 1000.0 / frames as f64,
        contacts_per_frame: contacts as f64 / frames as f64,
        rigid_body_steps: rigid,
        self_collision_pairs_per_frame: pairs as f64 / frames as f64,
    })
}
