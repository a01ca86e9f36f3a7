//! The flags every command that writes a run directory shares, and the hints the CLI adds
//! to the library's errors (the library's messages never name flags or commands).

use clap::Args;
use mad::embedding::eval::Reference;
use mad::run::{Existing, RunDir};
use mad::seed::{stream, Stream};
use mad::MadError;
use mad_envs::oracle::cells::{parse_cells, Discretization};
use mad_envs::oracle::GroundTruth;
use mad_envs::EnvId;
use std::path::Path;

/// What to do with an output directory that already holds a run.
#[derive(Debug, Clone, Copy, Args)]
pub struct ExistingArgs {
    /// Continue the run in the output directory from its latest checkpoint.
    #[arg(long, conflicts_with = "overwrite")]
    pub resume: bool,
    /// Replace what the output directory holds (only once the new run finishes).
    #[arg(long)]
    pub overwrite: bool,
}

impl ExistingArgs {
    /// Open `dir` for a training run under these flags. Ctrl-C stops it at its next stop
    /// point (`crate::interrupt`): with a checkpoint that `--resume` continues, or, with
    /// `--overwrite`, whose run writes into a staging directory that no `--resume` finds,
    /// by removing that staging directory, so the old contents stay whole and nothing is
    /// left beside them (`MadError::StoppedOverwrite`). (Without the flag, Ctrl-C killed an
    /// overwriting run outright and left its staging directory behind.)
    pub fn open(&self, dir: &Path) -> anyhow::Result<RunDir> {
        let run = output_dir(dir, self.resume, self.overwrite)?;
        Ok(run.with_stop(crate::interrupt::flag()))
    }
}

/// How long a goal-reaching evaluation runs, per policy.
#[derive(Debug, Clone, Copy, Args)]
pub struct BudgetArgs {
    /// Number of episodes (default: 100).
    #[arg(long, conflicts_with = "env_steps")]
    pub episodes: Option<usize>,
    /// Budget of environment steps (the paper: 100 000); the last episode finishes.
    #[arg(long)]
    pub env_steps: Option<usize>,
}

impl BudgetArgs {
    /// The budget, checked.
    pub fn budget(&self) -> anyhow::Result<mad::eval::Budget> {
        use mad::eval::Budget;
        let budget = match (self.episodes, self.env_steps) {
            (Some(n), None) => Budget::Episodes(n),
            (None, Some(t)) => Budget::EnvSteps(t),
            (None, None) => Budget::Episodes(100),
            (Some(_), Some(_)) => unreachable!("clap rejects both"),
        };
        budget.validate()?;
        Ok(budget)
    }
}

/// Create the folder an `--out` file goes into when it does not exist yet (`mad collect
/// --out runs/mc.npz` in a fresh checkout), naming it if that fails.
pub fn out_file_parent(path: &Path) -> anyhow::Result<()> {
    use anyhow::Context as _;
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() && !dir.exists() => std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the folder `{}` for --out", dir.display())),
        _ => Ok(()),
    }
}

/// Refuse to replace an existing `--out` file unless `overwrite` (a dataset or array
/// that took an hour to make is not lost to a repeated command line).
pub fn refuse_existing_out(path: &Path, overwrite: bool) -> anyhow::Result<()> {
    anyhow::ensure!(
        overwrite || !path.exists(),
        "--out {} already exists; pass --overwrite to replace it, or choose another --out",
        path.display()
    );
    Ok(())
}

/// Where a command's settings came from, so that an invalid one is named as the user
/// gave it: by the flag they typed, or by its name and the `--config` file.
#[derive(Debug, Default)]
pub struct SettingSources<'a> {
    /// The settings set by typed flags: the setting's name in the config (a prefix of
    /// the library's name for it: `shaping` covers `shaping.phi`) and the flag as typed.
    pub flags: Vec<(&'static str, String)>,
    /// The `--config` file, if any.
    pub config: Option<&'a Path>,
}

impl SettingSources<'_> {
    /// `result` (a settings type's `validate`), with an invalid setting named by its
    /// source: `--env-steps 0: ...` when a flag set it, `` `schedule.steps` (in
    /// cfg.json): ...`` when the config file did.
    pub fn check(&self, result: Result<(), MadError>) -> anyhow::Result<()> {
        result.map_err(|err| self.name(err))
    }

    /// `err`, an invalid setting named by its source as in [`SettingSources::check`];
    /// any other error as it is.
    pub fn name(&self, err: MadError) -> anyhow::Error {
        let MadError::InvalidSetting { setting, reason } = &err else {
            return err.into();
        };
        let covers = |prefix: &str| {
            setting == prefix
                || setting
                    .strip_prefix(prefix)
                    .is_some_and(|rest| rest.starts_with('.'))
        };
        if let Some((_, flag)) = self.flags.iter().find(|(p, _)| covers(p)) {
            return anyhow::anyhow!("invalid {flag} (setting `{setting}`): {reason}");
        }
        match self.config {
            Some(path) => anyhow::anyhow!(
                "invalid setting `{setting}` (in {}): {reason}",
                path.display()
            ),
            None => err.into(),
        }
    }
}

/// What the command that failed takes, so that a hint suggests only what it has.
#[derive(Debug, Clone, Copy, Default)]
pub struct Takes {
    /// `--config FILE` (settings merged over a preset).
    pub config: bool,
    /// `--resume`.
    pub resume: bool,
    /// `--overwrite`.
    pub overwrite: bool,
}

/// Open `dir` for a run: refuse one that holds something unless `resume` or `overwrite`.
pub fn output_dir(dir: &Path, resume: bool, overwrite: bool) -> Result<RunDir, MadError> {
    let existing = match (resume, overwrite) {
        (true, _) => Existing::Resume,
        (false, true) => Existing::Overwrite,
        (false, false) => Existing::Refuse,
    };
    RunDir::open(dir, existing)
}

/// What the user can do about `err`, if the CLI knows better than the library; only
/// flags the failed command `takes` are suggested.
pub fn hint(err: &anyhow::Error, takes: Takes) -> Option<String> {
    let mad = err.chain().find_map(|e| e.downcast_ref::<MadError>())?;
    Some(match mad {
        MadError::OutputExists { .. } => match (takes.resume, takes.overwrite) {
            (true, true) => {
                "pass --resume to continue it or --overwrite to replace it, or choose another --out".into()
            }
            (false, true) => "pass --overwrite to replace it, or choose another --out".into(),
            _ => "choose another --out".into(),
        },
        MadError::NoCheckpoint { .. } => "start the run without --resume".into(),
        MadError::StoppedOverwrite { .. } => {
            "run the same command again to replace it (--overwrite starts over)".into()
        }
        MadError::Interrupted { .. } => {
            "a training command continues it with the same arguments and --resume; a sweep's run continues when the sweep runs again"
                .into()
        }
        MadError::CheckpointMismatch { .. } if takes.overwrite => {
            "resume with the seed, settings and inputs (data, embedding) of the run's config.json, or start over with --overwrite"
                .into()
        }
        MadError::AlreadyFinished { .. } => {
            if takes.overwrite {
                "start over with --overwrite, or choose another --out".into()
            } else {
                "choose another --out".into()
            }
        }
        MadError::NoModel { kind, .. } => match *kind {
            "embedding" => "train one with `mad embed train --data FILE --out DIR`".into(),
            "dynamics" => {
                "train one with `mad dynamics train --data FILE --embedding DIR --out DIR`".into()
            }
            "agent" => "train one with `mad agent train --algo ddqn --env ID --out DIR`".into(),
            _ => return None,
        },
        MadError::Diverged { .. } if takes.config && takes.overwrite => {
            "change the setting in a --config FILE (e.g. {\"optimizer\": {\"lr\": 0.0005}}) and start over with --overwrite; resuming with the same settings diverges again"
                .into()
        }
        MadError::InvalidSetting { .. } if takes.config => {
            "a run's config.json shows every setting and its value; change one with `--config FILE`".into()
        }
        _ => return None,
    })
}

/// The discretised ground truth of a continuous env (MountainCar-v0).
#[derive(Debug, Args)]
pub struct TruthArgs {
    /// MountainCar-v0: cells of the discretised MAD, position × velocity (NxM or N).
    #[arg(long, default_value = Discretization::DEFAULT_CELLS, value_parser = cells_arg)]
    pub cells: [usize; 2],
    /// MountainCar-v0: goal tolerance in cells (a pair is as far as the steps to any cell
    /// within this many cells of the goal's, per dimension).
    #[arg(long, default_value_t = Discretization::DEFAULT.tolerance)]
    pub goal_tolerance: usize,
}

fn cells_arg(s: &str) -> Result<[usize; 2], String> {
    parse_cells(s).map_err(|e| e.to_string())
}

impl TruthArgs {
    pub fn discretization(&self) -> Discretization {
        Discretization {
            cells: self.cells,
            tolerance: self.goal_tolerance,
        }
    }

    /// The states to compare on `env`: all of a finite env, the dataset's on a discretised
    /// one (which then needs `data`).
    pub fn reference(
        &self,
        env: &EnvId,
        data: Option<&mad::data::Dataset>,
        seed: u64,
    ) -> anyhow::Result<Reference> {
        if GroundTruth::discretizes(env) && data.is_none() {
            anyhow::bail!(
                "{env} has a continuous state space: its MAD is discretised and measured between a dataset's states; pass --data FILE (e.g. from `mad collect --env {env}`)"
            );
        }
        Ok(Reference::for_env(
            env,
            data,
            self.discretization(),
            &mut stream(seed, Stream::Eval),
        )?)
    }
}
