//! Where inner runs execute (`outer.executor`). Every phase of `derl run`
//! (the race, the final protocol) hands its jobs to an [`Executor`] and
//! gets one [`InnerRecord`] per job back, each already written to its run
//! directory's `result.json`, whichever executor ran it:
//!
//! - [`Executor::Local`]: `outer.workers` threads of this process
//!   ([`exec::run_jobs`]); a built-in run trains in-process, an external
//!   trainer runs as a child process ([`external`]);
//! - [`Executor::Ray`]: one Ray task per job ([`ray`]); a built-in run is the
//!   command `derl inner-run` ([`worker`]), an external trainer its command.
//!
//! Failures mean the same everywhere: a run that fails, times out or leaves
//! no result scores 0 with its reason; only losing the executor itself (the
//! cluster unreachable) stops the outer run, which then resumes.

use std::path::Path;

use anyhow::{Context, Result};

use super::config::{Executor as Kind, RunConfig};
use super::exec::{self, Event, InnerRecord, Job, RESULT_FILE, Status};
use super::ray::{self, RayOptions, Report};
use super::task::{Outcome, Task};
use super::{external, fsx, worker};

/// Where inner runs execute.
#[derive(Debug, Clone, PartialEq)]
pub enum Executor {
    /// Threads of this process, this many at once.
    Local {
        /// Inner runs at once.
        workers: usize,
    },
    /// Tasks on a Ray cluster.
    Ray(RayOptions),
}

impl Executor {
    /// The executor `cfg` asks for; `dir` is the run directory.
    pub fn of(cfg: &RunConfig, dir: &Path) -> Executor {
        match cfg.outer.executor {
            Kind::Local => Executor::Local {
                workers: cfg.workers(),
            },
            Kind::Ray => Executor::Ray(RayOptions {
                address: cfg.outer.ray_address.clone().unwrap_or_default(),
                num_cpus: cfg.outer.ray_num_cpus,
                num_gpus: cfg.outer.ray_num_gpus,
                python: RayOptions::python(&cfg.outer.ray_python),
                log: dir.join(ray::DRIVER_LOG),
            }),
        }
    }

    /// Runs `jobs`, each capped at `limit_s` (0 = none), calling `on_event`
    /// as they start and finish. Records in job order.
    pub fn execute(
        &self,
        jobs: &[Job],
        limit_s: f64,
        on_event: impl FnMut(Event),
    ) -> Result<Vec<InnerRecord>> {
        match self {
            Executor::Local { workers } => Ok(exec::run_jobs(
                jobs,
                *workers,
                limit_s,
                None,
                &crate::train::train,
                on_event,
            )),
            Executor::Ray(opts) => on_ray(jobs, opts, limit_s, on_event),
        }
    }
}

/// `job` as a command: its external trainer, or the built-in run as
/// `derl inner-run` of the binary at `exe`.
pub fn task(job: &Job, exe: &Path, limit_s: f64) -> Result<Task, String> {
    if job.cfg.command.is_empty() {
        worker::task(job, exe, limit_s)
    } else {
        external::task(job, limit_s)
    }
}

/// The record of `job`'s command, which ended with `outcome`.
pub fn record(job: &Job, outcome: &Outcome, limit_s: f64) -> InnerRecord {
    if job.cfg.command.is_empty() {
        worker::record(outcome, job, limit_s)
    } else {
        external::record(outcome, job, limit_s)
    }
}

fn on_ray(
    jobs: &[Job],
    opts: &RayOptions,
    limit_s: f64,
    mut on_event: impl FnMut(Event),
) -> Result<Vec<InnerRecord>> {
    let exe = std::env::current_exe().context("locating the derl binary for `derl inner-run`")?;
    let mut out: Vec<Option<InnerRecord>> = vec![None; jobs.len()];
    let mut finish = |i: usize, rec: InnerRecord, on_event: &mut dyn FnMut(Event)| {
        // Persist before reporting, as the local executor does.
        let _ = fsx::write_json(&jobs[i].out.join(RESULT_FILE), &rec);
        out[i] = Some(rec.clone());
        on_event(Event::Finished(i, rec));
    };
    let mut tasks = Vec::new();
    let mut job_of = Vec::new();
    for (i, job) in jobs.iter().enumerate() {
        match task(job, &exe, limit_s) {
            Ok(t) => {
                tasks.push(t);
                job_of.push(i);
            }
            Err(e) => finish(
                i,
                InnerRecord::failed(Status::Failed, e, 0.0),
                &mut on_event,
            ),
        }
    }
    ray::run_tasks(&tasks, opts, |report| match report {
        Report::Connected(cluster) => {
            on_event(Event::Cluster(cluster));
            for &i in &job_of {
                on_event(Event::Started(i));
            }
        }
        Report::Finished(k, outcome) => {
            let i = job_of[k];
            finish(i, record(&jobs[i], &outcome, limit_s), &mut on_event);
        }
    })?;
    Ok(out
        .into_iter()
        .map(|r| r.unwrap_or_else(|| InnerRecord::failed(Status::Failed, "not run".into(), 0.0)))
        .collect())
}
