//! `weft wedge`: expansion (product, zip, refusals by key), variants that bake as the same scene
//! edited by hand, the local runner (no work twice, a killed task resumed) and a real Slurm
//! cluster (`.ci/slurm up`; skipped, saying why, where none answers).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use weft::scene::Scene;

fn weft(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_weft"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("weft runs")
}

fn ok(args: &[&str], dir: &Path) -> String {
    let out = weft(args, dir);
    assert!(
        out.status.success(),
        "weft {}: {}{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

/// The tablecloth demo at `n` subdivisions as a scene file in `dir/src`.
fn tablecloth(dir: &Path, n: usize) -> PathBuf {
    ok(
        &[
            "bake",
            "--demo",
            "tablecloth",
            "--subdivisions",
            &n.to_string(),
            "--write-scene",
            "src",
        ],
        dir,
    );
    dir.join("src/tablecloth.toml")
}

fn summary(out: &Path) -> weft::summary::Summary {
    weft::summary::read(out).unwrap().expect("a bake.json")
}

#[test]
fn expansion_takes_products_and_zips_and_refuses_what_a_bake_would_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let scene = tablecloth(dir.path(), 4);
    let expand = |vary: &[&str], zip: bool| {
        let vary: Vec<weft_wedge::Vary> = vary.iter().map(|v| v.parse().unwrap()).collect();
        let combine = if zip {
            weft_wedge::Combine::Zip
        } else {
            weft_wedge::Combine::Product
        };
        weft_wedge::expand(
            &scene,
            &vary,
            combine,
            &dir.path().join("w"),
            &Default::default(),
        )
    };
    let m = expand(
        &["cloth.preset=cotton,denim,silk", "solver.substeps=4,8"],
        false,
    )
    .unwrap();
    assert_eq!(m.tasks.len(), 6);
    assert_eq!(m.tasks[3].label(), "cloth.preset=denim, solver.substeps=8");
    let m = expand(&["cloth.preset=cotton,denim", "solver.substeps=4,8"], true).unwrap();
    assert_eq!(m.tasks.len(), 2);
    assert_eq!(m.tasks[1].label(), "cloth.preset=denim, solver.substeps=8");
    // Each variant's scene is the source with its values set, its mesh path absolute.
    let variant = Scene::parse(
        Path::new("v"),
        &std::fs::read_to_string(m.at(&m.tasks[1].inputs[0])).unwrap(),
    )
    .unwrap();
    assert_eq!(variant.cloths[0].preset, "denim");
    assert_eq!(variant.solver.substeps, 8);
    assert!(variant.cloths[0].mesh.is_absolute());
    assert_eq!(m.tasks[1].command[..2], ["weft", "bake"]);
    let refused = [
        (
            &["cloth.materal.density=0.1"][..],
            "unknown field `materal`",
        ),
        (&["cloth.material.density=heavy"], "cloth.material.density"),
        (&["cloth.material.densty=0.1"], "densty"),
        (&["cloth.preset=velvet"], "velvet"),
        (&["solver.substeps=0"], "substeps"),
        (&["frames=-3"], "frames"),
        (&["collider.tabletop.radius.x=1"], "not a table"),
        (&["collider.table.friction=0.5"], "collider"),
    ];
    for (vary, says) in refused {
        let e = format!("{:#}", expand(vary, false).unwrap_err());
        assert!(e.contains(says), "{vary:?}: {e}");
        let key = vary[0].split('=').next().unwrap();
        assert!(
            e.contains(&format!("--vary {key}")),
            "{vary:?} is not named: {e}"
        );
    }
    let e = expand(
        &["cloth.preset=cotton,denim", "solver.substeps=4,8,16"],
        true,
    )
    .unwrap_err();
    assert!(e.to_string().contains("--zip"), "{e}");

    // Expanded again into the same folder: an unchanged variant keeps what it baked, a changed
    // one starts clean (its old outputs would pass for its new values).
    let m = expand(&["cloth.preset=cotton,denim"], false).unwrap();
    let marks: Vec<PathBuf> = m
        .tasks
        .iter()
        .map(|t| m.at(&t.output).join("mark"))
        .collect();
    for mark in &marks {
        std::fs::create_dir_all(mark.parent().unwrap()).unwrap();
        std::fs::write(mark, "baked").unwrap();
    }
    expand(&["cloth.preset=cotton,silk"], false).unwrap();
    assert!(marks[0].exists(), "the unchanged variant lost its bake");
    assert!(
        !marks[1].exists(),
        "the changed variant kept the old one's bake"
    );
}

#[test]
fn a_variant_bakes_bit_identically_to_the_same_scene_edited_by_hand() {
    let dir = tempfile::tempdir().unwrap();
    let scene = tablecloth(dir.path(), 6);
    ok(
        &[
            "wedge",
            scene.to_str().unwrap(),
            "--vary",
            "cloth.preset=cotton,denim",
            "--vary",
            "frames=8",
            "--vary",
            "solver.substeps=4",
            "-o",
            "w",
        ],
        dir.path(),
    );
    ok(&["wedge", "run", "w", "--jobs", "2"], dir.path());
    let text = std::fs::read_to_string(&scene).unwrap();
    let edited = text
        .replace("preset = \"cotton\"", "preset = \"denim\"")
        .replace("frames = 100", "frames = 8")
        .replace(
            &format!(
                "substeps = {}\n",
                weft_core::SolverSettings::default().substeps
            ),
            "substeps = 4\n",
        );
    assert_eq!(
        edited.matches("denim").count(),
        1,
        "the edit found its lines"
    );
    assert!(edited.contains("frames = 8") && edited.contains("substeps = 4"));
    std::fs::write(dir.path().join("src/by-hand.toml"), edited).unwrap();
    ok(
        &[
            "bake",
            "src/by-hand.toml",
            "-o",
            "hand",
            "--progress",
            "none",
        ],
        dir.path(),
    );
    let (wedge, hand) = (dir.path().join("w/tasks/001/out"), dir.path().join("hand"));
    for file in ["tablecloth.pc2", "tablecloth_rest.obj"] {
        let (a, b) = (
            std::fs::read(wedge.join(file)).unwrap(),
            std::fs::read(hand.join(file)).unwrap(),
        );
        assert!(
            a == b,
            "{file} differs between the variant and the hand-edited scene"
        );
    }
    assert_eq!(
        summary(&wedge).cloths[0].drape_percent,
        summary(&hand).cloths[0].drape_percent
    );
}

fn kill(pid: u32) {
    let status = Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

#[test]
fn wedge_run_does_no_work_twice_and_a_killed_task_resumes_from_its_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let scene = tablecloth(dir.path(), 14);
    ok(
        &[
            "wedge",
            scene.to_str().unwrap(),
            "--vary",
            "cloth.material.density=0.1,0.2",
            "--vary",
            "frames=150",
            "--vary",
            "solver.substeps=4",
            "--checkpoint-every",
            "2",
            "-o",
            "w",
        ],
        dir.path(),
    );
    let w = dir.path().join("w");
    let mut runner = Command::new(env!("CARGO_BIN_EXE_weft"))
        .args(["wedge", "run", "w", "--jobs", "1"])
        .current_dir(dir.path())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill the bake of whichever task starts first, once it has a checkpoint.
    let started = Instant::now();
    let (record, checkpoint) = loop {
        let found = ["000", "001"].into_iter().find_map(|id| {
            let t = w.join("tasks").join(id);
            let c = t.join("out/.weft-resume/checkpoint.bin");
            let r = weft_wedge::status::read_record(&t.join("started.json"));
            r.filter(|_| c.exists()).map(|r| (r, id))
        });
        if let Some(f) = found {
            break f;
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no checkpoint appeared"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    kill(record.pid);
    let status = runner.wait().unwrap();
    assert!(!status.success(), "the runner reports the killed task");
    let killed = w.join("tasks").join(checkpoint);
    assert!(
        summary_missing(&killed.join("out")),
        "a killed bake leaves no bake.json"
    );
    let said =
        String::from_utf8_lossy(&weft(&["wedge", "status", "w"], dir.path()).stdout).into_owned();
    assert!(
        said.contains("interrupted (resumes from its checkpoint)"),
        "{said}"
    );

    let again = ok(&["wedge", "run", "w"], dir.path());
    assert!(again.contains("resumed"), "{again}");
    let log = std::fs::read_to_string(killed.join("log.txt")).unwrap();
    assert!(
        log.contains("--resume") && log.contains("resumed after frame"),
        "{log}"
    );
    // The resumed bake's caches are those of a bake never killed.
    let id: usize = checkpoint.parse().unwrap();
    let m = weft_wedge::Manifest::read(&w).unwrap();
    let variant = m.at(&m.tasks[id].inputs[0]);
    ok(
        &[
            "bake",
            variant.to_str().unwrap(),
            "-o",
            "whole",
            "--progress",
            "none",
        ],
        dir.path(),
    );
    let (a, b) = (
        std::fs::read(killed.join("out/tablecloth.pc2")).unwrap(),
        std::fs::read(dir.path().join("whole/tablecloth.pc2")).unwrap(),
    );
    assert!(
        a == b,
        "the resumed cache differs from an uninterrupted bake's"
    );

    let logs_before: Vec<String> = ["000", "001"]
        .iter()
        .map(|id| std::fs::read_to_string(w.join("tasks").join(id).join("log.txt")).unwrap())
        .collect();
    let third = ok(&["wedge", "run", "w", "--jobs", "2"], dir.path());
    assert!(
        third.contains("0 task(s) baked, 2 already complete"),
        "{third}"
    );
    for (id, before) in ["000", "001"].iter().zip(logs_before) {
        let after = std::fs::read_to_string(w.join("tasks").join(id).join("log.txt")).unwrap();
        assert_eq!(after, before, "task {id} ran again");
    }
    assert!(weft(&["wedge", "status", "w"], dir.path()).status.success());
}

fn summary_missing(out: &Path) -> bool {
    weft::summary::read(out).unwrap().is_none()
}

/// Why no Slurm cluster answers here, or None where one does.
fn no_slurm() -> Option<String> {
    match Command::new("sinfo").args(["-h", "-o", "%T"]).output() {
        Err(e) => Some(format!("no sinfo ({e}): start one with .ci/slurm up")),
        Ok(o) if !o.status.success() => Some(format!(
            "sinfo fails: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Ok(o) => {
            let states = String::from_utf8_lossy(&o.stdout).into_owned();
            if states
                .lines()
                .any(|s| s.starts_with("idle") || s.starts_with("mixed"))
            {
                None
            } else {
                Some(format!("no node is up (sinfo: {})", states.trim()))
            }
        }
    }
}

#[test]
fn a_six_variant_wedge_on_slurm_completes_and_drapes_as_it_does_here() {
    if let Some(why) = no_slurm() {
        eprintln!("skipped: {why}");
        println!("skipped: {why}");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let scene = tablecloth(dir.path(), 8);
    let vary = [
        "--vary",
        "cloth.preset=cotton,denim,silk",
        "--vary",
        "cloth.material.density=0.1,0.3",
        "--vary",
        "frames=12",
    ];
    for folder in ["slurm", "here"] {
        let mut args = vec!["wedge", scene.to_str().unwrap()];
        args.extend(vary);
        args.extend(["-o", folder]);
        ok(&args, dir.path());
    }
    let said = ok(&["wedge", "submit", "slurm", "--slurm"], dir.path());
    assert!(said.contains("submitted job"), "{said}");
    let started = Instant::now();
    while !weft(&["wedge", "status", "slurm"], dir.path())
        .status
        .success()
    {
        assert!(
            started.elapsed() < Duration::from_secs(600),
            "the Slurm wedge did not complete: {}",
            String::from_utf8_lossy(&weft(&["wedge", "status", "slurm"], dir.path()).stdout)
        );
        std::thread::sleep(Duration::from_millis(250));
    }
    ok(&["wedge", "run", "here", "--jobs", "2"], dir.path());
    let m = weft_wedge::Manifest::read(&dir.path().join("slurm")).unwrap();
    for t in &m.tasks {
        let exit = weft_wedge::status::read_record(&m.at(&t.exit)).expect("an exit record");
        assert_eq!(exit.code, Some(0));
        assert!(exit.runner.starts_with("slurm "), "{}", exit.runner);
    }
    ok(&["wedge", "report", "slurm"], dir.path());
    let csv = std::fs::read_to_string(dir.path().join("slurm/wedge.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 6, "{csv}");
    for (k, row) in rows.iter().enumerate() {
        let id = format!("{k:03}");
        let here = summary(&dir.path().join("here/tasks").join(&id).join("out"));
        let drape = here.cloths[0].drape_percent.unwrap();
        let fields: Vec<&str> = row.split(',').collect();
        assert_eq!(fields[4], "complete", "{row}");
        assert_eq!(fields[5], format!("{drape:.1}"), "task {id}: {row}");
        let slurm = summary(&dir.path().join("slurm/tasks").join(&id).join("out"));
        assert_eq!(slurm.cloths[0].drape_percent, Some(drape), "task {id}");
    }
    for f in ["wedge.md", "contact-sheet.png", "contact-sheet.svg"] {
        assert!(
            dir.path().join("slurm").join(f).metadata().unwrap().len() > 100,
            "{f}"
        );
    }
}
