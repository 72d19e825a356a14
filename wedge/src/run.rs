//! Running a wedge's tasks on this machine (`weft wedge run`, `--jobs N` bakes at a time) and one
//! task where a farm puts it (`weft wedge task`, what a Slurm array task runs). A task whose
//! `bake.json` says complete is skipped; one interrupted with a checkpoint goes on from it
//! (`--resume`); the others bake from frame 0. Each task's output goes to its log, and its exit
//! code to its exit record.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use crate::status::{self, Record, State};
use crate::{Manifest, Task};

/// How tasks are run.
#[derive(Clone, Debug)]
pub struct Runner {
    /// The `weft` executable that stands for the commands' `weft`.
    pub weft: PathBuf,
    /// Worker threads of each bake (`--threads`).
    pub threads: usize,
    /// Who runs them, for the records (`weft wedge run`, `slurm 12_3`).
    pub name: String,
}

/// What one task's run came to.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub index: usize,
    pub code: Option<i32>,
    pub wall_s: f64,
    pub resumed: bool,
}

fn write_record(path: &Path, record: &Record) -> Result<()> {
    let text = serde_json::to_string_pretty(record)?;
    weft_exporters::write_atomically(path, |w| w.write_all(text.as_bytes()))?;
    Ok(())
}

impl Runner {
    /// The command of `task` as this runner runs it: the manifest's, with `--threads` and, where
    /// a checkpoint is waiting, `--resume`.
    fn command(&self, m: &Manifest, task: &Task) -> (Command, bool) {
        let checkpoint = weft_bake::checkpoint::waiting(&m.at(&task.output));
        let mut c = Command::new(&self.weft);
        c.arg("--threads")
            .arg(self.threads.to_string())
            .args(&task.command[1..])
            .current_dir(&m.root)
            .stdin(Stdio::null());
        if checkpoint {
            c.arg("--resume");
        }
        (c, checkpoint)
    }

    /// Starts `task`'s bake, its output into its log.
    fn start(&self, m: &Manifest, task: &Task) -> Result<(Child, bool)> {
        let (mut command, resumed) = self.command(m, task);
        let log_path = m.at(&task.log);
        let mut log = File::options()
            .create(true)
            .append(true)
            .open(&log_path)
            .with_context(|| format!("cannot open task log {}", log_path.display()))?;
        writeln!(
            log,
            "== {} on {}: {}{}",
            self.name,
            status::host(),
            task.command.join(" "),
            if resumed { " --resume" } else { "" }
        )?;
        let _ = std::fs::remove_file(m.at(&task.exit));
        let child = command
            .stdout(log.try_clone()?)
            .stderr(log)
            .spawn()
            .with_context(|| format!("cannot start {}", self.weft.display()))?;
        write_record(
            &status::started_path(m, task),
            &Record {
                host: status::host(),
                pid: child.id(),
                runner: self.name.clone(),
                resumed,
                code: None,
                wall_s: 0.0,
            },
        )?;
        Ok((child, resumed))
    }

    fn finish(&self, m: &Manifest, task: &Task, o: &Outcome) -> Result<()> {
        write_record(
            &m.at(&task.exit),
            &Record {
                host: status::host(),
                pid: std::process::id(),
                runner: self.name.clone(),
                resumed: o.resumed,
                code: o.code,
                wall_s: o.wall_s,
            },
        )
    }

    /// Bakes one task and waits for it.
    pub fn run_one(&self, m: &Manifest, task: &Task) -> Result<Outcome> {
        let t = Instant::now();
        let (mut child, resumed) = self.start(m, task)?;
        let code = child.wait()?.code();
        let o = Outcome {
            index: task.index,
            code,
            wall_s: t.elapsed().as_secs_f64(),
            resumed,
        };
        self.finish(m, task, &o)?;
        Ok(o)
    }

    /// Bakes every task that is not complete, `jobs` at a time, the costliest first;
    /// `report(task, outcome)` as each ends. Returns the outcomes of those run.
    pub fn run_all(
        &self,
        m: &Manifest,
        jobs: usize,
        mut report: impl FnMut(&Task, &Outcome),
    ) -> Result<Vec<Outcome>> {
        let statuses = status::all(m)?;
        let mut todo: Vec<&Task> = m
            .tasks
            .iter()
            .zip(&statuses)
            .filter(|(_, s)| s.state.to_run())
            .map(|(t, _)| t)
            .collect();
        if let Some((t, _)) = m
            .tasks
            .iter()
            .zip(&statuses)
            .find(|(_, s)| s.state == State::Running)
        {
            anyhow::bail!(
                "task {} is being baked now (by another runner): wait for it, or stop that runner",
                t.id
            );
        }
        todo.sort_by(|a, b| {
            b.estimate_s
                .total_cmp(&a.estimate_s)
                .then(a.index.cmp(&b.index))
        });
        todo.reverse(); // popped from the end: costliest first
        let mut running: Vec<(&Task, Child, bool, Instant)> = Vec::new();
        let mut outcomes = Vec::new();
        while !todo.is_empty() || !running.is_empty() {
            while running.len() < jobs.max(1) {
                let Some(task) = todo.pop() else { break };
                let (child, resumed) = self.start(m, task)?;
                running.push((task, child, resumed, Instant::now()));
            }
            let mut k = 0;
            while k < running.len() {
                if let Some(exit) = running[k].1.try_wait()? {
                    let (task, _, resumed, t) = running.swap_remove(k);
                    let o = Outcome {
                        index: task.index,
                        code: exit.code(),
                        wall_s: t.elapsed().as_secs_f64(),
                        resumed,
                    };
                    self.finish(m, task, &o)?;
                    report(task, &o);
                    outcomes.push(o);
                } else {
                    k += 1;
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        outcomes.sort_by_key(|o| o.index);
        Ok(outcomes)
    }
}
