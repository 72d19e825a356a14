//! Slurm: a wedge's tasks as one job array (`sbatch --array`), one array task per wedge task,
//! each running `weft wedge task MANIFEST --index $SLURM_ARRAY_TASK_ID` (which runs the task's
//! command with `--threads $SLURM_CPUS_PER_TASK`, `--resume` after a preemption, and writes its
//! log and exit record). The batch script is `slurm/wedge.sbatch`, Slurm's own output per array
//! task `slurm/JOB_INDEX.out`, and the jobs submitted `slurm/jobs.json`. The wedge folder and
//! the weft executable must be at the same paths on the nodes (a shared file system).

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use crate::Manifest;

#[derive(Clone, Debug, Default)]
pub struct SubmitOptions {
    pub partition: Option<String>,
    /// CPUs per array task (`--cpus-per-task`), the threads of each bake.
    pub cpus: usize,
    /// At most this many array tasks at once (`--array=…%N`).
    pub throttle: Option<usize>,
    /// More `sbatch` options, as they are (`--time=1:00:00`, `--account=…`).
    pub extra: Vec<String>,
}

/// One submission.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Job {
    pub job_id: String,
    /// The wedge's task indices it runs.
    pub tasks: Vec<usize>,
}

fn jobs_path(m: &Manifest) -> std::path::PathBuf {
    m.root.join("slurm").join("jobs.json")
}

/// The jobs submitted for this wedge.
pub fn jobs(m: &Manifest) -> Vec<Job> {
    std::fs::read_to_string(jobs_path(m))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default()
}

fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Comma-separated indices, runs as ranges (`0-3,7`).
fn ranges(indices: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut k = 0;
    while k < indices.len() {
        let mut j = k;
        while j + 1 < indices.len() && indices[j + 1] == indices[j] + 1 {
            j += 1;
        }
        out.push(if j == k {
            indices[k].to_string()
        } else {
            format!("{}-{}", indices[k], indices[j])
        });
        k = j + 1;
    }
    out.join(",")
}

/// The batch script for the array of `indices`.
pub fn script(m: &Manifest, weft: &Path, indices: &[usize], o: &SubmitOptions) -> String {
    let name = m
        .root
        .file_name()
        .map_or("wedge".into(), |n| n.to_string_lossy().into_owned());
    let mut s = String::from("#!/bin/bash\n");
    s += &format!("#SBATCH --job-name=weft-{name}\n");
    s += &format!(
        "#SBATCH --array={}{}\n",
        ranges(indices),
        o.throttle.map_or(String::new(), |n| format!("%{n}"))
    );
    s += &format!("#SBATCH --chdir={}\n", m.root.display());
    s += &format!("#SBATCH --output={}/slurm/%A_%a.out\n", m.root.display());
    s += &format!("#SBATCH --cpus-per-task={}\n", o.cpus.max(1));
    if let Some(p) = &o.partition {
        s += &format!("#SBATCH --partition={p}\n");
    }
    s += "# Each array task bakes the wedge task of its index (see the manifest's commands).\n";
    s += &format!(
        "exec {} wedge task {} --index \"$SLURM_ARRAY_TASK_ID\"\n",
        shell_quote(&weft.to_string_lossy()),
        shell_quote(&m.root.join(crate::MANIFEST).to_string_lossy())
    );
    s
}

/// Submits every task that is not complete as one job array; returns the job, or None when
/// every task is complete.
pub fn submit(m: &Manifest, weft: &Path, o: &SubmitOptions) -> Result<Option<Job>> {
    let statuses = crate::status::all(m)?;
    let indices: Vec<usize> = m
        .tasks
        .iter()
        .zip(&statuses)
        .filter(|(_, s)| s.state.to_run())
        .map(|(t, _)| t.index)
        .collect();
    if indices.is_empty() {
        return Ok(None);
    }
    let dir = m.root.join("slurm");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join("wedge.sbatch");
    let text = script(m, weft, &indices, o);
    weft_exporters::write_atomically(&path, |w| std::io::Write::write_all(w, text.as_bytes()))?;
    let out = Command::new("sbatch")
        .arg("--parsable")
        .args(&o.extra)
        .arg(&path)
        .output()
        .context("cannot run sbatch (is Slurm installed here, and on the PATH?)")?;
    if !out.status.success() {
        bail!(
            "sbatch refused {}: {}",
            path.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    // `--parsable` prints `JOBID` or `JOBID;CLUSTER`.
    let stdout = String::from_utf8_lossy(&out.stdout);
    let job_id = stdout.trim().split(';').next().unwrap_or("").to_string();
    if job_id.is_empty() {
        bail!("sbatch printed no job id for {}", path.display());
    }
    let job = Job {
        job_id,
        tasks: indices,
    };
    let mut all = jobs(m);
    all.push(job.clone());
    let text = serde_json::to_string_pretty(&all)?;
    weft_exporters::write_atomically(&jobs_path(m), |w| {
        std::io::Write::write_all(w, text.as_bytes())
    })?;
    Ok(Some(job))
}

/// The Slurm state (`PENDING`, `RUNNING`, … with the reason of a pending one) of each wedge
/// task still queued, from `squeue`; empty where there is no Slurm or no job.
pub fn queue(m: &Manifest) -> HashMap<usize, String> {
    let jobs = jobs(m);
    let mut states = HashMap::new();
    if jobs.is_empty() {
        return states;
    }
    let ids: Vec<&str> = jobs.iter().map(|j| j.job_id.as_str()).collect();
    let Ok(out) = Command::new("squeue")
        .args(["-h", "-r", "-o", "%i|%K|%T|%r", "-j", &ids.join(",")])
        .output()
    else {
        return states;
    };
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let f: Vec<&str> = line.split('|').collect();
        if f.len() < 4 {
            continue;
        }
        if let Ok(index) = f[1].trim().parse::<usize>() {
            let state = match f[2].trim() {
                "PENDING" => format!("PENDING: {}", f[3].trim()),
                s => s.to_string(),
            };
            states.insert(index, state);
        }
    }
    states
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_indices_are_written_as_ranges() {
        assert_eq!(ranges(&[0, 1, 2, 3]), "0-3");
        assert_eq!(ranges(&[0, 2, 3, 4, 9]), "0,2-4,9");
        assert_eq!(ranges(&[5]), "5");
    }
}
