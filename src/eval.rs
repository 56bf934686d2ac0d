//! Scoring another agent's results file (the R2R submission format; REVERIE adds
//! `predObjId`) as the official evaluation scripts score it: see [`crate::metrics`] for the
//! definitions.
//!
//! A results file is a JSON list of `{"instr_id": "4332_0", "trajectory": [[viewpoint,
//! heading, elevation], ...], "predObjId": 123}`. Each entry is checked before it is scored:
//! its instruction id must name an instruction of the split, once; its trajectory must start
//! at the episode's start and every consecutive pair of viewpoints must be equal (a turn in
//! place) or joined by an edge of the navigation graph. A violation is an error naming the
//! instr_id; lenient parsing sets the entry aside and counts it instead.
//!
//! Instructions of the split that the file does not mention are reported as `missing`, not
//! an error: the official R2R script refuses such a file, but scoring a subset (one scan, the
//! first hundred episodes) is what a researcher debugging an agent wants, and the count says
//! how far from a full submission it is.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::Value;

use crate::metrics::{EpisodeScore, Metrics, score_episode, summarize};
use crate::sim::{Trajectory, TrajectoryPoint};
use crate::world::{Goal, Split, TaskRef, Vp, World, WorldError};

/// A policy's rollout as one results-file entry: its instr_id, the trajectory as walked, and
/// for an object instruction `predObjId` (the object's id, a number when the id is one, as
/// REVERIE's own files write it). [`read_results`] reads it back.
pub fn result_entry(
    world: &World,
    split: Split,
    task: TaskRef,
    rollout: &crate::policy::agent::Rollout,
) -> Value {
    let ep = world.episode(split, task).0;
    let mut entry = serde_json::json!({
        "instr_id": ep.instr_id(task.instruction),
        "trajectory": rollout.trajectory.trajectory,
    });
    if let Some(o) = rollout.predicted_object {
        let id = &world.scenes[ep.scene].objects[o].id;
        entry["predObjId"] = id
            .parse::<i64>()
            .map_or_else(|_| Value::String(id.clone()), Value::from);
    }
    entry
}

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// `message` is serde's, which names the line and column.
    #[error("{}: {message}", path.display())]
    Json {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{}: entry {index} ({instr_id}): {reason}", path.display())]
    Entry {
        path: PathBuf,
        index: usize,
        instr_id: String,
        reason: String,
    },
}

/// One accepted entry of a results file.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultEntry {
    pub task: TaskRef,
    pub trajectory: Trajectory,
    /// Viewpoint indices of the trajectory in the episode's scene.
    pub path: Vec<Vp>,
    /// `predObjId` as written (REVERIE), compared with the target's id as a string.
    pub pred_obj_id: Option<String>,
    /// The scene object it names, if any (an id no BBox file lists names none).
    pub pred_object: Option<usize>,
}

/// An entry set aside by lenient parsing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rejection {
    pub index: usize,
    pub instr_id: String,
    pub reason: String,
}

/// A checked results file.
#[derive(Debug, Clone, Default)]
pub struct Results {
    pub entries: Vec<ResultEntry>,
    pub rejected: Vec<Rejection>,
    /// Instructions of the split that no entry answers.
    pub missing: usize,
}

/// Reads and checks a results file against `split` of `world`. `lenient` sets bad entries
/// aside (counted in [`Results::rejected`]) instead of failing on the first one; a file that
/// is not a JSON list of objects fails either way.
pub fn read_results(
    path: &Path,
    world: &World,
    split: Split,
    lenient: bool,
) -> Result<Results, EvalError> {
    let text = std::fs::read_to_string(path).map_err(|source| EvalError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_results(&text, path, world, split, lenient)
}

/// [`read_results`] on text already read; `path` names it in errors.
pub fn parse_results(
    text: &str,
    path: &Path,
    world: &World,
    split: Split,
    lenient: bool,
) -> Result<Results, EvalError> {
    let value: Value = serde_json::from_str(text).map_err(|e| EvalError::Json {
        path: path.to_path_buf(),
        line: e.line(),
        message: e.to_string(),
    })?;
    let Value::Array(items) = value else {
        return Err(EvalError::Json {
            path: path.to_path_buf(),
            line: 1,
            message: "expected a JSON list of {\"instr_id\", \"trajectory\"} entries".into(),
        });
    };
    let mut results = Results::default();
    let mut seen = BTreeSet::new();
    for (index, item) in items.iter().enumerate() {
        let instr_id = item
            .get("instr_id")
            .map(|v| match v {
                Value::String(s) => s.clone(),
                other => other.to_string(),
            })
            .unwrap_or_else(|| "?".into());
        match check_entry(item, &instr_id, world, split, &seen) {
            Ok(entry) => {
                seen.insert(instr_id);
                results.entries.push(entry);
            }
            Err(reason) if lenient => results.rejected.push(Rejection {
                index,
                instr_id,
                reason,
            }),
            Err(reason) => {
                return Err(EvalError::Entry {
                    path: path.to_path_buf(),
                    index,
                    instr_id,
                    reason,
                });
            }
        }
    }
    let answered: BTreeSet<TaskRef> = results.entries.iter().map(|e| e.task).collect();
    results.missing = world.tasks(split).len() - answered.len();
    Ok(results)
}

fn check_entry(
    item: &Value,
    instr_id: &str,
    world: &World,
    split: Split,
    seen: &BTreeSet<String>,
) -> Result<ResultEntry, String> {
    if !item.is_object() {
        return Err("not an object".into());
    }
    if instr_id == "?" {
        return Err("no `instr_id`".into());
    }
    if seen.contains(instr_id) {
        return Err("a second entry for this instruction".into());
    }
    let (found, task) = world.find_task(instr_id).map_err(|e| match e {
        WorldError::UnknownEpisode(_) => format!("no instruction `{instr_id}` in {}", world.name),
        other => other.to_string(),
    })?;
    if found != split {
        return Err(format!("the instruction belongs to {found}, not {split}"));
    }
    let (episode, scene) = world.episode(split, task);
    let points = item
        .get("trajectory")
        .and_then(Value::as_array)
        .ok_or("no `trajectory` list")?;
    if points.is_empty() {
        return Err("empty trajectory".into());
    }
    let mut trajectory = Vec::with_capacity(points.len());
    let mut path = Vec::with_capacity(points.len());
    for (k, p) in points.iter().enumerate() {
        let (vp, heading, elevation) = match p {
            Value::Array(a) if !a.is_empty() => {
                let vp = a[0]
                    .as_str()
                    .ok_or(format!("point {k}: viewpoint is not a string"))?;
                let num = |i: usize| a.get(i).and_then(Value::as_f64).unwrap_or(0.0);
                (vp, num(1), num(2))
            }
            Value::String(vp) => (vp.as_str(), 0.0, 0.0),
            _ => {
                return Err(format!(
                    "point {k}: expected [viewpoint, heading, elevation]"
                ));
            }
        };
        let v = scene
            .viewpoint_index(vp)
            .ok_or_else(|| format!("point {k}: viewpoint {vp} is not in scan {}", scene.id))?;
        if let Some(&prev) = path.last() {
            if prev != v && !scene.graph.has_edge(prev, v) {
                return Err(format!(
                    "point {k}: jumps from {} to {vp}, which are not neighbours",
                    scene.viewpoints[prev].id
                ));
            }
        } else if v != episode.start() {
            return Err(format!(
                "starts at {vp}, not at the episode's start {}",
                scene.viewpoints[episode.start()].id
            ));
        }
        path.push(v);
        trajectory.push(TrajectoryPoint(vp.to_string(), heading, elevation));
    }
    let pred_obj_id = item.get("predObjId").and_then(|v| match v {
        Value::Null => None,
        Value::String(s) => Some(s.clone()),
        other => Some(other.to_string()),
    });
    let pred_object = pred_obj_id
        .as_ref()
        .and_then(|id| scene.objects.iter().position(|o| &o.id == id));
    Ok(ResultEntry {
        task,
        trajectory: Trajectory {
            instr_id: instr_id.to_string(),
            trajectory,
        },
        path,
        pred_obj_id,
        pred_object,
    })
}

/// One scored entry.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeRow {
    pub instr_id: String,
    pub scan: String,
    /// Moves: viewpoint changes along the trajectory.
    pub moves: usize,
    #[serde(flatten)]
    pub score: EpisodeScore,
}

/// Scores every accepted entry; the predicted object (REVERIE) is the scene object whose id
/// is `predObjId`.
pub fn score_results(world: &World, split: Split, results: &Results) -> (Metrics, Vec<EpisodeRow>) {
    let rows: Vec<EpisodeRow> = results
        .entries
        .iter()
        .map(|e| {
            let (episode, scene) = world.episode(split, e.task);
            let predicted = match episode.goal {
                Goal::Object { .. } => e.pred_object,
                Goal::Viewpoint => None,
            };
            EpisodeRow {
                instr_id: e.trajectory.instr_id.clone(),
                scan: scene.id.clone(),
                moves: e.path.windows(2).filter(|w| w[0] != w[1]).count(),
                score: score_episode(scene, episode, &e.path, predicted),
            }
        })
        .collect();
    let scores: Vec<EpisodeScore> = rows.iter().map(|r| r.score.clone()).collect();
    (summarize(&scores), rows)
}
