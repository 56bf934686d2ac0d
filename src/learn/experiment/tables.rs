//! The markdown tables docs/results.md shows of an experiment's results: stream and held-out
//! SR with their changes, forgetting, the p × alpha grid, path lengths, exploration.

use std::fmt::Write as _;

use super::VariantResult;
use crate::learn::run::adapt::AdaptReport;

/// Stream SR change over the base policy, in points.
pub fn delta_sr(r: &AdaptReport) -> f64 {
    r.metrics.sr - r.base_metrics.sr
}
/// Held-out SR change over the base policy, in points.
pub fn delta_held(r: &AdaptReport) -> f64 {
    r.heldout_metrics.sr - r.heldout_base_metrics.sr
}

pub fn standard_table(results: &[VariantResult]) -> String {
    let mut t = String::from(
        "| variant | stream SR | Δ stream SR | stream SPL | stream ASR | held-out SR | Δ held-out SR | held-out ASR |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    if let Some(first) = results.first() {
        let _ = writeln!(
            t,
            "| base policy | {} | | {} | | {} | | |",
            first.stat(|r| r.base_metrics.sr),
            first.stat(|r| r.base_metrics.spl),
            first.stat(|r| r.heldout_base_metrics.sr)
        );
    }
    for v in results {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            v.variant.label,
            v.stat(|r| r.metrics.sr),
            v.stat(delta_sr),
            v.stat(|r| r.metrics.spl),
            v.stat(|r| r.metrics.asr.unwrap_or(f64::NAN)),
            v.stat(|r| r.heldout_metrics.sr),
            v.stat(delta_held),
            v.stat(|r| r.heldout_metrics.asr.unwrap_or(f64::NAN)),
        );
    }
    t
}

pub fn forgetting_table(results: &[VariantResult]) -> String {
    let mut t = String::from(
        "| variant | val-seen SR, base | val-seen SR, after adapting on val-unseen | change | val-seen SPL, base | after |\n| --- | --- | --- | --- | --- | --- |\n",
    );
    for v in results {
        let seen = |r: &AdaptReport| r.seen_metrics.as_ref().map(|m| m.sr).unwrap_or(f64::NAN);
        let base = |r: &AdaptReport| {
            r.seen_base_metrics
                .as_ref()
                .map(|m| m.sr)
                .unwrap_or(f64::NAN)
        };
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} |",
            v.variant.label,
            v.stat(base),
            v.stat(seen),
            v.stat(|r| seen(r) - base(r)),
            v.stat(|r| r
                .seen_base_metrics
                .as_ref()
                .map(|m| m.spl)
                .unwrap_or(f64::NAN)),
            v.stat(|r| r.seen_metrics.as_ref().map(|m| m.spl).unwrap_or(f64::NAN)),
        );
    }
    t
}

pub fn grid_table(results: &[VariantResult]) -> String {
    let ps = [0.01, 0.05, 0.1, 0.2, 0.3];
    let alphas = [-0.01, -0.025, -0.05, -0.075, -0.1, -0.2, -0.3];
    let mut t = String::from(
        "Held-out SR gain over the base (mean over seeds); rows p, columns alpha.\n\n| p / alpha |",
    );
    for a in alphas {
        let _ = write!(t, " {a} |");
    }
    t += "\n| --- |";
    t += &" --- |".repeat(alphas.len());
    t += "\n";
    for (i, p) in ps.iter().enumerate() {
        let _ = write!(t, "| {p} |");
        for j in 0..alphas.len() {
            let v = &results[i * alphas.len() + j];
            let _ = write!(t, " {:+.2} |", v.stat(delta_held).mean);
        }
        t += "\n";
    }
    t
}

pub fn path_length_table(results: &[VariantResult]) -> String {
    let edges = [0.0, 8.0, 12.0, 16.0, 20.0, f64::INFINITY];
    let mut t = String::from(
        "| ground-truth path length | episodes per run | SR base | SR adapted |\n| --- | --- | --- | --- |\n",
    );
    for w in edges.windows(2) {
        let (lo, hi) = (w[0], w[1]);
        let label = if hi.is_infinite() {
            format!("≥ {lo} m")
        } else {
            format!("{lo}–{hi} m")
        };
        let v = &results[0];
        let rate = |r: &AdaptReport, base: bool| {
            let eps: Vec<_> = r
                .per_episode
                .iter()
                .filter(|e| e.gt_path_length >= lo && e.gt_path_length < hi)
                .collect();
            let hits = eps
                .iter()
                .filter(|e| if base { e.base_success } else { e.success })
                .count();
            100.0 * hits as f64 / eps.len().max(1) as f64
        };
        let count = v.stat(|r| {
            r.per_episode
                .iter()
                .filter(|e| e.gt_path_length >= lo && e.gt_path_length < hi)
                .count() as f64
        });
        let _ = writeln!(
            t,
            "| {label} | {:.0} | {} | {} |",
            count.mean,
            v.stat(|r| rate(r, true)),
            v.stat(|r| rate(r, false))
        );
    }
    t
}

pub fn exploration_table(results: &[VariantResult]) -> String {
    let mut t = String::from(
        "| transition (base → adapted) | episodes per run | TL base | TL adapted | TL increase |\n| --- | --- | --- | --- | --- |\n",
    );
    let v = &results[0];
    for (label, from, to) in [
        ("fail → success", false, true),
        ("success → success", true, true),
        ("success → fail", true, false),
        ("fail → fail", false, false),
    ] {
        let pick = |r: &AdaptReport| {
            r.per_episode
                .iter()
                .filter(|e| e.base_success == from && e.success == to)
                .cloned()
                .collect::<Vec<_>>()
        };
        let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len().max(1) as f64;
        let _ = writeln!(
            t,
            "| {label} | {:.0} | {} | {} | {} |",
            v.stat(|r| pick(r).len() as f64).mean,
            v.stat(|r| mean(&pick(r).iter().map(|e| e.base_tl).collect::<Vec<_>>())),
            v.stat(|r| mean(&pick(r).iter().map(|e| e.tl).collect::<Vec<_>>())),
            v.stat(|r| mean(&pick(r).iter().map(|e| e.tl - e.base_tl).collect::<Vec<_>>())),
        );
    }
    t
}

/// The table experiment `name` is shown with.
/// A table's title and the figure its cells show.
type Column = (&'static str, fn(&AdaptReport) -> f64);

/// `experiment budget`: one row per rule, one column per budget, each cell the held-out SR
/// change over the base policy (mean ± std over seeds), then the same for the stream, then
/// the predictor's AUROC. Variant labels are `RULE, N labels`.
pub fn budget_table(results: &[VariantResult]) -> String {
    let (rules, budgets) = budget_axes(results);
    let mut t = String::new();
    let header = |t: &mut String, what: &str| {
        let _ = write!(t, "| {what} |");
        for b in &budgets {
            let _ = write!(t, " {b} |");
        }
        t.push('\n');
        t.push_str("| --- |");
        for _ in &budgets {
            t.push_str(" --- |");
        }
        t.push('\n');
    };
    let sections: [Column; 4] = [
        ("Δ held-out SR by labels used", delta_held),
        ("Δ stream SR", delta_sr),
        ("labels used", |r| r.labels_used as f64),
        ("predictor AUROC", |r| r.predictor.auroc.unwrap_or(f64::NAN)),
    ];
    for (k, (what, f)) in sections.iter().enumerate() {
        if k > 0 {
            t.push('\n');
        }
        header(&mut t, what);
        for rule in &rules {
            let _ = write!(t, "| {rule} |");
            for b in &budgets {
                match budget_variant(results, rule, b) {
                    Some(v) => {
                        let _ = write!(t, " {} |", v.stat(f));
                    }
                    None => t.push_str(" |"),
                }
            }
            t.push('\n');
        }
    }
    t
}

/// The run of `rule` at `budget` (`200 labels`) in a budget experiment.
pub fn budget_variant<'a>(
    results: &'a [VariantResult],
    rule: &str,
    budget: &str,
) -> Option<&'a VariantResult> {
    results
        .iter()
        .find(|v| v.variant.label == format!("{rule}, {budget}"))
}

/// The rules and budgets (`50 labels`, ..., `all labels`) of a budget experiment, in order.
pub fn budget_axes(results: &[VariantResult]) -> (Vec<String>, Vec<String>) {
    let (mut rules, mut budgets): (Vec<String>, Vec<String>) = (Vec::new(), Vec::new());
    for v in results {
        if let Some((rule, budget)) = v.variant.label.rsplit_once(", ") {
            if !rules.iter().any(|r| r == rule) {
                rules.push(rule.to_string());
            }
            if !budgets.iter().any(|b| b == budget) {
                budgets.push(budget.to_string());
            }
        }
    }
    (rules, budgets)
}

pub fn table_for(name: &str, results: &[VariantResult]) -> String {
    match name {
        "budget" => budget_table(results),
        "forgetting" => forgetting_table(results),
        "grid" => grid_table(results),
        "path-length" => path_length_table(results),
        "exploration" => exploration_table(results),
        "annotators" => {
            standard_table(results)
                + "\n"
                + &annotators_table(results)
                + "\n"
                + &overlap_table(results)
        }
        _ => standard_table(results),
    }
}

/// Each team member per variant: their labels, gold accuracy, final weight and where they
/// were quarantined, per seed.
pub fn annotators_table(results: &[VariantResult]) -> String {
    let mut t = String::from(
        "| variant | annotator | labels | gold answers | gold accuracy | weight at the end | quarantined at their label (per seed) |\n| --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for v in results {
        let Some((_, first)) = v.reports.first() else {
            continue;
        };
        for (k, a) in first.annotators.iter().enumerate() {
            let member = |f: &dyn Fn(&crate::learn::run::adapt::AnnotatorReport) -> f64| {
                let s = v.stat(|r| r.annotators.get(k).map_or(f64::NAN, f));
                match s.mean.is_nan() {
                    true => "-".to_string(),
                    false => s.to_string(),
                }
            };
            let quarantined: Vec<String> = v
                .reports
                .iter()
                .map(|(_, r)| {
                    r.annotators
                        .get(k)
                        .and_then(|a| a.quarantined_at)
                        .map_or("-".to_string(), |q| q.to_string())
                })
                .collect();
            let _ = writeln!(
                t,
                "| {} | {} | {} | {} | {} | {} | {} |",
                v.variant.label,
                a.name,
                member(&|a| a.labels as f64),
                member(&|a| a.gold_answers as f64),
                member(&|a| a.gold_accuracy.map_or(f64::NAN, |x| x * 100.0)),
                member(&|a| a.weight as f64),
                quarantined.join(", ")
            );
        }
    }
    t
}

/// The `--overlap` variants: how often the merged label was right, how many episodes got
/// none, and the members' agreement.
pub fn overlap_table(results: &[VariantResult]) -> String {
    let mut t = String::from(
        "| variant | merged label accuracy (%) | episodes without a label | Fleiss' κ |\n| --- | --- | --- | --- |\n",
    );
    for v in results
        .iter()
        .filter(|v| v.reports.first().is_some_and(|(_, r)| r.overlap.is_some()))
    {
        let of = |f: &dyn Fn(&crate::learn::run::adapt::OverlapReport) -> f64| {
            v.stat(|r| r.overlap.as_ref().map_or(f64::NAN, f))
        };
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} |",
            v.variant.label,
            of(&|o| o.merged_accuracy.unwrap_or(f64::NAN)),
            of(&|o| o.no_label as f64),
            of(&|o| o.fleiss_kappa.unwrap_or(f64::NAN)),
        );
    }
    t
}
