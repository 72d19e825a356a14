//! Checkpoints and `--resume` (issue 21): a bake killed anywhere (mid-frame, while writing its
//! checkpoint, while renaming its caches into place, or by SIGKILL at an unknown moment) and then
//! resumed leaves caches bit-identical to an uninterrupted bake's, in every format, for a cloth
//! on a table, a rapier body in a hammock and a flag in gusty wind. Checkpoints of another scene
//! or of nothing readable are refused with the file named.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn weft() -> Command {
    Command::new(env!("CARGO_BIN_EXE_weft"))
}

fn bake(demo: &str, out: &Path, extra: &[&str], fault: Option<&str>) -> Output {
    let mut c = weft();
    c.args([
        "bake",
        "--demo",
        demo,
        "--subdivisions",
        "10",
        "--frames",
        "24",
    ])
    .args([
        "--format",
        "all",
        "--progress",
        "none",
        "--checkpoint-every",
        "5",
        "-o",
    ])
    .arg(out)
    .args(extra);
    match fault {
        Some(f) => c.env("WEFT_FAULT", f),
        None => c.env_remove("WEFT_FAULT"),
    };
    c.output().unwrap()
}

/// Every file under `dir` (relative path → bytes).
fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.insert(
                    p.strip_prefix(root).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

fn assert_same(reference: &Path, resumed: &Path, what: &str) {
    let (a, b) = (tree(reference), tree(resumed));
    let names = |t: &BTreeMap<PathBuf, Vec<u8>>| t.keys().cloned().collect::<Vec<_>>();
    assert_eq!(names(&a), names(&b), "{what}: different files");
    for (name, bytes) in &a {
        if name == Path::new(weft::summary::FILE) {
            // The summary holds wall times; all else in it must agree.
            let read = |t: &[u8]| {
                let mut s: weft::summary::Summary = serde_json::from_slice(t).unwrap();
                (s.simulation_s, s.wall_s) = (0.0, 0.0);
                serde_json::to_string(&s).unwrap()
            };
            assert_eq!(read(bytes), read(&b[name]), "{what}: bake.json differs");
            continue;
        }
        assert!(bytes == &b[name], "{what}: {} differs", name.display());
    }
    assert!(
        !resumed.join(".weft-resume").exists(),
        "{what}: journal left"
    );
}

#[test]
fn a_bake_killed_anywhere_resumes_to_bit_identical_caches() {
    let dir = tempfile::tempdir().unwrap();
    // Frames 5, 10, … are checkpointed: a kill at 13 resumes after 10; at the checkpoint of
    // frame 15, after 10 again (the half-written one is not taken); at the renames, after 20.
    let faults = ["frame:13", "checkpoint:15", "finish:0"];
    for demo in ["tablecloth", "hammock", "flag"] {
        let reference = dir.path().join(format!("{demo}-reference"));
        let done = bake(demo, &reference, &[], None);
        assert!(
            done.status.success(),
            "{demo}: {}",
            String::from_utf8_lossy(&done.stderr)
        );
        for fault in faults {
            let out = dir
                .path()
                .join(format!("{demo}-{}", fault.replace(':', "-")));
            let killed = bake(demo, &out, &[], Some(fault));
            assert!(
                !killed.status.success(),
                "{demo}: the fault {fault} did not stop the bake"
            );
            assert!(out.join(".weft-resume/checkpoint.bin").exists());
            let resumed = bake(demo, &out, &["--resume"], None);
            let log = String::from_utf8_lossy(&resumed.stderr);
            assert!(resumed.status.success(), "{demo}, {fault}: {log}");
            let after = if fault == "frame:13" || fault == "checkpoint:15" {
                10
            } else {
                20
            };
            assert!(
                log.contains(&format!("resumed after frame {after} ")),
                "{demo}, {fault}: {log}"
            );
            assert_same(&reference, &out, &format!("{demo} killed at {fault}"));
        }
    }
}

/// SIGKILL at whatever point the bake has reached once its first checkpoint is on disk.
#[test]
fn a_bake_killed_by_sigkill_resumes_to_bit_identical_caches() {
    let dir = tempfile::tempdir().unwrap();
    let args = |out: &Path| {
        let mut c = weft();
        c.args([
            "bake",
            "--demo",
            "tablecloth",
            "--subdivisions",
            "16",
            "--frames",
            "150",
        ])
        .args([
            "--format",
            "pc2,usd,gltf",
            "--progress",
            "none",
            "--checkpoint-every",
            "3",
        ])
        .arg("-o")
        .arg(out)
        .env_remove("WEFT_FAULT");
        c
    };
    let reference = dir.path().join("reference");
    assert!(args(&reference).output().unwrap().status.success());
    let out = dir.path().join("killed");
    let mut child = args(&out)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let checkpoint = out.join(".weft-resume/checkpoint.bin");
    let started = std::time::Instant::now();
    while !checkpoint.exists() && started.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    std::thread::sleep(std::time::Duration::from_millis(30));
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "the bake ended before it was killed: make it longer"
    );
    let resumed = args(&out).arg("--resume").output().unwrap();
    let log = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{log}");
    assert!(log.contains("resumed after frame "), "{log}");
    assert_same(&reference, &out, "tablecloth killed by SIGKILL");
}

#[test]
fn a_checkpoint_of_another_scene_or_unreadable_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    assert!(!bake("tablecloth", &out, &[], Some("frame:7"))
        .status
        .success());
    // Another scene: other solver settings.
    let other = bake("tablecloth", &out, &["--resume", "--substeps", "5"], None);
    let msg = String::from_utf8_lossy(&other.stderr);
    assert_eq!(other.status.code(), Some(1), "{msg}");
    assert!(
        msg.contains("checkpoint.bin") && msg.contains("another scene"),
        "{msg}"
    );
    // Garbage where the checkpoint was.
    std::fs::write(out.join(".weft-resume/checkpoint.bin"), b"not a checkpoint").unwrap();
    let bad = bake("tablecloth", &out, &["--resume"], None);
    let msg = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(1), "{msg}");
    assert!(msg.contains("not a checkpoint"), "{msg}");
    // A solver whose state a checkpoint cannot hold is refused by name.
    let qn = bake(
        "tablecloth",
        &out,
        &["--resume", "--solver", "quasi-newton"],
        None,
    );
    let msg = String::from_utf8_lossy(&qn.stderr);
    assert_eq!(qn.status.code(), Some(1), "{msg}");
    assert!(msg.contains("quasi-newton"), "{msg}");
}

/// A write error keeps the checkpoint and says how to go on.
#[test]
fn a_bake_stopped_by_a_write_error_says_how_to_resume() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // The frame-9 OBJ cannot be written: a folder stands where the file goes.
    std::fs::create_dir_all(out.join("tablecloth_obj_plain/tablecloth_0009.obj")).unwrap();
    let failed = bake("tablecloth", &out, &[], None);
    let msg = String::from_utf8_lossy(&failed.stderr);
    assert!(!failed.status.success());
    assert!(msg.contains("--resume") && msg.contains("frame 9"), "{msg}");
    assert!(out.join(".weft-resume/checkpoint.bin").exists());
    std::fs::remove_dir(out.join("tablecloth_obj_plain/tablecloth_0009.obj")).unwrap();
    let resumed = bake("tablecloth", &out, &["--resume"], None);
    let log = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{log}");
    assert!(log.contains("resumed after frame 5 "), "{log}");
    let reference = dir.path().join("reference");
    assert!(bake("tablecloth", &reference, &[], None).status.success());
    assert_same(&reference, &out, "tablecloth after a write error");
}
