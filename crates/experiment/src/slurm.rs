//! The SLURM executor's scripts: one sbatch job array per stage of the manifest
//! (`--array=FIRST-LAST%K`, each task `mad sweep run-one MANIFEST` with its index from
//! `SLURM_ARRAY_TASK_ID`), each stage after the previous one (`--dependency=afterok`),
//! and an aggregation job after the last.
//!
//! A manifest of one stage (independent runs) is one array `--array=0-(N-1)%K` and the
//! aggregation job, as the issue describes. Runs that read other runs' outputs (collect →
//! φ → ρ → evaluation) need their stage order; a job array has no per-task dependencies
//! beyond `aftercorr` (task i after task i of another array), which does not express
//! "after runs 3 and 7", so stages are the arrays. `--kill-on-invalid-dep=yes` makes a
//! failed stage cancel what waits for it instead of leaving it pending forever. A task
//! stopped by SIGINT (its time limit near) requeues itself rather than fail its stage.
//!
//! This module only writes text; submitting (`sbatch --parsable`) is the caller's.

use super::manifest::Manifest;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// How the jobs are submitted.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmOptions {
    /// The `mad` binary the jobs run (an absolute path on the cluster's shared disk).
    pub mad: PathBuf,
    /// The manifest file, absolute.
    pub manifest: PathBuf,
    /// At most this many tasks of one array at once (`%K`); all of them when `None`.
    pub max_parallel: Option<usize>,
    /// The partition, if not the cluster's default.
    pub partition: Option<String>,
    /// CPUs per task.
    pub cpus_per_task: usize,
    /// The job name prefix.
    pub job_name: String,
    /// Each task's time limit (`--time`, SLURM's formats: `90`, `1:30:00`, `1-00:00:00`).
    /// With one, SLURM sends the task's shell SIGINT [`STOP_GRACE_SECS`] before the limit
    /// (`--signal=B:INT@…`); it passes it on to `mad`, whose trainer saves a checkpoint,
    /// and requeues the task, which continues the run.
    pub time: Option<String>,
}

/// Seconds before a task's time limit at which SLURM asks it to stop.
pub const STOP_GRACE_SECS: u32 = 120;

/// A stage task's commands. `mad` runs as a child of the batch shell, which passes a
/// SIGINT on to it (SLURM's `--signal=B:INT`, or `scancel --signal=INT --batch`). A run
/// stopped so exits 130 with a checkpoint; the task then puts itself back into the queue
/// (`scontrol requeue`), so the next stage's `afterok` keeps waiting and the requeued
/// task continues the run, instead of ending FAILED and cancelling every later stage.
/// (A non-interactive shell starts `&` children with SIGINT ignored; `run-one` installs
/// its own handler, so the forwarded signal reaches it, while a collect or an evaluation
/// run, which has no stop point, finishes and exits 0.)
const STAGE_BODY: &str = r#"set -uo pipefail
{mad} sweep run-one {manifest} --index "$SLURM_ARRAY_TASK_ID" &
run=$!
trap 'kill -INT "$run" 2>/dev/null' INT
rc=0
wait "$run" || rc=$?
# A trapped signal ends `wait` early: wait again, for mad's own exit status.
while kill -0 "$run" 2>/dev/null; do rc=0; wait "$run" || rc=$?; done
if [ "$rc" = 130 ]; then
  echo "run $SLURM_ARRAY_TASK_ID stopped with a checkpoint; requeueing job $SLURM_JOB_ID to continue it"
  scontrol requeue "$SLURM_JOB_ID" || exit 130
  exit 0
fi
exit "$rc"
"#;

impl SlurmOptions {
    /// Refuse any value that would reach an `#SBATCH` line and could end it or change its
    /// meaning: a time limit that is not one of SLURM's formats (digits, `:` and one `-`),
    /// a partition outside SLURM's names (`[A-Za-z0-9_.-]`, `,` between several), a job
    /// name outside `[A-Za-z0-9_.-]`. A newline there would start a line of its own
    /// (`#SBATCH --wrap=...`). Each error names its setting (`time`, `partition`,
    /// `job_name`).
    pub fn validate(&self) -> mad::error::Result<()> {
        use mad::error::MadError;
        if let Some(t) = &self.time {
            let ok = !t.is_empty()
                && t.chars()
                    .all(|c| c.is_ascii_digit() || c == ':' || c == '-')
                && t.matches('-').count() <= 1
                && t.matches(':').count() <= 2
                && t.chars().next().is_some_and(|c| c.is_ascii_digit())
                && t.chars().last().is_some_and(|c| c.is_ascii_digit());
            if !ok {
                return Err(MadError::setting(
                    "time",
                    format!(
                        "{} is no SLURM time limit (minutes, or [D-]HH:MM:SS, e.g. 90, 1:30:00 or 1-00:00:00)",
                        shown(t)
                    ),
                ));
            }
        }
        if let Some(p) = &self.partition {
            let name = |n: &str| !n.is_empty() && n.chars().all(name_char);
            if !p.split(',').all(name) {
                return Err(MadError::setting(
                    "partition",
                    format!(
                        "{} is no SLURM partition name (letters, digits, `_`, `.` and `-`; several separated by `,`)",
                        shown(p)
                    ),
                ));
            }
        }
        if self.job_name.is_empty() || !self.job_name.chars().all(name_char) {
            return Err(MadError::setting(
                "job_name",
                format!(
                    "{} is no job name for an `#SBATCH` line (letters, digits, `_`, `.` and `-`)",
                    shown(&self.job_name)
                ),
            ));
        }
        Ok(())
    }
}

/// A character of a partition or job name.
fn name_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-')
}

/// A value as a message shows it: quoted, its control characters escaped.
fn shown(v: &str) -> String {
    format!("{v:?}")
}

/// Refuse a path that an `#SBATCH` line cannot hold as one word: sbatch reads its options
/// word by word, so whitespace would split it, a newline would start a line of its own,
/// and `%` is SLURM's pattern character (`%A`, `%a`, `%j`). Allowed: letters, digits and
/// `/ . _ - + , = @ ~ :`.
fn check_sbatch_path(what: &str, path: &Path) -> mad::error::Result<()> {
    let ok = path.to_str().is_some_and(|s| {
        !s.is_empty()
            && s.chars().all(|c| {
                c.is_ascii_alphanumeric()
                    || matches!(c, '/' | '.' | '_' | '-' | '+' | ',' | '=' | '@' | '~' | ':')
            })
    });
    if ok {
        return Ok(());
    }
    Err(mad::error::MadError::input(
        format!("{what} {}", shown(&path.to_string_lossy())),
        "cannot be written into an `#SBATCH --output` line: it may hold only letters, digits and `/ . _ - + , = @ ~ :` (no whitespace, control characters or `%`); move the sweep to such a path",
    ))
}

/// One sbatch script to submit.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmScript {
    /// File name inside the sweep's `slurm/` directory.
    pub file: String,
    /// The script.
    pub text: String,
    /// Whether it waits for the script before it (`afterok`).
    pub after_previous: bool,
}

/// Every script, in submission order, and the shell lines that submit them by hand.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmPlan {
    /// The stage arrays, then the aggregation job.
    pub scripts: Vec<SlurmScript>,
    /// `submit.sh`: the same submissions as a shell script, for a cluster where the
    /// sweep is launched by hand.
    pub submit_sh: String,
}

/// The directory of a sweep's SLURM scripts and job logs.
pub fn slurm_dir(root: &Path) -> PathBuf {
    root.join("slurm")
}

fn quote(p: &Path) -> String {
    let s = p.to_string_lossy();
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn header(o: &SlurmOptions, name: &str, log: &Path) -> String {
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(s, "#SBATCH --job-name={}-{name}", o.job_name);
    let _ = writeln!(s, "#SBATCH --output={}", log.display());
    let _ = writeln!(s, "#SBATCH --cpus-per-task={}", o.cpus_per_task);
    let _ = writeln!(s, "#SBATCH --ntasks=1");
    let _ = writeln!(s, "#SBATCH --kill-on-invalid-dep=yes");
    if let Some(p) = &o.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    // A requeued task appends to its log rather than truncate the stopped attempt's.
    let _ = writeln!(s, "#SBATCH --requeue");
    let _ = writeln!(s, "#SBATCH --open-mode=append");
    if let Some(t) = &o.time {
        let _ = writeln!(s, "#SBATCH --time={t}");
        let _ = writeln!(s, "#SBATCH --signal=B:INT@{STOP_GRACE_SECS}");
    }
    s
}

/// The scripts for `manifest`, once every value they write into an `#SBATCH` line is
/// checked ([`SlurmOptions::validate`], and the sweep directory the job logs go to).
pub fn plan<T>(manifest: &Manifest<T>, o: &SlurmOptions) -> mad::error::Result<SlurmPlan> {
    o.validate()?;
    let dir = slurm_dir(&manifest.root);
    check_sbatch_path("the sweep directory", &manifest.root)?;
    let mut scripts = Vec::new();
    for (k, (first, last)) in manifest.stages().into_iter().enumerate() {
        let mut text = header(o, &format!("stage{k}"), &dir.join("%A_%a.out"));
        let _ = write!(text, "#SBATCH --array={first}-{last}");
        if let Some(m) = o.max_parallel {
            let _ = write!(text, "%{m}");
        }
        text.push('\n');
        let _ = writeln!(
            text,
            "# Runs {first} to {last} of the manifest; each task is idempotent (a finished run is skipped), so requeues are safe."
        );
        let _ = write!(
            text,
            "{}",
            STAGE_BODY
                .replace("{mad}", &quote(&o.mad))
                .replace("{manifest}", &quote(&o.manifest))
        );
        scripts.push(SlurmScript {
            file: format!("stage-{k}.sbatch"),
            text,
            after_previous: k > 0,
        });
    }
    let mut text = header(o, "aggregate", &dir.join("aggregate-%j.out"));
    text.push_str("set -euo pipefail\n");
    let _ = writeln!(
        text,
        "exec {} sweep aggregate {}",
        quote(&o.mad),
        quote(&o.manifest)
    );
    scripts.push(SlurmScript {
        file: "aggregate.sbatch".into(),
        text,
        after_previous: !scripts.is_empty(),
    });

    let mut submit = String::from(
        "#!/bin/bash\n# Submit the sweep: each stage after the previous one, the aggregation last.\nset -euo pipefail\ncd \"$(dirname \"$0\")\"\n",
    );
    for (k, s) in scripts.iter().enumerate() {
        let dep = if s.after_previous {
            format!(" --dependency=afterok:$job{}", k - 1)
        } else {
            String::new()
        };
        let _ = writeln!(
            submit,
            "job{k}=$(sbatch --parsable{dep} {} | cut -d';' -f1)",
            s.file
        );
        let _ = writeln!(submit, "echo \"{}: job $job{k}\"", s.file);
    }
    Ok(SlurmPlan {
        scripts,
        submit_sh: submit,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::manifest::ManifestBuilder;

    fn options() -> SlurmOptions {
        SlurmOptions {
            mad: "/opt/mad/bin/mad".into(),
            manifest: "/scratch/sweep/manifest.jsonl".into(),
            max_parallel: Some(4),
            partition: Some("cpu".into()),
            cpus_per_task: 1,
            job_name: "mad".into(),
            time: None,
        }
    }

    #[test]
    fn one_stage_is_one_array_of_every_run_and_an_aggregation_after_it() {
        let mut b = ManifestBuilder::new();
        for i in 0..10 {
            b.add(format!("r{i}"), &[], ());
        }
        let m = b.build("/scratch/sweep").unwrap();
        let p = plan(&m, &options()).unwrap();
        assert_eq!(p.scripts.len(), 2);
        let array = &p.scripts[0].text;
        assert!(array.contains("#SBATCH --array=0-9%4\n"), "{array}");
        assert!(array.contains("#SBATCH --partition=cpu\n"));
        assert!(array.contains(
            "\n'/opt/mad/bin/mad' sweep run-one '/scratch/sweep/manifest.jsonl' --index \"$SLURM_ARRAY_TASK_ID\" &\n"
        ));
        assert!(
            array.contains("scontrol requeue \"$SLURM_JOB_ID\""),
            "{array}"
        );
        assert!(array.contains("#SBATCH --output=/scratch/sweep/slurm/%A_%a.out"));
        assert!(!p.scripts[0].after_previous && p.scripts[1].after_previous);
        assert!(p.scripts[1]
            .text
            .contains("sweep aggregate '/scratch/sweep/manifest.jsonl'"));
        assert!(p
            .submit_sh
            .contains("job1=$(sbatch --parsable --dependency=afterok:$job0 aggregate.sbatch"));
    }

    #[test]
    fn stages_become_chained_arrays_of_their_index_ranges() {
        let mut b = ManifestBuilder::new();
        let a = b.add("a", &[], ());
        let c = b.add("c", &[], ());
        b.add("a-phi", &[a], ());
        b.add("c-phi", &[c], ());
        let m = b.build("/s").unwrap();
        let mut o = options();
        o.max_parallel = None;
        o.partition = None;
        let p = plan(&m, &o).unwrap();
        assert_eq!(p.scripts.len(), 3);
        assert!(p.scripts[0].text.contains("#SBATCH --array=0-1\n"));
        assert!(p.scripts[1].text.contains("#SBATCH --array=2-3\n"));
        assert!(!p.scripts[0].text.contains("--partition"));
        assert!(p
            .submit_sh
            .contains("job1=$(sbatch --parsable --dependency=afterok:$job0 stage-1.sbatch"));
    }

    #[test]
    fn a_partition_with_a_newline_is_refused_and_no_sbatch_line_takes_a_control_character() {
        let mut b = ManifestBuilder::new();
        b.add("a", &[], ());
        let m = b.build("/scratch/sweep").unwrap();
        let mut o = options();
        for bad in [
            "cpu\n#SBATCH --wrap=touch /tmp/pwned",
            "cpu\r",
            "cpu gpu",
            "",
            "cpu,",
            "cpu;rm",
            "cpu\u{7f}",
        ] {
            o.partition = Some(bad.into());
            let e = plan(&m, &o).unwrap_err().to_string();
            assert!(
                e.contains("`partition`") && !e.contains('\n'),
                "{bad:?}: {e}"
            );
        }
        for good in ["cpu", "gpu-a100", "short,long", "p_1.x"] {
            o.partition = Some(good.into());
            let p = plan(&m, &o).unwrap();
            assert!(p.scripts[0]
                .text
                .contains(&format!("#SBATCH --partition={good}\n")));
        }
        o.partition = None;
        o.job_name = "mad\n#SBATCH --x".into();
        let e = plan(&m, &o).unwrap_err().to_string();
        assert!(e.contains("`job_name`"), "{e}");
        // The log directory is written into `#SBATCH --output=` too.
        o.job_name = "mad".into();
        for root in ["/scratch/new\nline", "/scratch/with space", "/scratch/100%"] {
            let mut b = ManifestBuilder::new();
            b.add("a", &[], ());
            let m = b.build(root).unwrap();
            let e = plan(&m, &o).unwrap_err().to_string();
            assert!(e.contains("the sweep directory"), "{root:?}: {e}");
        }
        // Every line of a valid plan is a line: no value brought a control character.
        let p = plan(&m, &options()).unwrap();
        for script in &p.scripts {
            assert!(!script.text.chars().any(|c| c.is_control() && c != '\n'));
        }
    }

    #[test]
    fn a_time_limit_asks_the_task_to_stop_before_it_and_bad_limits_are_refused() {
        let root = std::env::temp_dir().join("mad-slurm-time");
        let mut b = crate::manifest::ManifestBuilder::new();
        b.add("a", &[], 0u8);
        let m = b.build(&root).unwrap();
        let mut o = options();
        o.time = Some("1:30:00".into());
        o.validate().unwrap();
        let p = plan(&m, &o).unwrap();
        let array = &p.scripts[0].text;
        assert!(array.contains("#SBATCH --time=1:30:00\n"), "{array}");
        assert!(array.contains("#SBATCH --signal=B:INT@120\n"), "{array}");
        assert!(
            array.contains("trap 'kill -INT \"$run\"") && array.contains("#SBATCH --requeue\n"),
            "the shell passes the signal on to mad and may requeue the task"
        );
        assert!(!plan(&m, &options()).unwrap().scripts[0]
            .text
            .contains("--signal"));
        for bad in ["", "1h", "1:30:00\n#SBATCH --x", "-5", "1-2-3", "1:2:3:4"] {
            o.time = Some(bad.into());
            assert!(o.validate().is_err(), "{bad:?}");
        }
        for good in ["90", "30:00", "1-00:00:00", "2-12"] {
            o.time = Some(good.into());
            assert!(o.validate().is_ok(), "{good:?}");
        }
    }
}
