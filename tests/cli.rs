//! The `weft` binary itself: the bake protocol (`--progress json`), `presets list --json` and
//! `--version`, as a host such as the Blender extension reads them.

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

fn weft(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_weft"))
        .args(args)
        .output()
        .expect("the weft binary runs")
}

fn json_lines(out: &Output) -> Vec<Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not a JSON line ({e}): {l}")))
        .collect()
}

#[test]
fn version_names_the_protocol() {
    let out = weft(&["--version"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    // Fails if the version line and the protocol module disagree, or the protocol is dropped.
    assert_eq!(
        text.trim(),
        format!(
            "weft {} (protocol {})",
            env!("CARGO_PKG_VERSION"),
            weft::protocol::VERSION
        )
    );
}

#[test]
fn presets_list_json_has_every_preset_with_its_material() {
    let out = weft(&["presets", "list", "--json"]);
    assert!(out.status.success());
    let doc: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["protocol"], weft::protocol::VERSION);
    let presets = doc["presets"].as_array().unwrap();
    let built_in = weft::presets::built_in();
    assert_eq!(presets.len(), built_in.len());
    for (listed, preset) in presets.iter().zip(&built_in) {
        assert_eq!(listed["name"], preset.name.as_str());
        // The material's values, in SI, as the scene file takes them.
        assert_eq!(listed["material"]["density"], preset.material.density);
        assert_eq!(listed["material"]["bending"], preset.material.bending);
    }
}

#[test]
fn bake_progress_json_counts_frames_and_lists_files() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("bake");
    let out = weft(&[
        "bake",
        "--demo",
        "tablecloth",
        "--subdivisions",
        "6",
        "--frames",
        "4",
        "--format",
        "pc2,usd",
        "--progress",
        "json",
        "-o",
        out_dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines = json_lines(&out);
    let events: Vec<&str> = lines.iter().map(|l| l["event"].as_str().unwrap()).collect();
    assert_eq!(
        events,
        ["start", "frame", "frame", "frame", "frame", "done"]
    );
    assert_eq!(lines[0]["protocol"], weft::protocol::VERSION);
    assert_eq!(lines[0]["frames"], 4);
    assert_eq!(lines[0]["cloths"][0]["vertices"], 49);
    for (k, line) in lines[1..5].iter().enumerate() {
        assert_eq!(line["frame"], k + 1);
        assert_eq!(line["frames"], 4);
        assert!(line["remaining_s"].as_f64().unwrap() >= 0.0);
    }
    let done = &lines[5];
    let files: Vec<&str> = done["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    for f in &files {
        assert!(Path::new(f).exists(), "{f} is listed but missing");
    }
    assert!(files.iter().any(|f| f.ends_with("tablecloth.pc2")));
    assert!(files.iter().any(|f| f.ends_with("tablecloth.usda")));
    let strain = done["peak_strain"].as_f64().unwrap();
    assert!(strain > 0.0 && strain < 0.5, "peak strain {strain}");
}

#[test]
fn bake_errors_are_a_json_line_too() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no-such-scene.toml");
    let out = weft(&["bake", missing.to_str().unwrap(), "--progress", "json"]);
    assert_eq!(out.status.code(), Some(1));
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 1);
    assert_eq!(lines[0]["event"], "error");
    let message = lines[0]["message"].as_str().unwrap();
    assert!(message.contains("no-such-scene.toml"), "{message}");
    assert!(lines[0].get("unstable").is_none());
}

#[test]
fn an_unstable_bake_reports_frame_cause_and_remedy() {
    let dir = tempfile::tempdir().unwrap();
    // Symplectic Euler at one 40 ms step a frame: far past its stability limit for cotton.
    let out = weft(&[
        "bake",
        "--demo",
        "tablecloth",
        "--subdivisions",
        "10",
        "--frames",
        "20",
        "--solver",
        "explicit",
        "--substeps",
        "1",
        "--progress",
        "json",
        "-o",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let lines = json_lines(&out);
    let last = lines.last().unwrap();
    assert_eq!(last["event"], "error");
    let unstable = &last["unstable"];
    let frame = unstable["frame"].as_u64().unwrap();
    assert!(frame >= 1 && frame <= 20);
    // Every frame before it was reported, in order.
    let frames: Vec<u64> = lines
        .iter()
        .filter(|l| l["event"] == "frame")
        .map(|l| l["frame"].as_u64().unwrap())
        .collect();
    assert_eq!(frames, (1..frame).collect::<Vec<_>>());
    assert!(!unstable["remedy"].as_str().unwrap().is_empty());
    assert_eq!(unstable["cloth"], "tablecloth");
}
