//! Gradient checks against finite differences, and the model's shapes and refusals.

use super::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_obs(rng: &mut ChaCha8Rng, n_obj: usize, n_cand: usize) -> StepObs {
    random_obs_of(PolicyKind::Local, rng, n_obj, n_cand)
}

fn random_obs_of(kind: PolicyKind, rng: &mut ChaCha8Rng, n_obj: usize, n_cand: usize) -> StepObs {
    let mut o = StepObs::default();
    for i in 0..n_obj {
        o.objects
            .extend((0..kind.obj_in()).map(|_| rng.random::<f32>() - 0.5));
        o.object_ids.push(i);
    }
    for j in 0..=n_cand {
        o.cand_fixed
            .extend((0..kind.cand_fixed()).map(|_| rng.random::<f32>() - 0.5));
        let start = o.cand_objects.len() as u32;
        for k in 0..n_obj {
            if (j + k) % 2 == 0 {
                o.cand_objects.push(k as u16);
            }
        }
        o.cand_ranges.push((start, o.cand_objects.len() as u32));
    }
    o
}

struct Episode {
    tokens: Vec<f32>,
    steps: Vec<(StepObs, usize)>,
    ground: StepObs,
    /// Loss weights on each step's log-probabilities and the grounding log-probabilities.
    weights: Vec<Vec<f64>>,
    gweights: Vec<f64>,
}

fn episode(rng: &mut ChaCha8Rng) -> Episode {
    episode_of(PolicyKind::Local, rng)
}

fn episode_of(kind: PolicyKind, rng: &mut ChaCha8Rng) -> Episode {
    let tokens: Vec<f32> = (0..5 * LANG_IN)
        .map(|_| rng.random::<f32>() - 0.5)
        .collect();
    let steps = vec![
        (random_obs_of(kind, rng, 3, 2), 0),
        (random_obs_of(kind, rng, 0, 3), 2),
        (random_obs_of(kind, rng, 2, 1), 1),
    ];
    let ground = random_obs_of(kind, rng, 4, 0);
    let weights = steps
        .iter()
        .map(|(o, _)| {
            (0..o.num_options())
                .map(|_| rng.random::<f64>() - 0.5)
                .collect()
        })
        .collect();
    let gweights = (0..4).map(|_| rng.random::<f64>() - 0.5).collect();
    Episode {
        tokens,
        steps,
        ground,
        weights,
        gweights,
    }
}

/// L = Σ w · log p over every step and the grounding; returns L and fills the tape.
fn loss(m: &Model, p: &[f64], ep: &Episode, tape: &mut Tape<f64>) -> f64 {
    m.begin(p, &ep.tokens, tape);
    let mut l = 0.0;
    for (i, (obs, action)) in ep.steps.iter().enumerate() {
        let probs = m.step(p, obs, tape);
        l += probs
            .iter()
            .zip(&ep.weights[i])
            .map(|(q, w)| w * q.ln())
            .sum::<f64>();
        m.act(p, *action, tape);
    }
    let g = m.ground(p, &ep.ground, tape).unwrap();
    l + g
        .iter()
        .zip(&ep.gweights)
        .map(|(q, w)| w * q.ln())
        .sum::<f64>()
}

/// d(Σ_j w_j log p_j)/ds_k = w_k − p_k Σ_j w_j.
fn log_softmax_grad(w: &[f64], probs: &[f64], out: &mut [f64]) {
    let total: f64 = w.iter().sum();
    for k in 0..w.len() {
        out[k] = w[k] - probs[k] * total;
    }
}

#[test]
fn backward_matches_finite_differences_in_f64() {
    gradient_check(PolicyKind::Local);
}

/// The graph policy's inputs are wider (word matches, hops) and its options are the
/// map's frontier; the network and its backward pass are the same code.
#[test]
fn graph_policy_backward_matches_finite_differences_in_f64() {
    gradient_check(PolicyKind::Graph);
}

/// Place inputs and memory's offsets: the place tables get their gradient, and a fixed
/// offset changes the softmax the other parameters' gradients go through.
#[test]
fn place_inputs_and_memory_offsets_backward_match_finite_differences() {
    gradient_check_with(PolicyKind::Graph, true);
    gradient_check_with(PolicyKind::Local, true);
}

fn gradient_check(kind: PolicyKind) {
    gradient_check_with(kind, false);
}

fn gradient_check_with(kind: PolicyKind, places: bool) {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut config = ModelConfig {
        hidden: 6,
        kind,
        ..ModelConfig::default()
    };
    if places {
        config = config.with_places();
        config.places = 5;
    }
    let model = Model::new(config).unwrap();
    let p: Vec<f64> = model
        .init_params(&mut rng)
        .iter()
        .map(|&x| x as f64 + 0.05 * (rng.random::<f64>() - 0.5))
        .collect();
    let mut ep = episode_of(kind, &mut rng);
    if places {
        for (obs, _) in &mut ep.steps {
            let n = obs.num_options();
            obs.place = (0..n)
                .map(|_| [rng.random_range(0..50), rng.random_range(0..50)])
                .collect();
            obs.bias = (0..n).map(|_| rng.random::<f32>() * 2.0 - 1.0).collect();
        }
    }
    let mut tape = Tape::default();
    loss(&model, &p, &ep, &mut tape);
    tape.zero_loss_grads();
    for i in 0..ep.steps.len() {
        let off = tape.logit_offset(i);
        let n = tape.steps[i].n_opt;
        let probs = tape.step_probs(i).to_vec();
        log_softmax_grad(&ep.weights[i], &probs, &mut tape.dlogits[off..off + n]);
    }
    let gp = tape.g_probs.clone();
    tape.d_ground.resize(gp.len(), 0.0);
    log_softmax_grad(&ep.gweights, &gp, &mut tape.d_ground);
    let mut grads = vec![0.0; p.len()];
    model.backward(&p, &mut tape, &mut grads, true);
    let eps = 1e-6;
    let mut worst: f64 = 0.0;
    for i in 0..p.len() {
        let mut plus = p.clone();
        plus[i] += eps;
        let mut minus = p.clone();
        minus[i] -= eps;
        let num = (loss(&model, &plus, &ep, &mut Tape::default())
            - loss(&model, &minus, &ep, &mut Tape::default()))
            / (2.0 * eps);
        let err = (num - grads[i]).abs() / (1e-6 + num.abs().max(grads[i].abs()));
        let abs = (num - grads[i]).abs();
        assert!(
            err < 1e-4 || abs < 1e-8,
            "param {i} ({}): numeric {num} vs analytic {}",
            model
                .layout
                .entries
                .iter()
                .find(|e| e.range().contains(&i))
                .unwrap()
                .name,
            grads[i]
        );
        worst = worst.max(abs);
    }
    assert!(
        grads.iter().any(|g| g.abs() > 1e-3),
        "gradient is not trivially zero"
    );
}

/// Property: every decision and grounding is a probability distribution, whatever the
/// number of options and objects (including none seen).
#[test]
fn policies_are_distributions_for_any_option_count() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let model = Model::new(ModelConfig::default()).unwrap();
    let p = model.init_params(&mut rng);
    let mut tape = Tape::default();
    for trial in 0..50 {
        let tokens: Vec<f32> = (0..(1 + trial % 9) * LANG_IN)
            .map(|_| rng.random::<f32>() - 0.5)
            .collect();
        model.begin(&p, &tokens, &mut tape);
        for step in 0..4 {
            let obs = random_obs(&mut rng, (trial + step) % 5, (trial * 7 + step) % 9);
            let probs = model.step(&p, &obs, &mut tape).to_vec();
            assert_eq!(probs.len(), obs.num_options());
            assert!(probs.iter().all(|&q| (0.0..=1.0).contains(&q)));
            assert!((probs.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            // Move while there is somewhere to go; STOP ends the episode.
            let stop = probs.len() - 1;
            let action = if stop == 0 || step == 3 {
                stop
            } else {
                trial % stop
            };
            model.act(&p, action, &mut tape);
            if action == stop {
                break;
            }
        }
        let seen = random_obs(&mut rng, trial % 4, 0);
        match model.ground(&p, &seen, &mut tape) {
            Some(g) => assert!((g.iter().sum::<f32>() - 1.0).abs() < 1e-5),
            None => assert_eq!(seen.num_objects(), 0),
        }
    }
}

#[test]
#[should_panic(expected = "step after STOP")]
fn a_step_after_stop_is_refused() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let model = Model::new(ModelConfig {
        hidden: 6,
        ..ModelConfig::default()
    })
    .unwrap();
    let p = model.init_params(&mut rng);
    let mut tape = Tape::default();
    model.begin(&p, &[0.1; LANG_IN], &mut tape);
    let obs = random_obs(&mut rng, 1, 2);
    model.step(&p, &obs, &mut tape);
    model.act(&p, 2, &mut tape);
    model.step(&p, &obs, &mut tape);
}

#[test]
fn frozen_encoders_get_no_gradient_when_skipped() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let model = Model::new(ModelConfig {
        hidden: 6,
        ..ModelConfig::default()
    })
    .unwrap();
    let p: Vec<f64> = model
        .init_params(&mut rng)
        .iter()
        .map(|&x| x as f64)
        .collect();
    let ep = episode(&mut rng);
    let mut tape = Tape::default();
    loss(&model, &p, &ep, &mut tape);
    tape.zero_loss_grads();
    for x in tape.dlogits.iter_mut() {
        *x = 0.3;
    }
    let mut grads = vec![0.0; p.len()];
    model.backward(&p, &mut tape, &mut grads, false);
    for (g, &adapt) in grads.iter().zip(model.adaptable_mask()) {
        if !adapt {
            assert_eq!(*g, 0.0);
        }
    }
    assert!(model.num_adaptable() < model.num_params());
}

#[test]
fn unknown_adaptable_names_are_rejected() {
    let bad = ModelConfig {
        hidden: 8,
        adaptable: vec!["act.w".into(), "nope".into()],
        ..ModelConfig::default()
    };
    assert!(matches!(Model::new(bad), Err(ModelError::UnknownTensor(n)) if n == "nope"));
}
