use feedtta::learn::LearnerSettings;
use feedtta::learn::adapt::{Order, plan_stream};
use feedtta::learn::online::{Label, Online};
use feedtta::oracle::{Feedback, Verdict};
use feedtta::policy::agent::{Agent, RolloutMode};
use feedtta::world::{Split, World};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let world = World::from_spec(&args[1]).unwrap();
    let (model, params, _) =
        feedtta::policy::checkpoint::load(std::path::Path::new(&args[2])).unwrap();
    let split: Split = args[3].parse().unwrap();
    let mut s = LearnerSettings::default();
    for kv in args[4..].iter() {
        let (k, v) = kv.split_once('=').unwrap();
        s.set(k, v).unwrap();
    }
    let config = s.config().unwrap();
    let agent = Agent::new(model, world.lexicon.clone(), feedtta::sim::DEFAULT_STEP_CAP);
    let mut online = Online::new(
        agent,
        params,
        &config,
        RolloutMode::Sample { temperature: 0.5 },
        1,
    );
    let plan = plan_stream(&world, split, Order::General, 1, 0.2, None);
    let (stream, _) = &plan.segments[0];
    let mut c = std::collections::BTreeMap::<String, usize>::new();
    for (i, &task) in stream.iter().enumerate() {
        let (ep, _scene) = world.episode(split, task);
        let mut enc = feedtta::policy::Encoders::new(world.lexicon.clone());
        let recall = online
            .memory()
            .map(|m| m.recall(&world, split, task, &mut enc, 3.0));
        let played = online.play(&world, split, task, i);
        let truth = Verdict::of(&played.score);
        let r = &played.rollout;
        let has = recall.as_ref().and_then(|r| r.best_success().cloned());
        let start_walked = recall
            .as_ref()
            .is_some_and(|r| r.walked.contains_key(&ep.start()));
        let end = *r.path.last().unwrap();
        let at_cue = recall
            .as_ref()
            .is_some_and(|rc| rc.cue(end).is_some_and(|c| c.success > 0.0));
        let goal_cue = has.is_some()
            && recall.as_ref().is_some_and(|rc| {
                rc.cues.iter().any(|c| {
                    c.success > 0.0
                        && feedtta::metrics::score_episode(_scene, ep, &[c.viewpoint], None).success
                })
            });
        let key = format!(
            "cue={} startwalked={} atcue={} goodcue={} success={}",
            has.is_some(),
            start_walked,
            at_cue,
            goal_cue,
            truth.success
        );
        *c.entry(key).or_default() += 1;
        let judged = online.judge(&world, split, task, r, stream.len() - i);
        let f = if truth.success {
            Feedback::Success
        } else {
            Feedback::Fail
        };
        online.learn(
            &world,
            split,
            task,
            i,
            &played.rollout,
            &judged,
            Label::Asked(Some(f)),
            truth,
        );
    }
    for (k, v) in c {
        println!("{v:6} {k}");
    }
    if let Some(m) = online.memory() {
        println!(
            "memory {} episodes, {} viewpoints, {} houses",
            m.len(),
            m.viewpoints(),
            m.houses()
        );
    }
}
