//! The graph policy: trajectories that `feedtta eval` accepts with every hop listed, the
//! imitation expert from any map state, predict → eval, and a session that replays.

mod common;
use common::{feedtta, scratch, succeeded};

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use feedtta::eval::{parse_results, result_entry, score_results};
use feedtta::metrics::{score_episode, summarize};
use feedtta::policy::agent::{Agent, Decision, RolloutMode};
use feedtta::policy::checkpoint::{CheckpointMeta, save};
use feedtta::policy::graph::{Expert, TopoMap, expert_choice};
use feedtta::policy::{Model, ModelConfig, PolicyKind};
use feedtta::sim::DEFAULT_STEP_CAP;
use feedtta::world::{Scene, Split, Vp, World};

fn graph_model() -> Model {
    Model::new(ModelConfig {
        kind: PolicyKind::Graph,
        ..ModelConfig::default()
    })
    .unwrap()
}

/// An untrained graph policy, sampled: it wanders, backtracks and stops anywhere.
fn wanderer(world: &World) -> (Agent, Vec<f32>) {
    let model = graph_model();
    let params = model.init_params(&mut ChaCha8Rng::seed_from_u64(5));
    (
        Agent::new(model, world.lexicon.clone(), DEFAULT_STEP_CAP),
        params,
    )
}

#[test]
fn graph_trajectories_are_valid_results_with_every_hop_listed() {
    let world = World::from_spec("synth:3").unwrap();
    let (mut agent, params) = wanderer(&world);
    let split = Split::ValUnseen;
    let tasks: Vec<_> = world.tasks(split).into_iter().take(150).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mode = RolloutMode::Sample { temperature: 1.0 };
    let (mut entries, mut scores) = (Vec::new(), Vec::new());
    let mut long_walks = 0;
    for &task in &tasks {
        let ep = &world.episodes(split)[task.episode];
        let scene = &world.scenes[ep.scene];
        let r = agent.rollout(&params, scene, ep, task.instruction, mode, &mut rng, None);
        assert_eq!(r.decisions.len(), r.actions.len());
        assert_eq!(r.trajectory.trajectory.len(), r.path.len());
        for w in r.path.windows(2) {
            assert!(scene.graph.has_edge(w[0], w[1]), "hop {w:?} is not an edge");
        }
        // A decision that walks further than a neighbour lists each viewpoint on the way.
        for d in r.decisions.windows(2) {
            if d[1] - d[0] >= 2 {
                long_walks += 1;
            }
        }
        scores.push(score_episode(scene, ep, &r.path, r.predicted_object));
        entries.push(result_entry(&world, split, task, &r));
    }
    assert!(long_walks > 0, "the sampled policy never backtracked");
    let text = serde_json::to_string(&entries).unwrap();
    let results = parse_results(&text, Path::new("graph.json"), &world, split, false)
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(results.rejected.is_empty());
    let (metrics, rows) = score_results(&world, split, &results);
    assert_eq!(rows.len(), tasks.len());
    assert_eq!(metrics, summarize(&scores), "TL and the rest as walked");
}

/// Dijkstra from `from` to `to` using only visited viewpoints in between.
fn brute_route(scene: &Scene, visited: &[Vp], from: Vp, to: Vp) -> f64 {
    let n = scene.graph.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    dist[from] = 0.0;
    loop {
        let Some(v) = (0..n)
            .filter(|&v| !done[v] && dist[v].is_finite())
            .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))
        else {
            return dist[to];
        };
        done[v] = true;
        if v == to || !visited.contains(&v) {
            continue;
        }
        for &(nb, w) in scene.graph.neighbours(v) {
            if visited.contains(&nb) || nb == to {
                dist[nb] = dist[nb].min(dist[v] + w);
            }
        }
    }
}

#[test]
fn the_expert_from_any_map_state_starts_a_shortest_path() {
    let world = World::from_spec("synth:3").unwrap();
    let (mut agent, params) = wanderer(&world);
    let split = Split::Train;
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mode = RolloutMode::Sample { temperature: 1.0 };
    let mut checked = 0;
    for task in world.tasks(split).into_iter().take(60) {
        let ep = &world.episodes(split)[task.episode];
        let scene = &world.scenes[ep.scene];
        let goal = ep.goal_viewpoint();
        // Wherever the wandering policy has got to, the expert's move is the first leg of a
        // shortest path to the goal through what the agent may walk.
        let mut check = |d: &Decision<'_>| {
            let map: &TopoMap = d.map.expect("the graph policy shows its map");
            assert_eq!(map.frontier, d.options);
            match expert_choice(scene, map, d.here, goal) {
                Expert::Stop => assert_eq!(d.here, goal),
                Expert::Behind => assert!(map.is_visited(goal) && d.here != goal),
                Expert::Go(i) => {
                    let cost = |f: Vp| {
                        let (route, len) = map.route(f).unwrap();
                        assert_eq!((route[0], *route.last().unwrap()), (d.here, f));
                        let brute = brute_route(scene, &map.visited, d.here, f);
                        assert!((len - brute).abs() < 1e-9, "known route {len} vs {brute}");
                        len + scene.graph.distance(f, goal)
                    };
                    let best = map
                        .frontier
                        .iter()
                        .map(|&f| cost(f))
                        .fold(f64::MAX, f64::min);
                    assert!((cost(map.frontier[i]) - best).abs() < 1e-9);
                    checked += 1;
                }
            }
            None
        };
        agent.rollout(
            &params,
            scene,
            ep,
            task.instruction,
            mode,
            &mut rng,
            Some(&mut check),
        );
        // Followed from the start, the expert walks a shortest path and says STOP at the goal
        // (where the episode then ends is the untrained policy's best STOP score).
        let mut follow = |d: &Decision<'_>| match expert_choice(scene, d.map.unwrap(), d.here, goal)
        {
            Expert::Go(i) => Some(i),
            _ => Some(d.options.len()),
        };
        let r = agent.rollout(
            &params,
            scene,
            ep,
            task.instruction,
            mode,
            &mut rng,
            Some(&mut follow),
        );
        if r.actions.len() < DEFAULT_STEP_CAP {
            let at_stop = &r.path[..=*r.decisions.last().unwrap()];
            assert_eq!(*at_stop.last().unwrap(), goal);
            let walked = scene.graph.path_length(at_stop).unwrap();
            assert!((walked - scene.graph.distance(ep.start(), goal)).abs() < 1e-9);
        }
    }
    assert!(checked > 100, "only {checked} map states checked");
}

/// A graph checkpoint (untrained: the round trip and the replay do not need skill).
fn graph_checkpoint(dir: &Path) -> std::path::PathBuf {
    let model = graph_model();
    let params = model.init_params(&mut ChaCha8Rng::seed_from_u64(1));
    let path = dir.join("graph.safetensors");
    save(
        &path,
        &model,
        &params,
        &CheckpointMeta::new(&model, &params, "synth:7"),
    )
    .unwrap();
    path
}

/// The metrics row a command printed for `split`.
fn row<'a>(out: &'a str, split: &str) -> &'a str {
    out.lines()
        .find(|l| l.trim_start().starts_with(split))
        .unwrap_or_else(|| panic!("no {split} row in {out}"))
}

fn predict_then_eval(world: &str, policy: &Path, dir: &Path) {
    let results = dir.join("results.json");
    let out = feedtta()
        .args([
            "predict",
            "--world",
            world,
            "--split",
            "val_unseen",
            "--policy",
        ])
        .arg(policy)
        .arg("--out")
        .arg(&results)
        .output()
        .unwrap();
    let predicted = succeeded(&out);
    let out = feedtta()
        .args([
            "eval",
            "--world",
            world,
            "--split",
            "val_unseen",
            "--trajectories",
        ])
        .arg(&results)
        .output()
        .unwrap();
    let evaluated = succeeded(&out);
    assert!(
        evaluated.contains("(0 rejected, 0 instructions missing)"),
        "{evaluated}"
    );
    assert_eq!(row(&predicted, "val-unseen"), row(&evaluated, "val-unseen"));
}

#[test]
fn predict_writes_what_eval_scores_the_same() {
    let dir = scratch("graph", "predict");
    std::fs::create_dir_all(&dir).unwrap();
    let policy = graph_checkpoint(&dir);
    predict_then_eval("synth:3", &policy, &dir);
}

#[test]
fn predict_then_eval_on_two_real_scans() {
    let Some(data) = std::env::var_os("FEEDTTA_DATA") else {
        eprintln!("FEEDTTA_DATA unset: predict → eval runs on the synthetic world only");
        return;
    };
    let data = std::fs::canonicalize(data).unwrap();
    let dir = scratch("graph", "real");
    std::fs::create_dir_all(dir.join("connectivity")).unwrap();
    // Two val_unseen scans of REVERIE (object goals: predObjId round-trips too).
    let read = |p: &Path| -> Vec<serde_json::Value> {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    let records = read(&data.join("reverie/REVERIE_val_unseen.json"));
    let mut scans: Vec<String> = records
        .iter()
        .map(|r| r["scan"].as_str().unwrap().into())
        .collect();
    scans.sort();
    scans.dedup();
    scans.truncate(2);
    let kept: Vec<_> = records
        .iter()
        .filter(|r| scans.iter().any(|s| r["scan"] == **s))
        .collect();
    std::fs::write(
        dir.join("REVERIE_val_unseen.json"),
        serde_json::to_string(&kept).unwrap(),
    )
    .unwrap();
    for scan in &scans {
        let name = format!("{scan}_connectivity.json");
        std::os::unix::fs::symlink(
            data.join("matterport/connectivity").join(&name),
            dir.join("connectivity").join(&name),
        )
        .unwrap();
    }
    let world = format!(
        "reverie:{}|bbox={}|wordnet={}",
        dir.display(),
        data.join("reverie/BBox").display(),
        data.join("wordnet").display()
    );
    let policy = graph_checkpoint(&dir);
    predict_then_eval(&world, &policy, &dir);
    let entries: Vec<serde_json::Value> =
        serde_json::from_slice(&std::fs::read(dir.join("results.json")).unwrap()).unwrap();
    assert!(entries.iter().any(|e| e.get("predObjId").is_some()));
}

#[test]
fn a_session_on_a_graph_policy_replays_bit_for_bit() {
    let root = scratch("graph", "session");
    std::fs::create_dir_all(&root).unwrap();
    let policy = graph_checkpoint(&root);
    std::fs::write(
        root.join("s.txt"),
        "gt\ngt\nfail\ngt\nundo\nsuccess\ngt\nskip\ngt\ngt\n",
    )
    .unwrap();
    let out = feedtta()
        .current_dir(&root)
        .args([
            "session",
            "new",
            "g",
            "--world",
            "synth:7",
            "--episodes",
            "20",
            "--policy",
        ])
        .arg(&policy)
        .args(["--script", "s.txt"])
        .output()
        .unwrap();
    let made = succeeded(&out);
    let digest = made.lines().last().unwrap().to_string();
    assert!(digest.starts_with("parameters "), "{made}");
    let dir = root.join("sessions").join("g");
    let r = feedtta::session::replay(&dir, &mut |_, _| {}, None).unwrap();
    assert_eq!(format!("parameters {}", r.final_params_digest), digest);
    let out = feedtta().arg("replay").arg(&dir).output().unwrap();
    succeeded(&out);
}
