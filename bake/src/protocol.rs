//! The bake protocol: what `weft bake --progress json` prints, one JSON object a line on stdout,
//! for hosts (the Blender extension, farm wrappers) that run weft as a subprocess.
//!
//! Every line has an `event`: `start` (protocol, weft version, frames, fps, output folder, each
//! cloth's name and vertex count), then `frame` once per frame in order (frame 1..=frames,
//! elapsed and estimated remaining seconds), then either `done` (the files written and the
//! bake's statistics) or `error` (the message; for an unstable bake also its frame, cloth,
//! cause and remedy). A client checks `protocol` (also in `weft --version` and
//! `weft presets list --json`); it changes only when a field is removed or changes meaning.

use std::path::Path;

use serde_json::json;

use crate::bake::BakeReport;
use crate::scene::LoadedScene;

/// The protocol's version.
pub const VERSION: u32 = 1;

fn emit(line: serde_json::Value) {
    // stdout is line-buffered: each event reaches the host as it happens.
    println!("{line}");
}

/// The first line: what is about to be baked.
pub fn start(loaded: &LoadedScene, out: &Path) {
    let cloths: Vec<_> = loaded
        .cloths
        .iter()
        .map(|c| json!({ "name": c.name, "vertices": c.imported.file_to_sim.len() }))
        .collect();
    emit(json!({
        "event": "start",
        "protocol": VERSION,
        "weft": env!("CARGO_PKG_VERSION"),
        "frames": loaded.scene.frames,
        "fps": loaded.scene.fps,
        "output": out,
        "cloths": cloths,
    }));
}

/// After frame `frame` (1-based) of `frames` is written, `elapsed_s` into the bake.
pub fn frame(frame: usize, frames: usize, elapsed_s: f64) {
    let remaining_s = elapsed_s / frame as f64 * (frames - frame) as f64;
    emit(json!({
        "event": "frame",
        "frame": frame,
        "frames": frames,
        "elapsed_s": elapsed_s,
        "remaining_s": remaining_s,
    }));
}

/// The last line of a bake that finished.
pub fn done(report: &BakeReport, elapsed_s: f64) {
    emit(json!({
        "event": "done",
        "frames": report.frames,
        "files": report.files,
        "elapsed_s": elapsed_s,
        "simulation_s": report.simulation_s,
        "writing_s": report.writing_s,
        "peak_strain": report.peak_strain,
        "final_max_speed": report.final_max_speed,
    }));
}

/// The last line of a bake that failed (bad input, a write error, an unstable simulation).
/// An error and its causes, each once: a cause whose words its wrapper already says (an I/O
/// error that names its file and repeats the system's message) is not said twice.
pub fn message(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = cause.to_string();
        if text.contains(&part) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&part);
    }
    text
}

pub fn error(e: &anyhow::Error) {
    let unstable = e
        .chain()
        .find_map(|c| c.downcast_ref::<weft_core::Unstable>());
    let mut line = json!({ "event": "error", "message": message(e) });
    if let Some(u) = unstable {
        line["unstable"] = json!({
            "frame": u.frame,
            "cloth": u.cloth,
            "cause": u.cause,
            "remedy": u.remedy.to_string(),
            // The same remedy as settings, for a host to offer as a button.
            "remedy_settings": u.remedy,
        });
    }
    emit(line);
}
