//! What a session amounts to so far, computed from its log alone: progress, metrics, the
//! curves, the annotator's agreement with the ground truth; and the feedback dataset export.

use std::io::Write;

use serde::Serialize;

use super::{Event, SessionFiles, iso8601};
use crate::learn::Method;
use crate::learn::curves::Curves;
use crate::learn::predictor::PredictorQuality;
pub use crate::metrics::Agreement;
use crate::metrics::{AdaptationRates, Metrics};
use crate::oracle::Feedback;
use crate::world::Split;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnnotatorStats {
    pub overall: Agreement,
    pub last_50: Agreement,
}

/// One point per answer in effect, in stream order: [`Curves`] as `adapt` computes them
/// (its feedback curve is the person's labels; skips do not count), and the share of the
/// predictor's own labels.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SessionCurves {
    #[serde(flatten)]
    pub curves: Curves,
    /// The share of the labels the predictor gave the episodes not asked (all `None` when
    /// the session asks about every episode).
    pub cumulative_predictor_sr: Vec<Option<f64>>,
    /// ... and before the first: the initial policy's (known to an open session; a summary
    /// from the files alone leaves it out and charts start from the first answer).
    pub weight_l1_start: Option<f64>,
    /// With gold episodes, the plasticity signals at each answer ([`crate::learn::health`]):
    /// the adapted and the base policy's SR over the alarm's window of gold episodes (`None`
    /// until it is full), and the share of a person's labels so far that the success
    /// predictor's guess disagreed with, in percent.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub gold_sr: Vec<Option<f64>>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub gold_base_sr: Vec<Option<f64>>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub predictor_disagreement: Vec<Option<f64>>,
}

/// The plasticity alarm as the answers in effect leave it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HealthSummary {
    /// Stream position of its last firing.
    pub alarm_at: Option<usize>,
    /// Updates stopped until a person resumes them.
    pub frozen: bool,
    /// The adapted and the base policy's SR over the last window of gold episodes.
    pub gold_sr: Option<f64>,
    pub base_sr: Option<f64>,
    pub window: usize,
}

impl HealthSummary {
    /// One line: `gold SR 30 % against the base's 50 % over the last 10 gold episodes ·
    /// alarm at episode 412 · updates frozen until resumed`.
    pub fn line(&self) -> String {
        let mut out = match (self.gold_sr, self.base_sr) {
            (Some(a), Some(b)) => format!(
                "gold SR {a:.0} % against the base's {b:.0} % over the last {} gold episodes",
                self.window
            ),
            _ => format!("fewer than {} gold episodes so far", self.window),
        };
        if let Some(i) = self.alarm_at {
            out += &format!(" · alarm at episode {}", i + 1);
        }
        if self.frozen {
            out += " · updates frozen until a person resumes them";
        }
        out
    }
}

impl SessionCurves {
    /// The weight-magnitude curve as the change from the start (else from the first answer):
    /// the change is what a person watches, the magnitude itself (thousands) hides it.
    pub fn weight_change(&self) -> WeightChange {
        let (from, from_start) = match (self.weight_l1_start, self.curves.weight_l1.first()) {
            (Some(s), _) => (s, true),
            (None, Some(&f)) => (f, false),
            (None, None) => (0.0, true),
        };
        let values: Vec<f64> = self.curves.weight_l1.iter().map(|&v| v - from).collect();
        // The axis always holds zero (no change), padded a little.
        let (lo, hi) = values
            .iter()
            .fold((0f64, 0f64), |(lo, hi), &y| (lo.min(y), hi.max(y)));
        let pad = ((hi - lo) * 0.1).max(1e-4);
        let (lo, hi) = (lo - pad, hi + pad);
        WeightChange {
            values,
            from_start,
            axis: (lo, hi),
            decimals: crate::plot::tick_decimals(lo, hi),
        }
    }
}

/// [`SessionCurves::weight_change`]: the curve and how both front ends draw its axis.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightChange {
    pub values: Vec<f64>,
    /// Measured from the initial policy (else from the first answer).
    pub from_start: bool,
    /// The axis bounds, zero within.
    pub axis: (f64, f64),
    /// Decimals that tell the bounds apart.
    pub decimals: usize,
}

impl WeightChange {
    pub fn title(&self) -> &'static str {
        match self.from_start {
            true => "weight L1 change from the start",
            false => "weight L1 change from the first answer",
        }
    }

    /// The latest change, one digit finer than the axis.
    pub fn latest(&self) -> String {
        crate::plot::fmt_axis(
            self.values.last().copied().unwrap_or(0.0),
            self.decimals + 1,
        )
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub name: String,
    pub world: String,
    pub split: Split,
    pub method: Method,
    pub learner: String,
    /// Stream length.
    pub episodes: usize,
    /// Answers in effect (labels and skips, a person's and the predictor's).
    pub answered: usize,
    /// A person's labels in effect, those saying success, a person's skips.
    pub labelled: usize,
    pub labelled_success: usize,
    pub skipped: usize,
    /// Episodes not asked, answered by the predictor, and those it labelled (the rest it
    /// passed: not confident enough).
    pub predicted: usize,
    pub self_labelled: usize,
    pub events: usize,
    pub undos: usize,
    /// Share of a person's labels saying success, in percent.
    pub feedback_sr: Option<f64>,
    /// Ground truth of the answered episodes (adapted policy, as shown) and of the base
    /// policy on them; ASR/PSR/CSR compare the two.
    pub metrics: Option<Metrics>,
    pub base_metrics: Option<Metrics>,
    pub rates: Option<AdaptationRates>,
    /// A person's labels against the ground truth.
    pub annotator: Option<AnnotatorStats>,
    /// The predictor's own labels against the ground truth.
    pub self_labels: Option<AnnotatorStats>,
    /// The predictor's guesses against the ground truth, over the episodes answered after
    /// its first label (as `adapt --json` reports them); `None` when nothing was judged.
    pub predictor: Option<PredictorQuality>,
    pub update_us_median: Option<f64>,
    pub last_update_us: Option<f64>,
    pub curves: SessionCurves,
    /// How the k-th episode in a house fared: a person's labels there, and the ground truth
    /// where it is known.
    pub house_curve: crate::learn::curves::HouseCurve,
    /// Each person: labels, gold answers, weight, quarantine ([`super::annotators`]).
    pub annotators: Vec<super::TeamMember>,
    /// With gold episodes: the plasticity alarm.
    pub health: Option<HealthSummary>,
    /// With several people per episode: how far they agree (Cohen's κ, Fleiss' κ).
    pub agreement: Option<super::annotators::TeamAgreement>,
    /// Ground truth is withheld: the session is being labelled, without `--show-truth`
    /// ([`Summary::hide_truth`]).
    pub truth_hidden: bool,
}

impl Summary {
    /// Withholds everything the ground truth says while a person labels: SR by truth and the
    /// base policy's (when the adapted policy walks the base's path, a change in base SR
    /// tells the answer too), the truth and base curves, the person's and the predictor's
    /// accuracy, and the per-house SR. The labels' own share and curve stay, as does the
    /// predictor's guess (it never reads the truth).
    pub fn hide_truth(&mut self) {
        self.metrics = None;
        self.base_metrics = None;
        self.rates = None;
        self.annotator = None;
        self.self_labels = None;
        self.predictor = None;
        self.curves.curves.cumulative_sr.clear();
        self.curves.curves.cumulative_base_sr.clear();
        for b in &mut self.house_curve.bins {
            b.sr = None;
            b.base_sr = None;
        }
        for m in &mut self.annotators {
            m.accuracy = None;
        }
        // Gold episodes are episodes whose truth is known: their SR over the alarm's window
        // tells it (the alarm itself, and whether updates are frozen, stay).
        self.curves.gold_sr.clear();
        self.curves.gold_base_sr.clear();
        if let Some(h) = self.health.as_mut() {
            h.gold_sr = None;
            h.base_sr = None;
        }
        self.truth_hidden = true;
    }

    /// What an annotator may read (issue 36): no truth whether or not the session shows
    /// it, their own record alone with its gold answers as of [`super::GOLD_LAG`] answers
    /// ago (told at once, a change would say which episode was gold), and no agreement
    /// between people. `answers` are the session's answers in effect.
    pub fn for_annotator(
        &mut self,
        me: Option<&str>,
        config: &super::SessionConfig,
        answers: &[&Event],
    ) {
        self.hide_truth();
        let me = me.unwrap_or(crate::learn::team::UNNAMED);
        let own: Vec<super::TeamMember> = std::mem::take(&mut self.annotators)
            .into_iter()
            .filter(|m| m.name == me)
            .collect();
        self.annotators = super::view::lagged(config, answers, own);
        // Where a quarantine came says which gold answer was wrong: its weight (0) tells
        // the quarantine, as the session page does.
        for m in &mut self.annotators {
            m.quarantined_at = None;
        }
        self.agreement = None;
    }

    /// The per-house learning curve in words, one line per bin: `3–4: 12 episodes, labels
    /// 33 % success, SR 25 % (base 20 %)`.
    pub fn house_lines(&self) -> Vec<String> {
        let pc = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.0} %"));
        self.house_curve
            .bins
            .iter()
            .map(|b| {
                let mut line = format!(
                    "{}: {} episode{}, labels {} success",
                    b.label(),
                    b.episodes,
                    if b.episodes == 1 { "" } else { "s" },
                    pc(b.feedback_sr)
                );
                if b.sr.is_some() {
                    line += &format!(", SR {} (base {})", pc(b.sr), pc(b.base_sr));
                }
                line
            })
            .collect()
    }
}

impl Summary {
    /// What the predictor did, in words, for `session show` and the web summary: the
    /// episodes it answered (with its labels against the ground truth), its guesses'
    /// quality, and the reliability curve. Empty when it neither answered nor judged.
    pub fn predictor_lines(&self) -> Vec<(&'static str, String)> {
        let mut out = Vec::new();
        if self.predicted > 0 {
            let labels = self.self_labels.as_ref().map_or(String::new(), |a| {
                format!(
                    " (accuracy {} %, precision {} %, recall {} %)",
                    percent(a.overall.accuracy, "-", ""),
                    percent(a.overall.precision, "-", ""),
                    percent(a.overall.recall, "-", "")
                )
            });
            out.push((
                "predictor",
                format!(
                    "answered {} episodes not asked: {} self-labels{labels}, {} passed",
                    self.predicted,
                    self.self_labelled,
                    self.predicted - self.self_labelled
                ),
            ));
        }
        if let Some(q) = &self.predictor {
            out.push((
                "success guess",
                format!(
                    "{} over {} episodes (against the ground truth)",
                    q.describe(),
                    q.judged
                ),
            ));
            let bins: Vec<String> = q
                .reliability
                .iter()
                .map(|b| format!("{:.2}->{:.2} ({})", b.predicted, b.observed, b.episodes))
                .collect();
            out.push((
                "reliability",
                format!("guessed->observed (episodes): {}", bins.join("  ")),
            ));
        }
        out
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportFormat {
    Jsonl,
    Csv,
}

impl std::str::FromStr for ExportFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "jsonl" => Ok(ExportFormat::Jsonl),
            "csv" => Ok(ExportFormat::Csv),
            _ => Err(format!(
                "unknown export format `{s}` (expected jsonl or csv)"
            )),
        }
    }
}

/// One exported label. `instr_id` and `trajectory` are exactly an entry of the R2R results
/// format (REVERIE's `predObjId` beside them when an object was grounded), so the file is
/// both a feedback dataset and a results file other tools read.
#[derive(Debug, Serialize)]
struct ExportRecord<'a> {
    instr_id: &'a str,
    trajectory: &'a [crate::sim::TrajectoryPoint],
    #[serde(rename = "predObjId", skip_serializing_if = "Option::is_none")]
    pred_obj_id: Option<&'a str>,
    session: &'a str,
    seq: u64,
    index: usize,
    scan: &'a str,
    instruction: &'a str,
    /// `success`, `fail`, or `unsure` (a skip with a reason; bare skips are not exported).
    feedback: &'static str,
    /// Why it is `unsure`.
    #[serde(skip_serializing_if = "Option::is_none")]
    reason: Option<super::UnsureReason>,
    /// What the annotator wrote beside the answer.
    #[serde(skip_serializing_if = "Option::is_none")]
    comment: Option<&'a str>,
    annotator: Option<&'a str>,
    revealed_goal: bool,
    shown_at: String,
    answered_at: String,
    ground_truth_success: Option<bool>,
    /// A gold episode; kept in the log, not applied (retracted); the update's scale.
    /// Whether the episode was gold; `null` in an export without the truth (issue 36: a
    /// `false` there would be wrong data).
    gold: Option<bool>,
    withheld: bool,
    weight: f32,
    /// The annotator's share right on gold over the session, in percent.
    annotator_gold_accuracy: Option<f64>,
    /// With several people per episode: what each said, merged into `feedback`.
    #[serde(skip_serializing_if = "<[_]>::is_empty")]
    votes: &'a [super::Vote],
}

/// The characters a spreadsheet starts a formula with (OWASP's list), and their fullwidth
/// forms, which spreadsheets in CJK locales read as the same.
const FORMULA_STARTS: [char; 10] = [
    '=', '+', '-', '@', '\t', '\r', '\u{FF1D}', '\u{FF0B}', '\u{FF0D}', '\u{FF20}',
];

/// One CSV cell. A cell a spreadsheet would run as a formula (starting, after any
/// whitespace, a no-break or an ideographic space included, with one of [`FORMULA_STARTS`]) gets a `'` in front, so an annotator named
/// `=HYPERLINK(...)` stays text. A cell holding any separator a spreadsheet may split on
/// (`,`, `;` in locales with a decimal comma, a tab) or a quote or line break is quoted.
fn csv_field(s: &str) -> String {
    let s = match s.trim_start().starts_with(FORMULA_STARTS) {
        true => format!("'{s}"),
        false => s.to_string(),
    };
    if s.contains([',', ';', '\t', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

/// Writes one record per labelled episode in effect (skips and undone answers are not
/// labels); returns how many. Without `truth` the ground truth, whether an episode was gold
/// and each person's gold accuracy are left out (empty in CSV, `null` in JSON lines): an export for someone who may not see them.
pub fn export(
    files: &SessionFiles,
    format: ExportFormat,
    truth: bool,
    out: &mut dyn Write,
) -> std::io::Result<usize> {
    if format == ExportFormat::Csv {
        writeln!(
            out,
            "session,seq,index,instr_id,scan,feedback,annotator,revealed_goal,shown_at,\
             answered_at,ground_truth_success,predicted_object,path,instruction,gold,withheld,\
             weight,annotator_gold_accuracy,votes,reason,comment"
        )?;
    }
    // Each annotator's gold record, from the answers alone (not the whole summary).
    let answers: Vec<&Event> = files.answers().collect();
    let team = super::annotators::team_of(&files.config, &answers);
    let gold_of = |who: Option<&str>| {
        let who = who.unwrap_or(crate::learn::team::UNNAMED);
        team.iter().find(|m| m.name == who)?.gold_accuracy
    };
    let mut n = 0;
    for e in files.answers() {
        let Some(r) = e.record.as_deref() else {
            continue;
        };
        // Labels, and the skips a person said why of (`unsure`); a bare skip says nothing.
        let said = match (r.feedback, r.unsure) {
            (Some(f), _) => Feedback::word(Some(f)),
            (None, Some(_)) => "unsure",
            (None, None) => continue,
        };
        let rec = ExportRecord {
            instr_id: &r.trajectory.instr_id,
            trajectory: &r.trajectory.trajectory,
            pred_obj_id: r.predicted_object.as_deref(),
            session: &files.config.name,
            seq: e.seq,
            index: r.index,
            scan: &r.scan,
            instruction: &r.instruction,
            feedback: said,
            reason: r.unsure,
            comment: r.comment.as_deref(),
            annotator: e.annotator.as_deref(),
            revealed_goal: r.revealed_goal,
            shown_at: iso8601(r.shown_ms),
            answered_at: iso8601(e.time_ms),
            ground_truth_success: r.truth.as_ref().map(|t| t.success).filter(|_| truth),
            gold: Some(r.gold).filter(|_| truth),
            withheld: r.withheld,
            weight: r.update.weight.unwrap_or(1.0),
            annotator_gold_accuracy: gold_of(e.annotator.as_deref()).filter(|_| truth),
            votes: &r.votes,
        };
        match format {
            ExportFormat::Jsonl => {
                serde_json::to_writer(&mut *out, &rec)?;
                writeln!(out)?;
            }
            ExportFormat::Csv => {
                let path: Vec<&str> = rec.trajectory.iter().map(|p| p.0.as_str()).collect();
                let fields = [
                    rec.session.to_string(),
                    rec.seq.to_string(),
                    rec.index.to_string(),
                    rec.instr_id.to_string(),
                    rec.scan.to_string(),
                    said.into(),
                    rec.annotator.unwrap_or_default().to_string(),
                    rec.revealed_goal.to_string(),
                    rec.shown_at.clone(),
                    rec.answered_at.clone(),
                    rec.ground_truth_success
                        .map(|b| b.to_string())
                        .unwrap_or_default(),
                    rec.pred_obj_id.unwrap_or_default().to_string(),
                    path.join(" "),
                    rec.instruction.to_string(),
                    rec.gold.map(|g| g.to_string()).unwrap_or_default(),
                    rec.withheld.to_string(),
                    rec.weight.to_string(),
                    rec.annotator_gold_accuracy
                        .map(|a| format!("{a:.1}"))
                        .unwrap_or_default(),
                    rec.votes
                        .iter()
                        .map(|v| {
                            let said = match (v.feedback, v.unsure) {
                                (None, Some(_)) => "unsure",
                                (f, _) => Feedback::word(f),
                            };
                            format!("{}:{said}", v.annotator.as_deref().unwrap_or_default())
                        })
                        .collect::<Vec<_>>()
                        .join(" "),
                    rec.reason.map(|r| r.word()).unwrap_or_default().to_string(),
                    rec.comment.unwrap_or_default().to_string(),
                ];
                let line: Vec<String> = fields.iter().map(|f| csv_field(f)).collect();
                writeln!(out, "{}", line.join(","))?;
            }
        }
        n += 1;
    }
    Ok(n)
}

/// A rate in percent to one decimal with `unit` after it (`62.5 %`), or `missing` when there
/// is none yet (nothing labelled, no ground truth): how every front end prints SR and the
/// annotator's agreement.
pub fn percent(x: Option<f64>, missing: &str, unit: &str) -> String {
    x.map_or(missing.to_string(), |v| format!("{v:.1}{unit}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_are_quoted_when_needed() {
        assert_eq!(csv_field("plain"), "plain");
        // Issue 14, item 10: no formula runs when the export is opened in a spreadsheet.
        assert_eq!(csv_field("=HYPERLINK(\"x\")"), "\"'=HYPERLINK(\"\"x\"\")\"");
        assert_eq!(csv_field("+1"), "'+1");
        assert_eq!(csv_field("@me"), "'@me");
        assert_eq!(csv_field("a, \"b\""), "\"a, \"\"b\"\"\"");
        // Issue 25, item 10: `;` splits cells where the decimal point is a comma, and a
        // fullwidth `＝` starts a formula too.
        assert_eq!(csv_field("x;=1+1"), "\"x;=1+1\"");
        assert_eq!(csv_field("\u{FF1D}1+1"), "'\u{FF1D}1+1");
        assert_eq!(csv_field("\u{FF0B}1"), "'\u{FF0B}1");
        assert_eq!(csv_field(" =1+1"), "' =1+1");
        assert_eq!(csv_field("a\tb"), "\"a\tb\"");
        // Issue 36, item 8: a no-break or an ideographic space before it.
        assert_eq!(csv_field("\u{a0}=1+1"), "'\u{a0}=1+1");
        assert_eq!(csv_field("\u{3000}=1+1"), "'\u{3000}=1+1");
    }
}
