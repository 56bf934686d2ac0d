//! Headless online adaptation: one stream of unseen episodes, each rolled out, judged by an
//! oracle and learned from, beside the frozen base policy on the same stream; then the
//! adapted policy, frozen, on held-out episodes the stream never contained.
//!
//! Independent RNG streams (all derived from the one recorded seed) drive the order, the
//! rollouts, the learner (SGR masks) and the oracle, so the base policy's outcomes are the same
//! whichever method runs, and a run is bit-identical to any other with the same
//! configuration. When actions are sampled, the base and the adapted policy draw episode `i`
//! from the same generator state (common random numbers): with unchanged weights they take
//! the same path, so a difference between them is the learner's doing, not the dice's, and
//! ASR compares the same sample before and after adaptation as the paper intends.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::learn::core::config::LearnerConfig;
use crate::learn::labels::health::Observed;
use crate::learn::labels::predictor::PredictorQuality;
use crate::learn::run::evaluate::{Scored, evaluate};
use crate::learn::run::online::{Label, Lesson, Online, Played, Taught, rng};
use crate::learn::run::sim_team::SimTeam;
pub use crate::learn::run::sim_team::{AnnotatorReport, OverlapReport};
pub use crate::learn::run::stream::{Order, StreamPlan, plan_stream};
use crate::learn::update::learner::UpdateStats;
use crate::metrics::{AdaptationRates, EpisodeScore, Metrics, adaptation_rates, summarize};
use crate::oracle::{Feedback, OracleError, OracleSpec, OracleStats, Seen, Verdict};
use crate::policy::agent::{Agent, Rollout, RolloutMode};
use crate::world::{Split, TaskRef, World};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdaptConfig {
    pub split: Split,
    pub learner: LearnerConfig,
    pub oracle: OracleSpec,
    pub order: Order,
    pub rollout: RolloutMode,
    /// Stream length cap (default: every stream episode once).
    pub episodes: Option<usize>,
    pub seed: u64,
    /// Fraction of the split's paths (all their instructions) held out of the stream.
    pub heldout_fraction: f64,
    /// After the stream, also score the adapted policy (frozen, greedy) on val-seen beside the
    /// base policy: forgetting (Table 6).
    pub eval_seen: bool,
}

/// The defaults of `feedtta adapt`: the default learner on val-unseen in general order with
/// the ground-truth oracle, actions sampled at temperature 0.5, 20 % of the paths held out.
impl Default for AdaptConfig {
    fn default() -> Self {
        AdaptConfig {
            split: Split::ValUnseen,
            learner: LearnerConfig::default(),
            oracle: OracleSpec::Gt,
            order: Order::General,
            rollout: RolloutMode::Sample { temperature: 0.5 },
            episodes: None,
            seed: 0,
            heldout_fraction: 0.2,
            eval_seen: false,
        }
    }
}

/// Metrics of one run in the paper's table form, in percent (rates) and metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    pub episodes: usize,
    pub tl: f64,
    pub ne: f64,
    pub sr: f64,
    pub osr: f64,
    pub spl: f64,
    pub rgs: Option<f64>,
    pub rgspl: Option<f64>,
    pub asr: Option<f64>,
    pub psr: Option<f64>,
    pub csr: Option<f64>,
}

impl TableRow {
    fn new(m: Metrics, rates: Option<AdaptationRates>) -> Self {
        TableRow {
            episodes: m.episodes,
            tl: m.tl,
            ne: m.ne,
            sr: m.sr,
            osr: m.osr,
            spl: m.spl,
            rgs: m.rgs,
            rgspl: m.rgspl,
            asr: rates.and_then(|r| r.asr),
            psr: rates.and_then(|r| r.psr),
            csr: rates.and_then(|r| r.csr),
        }
    }
}

/// One episode of an `adapt` stream as its report lists it (`per_episode`); a session's
/// logged episode is [`crate::session::EpisodeRecord`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StreamEpisode {
    pub instr_id: String,
    pub scan: String,
    /// Ground-truth success of the adapted policy's episode (what SR counts).
    pub success: bool,
    pub base_success: bool,
    pub feedback: Option<Feedback>,
    pub tl: f64,
    pub ne: f64,
    pub base_tl: f64,
    pub gt_path_length: f64,
    pub updated: bool,
    pub grad_norm: f32,
    pub reversed_fraction: f32,
    /// What a perfect judge would say (success with the right object, for object goals).
    pub success_verdict: bool,
    /// Whether the oracle was asked (`--budget`, `--query`).
    pub asked: bool,
    /// The success predictor's P(success), made before the episode was labelled.
    pub guess: f32,
    /// The predictor's own label, for an episode not asked about (`--self-label`).
    pub self_label: Option<Feedback>,
    /// Who answered, with a team oracle or gold episodes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub annotator: Option<String>,
    /// A gold episode (its outcome known, every member of a team asked).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub gold: bool,
    /// With `--overlap K`: each member's answer, merged into `feedback`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub votes: Vec<(String, Feedback)>,
}

use crate::learn::run::curves::{CurvePoint, CurveTally, HouseTally};
pub use crate::learn::run::curves::{Curves, HouseCurve};

/// Wall-clock medians. They differ run to run, so they are written only when asked for
/// (`--timing`), keeping the report byte-identical for identical runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    pub rollout_us_median: Option<f64>,
    pub update_us_median: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AdaptReport {
    pub config: serde_json::Value,
    pub metrics: TableRow,
    pub base_metrics: TableRow,
    /// The base policy scored greedily on the stream (when the stream is sampled).
    pub base_greedy_metrics: Option<TableRow>,
    pub heldout_metrics: TableRow,
    pub heldout_base_metrics: TableRow,
    /// With `eval_seen`: the adapted and the base policy on val-seen, greedy.
    pub seen_metrics: Option<TableRow>,
    pub seen_base_metrics: Option<TableRow>,
    pub curves: Curves,
    /// SR of the k-th stream episode in its house (what a memory of houses moves).
    pub house_curve: HouseCurve,
    /// With `--memory on`: what the memory held after the stream.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub memory: Option<MemorySize>,
    /// With `--map on`: what the map held after the stream.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map: Option<MapSize>,
    pub per_episode: Vec<StreamEpisode>,
    pub timing: Timing,
    /// The oracle's feedback against the ground truth (the form of Table 4).
    pub oracle_quality: OracleQuality,
    /// Labels asked of the oracle over the stream.
    pub labels_used: usize,
    /// The success predictor's guesses against the ground truth, over the stream episodes
    /// played after its first label.
    pub predictor: PredictorQuality,
    /// With a team oracle or gold episodes: each annotator, in turn order.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub annotators: Vec<AnnotatorReport>,
    /// With `--overlap K`: how the answers agreed and what merging them gave.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub overlap: Option<OverlapReport>,
    /// With gold episodes: the plasticity alarm ([`crate::learn::labels::health`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub health: Option<HealthReport>,
}

/// The plasticity alarm over a run: the adapted and the base policy's SR over the alarm's
/// window at each gold episode, and where the alarm fired (and froze updates).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct HealthReport {
    pub gold_sr: Vec<GoldPoint>,
    pub alarms: Vec<usize>,
    pub frozen_at: Option<usize>,
}

impl HealthReport {
    /// Gold episode `index`: what the alarm made of it, and the window's SRs after it.
    fn push(&mut self, index: usize, observed: Observed, window: Option<(f64, f64)>) {
        self.gold_sr.push(GoldPoint {
            index,
            adapted_sr: window.map(|w| w.0),
            base_sr: window.map(|w| w.1),
        });
        if observed.alarm {
            self.alarms.push(index);
        }
        if observed.frozen_now {
            self.frozen_at.get_or_insert(index);
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoldPoint {
    /// Stream position of the gold episode.
    pub index: usize,
    /// SR over the last window of gold episodes (`None` until it is full).
    pub adapted_sr: Option<f64>,
    pub base_sr: Option<f64>,
}

/// The memory's size after a stream.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MemorySize {
    pub episodes: usize,
    pub viewpoints: usize,
    pub houses: usize,
    /// Values its learner state holds (`memory.*` keys, f32 each).
    pub state_values: usize,
}

/// The map's size after a stream.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapSize {
    pub walks: usize,
    /// Viewpoints stood at, over every house.
    pub places: usize,
    pub houses: usize,
    /// Values its learner state holds (`map.*` keys, f32 each).
    pub state_values: usize,
}

/// How good the feedback was: accuracy, precision and recall of its success judgments over
/// the episodes it judged, and how many it left without feedback.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OracleQuality {
    pub oracle: String,
    pub agreement: crate::metrics::Agreement,
    pub episodes: usize,
    pub no_feedback: usize,
    #[serde(flatten)]
    pub stats: OracleStats,
}

/// How many f32 values `write` puts into a learner state.
fn state_values(write: impl FnOnce(&mut crate::learn::core::LearnerState)) -> usize {
    let mut state = crate::learn::core::LearnerState::new();
    write(&mut state);
    state.values().map(Vec::len).sum()
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Progress callback: (episodes done, total).
pub type Progress<'a> = dyn FnMut(usize, usize) + 'a;

#[derive(Debug, thiserror::Error)]
pub enum AdaptError {
    #[error(transparent)]
    Oracle(#[from] OracleError),
}

/// One stream episode as it was learned from, for observers (a recording).
#[derive(Debug)]
pub struct AdaptStep<'a> {
    pub index: usize,
    pub split: Split,
    pub task: TaskRef,
    pub rollout: &'a Rollout,
    pub feedback: Option<Feedback>,
    /// Ground truth of the episode (the oracle's input; the learner never sees it).
    pub success: bool,
    pub stats: UpdateStats,
    pub weight_l1: f64,
}

/// Runs the stream. `config_record` is copied into the report verbatim.
pub fn run_adapt(
    world: &World,
    agent: &mut Agent,
    base_params: &[f32],
    config: &AdaptConfig,
    config_record: serde_json::Value,
    measure_time: bool,
    progress: &mut Progress<'_>,
) -> Result<AdaptReport, AdaptError> {
    run_adapt_observed(
        world,
        agent,
        base_params,
        config,
        config_record,
        measure_time,
        progress,
        &mut |_| {},
    )
}

/// [`run_adapt`], calling `observe` after every stream episode's update.
#[allow(clippy::too_many_arguments)]
pub fn run_adapt_observed(
    world: &World,
    agent: &mut Agent,
    base_params: &[f32],
    config: &AdaptConfig,
    config_record: serde_json::Value,
    measure_time: bool,
    progress: &mut Progress<'_>,
    observe: &mut dyn FnMut(&AdaptStep<'_>),
) -> Result<AdaptReport, AdaptError> {
    let split = config.split;
    let plan = plan_stream(
        world,
        split,
        config.order,
        config.seed,
        config.heldout_fraction,
        config.episodes,
    );
    let total: usize = plan.segments.iter().map(|(s, _)| s.len()).sum();
    let mut team = SimTeam::new(&config.oracle, config.seed, &config.learner.team)?;
    let mut online = Online::new(
        agent.clone(),
        base_params.to_vec(),
        &config.learner,
        config.rollout,
        config.seed,
    );
    let mut eval_rng = rng(config.seed, 6);
    let sampling = matches!(config.rollout, RolloutMode::Sample { .. });
    let mut records = Vec::with_capacity(total);
    let mut scores: Vec<EpisodeScore> = Vec::new();
    let mut base_scores: Vec<EpisodeScore> = Vec::new();
    let mut base_greedy_scores: Vec<EpisodeScore> = Vec::new();
    let mut held_scores: Vec<EpisodeScore> = Vec::new();
    let mut held_base_scores: Vec<EpisodeScore> = Vec::new();
    let mut curves = Curves::default();
    let mut tally = CurveTally::default();
    let mut houses = HouseTally::default();
    let (mut rollout_us, mut update_us) = (Vec::new(), Vec::new());

    let mut guesses: Vec<(f32, bool)> = Vec::new();
    let mut health = HealthReport::default();
    let mut index = 0;
    let mut last_params = base_params.to_vec();
    for (segment, heldout) in &plan.segments {
        online.reset();
        for &task in segment {
            let (ep, scene) = world.episode(split, task);
            let base = online.play_base(world, split, task, index, config.rollout);
            if sampling {
                let greedy = online.play_base(world, split, task, index, RolloutMode::Greedy);
                base_greedy_scores.push(greedy.score);
            }
            let t0 = std::time::Instant::now();
            let Played { rollout, score } = online.play(world, split, task, index);
            let t1 = std::time::Instant::now();
            let truth = Verdict::of(&score);
            let end = rollout.trajectory.trajectory.last();
            let seen = Seen {
                scene,
                instruction: &ep.instructions[task.instruction],
                viewpoint: rollout.path[rollout.path.len() - 1],
                heading: end.map_or(ep.heading, |p| p.1),
            };
            let judged = online.judge(world, split, task, &rollout, total - index);
            // Gold whether asked or not (the alarm reads every gold outcome); answered only
            // when asked.
            let gold_episode = online.is_gold(index);
            let answers = team.ask(
                &online,
                &config.learner.team,
                judged.ask,
                judged.ask && gold_episode,
                index,
                total,
                truth,
                &seen,
            )?;
            let feedback = answers.feedback;
            let t2 = std::time::Instant::now();
            let label = if judged.ask {
                Label::Asked(feedback)
            } else {
                Label::NotAsked
            };
            let labelled = online.predictor_labels() > 0;
            let name = team.learner_name(&answers);
            let votes = team.votes(&answers);
            let voted: Vec<(&str, Feedback)> =
                votes.iter().map(|(n, f)| (n.as_str(), *f)).collect();
            let Taught { learned, observed } = online.teach(
                world,
                split,
                Lesson {
                    base: Some(Verdict::of(&base.score).success),
                    by: name.as_deref(),
                    votes: &voted,
                    ..Lesson::new(task, index, &rollout, &judged, label, truth)
                },
            );
            if gold_episode {
                let window = online.health().window_sr(&config.learner.team);
                health.push(index, observed, window);
            }
            team.after_learning(&mut online, &answers, index, total, truth, &seen)?;
            let stats: UpdateStats = learned.stats;
            let t3 = std::time::Instant::now();
            if labelled {
                guesses.push((judged.guess, truth.success));
            }
            if measure_time {
                rollout_us.push((t1 - t0).as_secs_f64() * 1e6);
                if stats.updated {
                    update_us.push((t3 - t2).as_secs_f64() * 1e6);
                }
            }
            index += 1;
            tally.push(
                &mut curves,
                CurvePoint {
                    truth: Some((score.success, base.score.success)),
                    feedback,
                    weight_l1: online.weight_l1(),
                },
            );
            houses.push(
                &ep.scan,
                feedback,
                Some((score.success, base.score.success)),
            );
            observe(&AdaptStep {
                index: index - 1,
                split,
                task,
                rollout: &rollout,
                feedback,
                success: truth.success,
                stats,
                weight_l1: online.weight_l1(),
            });
            records.push(StreamEpisode {
                instr_id: ep.instr_id(task.instruction),
                scan: ep.scan.clone(),
                success: score.success,
                base_success: base.score.success,
                feedback,
                tl: score.tl,
                ne: score.ne,
                base_tl: base.score.tl,
                gt_path_length: scene.graph.distance(ep.start(), ep.goal_viewpoint()),
                updated: stats.updated,
                grad_norm: stats.grad_norm,
                reversed_fraction: stats.reversed_fraction,
                success_verdict: truth.success,
                asked: judged.ask,
                guess: judged.guess,
                self_label: (!judged.ask).then_some(learned.feedback).flatten(),
                annotator: team.annotator(&answers, judged.ask),
                gold: answers.gold,
                votes,
            });
            scores.push(score);
            base_scores.push(base.score);
            progress(index, total);
        }
        // Held-out: the adapted policy frozen, greedy, beside the greedy base policy.
        // Its memory is read, never written.
        let held: Vec<Scored> = online.evaluate(
            true,
            world,
            split,
            heldout,
            RolloutMode::Greedy,
            &mut eval_rng,
        );
        held_scores.extend(held.into_iter().map(|s| s.score));
        let held_base = online.evaluate(
            false,
            world,
            split,
            heldout,
            RolloutMode::Greedy,
            &mut eval_rng,
        );
        held_base_scores.extend(held_base.into_iter().map(|s| s.score));
        last_params = online.params().to_vec();
    }
    // Forgetting: the last segment's adapted weights on the training houses' new episodes.
    let (mut seen_metrics, mut seen_base_metrics) = (None, None);
    if config.eval_seen {
        let tasks = world.tasks(Split::ValSeen);
        let summary = |agent: &mut Agent, p: &[f32], rng: &mut ChaCha8Rng| {
            let scored = evaluate(
                agent,
                p,
                world,
                Split::ValSeen,
                &tasks,
                RolloutMode::Greedy,
                rng,
            );
            let scores: Vec<EpisodeScore> = scored.into_iter().map(|s| s.score).collect();
            scores
        };
        let adapted = summary(agent, &last_params, &mut eval_rng);
        let base = summary(agent, base_params, &mut eval_rng);
        let rates = adaptation_rates(
            &base.iter().map(|s| s.success).collect::<Vec<_>>(),
            &adapted.iter().map(|s| s.success).collect::<Vec<_>>(),
        );
        seen_metrics = Some(TableRow::new(summarize(&adapted), Some(rates)));
        seen_base_metrics = Some(TableRow::new(summarize(&base), None));
    }
    let succ = |v: &[EpisodeScore]| v.iter().map(|s| s.success).collect::<Vec<bool>>();
    let rates = adaptation_rates(&succ(&base_scores), &succ(&scores));
    let held_rates = adaptation_rates(&succ(&held_base_scores), &succ(&held_scores));
    Ok(AdaptReport {
        config: config_record,
        metrics: TableRow::new(summarize(&scores), Some(rates)),
        base_metrics: TableRow::new(summarize(&base_scores), None),
        base_greedy_metrics: sampling.then(|| TableRow::new(summarize(&base_greedy_scores), None)),
        heldout_metrics: TableRow::new(summarize(&held_scores), Some(held_rates)),
        heldout_base_metrics: TableRow::new(summarize(&held_base_scores), None),
        seen_metrics,
        seen_base_metrics,
        curves,
        house_curve: houses.curve(),
        memory: online.memory().map(|m| MemorySize {
            episodes: m.len(),
            viewpoints: m.viewpoints(),
            houses: m.houses(),
            state_values: state_values(|s| m.state(s)),
        }),
        map: online.map().map(|m| MapSize {
            walks: m.walks(),
            places: m.places(),
            houses: m.houses(),
            state_values: state_values(|s| m.state(s)),
        }),
        overlap: team.overlap(&config.learner.team),
        health: config.learner.team.active().then_some(health),
        annotators: team.annotators(&online),
        oracle_quality: OracleQuality {
            oracle: team.oracle_name(&config.oracle),
            agreement: crate::metrics::Agreement::of(
                records
                    .iter()
                    .filter_map(|r| Some((r.feedback?, r.success_verdict))),
            ),
            episodes: records.len(),
            no_feedback: records.iter().filter(|r| r.feedback.is_none()).count(),
            stats: team.stats(),
        },
        labels_used: online.labels_used(),
        predictor: PredictorQuality::of(&guesses),
        per_episode: records,
        timing: Timing {
            rollout_us_median: median(rollout_us),
            update_us_median: median(update_us),
        },
    })
}
