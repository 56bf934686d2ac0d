//! Pretraining, the learners and the online runner on a compact world: determinism, what the
//! learner may touch, and that the goal never reaches it.

use feedtta::learn::adapt::{AdaptConfig, Order, run_adapt};
use feedtta::learn::pretrain::{PretrainConfig, pretrain};
use feedtta::learn::{LearnerConfig, Method, RegKind, Signal, Step, build};
use feedtta::oracle::{Feedback, OracleSpec};
use feedtta::policy::agent::{Agent, RolloutMode};
use feedtta::policy::{Model, ModelConfig};
use feedtta::sim::DEFAULT_STEP_CAP;
use feedtta::world::synth::{SynthConfig, generate};
use feedtta::world::{Goal, Split, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::OnceLock;

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| generate("compact", 11, &SynthConfig::compact()).unwrap())
}

fn agent() -> Agent {
    let model = Model::new(ModelConfig {
        hidden: 16,
        ..ModelConfig::default()
    })
    .unwrap();
    Agent::new(model, world().lexicon.clone(), DEFAULT_STEP_CAP)
}

fn base() -> &'static (Vec<f32>, feedtta::learn::pretrain::PretrainReport) {
    static B: OnceLock<(Vec<f32>, feedtta::learn::pretrain::PretrainReport)> = OnceLock::new();
    B.get_or_init(|| {
        let config = PretrainConfig {
            epochs: 6,
            ..PretrainConfig::default()
        };
        pretrain(world(), &mut agent(), &config, &mut |_, _, _| true).expect("never stopped")
    })
}

fn learner(method: Method, kind: RegKind) -> LearnerConfig {
    let mut config = LearnerConfig {
        method,
        lr: 0.001,
        max_grad_norm: None,
        ..LearnerConfig::default()
    };
    config.reg.kind = kind;
    config.check().unwrap()
}

/// The base policy adapted on the compact world's stream under `config`.
fn adapt(config: &AdaptConfig) -> feedtta::learn::adapt::AdaptReport {
    run_adapt(
        world(),
        &mut agent(),
        &base().0,
        config,
        serde_json::json!({}),
        false,
        &mut |_, _| {},
    )
    .unwrap()
}

fn adapt_config(method: Method, oracle: OracleSpec) -> AdaptConfig {
    AdaptConfig {
        split: Split::ValUnseen,
        learner: learner(method, RegKind::Sgr),
        oracle,
        order: Order::General,
        rollout: RolloutMode::Sample { temperature: 1.0 },
        episodes: Some(40),
        seed: 3,
        heldout_fraction: 0.2,
        eval_seen: false,
    }
}

#[test]
fn pretraining_learns_to_imitate_the_expert() {
    let (params, report) = base();
    let first = &report.epochs[0];
    let last = report.epochs.last().unwrap();
    assert!(
        last.accuracy > first.accuracy + 0.05,
        "{first:?} -> {last:?}"
    );
    assert!(params.iter().all(|x| x.is_finite()));
    assert_eq!(
        report.val_seen.episodes,
        world().tasks(Split::ValSeen).len()
    );
}

#[test]
fn adapt_is_deterministic_and_the_base_does_not_depend_on_the_method() {
    let run = |method| {
        let r = adapt(&adapt_config(method, OracleSpec::Gt));
        serde_json::to_string(&r).unwrap()
    };
    let a = run(Method::Feedtta);
    assert_eq!(a, run(Method::Feedtta), "same seed, same bytes");
    let j: serde_json::Value = serde_json::from_str(&a).unwrap();
    let n: serde_json::Value = serde_json::from_str(&run(Method::None)).unwrap();
    assert_eq!(j["base_metrics"], n["base_metrics"]);
    assert_eq!(j["heldout_base_metrics"], n["heldout_base_metrics"]);
    // The frozen policy's weights never move; FeedTTA's do.
    let l1 = |v: &serde_json::Value| {
        v["curves"]["weight_l1"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect::<Vec<_>>()
    };
    let frozen = l1(&n);
    assert!(frozen.windows(2).all(|w| w[0] == w[1]));
    let adapted = l1(&j);
    assert!(adapted.first() != adapted.last());
    assert_eq!(j["per_episode"].as_array().unwrap().len(), 40);
}

#[test]
fn sparse_oracles_give_fewer_updates() {
    let updates = |oracle| {
        let r = adapt(&adapt_config(Method::Feedtta, oracle));
        r.per_episode.iter().filter(|e| e.updated).count()
    };
    assert_eq!(updates(OracleSpec::Gt), 40);
    assert_eq!(updates(OracleSpec::Interval { every: 10 }), 4);
    assert_eq!(updates(OracleSpec::FirstK { fraction: 0.25 }), 10);
}

/// The learner sees the trajectory and F only: an episode whose goal is moved elsewhere gives
/// the same rollout and, with the same feedback, the same update.
#[test]
fn the_goal_never_reaches_the_policy_or_the_learner() {
    let (params, _) = base();
    let w = world();
    let ep = w
        .episodes(Split::ValUnseen)
        .iter()
        .find(|e| matches!(e.goal, Goal::Viewpoint))
        .unwrap();
    let scene = &w.scenes[ep.scene];
    let mut moved = ep.clone();
    let far = (0..scene.viewpoints.len())
        .max_by(|&a, &b| {
            scene
                .graph
                .distance(ep.start(), a)
                .total_cmp(&scene.graph.distance(ep.start(), b))
        })
        .unwrap();
    moved.path = scene.graph.shortest_path(ep.start(), far).unwrap();
    let run = |episode: &feedtta::world::Episode| {
        let mut a = agent();
        let mut p = params.clone();
        let mode = RolloutMode::Sample { temperature: 1.0 };
        let rollout = a.rollout(
            &p,
            scene,
            episode,
            0,
            mode,
            &mut ChaCha8Rng::seed_from_u64(1),
            None,
        );
        let mut l = build(&learner(Method::Feedtta, RegKind::Sgr), &a.model);
        let signal = Signal {
            feedback: Some(Feedback::Fail),
            dense: None,
            temperature: 1.0,
            weight: 1.0,
        };
        let rng = &mut ChaCha8Rng::seed_from_u64(2);
        l.update(
            Step {
                model: &a.model,
                params: &mut p,
                tape: &mut a.tape,
                rollout: &rollout,
                rng,
            },
            signal,
        );
        (rollout.trajectory, p)
    };
    assert_eq!(run(ep), run(&moved));
}

#[test]
fn every_learner_changes_only_the_adaptable_dimensions() {
    let (params, _) = base();
    let w = world();
    for method in [Method::Feedtta, Method::Tent, Method::Fstta, Method::Dense] {
        let mut a = agent();
        let mut p = params.clone();
        let mut l = build(&learner(method, RegKind::Sgr), &a.model);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for ep in w.episodes(Split::ValUnseen).iter().take(12) {
            let scene = &w.scenes[ep.scene];
            let rollout = a.rollout(
                &p,
                scene,
                ep,
                0,
                RolloutMode::Sample { temperature: 1.0 },
                &mut rng,
                None,
            );
            let dense = feedtta::learn::DenseReward {
                distances: rollout
                    .path
                    .iter()
                    .map(|&v| scene.graph.distance(v, ep.goal_viewpoint()))
                    .collect(),
                success: false,
            };
            let signal = Signal {
                feedback: Some(Feedback::Fail),
                dense: Some(&dense),
                temperature: 1.0,
                weight: 1.0,
            };
            l.update(
                Step {
                    model: &a.model,
                    params: &mut p,
                    tape: &mut a.tape,
                    rollout: &rollout,
                    rng: &mut rng,
                },
                signal,
            );
        }
        let mask = a.model.adaptable_mask();
        let changed = p
            .iter()
            .zip(params)
            .zip(mask)
            .filter(|((x, y), _)| x != y)
            .collect::<Vec<_>>();
        assert!(!changed.is_empty(), "{method:?} changed nothing");
        assert!(
            changed.iter().all(|(_, m)| **m),
            "{method:?} touched a frozen weight"
        );
    }
}

#[test]
fn experiments_on_two_threads_match_sequential_runs() {
    use feedtta::learn::experiment::{Variant, run_variants};
    let (params, _) = base();
    let a = agent();
    let variants = vec![
        Variant {
            label: "gt".into(),
            flags: String::new(),
            config: adapt_config(Method::Feedtta, OracleSpec::Gt),
        },
        Variant {
            label: "none".into(),
            flags: String::new(),
            config: adapt_config(Method::None, OracleSpec::Gt),
        },
    ];
    let results =
        run_variants(world(), &a.model, params, &variants, &[3, 4], 2, &|_, _| {}).unwrap();
    assert_eq!(results.len(), 2);
    for (v, r) in variants.iter().zip(&results) {
        assert_eq!(
            r.reports.iter().map(|(s, _)| *s).collect::<Vec<_>>(),
            vec![3, 4]
        );
        for (seed, report) in &r.reports {
            let mut config = v.config.clone();
            config.seed = *seed;
            let alone = adapt(&config);
            assert_eq!(
                serde_json::to_string(report).unwrap(),
                serde_json::to_string(&alone).unwrap()
            );
        }
    }
}

#[test]
fn a_budget_is_never_exceeded_and_only_asked_episodes_reach_the_oracle() {
    use feedtta::learn::{Query, SelfLabel};
    for query in [Query::First, Query::Entropy, Query::Uncertain] {
        let mut config = adapt_config(Method::Feedtta, OracleSpec::Gt);
        config.episodes = Some(60);
        config.learner.labels.budget = Some(12);
        config.learner.labels.query = query;
        config.learner.labels.self_label = SelfLabel::Predictor { confidence: 0.6 };
        config.learner.labels.replay = 2;
        let r = adapt(&config);
        assert!(r.labels_used <= 12, "{query:?}: {}", r.labels_used);
        let asked = r.per_episode.iter().filter(|e| e.asked).count();
        assert_eq!(asked, r.labels_used, "{query:?}");
        for e in &r.per_episode {
            // The oracle answers only what it was asked; the predictor labels only the rest.
            assert!(e.asked || e.feedback.is_none(), "{query:?}: {e:?}");
            assert!(!e.asked || e.self_label.is_none(), "{query:?}: {e:?}");
            assert!((0.0..=1.0).contains(&e.guess));
        }
        if query == Query::First {
            assert!(r.per_episode[..12].iter().all(|e| e.asked));
        }
        assert_eq!(r.predictor.judged, 59, "guesses after the first label");
        // Same configuration, same bytes.
        let again = adapt(&config);
        assert_eq!(
            serde_json::to_string(&r).unwrap(),
            serde_json::to_string(&again).unwrap()
        );
    }
}

#[test]
fn atena_sharpens_after_success_and_flattens_after_failure() {
    let (params, _) = base();
    let w = world();
    let mut agent = agent();
    let ep = &w.episodes(Split::ValUnseen)[0];
    let scene = &w.scenes[ep.scene];
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let config = learner(Method::Atena, RegKind::None);
    // The first decision's state does not depend on the parameters: its entropy compares.
    let mean_entropy = |agent: &mut Agent, p: &[f32]| {
        let mut unused = ChaCha8Rng::seed_from_u64(0);
        let r = agent.rollout(p, scene, ep, 0, RolloutMode::Greedy, &mut unused, None);
        r.entropies[0]
    };
    let h0 = mean_entropy(&mut agent, params);
    for (feedback, sharper) in [(Feedback::Success, true), (Feedback::Fail, false)] {
        let mut l = build(&config, &agent.model);
        let mut p = params.clone();
        let model = agent.model.clone();
        let rollout = agent.rollout(&p, scene, ep, 0, RolloutMode::Greedy, &mut rng, None);
        let signal = Signal {
            feedback: Some(feedback),
            dense: None,
            temperature: 1.0,
            weight: 1.0,
        };
        for _ in 0..5 {
            agent.rollout(&p, scene, ep, 0, RolloutMode::Greedy, &mut rng, None);
            l.update(
                Step {
                    model: &model,
                    params: &mut p,
                    tape: &mut agent.tape,
                    rollout: &rollout,
                    rng: &mut rng,
                },
                signal,
            );
        }
        let h = mean_entropy(&mut agent, &p);
        assert_eq!(h < h0, sharper, "{feedback:?}: {h0} -> {h}");
    }
}

#[test]
fn a_fail_weight_scales_only_the_fail_updates() {
    let (params, _) = base();
    let w = world();
    let mut agent = agent();
    let ep = &w.episodes(Split::ValUnseen)[0];
    let scene = &w.scenes[ep.scene];
    let moved = |fail_weight: Option<f32>, feedback: Feedback, agent: &mut Agent| {
        let mut config = learner(Method::Feedtta, RegKind::None);
        config.fail_weight = fail_weight;
        let mut l = build(&config, &agent.model);
        let mut p = params.clone();
        let model = agent.model.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let rollout = agent.rollout(&p, scene, ep, 0, RolloutMode::Greedy, &mut rng, None);
        let signal = Signal {
            feedback: Some(feedback),
            dense: None,
            temperature: 1.0,
            weight: 1.0,
        };
        l.update(
            Step {
                model: &model,
                params: &mut p,
                tape: &mut agent.tape,
                rollout: &rollout,
                rng: &mut rng,
            },
            signal,
        );
        p.iter()
            .zip(params)
            .map(|(a, b)| (a - b).abs())
            .sum::<f32>()
    };
    let full = moved(None, Feedback::Fail, &mut agent);
    let quarter = moved(Some(0.25), Feedback::Fail, &mut agent);
    assert!(full > 0.0);
    assert!((quarter / full - 0.25).abs() < 0.02, "{quarter} / {full}");
    assert_eq!(moved(Some(0.0), Feedback::Fail, &mut agent), 0.0);
    assert_eq!(
        moved(Some(0.25), Feedback::Success, &mut agent),
        moved(None, Feedback::Success, &mut agent)
    );
}

/// A simulated team takes the asked episodes in turn; every member answers a gold episode;
/// the inverted member's gold answers bring its weight to 0 and then quarantine it, after
/// which its labels change nothing. An honest team with gold learns exactly as one gt
/// oracle would (weight 1 throughout), and the run is bit-identical when repeated.
#[test]
fn a_team_is_weighed_on_gold_and_a_wrong_member_is_quarantined() {
    let mut config = adapt_config(
        Method::Feedtta,
        "team:gt,gt,inverted".parse::<OracleSpec>().unwrap(),
    );
    config.episodes = Some(90);
    config.learner.team.gold_rate = 0.2;
    let r = adapt(&config);
    assert_eq!(r.annotators.len(), 3);
    let names: Vec<&str> = r.annotators.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, ["gt#1", "gt#2", "inverted#3"]);
    let (gt, inv) = (&r.annotators[0], &r.annotators[2]);
    assert_eq!(gt.gold_accuracy, Some(1.0));
    assert_eq!(gt.weight, 1.0);
    assert!(gt.quarantined_at.is_none());
    assert_eq!(inv.gold_accuracy, Some(0.0));
    assert_eq!(inv.weight, 0.0);
    let q = inv
        .quarantined_at
        .expect("the inverted member is quarantined");
    assert!(q <= 10, "quarantined at its label {q}");
    // Turns: the non-gold asked episodes go round the team in order.
    let turns: Vec<&str> = r
        .per_episode
        .iter()
        .filter_map(|e| e.annotator.as_deref())
        .take(3)
        .collect();
    assert_eq!(turns, ["gt#1", "gt#2", "inverted#3"]);
    let gold = r.per_episode.iter().filter(|e| e.gold).count();
    assert!((8..30).contains(&gold), "{gold} gold of 90");
    // Once quarantined, an inverted label does not update.
    let mut seen = 0;
    for e in r
        .per_episode
        .iter()
        .filter(|e| e.annotator.as_deref() == Some("inverted#3"))
    {
        seen += 1;
        if seen > q {
            assert!(!e.updated, "{e:?}");
        }
    }
    let again = adapt(&config);
    assert_eq!(
        serde_json::to_string(&r).unwrap(),
        serde_json::to_string(&again).unwrap()
    );

    // Honest members, weight 1: the same parameters as the plain oracle.
    let mut honest = config.clone();
    honest.oracle = "team:gt,gt".parse().unwrap();
    let mut plain = config.clone();
    plain.oracle = OracleSpec::Gt;
    plain.learner.team = Default::default();
    let (h, p) = (adapt(&honest), adapt(&plain));
    assert_eq!(h.curves.weight_l1, p.curves.weight_l1);
    assert!(h.annotators.iter().all(|a| a.weight == 1.0));
    assert!(p.annotators.is_empty(), "no team, no annotators key");
}

/// Issue 24: with `--overlap 2`, two members answer each asked episode in turn and the
/// learner takes their merged label; Dawid–Skene finds the noisy member and follows the
/// others where they disagree; the report gives each pair's κ and Fleiss' κ.
#[test]
fn overlapping_answers_are_merged_and_their_agreement_reported() {
    use feedtta::learn::agreement::Merge;
    let mut config = adapt_config(
        Method::Feedtta,
        "team:gt,gt,noisy:0.6".parse::<OracleSpec>().unwrap(),
    );
    config.episodes = Some(120);
    config.learner.team.overlap = 2;
    config.learner.team.merge = Merge::DawidSkene;
    let r = adapt(&config);
    let o = r.overlap.as_ref().expect("an overlap report");
    assert_eq!((o.k, o.items, o.no_label), (2, r.per_episode.len(), 0));
    assert!(o.merged_accuracy.unwrap() >= 95.0, "{o:?}");
    assert_eq!(o.pairs.len(), 3, "every pair shares episodes in turn");
    let honest = o.pairs.iter().find(|p| p.b == "gt#2").unwrap();
    assert_eq!(honest.kappa, Some(1.0));
    assert!(
        o.pairs
            .iter()
            .all(|p| p.kappa.unwrap() < 1.0 || p.b == "gt#2")
    );
    assert!(o.estimated_accuracy[2] < o.estimated_accuracy[0], "{o:?}");
    let e = &r.per_episode[0];
    assert_eq!(e.votes.len(), 2);
    assert_eq!(e.annotator.as_deref(), Some("gt#1+gt#2"));
    assert_eq!(
        r.per_episode[1].annotator.as_deref(),
        Some("noisy:0.6#3+gt#1")
    );
    assert_eq!(
        serde_json::to_string(&r).unwrap(),
        serde_json::to_string(&adapt(&config)).unwrap()
    );
    // Majority: a disagreement of two equal weights gives no label.
    config.learner.team.merge = Merge::Majority;
    let m = adapt(&config);
    let o = m.overlap.unwrap();
    assert!(o.no_label > 0 && o.merged_accuracy == Some(100.0), "{o:?}");
}
