//! What the screen shows of a session, copied out of it by the worker after every event, so
//! the UI thread draws without touching the session (which the learner thread owns).

use std::sync::Arc;

use super::{EpisodeRef, Session, SessionCurves, StepRecord};
use crate::oracle::Feedback;
use crate::world::{Goal, Split, Vp, World};

mod words;
pub use words::memory_lines;

/// The pending episode as drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct PendingView {
    pub episode: EpisodeRef,
    /// Stream position (0-based).
    pub index: usize,
    /// Scene index in the world.
    pub scene: usize,
    pub scan: String,
    pub instruction: String,
    /// Viewpoints visited, start first; `headings[t]` is the heading at `path[t]`.
    pub path: Vec<Vp>,
    pub headings: Vec<f64>,
    /// The policy's decisions: one per path step for the local policy; the graph policy's
    /// say where they were made ([`StepRecord::at`]).
    pub steps: Vec<StepRecord>,
    /// The graph policy's options at each decision (its map's frontier; empty otherwise).
    pub frontiers: Vec<Vec<Vp>>,
    /// Object id grounded at the end, if the instruction asks for one.
    pub predicted_object: Option<String>,
    /// The expert path and goal: drawn only once the annotator reveals them.
    pub expert: Vec<Vp>,
    pub goal: Vp,
    pub goal_object: Option<String>,
    /// The success predictor's guess for this episode, P(success) from the policy's own
    /// signals (never the goal). Front ends show it before the answer only when asked, so
    /// it does not sway the person; `None` for another agent's episodes.
    pub guess: Option<f32>,
    /// What memory did in this episode, in words, once per remembered episode
    /// ([`crate::policy::recall::Shaped::describe`]; empty without memory).
    pub memory: Vec<String>,
    /// With several people per episode (`--overlap K`): who answered it so far, and K.
    pub voted: Vec<String>,
    pub overlap: usize,
    /// The success rule in words ([`Goal::rule`]).
    pub rule: &'static str,
    /// The episode's viewpoints numbered for people, in order of first appearance: the
    /// path, then the graph policy's frontiers, then the path's neighbours. `places[k]` is
    /// place `k + 1` on the map, the panorama's markers and the policy line alike (a
    /// Matterport id is 32 hex digits no one reads).
    pub places: Vec<Vp>,
    /// The navigable directions at each step of the path, as the agent stood there (its
    /// heading then): what a screen marks on the panorama and names in the policy's line,
    /// so drawing asks the simulator nothing.
    pub candidates: Vec<Vec<crate::sim::Candidate>>,
    /// The walked edges known in this house before this episode (each once, the lower
    /// viewpoint first; empty without memory or the map): the remembered map, drawn apart
    /// from this walk.
    pub remembered: Vec<[Vp; 2]>,
    /// The house's rooms have names (synthetic houses; Matterport scans as loaded here do
    /// not), so a place can be told by its room.
    pub rooms_known: bool,
}

/// What the screens say where a house's rooms have no names.
pub const ROOMS_UNKNOWN: &str = "room names unknown in this scan";

/// A person's last answer in effect, with what the predictor guessed for it and did after.
#[derive(Debug, Clone, PartialEq)]
pub struct LastAnswer {
    pub episode_id: String,
    /// Who gave it, as logged.
    pub annotator: Option<String>,
    /// `None`: skipped.
    pub feedback: Option<Feedback>,
    /// A skip with a reason: the `unsure` answer.
    pub unsure: Option<super::UnsureReason>,
    pub guess: Option<f32>,
    /// Episodes the predictor answered since (not asked), and of them those it labelled.
    pub predicted_after: usize,
    pub labelled_after: usize,
    /// What the learner did with it: `Some(change)` in the weights' L1 magnitude when it
    /// updated, `None` when it did not (a skip, or a learner that changes nothing).
    pub weight_change: Option<f64>,
    /// The update's gradient norm, when it updated.
    pub grad_norm: Option<f32>,
    /// STOP's probability where the episode ended, before the update and after it
    /// ([`Session::last_stop`]).
    pub stop: Option<(f32, Option<f32>)>,
    /// Whether the policy chose STOP where the episode ended (`false`: out of steps);
    /// `None` without its decisions (another agent's episodes).
    pub stopped: Option<bool>,
}

/// How an episode ended, at its last path step: the rule both front ends put in words.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The graph policy: the visited viewpoint it scored best for STOP.
    BestStop,
    /// The policy chose STOP there.
    Stopped,
    /// Another agent's trajectory, without the policy's decisions.
    External,
    /// Out of steps before choosing STOP.
    StepLimit,
}

/// How the labelling goes: a person's answers (labels and skips apart), the time spent on
/// them, the recent pace and when the asking ends at that pace.
#[derive(Debug, Clone, PartialEq)]
pub struct Pace {
    pub labels: usize,
    pub skips: usize,
    /// Time on the answers in effect: each from shown to answered, at most
    /// [`Pace::AWAY_MS`] (a break is not labelling).
    pub elapsed_ms: u64,
    /// A person's answers per hour over the last [`Pace::RECENT`].
    pub per_hour: Option<f64>,
    /// Episodes still to be asked: the budget's rest, or the stream's.
    pub to_ask: usize,
    /// `to_ask` at `per_hour`.
    pub eta_ms: Option<u64>,
}

impl Pace {
    /// Longer on one episode than this counts as a break.
    pub const AWAY_MS: u64 = 5 * 60 * 1000;
    /// Answers the pace is measured over.
    pub const RECENT: usize = 20;

    fn of(session: &Session) -> Pace {
        session.tallied(|t| Pace::from_times(session, t.pace()))
    }

    /// The pace of a person's `labels` and `skips`, each answer having taken `times`.
    fn from_times(session: &Session, (labels, skips, times): (usize, usize, &[u64])) -> Pace {
        let person = labels + skips;
        let recent = &times[times.len().saturating_sub(Pace::RECENT)..];
        let recent_ms: u64 = recent.iter().sum();
        // A pace needs a few answers and half a minute of them (a script's are instant).
        let per_hour = (recent.len() >= 2 && recent_ms >= 30_000)
            .then(|| recent.len() as f64 * 3_600_000.0 / recent_ms as f64);
        let (answered, total) = session.progress();
        let left = total - answered.min(total);
        let to_ask = match session.config().learner.labels.budget {
            Some(b) => b.saturating_sub(person).min(left),
            None => left,
        };
        Pace {
            labels,
            skips,
            elapsed_ms: times.iter().sum(),
            per_hour,
            to_ask,
            eta_ms: per_hour.map(|r| (to_ask as f64 / r * 3_600_000.0) as u64),
        }
    }
}

/// One answer in effect, as the history lists it: a person's can be changed
/// ([`super::Command::Relabel`] names it by `seq`).
#[derive(Debug, Clone, PartialEq)]
pub struct HistoryEntry {
    pub seq: u64,
    /// Stream position (0-based).
    pub index: usize,
    /// Shared, not copied: a view lists every answer, and is made after every event.
    pub episode_id: Arc<str>,
    /// `None`: skipped (or passed, by the predictor).
    pub feedback: Option<Feedback>,
    /// A skip with a reason: the `unsure` answer.
    pub unsure: Option<super::UnsureReason>,
    /// What its person wrote beside it.
    pub comment: Option<Arc<str>>,
    pub annotator: Option<Arc<str>>,
    /// The predictor's (not changeable: change the person's answer before it instead).
    pub auto: bool,
    /// Made anew by a relabel (the changed answer and those after it).
    pub redone: bool,
    /// The answer as logged, to watch again ([`PendingView::of_answer`]); its instruction
    /// and any stale verdict are read from it. Shared: the history is copied into every
    /// view.
    pub record: Option<Arc<super::EpisodeRecord>>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct View {
    pub session: String,
    pub world_name: String,
    pub split: Split,
    pub learner: String,
    /// (answered, stream length).
    pub progress: (usize, usize),
    pub pace: Pace,
    /// The sequence number the next event gets (an undo names it).
    pub next_seq: u64,
    pub can_undo: bool,
    /// The episode for a person to answer; `None` when the session is finished, or while
    /// the predictor gives its answers owed before the next one ([`View::predictor_busy`]).
    pub pending: Option<PendingView>,
    /// The predictor is answering the episodes it was not asked about (in the background,
    /// a slice at a time); `progress` grows as it goes.
    pub predictor_busy: bool,
    pub curves: SessionCurves,
    pub feedback_sr: Option<f64>,
    pub ground_truth_sr: Option<f64>,
    pub base_sr: Option<f64>,
    /// Ground truth is withheld until the session ends ([`super::Summary::hide_truth`]).
    pub truth_hidden: bool,
    pub labelled: usize,
    /// Episodes the predictor answered (not asked) so far.
    pub predicted: usize,
    pub last_answer: Option<LastAnswer>,
    pub last_update_us: Option<f64>,
    /// What the last event was, for the status line.
    pub last_event: Option<String>,
    /// The answers in effect, oldest first.
    pub history: Vec<HistoryEntry>,
    /// How many people answer each episode (`--overlap K`).
    pub overlap: usize,
    /// Each person as they are told about themselves: their gold record as of
    /// [`GOLD_LAG`] answers ago (so no change points at one episode), their quarantine too.
    pub annotators: Vec<super::TeamMember>,
    /// With gold episodes: the plasticity alarm.
    pub health: Option<super::HealthSummary>,
}

/// A person's own gold record on screen is as it was [`GOLD_LAG`] answers ago: told at
/// once, a change would say which episode was gold. Their quarantine too (issue 36: told at
/// once, it said their last gold answer was wrong).
pub const GOLD_LAG: usize = 10;

/// Each person as [`View::own_line`] tells them: gold answers, weight and quarantine as of
/// [`GOLD_LAG`] answers ago, the rest (labels) as now.
fn own_records(session: &Session, now: Vec<super::TeamMember>) -> Vec<super::TeamMember> {
    let answers: Vec<&super::Event> = match session.config().learner.team.active() {
        true => session.answers().collect(),
        // No gold episodes: nothing to lag, and no second pass over the answers.
        false => return now,
    };
    lagged(session.config(), &answers, now)
}

/// `now` (each person's record over `answers`, the answers in effect) with the gold answers,
/// weight and quarantine as they were before that person's own last [`GOLD_LAG`] answers:
/// what a person may be told of themselves.
pub(crate) fn lagged(
    config: &super::SessionConfig,
    answers: &[&super::Event],
    now: Vec<super::TeamMember>,
) -> Vec<super::TeamMember> {
    if !config.learner.team.active() {
        return now;
    }
    // Each person's record as it was before their own last GOLD_LAG answers: others'
    // answers do not move it (they would tick it while its reader does nothing).
    now.into_iter()
        .map(|mut m| {
            let mine: Vec<usize> = (0..answers.len())
                .filter(|&i| answers[i].annotator.as_deref() == Some(m.name.as_str()))
                .collect();
            // Up to the first of their last GOLD_LAG answers (none of theirs before it: 0).
            let cut = match mine.len().checked_sub(GOLD_LAG) {
                Some(k) => mine.get(k).copied().unwrap_or(answers.len()),
                None => 0,
            };
            let then = super::team_of(config, &answers[..cut]);
            let old = then.iter().find(|t| t.name == m.name);
            m.gold_answers = old.map_or(0, |t| t.gold_answers);
            m.gold_accuracy = old.and_then(|t| t.gold_accuracy);
            // The quarantine too: told at once, it says the last gold answer was wrong.
            m.quarantined_at = old.and_then(|t| t.quarantined_at);
            m.weight = old.map_or(1.0, |t| t.weight);
            m
        })
        .collect()
}

/// What a screen draws of one walk, from the pending rollout or from an answer's record.
struct Walk<'a> {
    path: Vec<Vp>,
    headings: Vec<f64>,
    steps: &'a [StepRecord],
    /// The graph policy's options at each decision, where the rollout kept them.
    options: &'a [Vec<Vp>],
    predicted_object: Option<String>,
    guess: Option<f32>,
    remembered: Vec<[Vp; 2]>,
    shaped: &'a [crate::policy::recall::Shaped],
    voted: Vec<String>,
}

/// Episode `task` (stream position `index`) walked as `walk`, as a screen draws it; `at` is
/// the split and how many people answer each episode.
fn episode_view(
    world: &World,
    (split, overlap): (Split, usize),
    episode: EpisodeRef,
    index: usize,
    task: crate::world::TaskRef,
    walk: Walk<'_>,
) -> PendingView {
    let (ep, scene) = world.episode(split, task);
    let frontiers = match walk.steps.first().and_then(|s| s.at) {
        Some(_) if !walk.options.is_empty() => walk.options.to_vec(),
        Some(_) => {
            let at: Vec<usize> = walk.steps.iter().filter_map(|s| s.at).collect();
            crate::policy::graph::TopoMap::frontiers(scene, &walk.path, &at)
        }
        None => Vec::new(),
    };
    let candidates = walk
        .path
        .iter()
        .zip(&walk.headings)
        .map(|(&v, &h)| crate::sim::candidates_at(scene, v, h))
        .collect();
    // The path's viewpoints, the frontiers', then each path viewpoint's neighbours (the
    // panorama's markers): every place a screen can point at has one number.
    let neighbours = walk
        .path
        .iter()
        .flat_map(|&v| scene.graph.neighbours(v).iter().map(|n| n.0));
    let mut places: Vec<Vp> = Vec::new();
    for v in walk
        .path
        .iter()
        .chain(frontiers.iter().flatten())
        .copied()
        .chain(neighbours)
    {
        if !places.contains(&v) {
            places.push(v);
        }
    }
    PendingView {
        episode,
        index,
        scene: ep.scene,
        scan: ep.scan.clone(),
        instruction: ep.instructions[task.instruction].clone(),
        memory: memory_lines(scene, walk.shaped, &places),
        places,
        path: walk.path,
        headings: walk.headings,
        steps: walk.steps.to_vec(),
        frontiers,
        predicted_object: walk.predicted_object,
        expert: ep.path.clone(),
        goal: ep.goal_viewpoint(),
        goal_object: match &ep.goal {
            Goal::Object { object, .. } => Some(scene.objects[*object].category.clone()),
            Goal::Viewpoint => None,
        },
        guess: walk.guess,
        remembered: walk.remembered,
        rule: ep.goal.rule(),
        rooms_known: !scene.regions.is_empty(),
        candidates,
        voted: walk.voted,
        overlap,
    }
}

impl PendingView {
    /// An answer in effect (`entry`, from [`View::history`]) as it walked, to watch again:
    /// what it was judged on, or for one waiting to be judged again its new walk. What
    /// memory did there is not kept with an answer, so `memory` and the remembered map are
    /// empty. `None` when the record does not fit `world` (another world's session).
    pub fn of_answer(world: &World, view: &View, entry: &HistoryEntry) -> Option<PendingView> {
        let r = entry.record.as_deref()?;
        let (split, task) = world.find_task(&r.episode_id).ok()?;
        if split != view.split {
            return None;
        }
        let (_, scene) = world.episode(split, task);
        let walk = Walk {
            path: r.trajectory.viewpoints(scene).ok()?,
            headings: r.trajectory.trajectory.iter().map(|t| t.1).collect(),
            steps: &r.steps,
            options: &[],
            predicted_object: r.predicted_object.clone(),
            guess: r.success_estimate,
            remembered: Vec::new(),
            shaped: &[],
            voted: r.votes.iter().filter_map(|v| v.annotator.clone()).collect(),
        };
        let episode = EpisodeRef {
            id: r.episode_id.clone(),
            seq: entry.seq,
        };
        let at = (split, view.overlap);
        Some(episode_view(world, at, episode, r.index, task, walk))
    }
}

impl View {
    pub fn of(session: &Session) -> View {
        let world: &Arc<World> = session.world();
        let config = session.config();
        let summary = session.summary();
        let predictor_busy = session.owes();
        let pending = session.pending().filter(|_| !predictor_busy).map(|p| {
            let walk = Walk {
                path: p.rollout.path.clone(),
                headings: p
                    .rollout
                    .trajectory
                    .trajectory
                    .iter()
                    .map(|t| t.1)
                    .collect(),
                steps: &p.steps,
                options: &p.rollout.options,
                predicted_object: p.rollout.predicted_object.map(|o| {
                    let (_, scene) = world.episode(config.split, p.task);
                    scene.objects[o].id.clone()
                }),
                guess: (!session.is_external()).then_some(p.judged.guess),
                remembered: p
                    .rollout
                    .remembered
                    .iter()
                    .flat_map(|(&a, to)| to.iter().filter(move |e| a < e.0).map(move |e| [a, e.0]))
                    .collect(),
                shaped: &p.rollout.shaped,
                voted: session
                    .pending_votes()
                    .into_iter()
                    .filter_map(|v| v.annotator)
                    .collect(),
            };
            let at = (config.split, config.learner.team.overlap);
            episode_view(world, at, p.episode.clone(), p.index, p.task, walk)
        });
        // From the newest: the predictor's answers after a person's last, that answer, and
        // the one before it (whose weights it started from).
        let mut newest = session.answers().rev();
        let mut after: Vec<&super::Event> = Vec::new();
        let person = loop {
            match newest.next() {
                Some(e) if e.is_auto() => after.push(e),
                other => break other,
            }
        };
        let previous = person.and_then(|_| newest.next());
        let undone = session
            .events()
            .last()
            .is_some_and(|e| matches!(e.action, super::Action::Undo | super::Action::Relabel));
        // Echoed only right after it was given (after an undo the status says so instead).
        let last_answer = person.filter(|_| !undone).map(|e| {
            let record = e.record.as_deref();
            // The weights before it: the answer before's, else the initial policy's.
            let before = previous
                .and_then(|p| p.record.as_deref())
                .map(|r| r.weight_l1)
                .or(summary.curves.weight_l1_start);
            let updated = record.filter(|r| r.update.updated);
            LastAnswer {
                stop: session.last_stop(),
                stopped: record
                    .and_then(|r| r.steps.last())
                    .map(|s| s.action + 1 == s.probs.len()),
                annotator: e.annotator.clone(),
                weight_change: updated.zip(before).map(|(r, b)| r.weight_l1 - b),
                grad_norm: updated.map(|r| r.update.grad_norm),
                episode_id: e.episode_id.clone(),
                feedback: record.and_then(|r| r.feedback),
                unsure: e.unsure(),
                guess: record.and_then(|r| r.success_estimate),
                predicted_after: after.len(),
                labelled_after: after
                    .iter()
                    .filter(|e| e.record.as_ref().is_some_and(|r| r.feedback.is_some()))
                    .count(),
            }
        });
        let name = |a: super::Action| {
            serde_json::to_value(a)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default()
        };
        let events = session.events();
        let said = |e: &super::Event| Feedback::word(e.record.as_ref().and_then(|r| r.feedback));
        let last_event = events.last().map(|e| {
            let who = |r: &super::Event| r.annotator.clone().unwrap_or("someone".into());
            // What an undo or a relabel changed: whose answer, which, on which episode.
            let before = e
                .undone
                .and_then(|k| latest_answer(&events[..events.len() - 1], k));
            match (e.action, before) {
                (super::Action::Undo, Some(r)) => format!(
                    "event {}: undo — removed {}'s {} on {} (event {})",
                    e.seq,
                    who(r),
                    name(r.action),
                    r.episode_id,
                    r.seq
                ),
                (super::Action::Relabel, Some(r)) => {
                    let later = e.redo.len().saturating_sub(1);
                    // Those whose episodes now walk elsewhere wait to be judged again.
                    let moved = e.redo[1.min(e.redo.len())..]
                        .iter()
                        .filter(|x| x.record.as_ref().is_some_and(|r| r.stale.is_some()))
                        .count();
                    // What asks something of the reader first: a narrow status row keeps
                    // the front and cuts the rest at a word.
                    let mut out = format!("event {}: ", e.seq);
                    if moved > 0 {
                        out += &format!(
                            "{moved} answer{} to judge again (their walks moved) · ",
                            if moved == 1 { "" } else { "s" }
                        );
                    }
                    out += &format!(
                        "changed {}'s {} on {} (event {}) to {}",
                        who(r),
                        said(r),
                        r.episode_id,
                        r.seq,
                        e.redo.first().map_or("?", said)
                    );
                    if later > 0 {
                        out += &format!(
                            " · {later} later answer{} applied again",
                            if later == 1 { "" } else { "s" }
                        );
                    }
                    out
                }
                _ => format!("event {}: {} {}", e.seq, name(e.action), e.episode_id),
            }
        });
        View {
            session: config.name.clone(),
            world_name: config.world.clone(),
            split: config.split,
            learner: config.learner.describe(),
            progress: session.progress(),
            pace: Pace::of(session),
            next_seq: session.next_seq(),
            // Undo reverts a person's answer (the predictor's go with it), or a revert.
            can_undo: person.is_some() || session.undoable_revert().is_some(),
            pending,
            predictor_busy,
            feedback_sr: summary.feedback_sr,
            ground_truth_sr: summary.metrics.as_ref().map(|m| m.sr),
            base_sr: summary.base_metrics.as_ref().map(|m| m.sr),
            truth_hidden: summary.truth_hidden,
            labelled: summary.labelled,
            predicted: summary.predicted,
            last_answer,
            last_update_us: summary.last_update_us,
            curves: summary.curves,
            last_event,
            history: session.history(),
            overlap: config.learner.team.overlap,
            annotators: own_records(session, summary.annotators),
            health: summary.health,
        }
    }

    /// The answers waiting to be judged again, oldest first: a change of an earlier answer
    /// re-rolled their episodes, which now walk elsewhere ([`super::StaleVerdict`]). Both
    /// front ends show them before the next episode.
    pub fn judge_again(&self) -> impl Iterator<Item = &HistoryEntry> {
        self.history.iter().filter(|e| e.stale().is_some())
    }

    /// With several people per episode, what the pending one waits for: `you answered; waiting
    /// for 1 more person (ana answered)`; `None` with one person per episode.
    pub fn waiting_line(&self, me: Option<&str>) -> Option<String> {
        let p = self.pending.as_ref().filter(|p| p.overlap > 1)?;
        let me = me.unwrap_or(crate::learn::team::UNNAMED);
        let left = p.overlap - p.voted.len();
        let more = format!(
            "{left} more {}",
            if left == 1 { "person" } else { "people" }
        );
        let others: Vec<&str> = p
            .voted
            .iter()
            .map(String::as_str)
            .filter(|n| *n != me)
            .collect();
        let who = match others.is_empty() {
            true => String::new(),
            false => format!(" ({} answered)", others.join(", ")),
        };
        Some(match p.voted.iter().any(|n| n == me) {
            true => format!("you answered; waiting for {more}{who}"),
            false => format!(
                "{} people answer each episode; {more} to go{who}",
                p.overlap
            ),
        })
    }

    /// What `me` is told about themselves ([`super::TeamMember::own_line`]): their gold answers and
    /// weight, or their quarantine.
    pub fn own_line(&self, me: Option<&str>) -> Option<String> {
        let me = me.unwrap_or(crate::learn::team::UNNAMED);
        self.annotators.iter().find(|m| m.name == me)?.own_line()
    }
}

/// The latest version of answer `seq` in `events`: a relabel's re-made one, else its own
/// line (event `seq` is line `seq` of the log).
fn latest_answer(events: &[super::Event], seq: u64) -> Option<&super::Event> {
    for e in events.iter().rev() {
        if let Some(r) = e.redo.iter().find(|r| r.seq == seq) {
            return Some(r);
        }
    }
    let e = events.get(usize::try_from(seq).ok()?.checked_sub(1)?)?;
    (e.seq == seq && e.is_answer()).then_some(e)
}
