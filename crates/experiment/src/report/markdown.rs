//! `report.md`: the header (what ran, over which seeds), Table 1, Fig. 3 and Fig. 4 as
//! tables beside their figures, and the claims with their verdicts. A seed whose run gave
//! no value is named as missing in its cell.

use super::read::{Finished, PerSeed, Runs};
use super::verdict::{
    seed_list, ClaimRow, Verdict, MAX_SEEDS_FOR_SIGN_FLIP, MIN_SEEDS_FOR_VERDICT,
};
use crate::paper::{agent_names, PaperSettings, Protocol, SLIGHT};
use crate::stats::{self, mean, std};
use mad::data::authors;
use std::fmt::Write;

/// The report's text.
pub fn markdown(
    s: &PaperSettings,
    p: Protocol,
    finished: &Finished,
    runs: &Runs,
    claims: &[ClaimRow],
) -> String {
    let mut md = String::new();
    header(&mut md, s, p, finished);
    table_1(&mut md, p, runs);
    fig_3(&mut md, s, p, runs);
    fig_4(&mut md, s, p, runs);
    claims_table(&mut md, p, claims);
    md
}

/// `mean ± std; IQM [lo, hi]` over the seeds with a value, naming the seeds without one.
fn cell(per: &PerSeed, digits: usize) -> String {
    let v = per.present();
    let missing = per.missing();
    if v.is_empty() {
        return format!("missing ({})", seed_list(&missing));
    }
    let e = stats::iqm_ci(&v, 0);
    format!(
        "{:.d$} ± {:.d$}; IQM {:.d$} [{:.d$}, {:.d$}]{}",
        mean(&v),
        std(&v),
        e.value,
        e.lo,
        e.hi,
        missing_note(&missing),
        d = digits
    )
}

/// `mean ± std` (times `scale`, `unit` after the mean) over the seeds with a value, naming
/// the seeds without one; `missing (seeds …)` when no seed has one.
fn mean_std(per: &PerSeed, digits: usize, scale: f64, unit: &str) -> String {
    let v = per.present();
    let missing = per.missing();
    if v.is_empty() {
        return format!("missing ({})", seed_list(&missing));
    }
    format!(
        "{:.d$}{unit} ± {:.d$}{}",
        scale * mean(&v),
        scale * std(&v),
        missing_note(&missing),
        d = digits
    )
}

/// `; missing: seeds 3, 7`, or nothing when no seed is missing.
fn missing_note(missing: &[u64]) -> String {
    if missing.is_empty() {
        String::new()
    } else {
        format!("; missing: {}", seed_list(missing))
    }
}

/// The title, the subset and the data, a partial report's warning, and the sizes.
fn header(md: &mut String, s: &PaperSettings, p: Protocol, finished: &Finished) {
    let seeds = &finished.seeds;
    let w = s.smoothing;
    let _ = writeln!(
        md,
        "# The paper's experiments, reproduced {}{}\n",
        p.title(),
        if s.quick { " (quick look)" } else { "" }
    );
    if !s.envs.is_empty() {
        let _ = writeln!(
            md,
            "**A subset of the paper's envs: {}.** Claims about the other envs are not judged here.\n",
            s.envs.join(", ")
        );
    }
    if p == Protocol::Authors {
        let files: Vec<String> = s
            .classic()
            .map(|t| t.env)
            .chain(s.goal().map(|t| t.env))
            .map(|env| match authors::for_env(env) {
                Some(d) => format!("{env}: `{}`", d.name),
                None => format!("{env}: collected per seed (no committed file it can replay)"),
            })
            .collect();
        let _ = writeln!(
            md,
            "The offline methods and the shaped agents learn from the authors' committed datasets \
             (`data/authors/`, provenance in its README), the same file for every seed as the authors ran CartPole \
             (their Pendulum seeds each collected their own; the committed one serves every seed here): {}. \
             The plain agents are the same runs as under the collected protocol.\n",
            files.join("; ")
        );
    }
    if seeds.len() < s.seeds {
        let _ = writeln!(
            md,
            "**Partial report: {} of the suite's {} seeds.** The runs of the other seeds had not all finished \
             ({} runs left); every figure below is over the seeds named in the next line only.\n",
            seeds.len(),
            s.seeds,
            finished.unfinished_runs
        );
    }
    let _ = writeln!(
        md,
        "Steccanella & Jonsson, *State Representation Learning for Goal-Conditioned RL* (ECML-PKDD 2022). {} seed{} ({}); \
         φ {} steps and ρ {} (classic control: {} and {}), GCSL/GCSL-TVP {} steps; agents and classic-control evaluations {} env steps \
         (the paper's text says 200 000, the authors' scripts ran 100 000); goal-reaching evaluations {} env steps. \
         {} runs, {:.0} s of run time in total (one core each). Curves: mean ± std over seeds after a moving average \
         of {w} episodes; tables: mean ± std; IQM [95% CI] over seeds: the percentile bootstrap over seeds, {resamples} resamples \
         (Agarwal et al. 2021; one env at a time, so one stratum). A seed whose run gave no value is named as missing. \
         Every per-seed value, with the manifest run it comes from (`mad sweep run-one --index I` reruns it), is in `{values_file}`.\n",
        seeds.len(),
        if seeds.len() == 1 { "" } else { "s" },
        seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
        s.phi_steps,
        s.rho_steps,
        s.phi_steps_classic,
        s.rho_steps_classic,
        s.gcsl_steps,
        s.agent_env_steps,
        s.goal_env_steps,
        finished.runs,
        finished.run_secs,
        resamples = stats::BOOTSTRAP_RESAMPLES,
        values_file = p.values_file()
    );
}

/// Table 1: the paper's dataset figures beside ours, both readings.
fn table_1(md: &mut String, p: Protocol, runs: &Runs) {
    let _ = writeln!(md, "## Table 1: the classic-control datasets\n");
    let _ = writeln!(
        md,
        "The paper's Table 1 counts states per trajectory where the reward is ±1 per step (its CartPole +89.42 / +172 is the mean and \
         longest number of states; MountainCar's and Acrobot's −164.26 / −112 and −158.28 / −92 minus the mean and the fewest); its Pendulum \
         figures are returns. Both readings are here.\n"
    );
    let _ = writeln!(
        md,
        "| env | trajectories | data | paper: average / max | ours: average return (mean ± std over seeds) | ours: max return (over seeds) | ours: states per trajectory, mean / fewest / most | transitions (mean) |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for d in &runs.datasets {
        let t = d.task;
        let data = match p.authors_data(t.env) {
            Some(a) => format!("the authors' `{}`", a.name),
            None => format!("{} per seed", agent_names(t).0),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {data} | {:.2} / {:.2} | {} | {:.2} | {:.2} / {} / {} | {:.0} |",
            t.env,
            t.trajectories,
            t.paper_average,
            t.paper_max,
            mean_std(&d.average_return, 2, 1.0, ""),
            d.max_return,
            mean(&d.mean_states),
            if d.fewest_states.is_finite() {
                format!("{:.0}", d.fewest_states)
            } else {
                "–".into()
            },
            d.most_states,
            mean(&d.transitions)
        );
    }
}

/// Fig. 3: each method's final return and an agent's return over all episodes.
fn fig_3(md: &mut String, s: &PaperSettings, p: Protocol, runs: &Runs) {
    let _ = writeln!(md, "\n## Fig. 3: classic control\n");
    let _ = writeln!(
        md,
        "Total environment reward per episode against environment steps (the offline methods: steps of their evaluation with the env's fixed goal). \
         Final figures per seed: the agents' mean return over their last 100 episodes, and over all episodes (learning speed); \
         the offline methods' mean return over their evaluation.\n"
    );
    let _ = writeln!(
        md,
        "| env | method | final return: mean ± std; IQM [95% CI] | mean return over all episodes |\n| --- | --- | --- | --- |"
    );
    for r in &runs.classic {
        let all = match &r.all_episodes {
            None => String::new(),
            Some(all) => mean_std(all, 2, 1.0, ""),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {all} |",
            r.task.env,
            r.method,
            cell(&r.final_return, 2)
        );
    }
    for t in s.classic() {
        let _ = writeln!(
            md,
            "\n![{}](figures/{}fig3-{}.png)",
            t.env,
            p.figure_prefix(),
            t.env
        );
    }
}

/// Fig. 4: final distance, episode length and success per method.
fn fig_4(md: &mut String, s: &PaperSettings, p: Protocol, runs: &Runs) {
    let _ = writeln!(md, "\n## Fig. 4: goal reaching\n");
    if s.goal().next().is_none() {
        let _ = writeln!(
            md,
            "Not in this subset of envs: Fig. 4's are GridWorld-v1 and SawyerReachXYZ-v0."
        );
    } else {
        let _ = writeln!(
            md,
            "A new goal each episode; final distance to the goal (GridWorld-v1: the exact MAD in steps, half a coordinate unit each; Sawyer: metres) and episode length. \
             Per seed: the mean over the evaluation's episodes.\n"
        );
        let _ = writeln!(
            md,
            "| env | method | final distance: mean ± std; IQM [95% CI] | episode length: mean ± std; IQM [95% CI] | success |\n| --- | --- | --- | --- | --- |"
        );
    }
    for r in &runs.goal {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} |",
            r.task.env,
            r.method,
            cell(&r.distance, if r.task.distance_unit == "m" { 4 } else { 2 }),
            cell(&r.length, 2),
            mean_std(&r.success, 1, 100.0, "%")
        );
    }
    for t in s.goal() {
        let _ = writeln!(
            md,
            "\n![{e} distance](figures/{f}fig4-{e}-distance.png) ![{e} length](figures/{f}fig4-{e}-length.png)",
            e = t.env,
            f = p.figure_prefix()
        );
    }
}

/// The claims: how they are judged, the table and the count of each verdict.
fn claims_table(md: &mut String, p: Protocol, claims: &[ClaimRow]) {
    let _ = writeln!(md, "\n## The paper's claims\n");
    let _ = writeln!(
        md,
        "Each claim is judged from the 95% bootstrap CI of the seed-by-seed difference, over the seeds where both sides have a value (the same seed gives both sides the same data, starts and goals): \
         *better* — reproduced when the CI lies above 0, not reproduced when it lies below; *not worse* (≥, does not hurt) — reproduced when the CI lies \
         above −m, not when below −m; *similar* — reproduced when the CI lies within ±m, not when entirely outside; m is 5% of the reference's mean; \
         *slightly better* — reproduced when the CI lies within (0, s], not when below 0 or entirely above s, with s {slight:.0}% of the larger mean. \
         Anything else is inconclusive. A claim measured on fewer than {MIN_SEEDS_FOR_VERDICT} paired seeds gets no verdict (*too few seeds*): \
         with 3 seeds the percentile bootstrap's 95% interval is the values' range, so \"reproduced\" would only mean that the signs agree. \
         At up to {MAX_SEEDS_FOR_SIGN_FLIP} paired seeds each claim also gives the two-sided p-value of the paired sign-flip permutation test of \
         \"no difference\", enumerated exactly over the 2^n sign patterns (its smallest possible value is 2/2^n: 0.063 at 5 seeds, 0.002 at 10). \
         The per-seed differences are rows of `{values_file}`.\n",
        slight = 100.0 * SLIGHT,
        values_file = p.values_file()
    );
    let _ = writeln!(
        md,
        "| claim | measured (ours; 95% CI) | verdict |\n| --- | --- | --- |"
    );
    for c in claims {
        let _ = writeln!(
            md,
            "| {} | {} | {} |",
            c.claim,
            c.measured,
            c.verdict.text()
        );
    }
    let count = |v: Verdict| claims.iter().filter(|c| c.verdict == v).count();
    let _ = writeln!(
        md,
        "\n{} claim{}: {} reproduced, {} not reproduced, {} inconclusive{}.",
        claims.len(),
        if claims.len() == 1 { "" } else { "s" },
        count(Verdict::Reproduced),
        count(Verdict::NotReproduced),
        count(Verdict::Inconclusive),
        match count(Verdict::TooFewSeeds) {
            0 => String::new(),
            n => format!(", {n} on too few seeds"),
        }
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::read::GoalRuns;
    use std::collections::BTreeMap;

    fn per_seed(values: &[(u64, f64)]) -> PerSeed {
        PerSeed {
            values: values.iter().copied().collect(),
        }
    }

    /// GridWorld-v1 alone over seeds 0 and 1: Plan-Dist's seed 1 evaluation wrote no
    /// episode for the length (but one for the distance), GCSL's no distance at all.
    fn gridworld() -> (PaperSettings, Runs, Vec<ClaimRow>) {
        let s = PaperSettings {
            envs: vec!["GridWorld-v1".into()],
            ..PaperSettings::quick(2)
        };
        let task = s.goal().next().unwrap();
        let goal = |method, distance, length, success| GoalRuns {
            task,
            method,
            distance,
            length,
            success,
            distance_curves: Vec::new(),
            length_curves: Vec::new(),
            run_dirs: BTreeMap::new(),
        };
        let runs = Runs {
            datasets: Vec::new(),
            classic: Vec::new(),
            goal: vec![
                goal(
                    "Plan-Dist",
                    per_seed(&[(0, 2.0), (1, 4.0)]),
                    per_seed(&[(0, 10.0), (1, f64::NAN)]),
                    per_seed(&[(0, 1.0), (1, 0.0)]),
                ),
                goal(
                    "GCSL",
                    per_seed(&[(0, f64::NAN), (1, f64::NAN)]),
                    per_seed(&[(0, 20.0), (1, 30.0)]),
                    per_seed(&[(0, f64::NAN), (1, f64::NAN)]),
                ),
            ],
        };
        let claims = vec![ClaimRow {
            claim: "GridWorld-v1: Plan-Dist takes shorter paths than GCSL".into(),
            measured: "10.000 vs 25.000 steps".into(),
            verdict: Verdict::NotReproduced,
            env: "GridWorld-v1".into(),
            difference: "GCSL − Plan-Dist".into(),
            differences: per_seed(&[(0, 10.0)]),
        }];
        (s, runs, claims)
    }

    fn finished(seeds: &[u64], unfinished_runs: usize) -> Finished {
        Finished {
            seeds: seeds.to_vec(),
            unfinished_runs,
            runs: 12,
            run_secs: 34.4,
        }
    }

    fn line<'a>(md: &'a str, start: &str) -> &'a str {
        md.lines()
            .find(|l| l.starts_with(start))
            .unwrap_or_else(|| panic!("no line `{start}` in\n{md}"))
    }

    #[test]
    fn the_tables_hold_each_methods_cells_and_show_a_missing_value_as_missing() {
        let (s, runs, claims) = gridworld();
        let md = markdown(
            &s,
            Protocol::Collected,
            &finished(&[0, 1], 0),
            &runs,
            &claims,
        );
        // Two seeds of 2 and 4: mean 3 ± 1; the IQM of two values is their mean, and the
        // bootstrap's resamples range from both 2 to both 4.
        assert_eq!(
            line(&md, "| GridWorld-v1 | Plan-Dist |"),
            "| GridWorld-v1 | Plan-Dist | 3.00 ± 1.00; IQM 3.00 [2.00, 4.00] | 10.00 ± 0.00; IQM 10.00 [10.00, 10.00]; missing: seed 1 | 50.0% ± 50.0 |"
        );
        assert!(
            line(&md, "| GridWorld-v1 | GCSL |").starts_with(
                "| GridWorld-v1 | GCSL | missing (seeds 0, 1) | 25.00 ± 5.00; IQM 25.00 ["
            ),
            "{md}"
        );
        // A success rate no seed has is missing, not 0 %.
        assert!(
            line(&md, "| GridWorld-v1 | GCSL |").ends_with("| missing (seeds 0, 1) |"),
            "{md}"
        );
        assert!(md.contains("![GridWorld-v1 distance](figures/fig4-GridWorld-v1-distance.png)"));
        assert_eq!(
            line(&md, "| GridWorld-v1: Plan-Dist"),
            "| GridWorld-v1: Plan-Dist takes shorter paths than GCSL | 10.000 vs 25.000 steps | **not reproduced** |"
        );
        assert!(md.contains("\n1 claim: 0 reproduced, 1 not reproduced, 0 inconclusive.\n"));
        assert!(md.contains(" 2 seeds (0, 1); "), "{md}");
        assert!(md.contains(" 12 runs, 34 s of run time in total "), "{md}");
        assert!(md.contains("**A subset of the paper's envs: GridWorld-v1.**"));
        assert!(!md.contains("Partial report"));
        assert!(!md.contains("Not in this subset of envs"));
    }

    #[test]
    fn a_partial_report_says_so_and_names_its_seeds() {
        let (s, runs, claims) = gridworld();
        let md = markdown(&s, Protocol::Authors, &finished(&[0], 3), &runs, &claims);
        assert!(md.contains(
            "**Partial report: 1 of the suite's 2 seeds.** The runs of the other seeds had not all finished (3 runs left);"
        ));
        assert!(md.contains(" 1 seed (0); "), "{md}");
        assert!(md.starts_with(
            "# The paper's experiments, reproduced on the authors' committed datasets"
        ));
        assert!(md.contains("the same file for every seed as the authors ran CartPole"));
        assert!(md.contains("): GridWorld-v1: `PointMass`. "), "{md}");
        assert!(md.contains("figures/authors-fig4-GridWorld-v1-length.png"));
    }

    #[test]
    fn a_subset_without_fig_4_says_so() {
        let s = PaperSettings {
            envs: vec!["CartPole-v0".into()],
            ..PaperSettings::quick(2)
        };
        let runs = Runs {
            datasets: Vec::new(),
            classic: Vec::new(),
            goal: Vec::new(),
        };
        let md = markdown(&s, Protocol::Collected, &finished(&[0, 1], 0), &runs, &[]);
        assert!(md.contains(
            "\n## Fig. 4: goal reaching\n\nNot in this subset of envs: Fig. 4's are GridWorld-v1 and SawyerReachXYZ-v0.\n"
        ));
        assert!(md.contains("![CartPole-v0](figures/fig3-CartPole-v0.png)"));
        assert!(md.contains("\n0 claims: 0 reproduced, 0 not reproduced, 0 inconclusive.\n"));
    }
}
