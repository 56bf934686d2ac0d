//! The summary page: progress, metrics, the people, the curves, and the rewinds.

use askama::Template;
use axum::extract::{Extension, Path, State};
use axum::response::{IntoResponse, Response};

use super::{TRUTH_LATER, charts, render};
use crate::people::Role;
use crate::web::listing::{files, summary_for};
use crate::web::pct;
use crate::web::{ApiError, Caller, Shared};

#[derive(Template)]
#[template(path = "summary.html")]
struct SummaryPage {
    name: String,
    lines: Vec<(String, String)>,
    sr_chart: String,
    l1_chart: String,
    /// The per-house learning curve, in words and drawn.
    houses: Vec<String>,
    house_chart: String,
    /// Each person as the learner weighs them.
    annotators: Vec<String>,
    /// The people a reviewer may retract: name, whether their answers are withheld now
    /// (retracted or quarantined: the button applies them again), and whether by quarantine.
    people: Vec<(String, bool, bool)>,
    /// Events logged, and the seq the next gets (what the revert form names).
    events: usize,
    next_seq: usize,
    /// What the reader may do here: rewind (an admin), retract and export (a reviewer).
    admin: bool,
    reviewer: bool,
}

pub async fn summary_show(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
) -> Result<Response, ApiError> {
    let s = summary_for(&files(&state, &name).await?, &caller);
    let metric = |m: &Option<crate::metrics::Metrics>| {
        m.as_ref().map_or("–".to_string(), |m| {
            format!(
                "SR {:.1}  SPL {:.1}  OSR {:.1}  NE {:.2} m  TL {:.2} m{}",
                m.sr,
                m.spl,
                m.osr,
                m.ne,
                m.tl,
                m.rgs
                    .map(|r| format!("  RGS {r:.1}  RGSPL {:.1}", m.rgspl.unwrap_or(0.0)))
                    .unwrap_or_default()
            )
        })
    };
    let mut lines = vec![
        ("world".to_string(), format!("{} {}", s.world, s.split)),
        ("learner".to_string(), s.learner.clone()),
        (
            "progress".to_string(),
            format!(
                "{} / {} answered ({} labelled: {} success; {} skipped), {} events, {} undos",
                s.answered,
                s.episodes,
                s.labelled,
                s.labelled_success,
                s.skipped,
                s.events,
                s.undos
            ),
        ),
        ("feedback SR".to_string(), pct(s.feedback_sr)),
    ];
    if caller.role == Role::Annotator {
        let said = crate::web::NOT_FOR_ANNOTATORS;
        lines.push(("ground truth".to_string(), said.to_string()));
    } else if s.truth_hidden {
        lines.push(("ground truth".to_string(), TRUTH_LATER.to_string()));
    } else {
        lines.push(("adapted (ground truth)".to_string(), metric(&s.metrics)));
        lines.push(("base policy".to_string(), metric(&s.base_metrics)));
    }
    if let Some(r) = &s.rates {
        lines.push((
            "adaptation".to_string(),
            format!(
                "ASR {}  PSR {}  CSR {} (PSR: the base policy's failures the adapted one \
                 turned into successes; CSR: its successes kept; ASR: their mean)",
                pct(r.asr),
                pct(r.psr),
                pct(r.csr)
            ),
        ));
    }
    if let Some(a) = &s.annotator {
        let line = |x: &crate::session::Agreement| {
            format!(
                "accuracy {}, precision {}, recall {} over {} labels",
                pct(x.accuracy),
                pct(x.precision),
                pct(x.recall),
                x.labels
            )
        };
        lines.push(("annotator vs ground truth".to_string(), line(&a.overall)));
        lines.push(("  over the last 50".to_string(), line(&a.last_50)));
    }
    if let Some(h) = &s.health {
        let line = match caller.role {
            // Gold SR is the truth on gold episodes.
            Role::Annotator => format!(
                "gold SR {}{}",
                crate::web::NOT_FOR_ANNOTATORS,
                if h.frozen {
                    " · updates frozen until a reviewer resumes them"
                } else {
                    ""
                }
            ),
            _ => h.line(),
        };
        lines.push(("plasticity".to_string(), line));
    }
    if let Some(a) = &s.agreement {
        lines.push(("agreement".to_string(), a.line()));
    }
    lines.extend(
        s.predictor_lines()
            .into_iter()
            .map(|(k, v)| (k.to_string(), v)),
    );
    let (sr_chart, l1_chart) = charts(&s.curves, s.truth_hidden);
    // A line needs two points: one bin is said in words only.
    let house_chart = match s.house_curve.bins.len() {
        0 | 1 => String::new(),
        _ => s
            .house_curve
            .svg("success of the k-th episode in its house"),
    };
    Ok(render(&SummaryPage {
        name: s.name.clone(),
        lines,
        sr_chart,
        l1_chart,
        houses: s.house_lines(),
        house_chart,
        // An annotator reads their own record as their session page tells it (lagged, no
        // label where a quarantine came), not the reviewers' line.
        annotators: s
            .annotators
            .iter()
            .map(|m| match caller.role {
                Role::Annotator => format!(
                    "{}: {} labels{}",
                    m.name,
                    m.labels,
                    m.own_line().map(|l| format!(" · {l}")).unwrap_or_default()
                ),
                _ => m.line(),
            })
            .collect(),
        people: s
            .annotators
            .iter()
            .map(|m| {
                let quarantined = m.quarantined_at.is_some();
                (m.name.clone(), m.withheld > 0 || quarantined, quarantined)
            })
            .collect(),
        events: s.events,
        next_seq: s.events + 1,
        admin: caller.role >= Role::Admin,
        reviewer: caller.role >= Role::Reviewer,
    })?
    .into_response())
}
