//! Several annotators on one episode: how far they agree (Cohen's κ per pair, Fleiss' κ
//! overall) and the label their answers merge into (majority, or Dawid–Skene EM).
//!
//! Choices, as a labelling team would make them:
//! - **Majority** counts each answer once; a tie goes to the side whose annotators weigh
//!   more ([`super::team`]), and an exact tie of weights gives no label (nothing is learned).
//! - **Dawid–Skene** uses the one-coin model (each annotator right with probability p_j,
//!   whatever the truth; binary labels leave little to gain from a full confusion matrix)
//!   and the class prior π, estimated by EM over every item answered so far, with gold items
//!   clamped to their known outcome. It starts from the majority vote and runs
//!   [`DS_ITERATIONS`] rounds, a fixed number, so a replay computes the same label; p_j is
//!   smoothed by one right and one wrong answer so a perfect record does not become certainty.

use serde::Serialize;

use crate::oracle::Feedback;

/// EM rounds of [`dawid_skene`].
pub const DS_ITERATIONS: usize = 20;

/// How several answers become one label.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Merge {
    Majority,
    DawidSkene,
}

impl std::str::FromStr for Merge {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "majority" => Ok(Merge::Majority),
            "dawid-skene" => Ok(Merge::DawidSkene),
            _ => Err(format!(
                "unknown merge rule `{s}` (expected majority or dawid-skene)"
            )),
        }
    }
}

impl std::fmt::Display for Merge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Merge::Majority => "majority",
            Merge::DawidSkene => "dawid-skene",
        })
    }
}

/// One item several annotators answered: (annotator index, said success), and its known
/// outcome if it is gold.
#[derive(Debug, Clone, PartialEq)]
pub struct Item {
    pub votes: Vec<(usize, bool)>,
    pub gold: Option<bool>,
}

/// The majority of `votes`, ties broken by the summed `weights` of each side; `None` on an
/// exact tie.
pub fn majority(votes: &[(usize, bool)], weights: &[f32]) -> Option<Feedback> {
    let yes = votes.iter().filter(|v| v.1).count();
    let no = votes.len() - yes;
    if yes != no {
        return Some(Feedback::from_success(yes > no));
    }
    let side = |s: bool| -> f32 {
        votes
            .iter()
            .filter(|v| v.1 == s)
            .map(|v| weights.get(v.0).copied().unwrap_or(1.0))
            .sum()
    };
    let (w_yes, w_no) = (side(true), side(false));
    (w_yes != w_no).then(|| Feedback::from_success(w_yes > w_no))
}

/// Dawid–Skene (one-coin) over `items` and `annotators` annotators: P(success) of each item,
/// and each annotator's estimated accuracy.
pub fn dawid_skene(items: &[Item], annotators: usize) -> (Vec<f64>, Vec<f64>) {
    // Start from the majority (gold clamped).
    let mut post: Vec<f64> = items
        .iter()
        .map(|it| match it.gold {
            Some(g) => f64::from(u8::from(g)),
            None => {
                let yes = it.votes.iter().filter(|v| v.1).count() as f64;
                let n = it.votes.len().max(1) as f64;
                yes / n
            }
        })
        .collect();
    let mut acc = vec![0.5; annotators];
    for _ in 0..DS_ITERATIONS {
        // M step: each annotator's accuracy, and the prior.
        let mut right = vec![1.0; annotators];
        let mut total = vec![2.0; annotators];
        for (it, &q) in items.iter().zip(&post) {
            for &(j, said) in &it.votes {
                if j < annotators {
                    right[j] += if said { q } else { 1.0 - q };
                    total[j] += 1.0;
                }
            }
        }
        for j in 0..annotators {
            acc[j] = right[j] / total[j];
        }
        let prior = (post.iter().sum::<f64>() + 1.0) / (post.len() as f64 + 2.0);
        // E step: each item's posterior.
        for (it, q) in items.iter().zip(post.iter_mut()) {
            if let Some(g) = it.gold {
                *q = f64::from(u8::from(g));
                continue;
            }
            let (mut ly, mut ln) = (prior.ln(), (1.0 - prior).ln());
            for &(j, said) in &it.votes {
                let p = acc.get(j).copied().unwrap_or(0.5).clamp(1e-6, 1.0 - 1e-6);
                if said {
                    ly += p.ln();
                    ln += (1.0 - p).ln();
                } else {
                    ly += (1.0 - p).ln();
                    ln += p.ln();
                }
            }
            let m = ly.max(ln);
            *q = (ly - m).exp() / ((ly - m).exp() + (ln - m).exp());
        }
    }
    (post, acc)
}

/// The label the last of `items` merges into: its majority by `weights` (one per annotator
/// index), or its Dawid–Skene posterior over every item (`annotators` of them). No label
/// when it holds no vote, or on an exact tie.
pub fn merge_last(
    items: &[Item],
    merge: Merge,
    weights: &[f32],
    annotators: usize,
) -> Option<Feedback> {
    let last = items.last().filter(|it| !it.votes.is_empty())?;
    match merge {
        Merge::Majority => majority(&last.votes, weights),
        Merge::DawidSkene => {
            let (post, _) = dawid_skene(items, annotators);
            let q = *post.last()?;
            (q != 0.5).then(|| Feedback::from_success(q > 0.5))
        }
    }
}

/// Cohen's κ of one pair of annotators, named.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairKappa {
    pub a: String,
    pub b: String,
    pub items: usize,
    pub kappa: Option<f64>,
}

/// Cohen's κ of every pair of annotators who answered items in common (in the order of
/// their indices, named by `name`), and Fleiss' κ over the items with exactly `k` votes.
pub fn kappas(
    items: &[Item],
    k: usize,
    name: impl Fn(usize) -> String,
) -> (Vec<PairKappa>, Option<f64>) {
    let mut pairs: std::collections::BTreeMap<(usize, usize), Vec<(bool, bool)>> =
        Default::default();
    for it in items {
        for (i, &(a, x)) in it.votes.iter().enumerate() {
            for &(b, y) in &it.votes[i + 1..] {
                let (key, pair) = if a < b {
                    ((a, b), (x, y))
                } else {
                    ((b, a), (y, x))
                };
                pairs.entry(key).or_default().push(pair);
            }
        }
    }
    let full: Vec<Item> = items
        .iter()
        .filter(|it| it.votes.len() == k)
        .cloned()
        .collect();
    let pairs = pairs
        .iter()
        .map(|(&(a, b), p)| PairKappa {
            a: name(a),
            b: name(b),
            items: p.len(),
            kappa: cohen_kappa(p),
        })
        .collect();
    (pairs, fleiss_kappa(&full))
}

/// Cohen's κ of two annotators over the items both answered (their two answers to each);
/// `None` when there is none or chance agreement is total.
pub fn cohen_kappa(pairs: &[(bool, bool)]) -> Option<f64> {
    if pairs.is_empty() {
        return None;
    }
    let n = pairs.len() as f64;
    let observed = pairs.iter().filter(|(a, b)| a == b).count() as f64 / n;
    let pa = pairs.iter().filter(|p| p.0).count() as f64 / n;
    let pb = pairs.iter().filter(|p| p.1).count() as f64 / n;
    let chance = pa * pb + (1.0 - pa) * (1.0 - pb);
    (chance < 1.0).then(|| (observed - chance) / (1.0 - chance))
}

/// Fleiss' κ over items each answered by the same number of annotators (≥ 2); `None`
/// otherwise or when chance agreement is total.
pub fn fleiss_kappa(items: &[Item]) -> Option<f64> {
    let k = items.first()?.votes.len();
    if k < 2 || items.iter().any(|it| it.votes.len() != k) {
        return None;
    }
    let (n, kf) = (items.len() as f64, k as f64);
    let mut yes_share = 0.0;
    let mut p_bar = 0.0;
    for it in items {
        let yes = it.votes.iter().filter(|v| v.1).count() as f64;
        let no = kf - yes;
        yes_share += yes / (n * kf);
        p_bar += (yes * (yes - 1.0) + no * (no - 1.0)) / (kf * (kf - 1.0));
    }
    p_bar /= n;
    let chance = yes_share * yes_share + (1.0 - yes_share) * (1.0 - yes_share);
    (chance < 1.0).then(|| (p_bar - chance) / (1.0 - chance))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kappas_match_worked_examples() {
        // Perfect agreement on a mixed set: 1; independent halves: 0.
        let same = [(true, true), (false, false), (true, true), (false, false)];
        assert_eq!(cohen_kappa(&same), Some(1.0));
        let indep = [(true, true), (true, false), (false, true), (false, false)];
        assert_eq!(cohen_kappa(&indep), Some(0.0));
        assert_eq!(cohen_kappa(&[]), None);
        // Fleiss: every item unanimous but mixed across items → 1.
        let items: Vec<Item> = [true, false, true]
            .iter()
            .map(|&s| Item {
                votes: vec![(0, s), (1, s), (2, s)],
                gold: None,
            })
            .collect();
        assert!((fleiss_kappa(&items).unwrap() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn majority_breaks_ties_by_weight_and_dawid_skene_finds_the_wrong_annotator() {
        assert_eq!(
            majority(&[(0, true), (1, false)], &[1.0, 0.2]),
            Some(Feedback::Success)
        );
        assert_eq!(majority(&[(0, true), (1, false)], &[1.0, 1.0]), None);
        assert_eq!(
            majority(&[(0, false), (1, false), (2, true)], &[0.0, 0.0, 1.0]),
            Some(Feedback::Fail)
        );
        // Annotators 0 and 1 right, 2 always wrong: DS says so and follows 0 and 1.
        let truth = [true, false, false, true, true, false, true, false];
        let items: Vec<Item> = truth
            .iter()
            .map(|&t| Item {
                votes: vec![(0, t), (1, t), (2, !t)],
                gold: None,
            })
            .collect();
        let (post, acc) = dawid_skene(&items, 3);
        assert!(acc[0] > 0.8 && acc[1] > 0.8 && acc[2] < 0.2, "{acc:?}");
        for (q, &t) in post.iter().zip(&truth) {
            assert_eq!(*q > 0.5, t);
        }
    }
}
