//! What state each task is in, read from what its bake and its runner left: the bake's
//! `bake.json` (complete or failed, written last), the runner's start and exit records, a
//! checkpoint to resume from, and the Slurm queue.

use std::collections::HashMap;
use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};
use weft_bake::summary::{self, Summary};

use crate::{Manifest, Task};

/// Written by a runner when it starts a task (`tasks/NNN/started.json`) and when it ends
/// (`tasks/NNN/exit.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Record {
    pub host: String,
    pub pid: u32,
    /// `weft wedge run` or `slurm JOB_TASK`.
    pub runner: String,
    /// Went on from a checkpoint (`--resume`).
    pub resumed: bool,
    /// The bake's exit code (None: killed by a signal; absent in a start record).
    #[serde(default)]
    pub code: Option<i32>,
    #[serde(default)]
    pub wall_s: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub enum State {
    /// Its `bake.json` says complete.
    Complete,
    /// Its bake failed (the bake's error, or the exit code and the log's last line).
    Failed(String),
    /// A runner on this host is baking it now, or Slurm says it runs.
    Running,
    /// Queued in Slurm (its reason).
    Pending(String),
    /// Started and stopped part way (killed by a signal, preempted, its runner gone): runs
    /// again, from its checkpoint where it has one.
    Interrupted {
        checkpoint: bool,
    },
    NotRun,
}

impl State {
    pub fn word(&self) -> String {
        match self {
            State::Complete => "complete".into(),
            State::Failed(why) => format!("failed: {why}"),
            State::Running => "running".into(),
            State::Pending(reason) => format!("pending ({reason})"),
            State::Interrupted { checkpoint: true } => {
                "interrupted (resumes from its checkpoint)".into()
            }
            State::Interrupted { checkpoint: false } => "interrupted".into(),
            State::NotRun => "not run".into(),
        }
    }

    /// Worth running (again) by a runner that finds it so.
    pub fn to_run(&self) -> bool {
        matches!(
            self,
            State::NotRun | State::Interrupted { .. } | State::Failed(_)
        )
    }
}

pub struct TaskStatus {
    pub state: State,
    pub summary: Option<Summary>,
    pub exit: Option<Record>,
}

pub fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

pub fn read_record(path: &Path) -> Option<Record> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// The start record beside a task's exit record.
pub fn started_path(m: &Manifest, task: &Task) -> std::path::PathBuf {
    m.at(&task.exit).with_file_name("started.json")
}

fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

fn last_line(path: &Path) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .map(|l| l.trim().to_string())
}

/// The state of `task`; `queue` holds the Slurm states of the manifest's array indices.
pub fn of(m: &Manifest, task: &Task, queue: &HashMap<usize, String>) -> Result<TaskStatus> {
    let out = m.at(&task.output);
    let summary = summary::read(&out)?;
    let exit = read_record(&m.at(&task.exit));
    let state = match (&summary, queue.get(&task.index)) {
        (Some(s), _) if s.status == summary::Status::Complete => State::Complete,
        (Some(s), None) => State::Failed(s.error.clone().unwrap_or_else(|| "failed".into())),
        (_, Some(q)) if q.starts_with("RUNNING") || q.starts_with("COMPLETING") => State::Running,
        (_, Some(q)) => State::Pending(q.trim_start_matches("PENDING: ").to_lowercase()),
        (None, None) => {
            let started = read_record(&started_path(m, task));
            let here = host();
            match (&exit, started) {
                (_, Some(s)) if s.host == here && alive(s.pid) && exit.is_none() => State::Running,
                (Some(Record { code: Some(c), .. }), _) if *c != 0 => State::Failed(format!(
                    "exit {c}{}",
                    last_line(&m.at(&task.log)).map_or(String::new(), |l| format!(": {l}"))
                )),
                (_, Some(_)) | (Some(_), None) => State::Interrupted {
                    checkpoint: weft_bake::checkpoint::waiting(&out),
                },
                (None, None) => State::NotRun,
            }
        }
    };
    Ok(TaskStatus {
        state,
        summary,
        exit,
    })
}

/// Every task's status, with the Slurm queue read once.
pub fn all(m: &Manifest) -> Result<Vec<TaskStatus>> {
    let queue = crate::slurm::queue(m);
    m.tasks.iter().map(|t| of(m, t, &queue)).collect()
}
