//! The verdicts: each of the paper's claims judged from the 95% bootstrap CI of the
//! seed-by-seed difference between its two sides, over the seeds where both have a value
//! (the same seed gives both sides the same data, starts and goals). No verdict below
//! [`MIN_SEEDS_FOR_VERDICT`] paired seeds; up to [`MAX_SEEDS_FOR_SIGN_FLIP`], the exact
//! sign-flip p-value stands beside the interval.

use super::read::PerSeed;
use crate::paper::{Better, Claim, Expect, MARGIN, SLIGHT};
use crate::stats::{self, mean, Estimate};

/// Claims measured on fewer paired seeds get no verdict: a percentile bootstrap over three
/// paired values puts its 95% interval at (nearly) their range, so "the interval lies
/// above 0" would mean no more than "the signs agree".
pub const MIN_SEEDS_FOR_VERDICT: usize = 5;

/// Claims over at most this many paired seeds also get the exact sign-flip p-value
/// ([`stats::sign_flip_p`]), where a bootstrap interval alone says little.
pub const MAX_SEEDS_FOR_SIGN_FLIP: usize = 10;

/// A claim's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The CI supports the claim.
    Reproduced,
    /// The CI contradicts it.
    NotReproduced,
    /// The CI does neither.
    Inconclusive,
    /// Fewer than [`MIN_SEEDS_FOR_VERDICT`] paired seeds: no verdict.
    TooFewSeeds,
}

impl Verdict {
    /// The verdict on a claim of kind `expect` from the CI `d` of its oriented paired
    /// difference, with margin `margin` (see [`Expect`]).
    fn of(expect: Expect, d: Estimate, margin: f64) -> Verdict {
        use Verdict::*;
        match expect {
            Expect::Better if d.lo > 0.0 => Reproduced,
            Expect::Better if d.hi < 0.0 => NotReproduced,
            Expect::SlightlyBetter if d.lo > 0.0 && d.hi <= margin => Reproduced,
            Expect::SlightlyBetter if d.hi < 0.0 || d.lo > margin => NotReproduced,
            Expect::NotWorse if d.lo > -margin => Reproduced,
            Expect::NotWorse if d.hi < -margin => NotReproduced,
            Expect::Similar if d.lo > -margin && d.hi < margin => Reproduced,
            Expect::Similar if d.lo > margin || d.hi < -margin => NotReproduced,
            _ => Inconclusive,
        }
    }

    /// As the claims table writes it.
    pub fn text(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::NotReproduced => "**not reproduced**",
            Verdict::Inconclusive => "inconclusive",
            Verdict::TooFewSeeds => "too few seeds",
        }
    }
}

/// One row of the claims table, with the per-seed differences it was judged from.
#[derive(Debug, Clone, PartialEq)]
pub struct ClaimRow {
    /// What the paper says.
    pub claim: String,
    /// What we measured, with its CI.
    pub measured: String,
    /// The verdict.
    pub verdict: Verdict,
    /// The env.
    pub env: String,
    /// The difference judged, as the values read (`GCSL − Plan-Dist` where lower is
    /// better).
    pub difference: String,
    /// That difference at each paired seed (higher is better).
    pub differences: PerSeed,
}

/// Judge `claim` from its sides' values `a` and `b`, over the report's `seeds` (the
/// seeds not paired are named as missing).
pub fn judge(claim: &Claim, a: &PerSeed, b: &PerSeed, seeds: &[u64]) -> ClaimRow {
    let paired = a.paired(b);
    let (a, b) = (&paired.a, &paired.b);
    let (a_name, b_name) = (claim.a.method, claim.b.method);
    // `sign` −1 turns "lower is better" into d > 0.
    let (sign, difference, better) = match claim.better {
        Better::Higher => (1.0, format!("{a_name} − {b_name}"), "higher"),
        Better::Lower => (-1.0, format!("{b_name} − {a_name}"), "lower"),
    };
    let mut row = ClaimRow {
        claim: claim.text.clone(),
        measured: String::new(),
        verdict: Verdict::TooFewSeeds,
        env: claim.env.into(),
        difference,
        differences: PerSeed::default(),
    };
    let unpaired: Vec<u64> = seeds
        .iter()
        .copied()
        .filter(|s| !paired.seeds.contains(s))
        .collect();
    let unpaired_note = if unpaired.is_empty() {
        String::new()
    } else {
        format!("; missing: {}", seed_list(&unpaired))
    };
    if paired.seeds.is_empty() {
        row.measured = format!("no paired seeds{unpaired_note}");
        return row;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| sign * (x - y)).collect();
    row.differences.values = paired
        .seeds
        .iter()
        .copied()
        .zip(d.iter().copied())
        .collect();
    let ci = stats::paired_difference_ci(&d, 0);
    let margin = match claim.expect {
        Expect::SlightlyBetter => SLIGHT * mean(a).abs().max(mean(b).abs()),
        _ => MARGIN * mean(b).abs(),
    };
    let n = paired.seeds.len();
    let too_few = n < MIN_SEEDS_FOR_VERDICT;
    if !too_few {
        row.verdict = Verdict::of(claim.expect, ci, margin);
    }
    row.measured = format!(
        "{:.3} vs {:.3}{}; paired difference ({better} is better) {:+.3} [{:+.3}, {:+.3}]{}; {n} paired seed{}{}{}{}",
        mean(a),
        mean(b),
        claim.unit,
        ci.value,
        ci.lo,
        ci.hi,
        match claim.expect {
            Expect::Better => String::new(),
            Expect::SlightlyBetter => format!(", slightly: by at most {margin:.3}"),
            _ => format!(", margin ±{margin:.3}"),
        },
        if n == 1 { "" } else { "s" },
        if n <= MAX_SEEDS_FOR_SIGN_FLIP {
            format!(", sign-flip p = {:.3}", stats::sign_flip_p(&d))
        } else {
            String::new()
        },
        unpaired_note,
        if too_few {
            format!(" (a verdict needs {MIN_SEEDS_FOR_VERDICT})")
        } else {
            String::new()
        }
    );
    row
}

/// `seeds 3, 7` (or `seed 3`).
pub fn seed_list(seeds: &[u64]) -> String {
    format!(
        "seed{} {}",
        if seeds.len() == 1 { "" } else { "s" },
        seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paper::{Measure, Side};

    fn ci(lo: f64, hi: f64) -> Estimate {
        Estimate {
            value: (lo + hi) / 2.0,
            lo,
            hi,
        }
    }

    #[test]
    fn verdicts_follow_the_confidence_interval_and_the_margin() {
        use Verdict::*;
        assert_eq!(Verdict::of(Expect::Better, ci(0.1, 2.0), 1.0), Reproduced);
        assert_eq!(
            Verdict::of(Expect::Better, ci(-0.1, 2.0), 1.0),
            Inconclusive
        );
        assert_eq!(
            Verdict::of(Expect::Better, ci(-2.0, -0.1), 1.0),
            NotReproduced
        );
        assert_eq!(
            Verdict::of(Expect::NotWorse, ci(-0.5, 3.0), 1.0),
            Reproduced
        );
        assert_eq!(
            Verdict::of(Expect::NotWorse, ci(-1.5, 3.0), 1.0),
            Inconclusive
        );
        assert_eq!(
            Verdict::of(Expect::NotWorse, ci(-3.0, -1.5), 1.0),
            NotReproduced
        );
        assert_eq!(Verdict::of(Expect::Similar, ci(-0.5, 0.5), 1.0), Reproduced);
        assert_eq!(
            Verdict::of(Expect::Similar, ci(-0.5, 1.5), 1.0),
            Inconclusive
        );
        assert_eq!(
            Verdict::of(Expect::Similar, ci(1.5, 3.0), 1.0),
            NotReproduced
        );
        let slightly = |lo, hi| Verdict::of(Expect::SlightlyBetter, ci(lo, hi), 1.0);
        assert_eq!(slightly(0.2, 0.9), Reproduced);
        assert_eq!(slightly(0.2, 1.5), Inconclusive);
        assert_eq!(slightly(-0.2, 0.5), Inconclusive);
        assert_eq!(
            slightly(1.5, 3.0),
            NotReproduced,
            "much better is not slightly"
        );
        assert_eq!(slightly(-2.0, -0.1), NotReproduced);
    }

    fn per_seed(values: &[(u64, f64)]) -> PerSeed {
        PerSeed {
            values: values.iter().copied().collect(),
        }
    }

    fn claim(better: Better, expect: Expect) -> Claim {
        Claim {
            text: "Toy-v0: A beats B".into(),
            env: "Toy-v0",
            a: Side {
                method: "A",
                measure: Measure::FinalReturn,
            },
            b: Side {
                method: "B",
                measure: Measure::FinalReturn,
            },
            better,
            expect,
            unit: " steps".into(),
        }
    }

    #[test]
    fn five_paired_seeds_where_a_is_always_ahead_reproduce_a_better_claim() {
        let seeds = [0, 1, 2, 3, 4];
        let a = per_seed(&[(0, 12.0), (1, 11.0), (2, 13.0), (3, 12.5), (4, 11.5)]);
        let b = per_seed(&[(0, 10.0), (1, 10.0), (2, 10.0), (3, 10.0), (4, 10.0)]);
        let row = judge(&claim(Better::Higher, Expect::Better), &a, &b, &seeds);
        assert_eq!(row.verdict, Verdict::Reproduced, "{}", row.measured);
        assert_eq!(row.difference, "A − B");
        assert_eq!(
            row.differences,
            per_seed(&[(0, 2.0), (1, 1.0), (2, 3.0), (3, 2.5), (4, 1.5)])
        );
        // Every difference positive: 2 of the 2^5 sign patterns are as extreme.
        assert!(
            row.measured.starts_with(
                "12.000 vs 10.000 steps; paired difference (higher is better) +2.000 ["
            ),
            "{}",
            row.measured
        );
        assert!(
            row.measured
                .contains("; 5 paired seeds, sign-flip p = 0.062"),
            "{}",
            row.measured
        );
        assert!(!row.measured.contains("missing"), "{}", row.measured);
        // The same values with lower better: B is ahead, and the difference reads B − A.
        let row = judge(&claim(Better::Lower, Expect::Better), &a, &b, &seeds);
        assert_eq!(row.verdict, Verdict::NotReproduced, "{}", row.measured);
        assert_eq!(row.difference, "B − A");
        assert_eq!(row.differences.values[&2], -3.0);
    }

    #[test]
    fn fewer_than_five_paired_seeds_get_no_verdict_and_say_why() {
        let seeds = [0, 1, 2, 3];
        let a = per_seed(&[(0, 12.0), (1, 11.0), (2, 13.0), (3, 12.5)]);
        let b = per_seed(&[(0, 10.0), (1, 10.0), (2, 10.0), (3, 10.0)]);
        let row = judge(&claim(Better::Higher, Expect::Better), &a, &b, &seeds);
        assert_eq!(row.verdict, Verdict::TooFewSeeds);
        assert!(
            row.measured
                .ends_with("; 4 paired seeds, sign-flip p = 0.125 (a verdict needs 5)"),
            "{}",
            row.measured
        );
    }

    #[test]
    fn a_missing_seed_is_left_out_of_the_pairs_and_named() {
        // Seed 2 of `a` gave no value, and `b` has no seed 5: five seeds pair, not six.
        let seeds = [0, 1, 2, 3, 4, 5, 6];
        let a = per_seed(&[
            (0, 1.0),
            (1, 1.0),
            (2, f64::NAN),
            (3, 1.0),
            (4, 1.0),
            (5, 1.0),
            (6, 1.0),
        ]);
        let b = per_seed(&[(0, 1.0), (1, 1.0), (2, 1.0), (3, 1.0), (4, 1.0), (6, 1.0)]);
        let row = judge(&claim(Better::Higher, Expect::Similar), &a, &b, &seeds);
        assert_eq!(
            row.differences.values.keys().copied().collect::<Vec<_>>(),
            [0, 1, 3, 4, 6]
        );
        assert!(
            row.measured
                .contains("; 5 paired seeds, sign-flip p = 1.000; missing: seeds 2, 5"),
            "{}",
            row.measured
        );
        // Identical sides: the CI is [0, 0], inside any margin.
        assert_eq!(row.verdict, Verdict::Reproduced, "{}", row.measured);
        assert!(row.measured.contains(", margin ±0.050"), "{}", row.measured);
        let none = judge(
            &claim(Better::Higher, Expect::Similar),
            &a,
            &PerSeed::default(),
            &seeds,
        );
        assert_eq!(none.verdict, Verdict::TooFewSeeds);
        assert_eq!(
            none.measured,
            "no paired seeds; missing: seeds 0, 1, 2, 3, 4, 5, 6"
        );
        assert!(none.differences.values.is_empty());
    }
}
