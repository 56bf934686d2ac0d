//! Rerun recordings of sessions and adaptation runs (cargo feature `rerun`, on by default): a
//! front end like the terminal UI, so the engine knows nothing of Rerun.
//!
//! What is logged, with the timelines `episode` (stream position), `step` (position on the
//! trajectory) and `event` (the session event, for sessions):
//!
//! ```text
//! world/<scan>/floor_<f>/graph        static line strips: the navigation graph (3-D, metres)
//! world/<scan>/floor_<f>/viewpoints   static points, labelled with the viewpoint ids
//! world/<scan>/agent/path             the agent's path so far, growing step by step
//! world/<scan>/agent/position         where it is at the step
//! world/<scan>/expert/path            the expert path, growing step by step (ground truth)
//! panorama                            the panorama at the step (PNG), as the annotator sees it
//! log/instruction                     text log, once per episode
//! log/feedback                        text log: success / fail / skip / undo, the annotator
//! curves/sr_feedback                  cumulative SR by a person's (or oracle's) labels (percent)
//! curves/sr_predictor                 cumulative SR by the labels the predictor gave the
//!                                     episodes a session did not ask about (percent)
//! curves/sr_ground_truth              cumulative SR by ground truth (percent)
//! curves/weight_l1                    L1 magnitude of the adaptable weights
//! curves/grad_norm                    the update's raw gradient norm
//! curves/reversed_fraction            share of dimensions SGR reversed
//! ```
//!
//! Each house stands at its own place along x (a static transform on `world/<scan>`), so the
//! 3-D view shows every house visited side by side.
//!
//! Interactive callers never wait: [`Recorder::send`] puts items on a bounded channel to one
//! logging thread; when it falls behind (a slow or vanished viewer), further items are dropped
//! and counted, and the caller is told once. Offline callers (replay, adapt) use
//! [`Recorder::send_waiting`], which waits for room, so their recordings are complete. [`Recorder::finish`] drains, flushes and closes the stream (a saved
//! file gets its footer); [`Recorder::interrupt`] makes the thread close the stream at once,
//! for Ctrl-C.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::oracle::Feedback;
use crate::render::{PanoramaOptions, TopDown, render_panorama};
use crate::session::{Action, Event};
use crate::sim::observe;
use crate::world::{Split, TaskRef, Vp, World};

/// Where a recording goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    /// An .rrd file.
    Save(PathBuf),
    /// A running viewer (`rerun+http://127.0.0.1:9876/proxy` by default).
    Connect(String),
    /// Kept in memory (tests).
    Memory,
}

pub const DEFAULT_CONNECT: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Items waiting for the logging thread before new ones are dropped.
pub const QUEUE: usize = 256;

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("rerun: {0}")]
    Rerun(String),
    #[error("rerun logging thread: {0}")]
    Thread(String),
}

/// One episode as logged: owned, so the logging thread can render and log it at its pace.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeItem {
    /// Stream position.
    pub index: usize,
    /// The session event that answered it (none for `adapt`).
    pub seq: Option<u64>,
    pub split: Split,
    pub task: TaskRef,
    /// Viewpoints visited and the heading at each.
    pub path: Vec<Vp>,
    pub headings: Vec<f64>,
    /// Option taken at each step.
    pub actions: Vec<usize>,
    pub feedback: Option<Feedback>,
    pub annotator: Option<String>,
    /// Ground-truth success, when known.
    pub success: Option<bool>,
    pub grad_norm: f32,
    pub reversed_fraction: f32,
    pub weight_l1: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Item {
    Episode(Box<EpisodeItem>),
    /// Event `seq` reverted the answer of event `undone` (stream position `index`).
    Undo {
        seq: u64,
        undone: u64,
        index: usize,
    },
}

impl Item {
    /// The item for a session event (`None` if its episode is not in `world`).
    pub fn of_event(world: &World, event: &Event) -> Option<Item> {
        if event.action == Action::Undo {
            return Some(Item::Undo {
                seq: event.seq,
                undone: event.undone?,
                index: event.index,
            });
        }
        let r = event.record.as_deref()?;
        let (split, task) = world.find_task(&r.episode_id).ok()?;
        let scene = world.episode(split, task).1;
        Some(Item::Episode(Box::new(EpisodeItem {
            index: r.index,
            seq: Some(event.seq),
            split,
            task,
            path: r.trajectory.viewpoints(scene).ok()?,
            headings: r.trajectory.trajectory.iter().map(|p| p.1).collect(),
            actions: r.steps.iter().map(|s| s.action).collect(),
            feedback: r.feedback,
            annotator: event.annotator.clone(),
            success: r.truth.as_ref().map(|t| t.success),
            grad_norm: r.update.grad_norm,
            reversed_fraction: r.update.reversed_fraction,
            weight_l1: r.weight_l1,
        })))
    }
}

pub struct Recorder {
    tx: Option<SyncSender<Item>>,
    handle: Option<JoinHandle<Result<(), String>>>,
    dropped: Arc<AtomicUsize>,
    stop: Arc<AtomicBool>,
    closed: Arc<AtomicBool>,
    told: bool,
    memory: Option<rerun::sink::MemorySinkStorage>,
}

impl Recorder {
    pub fn start(target: &Target, world: Arc<World>) -> Result<Recorder, RecordingError> {
        let builder = rerun::RecordingStreamBuilder::new("feedtta");
        let err = |e: rerun::RecordingStreamError| RecordingError::Rerun(e.to_string());
        let (rec, memory) = match target {
            Target::Save(p) => (builder.save(p).map_err(err)?, None),
            Target::Connect(url) => (builder.connect_grpc_opts(url.clone()).map_err(err)?, None),
            Target::Memory => {
                let (rec, storage) = builder.memory().map_err(err)?;
                (rec, Some(storage))
            }
        };
        let (tx, rx) = sync_channel::<Item>(QUEUE);
        let stop = Arc::new(AtomicBool::new(false));
        let stop_thread = Arc::clone(&stop);
        let closed = Arc::new(AtomicBool::new(false));
        let closed_thread = Arc::clone(&closed);
        let handle = std::thread::Builder::new()
            .name("feedtta-rerun".into())
            .spawn(move || {
                let mut logger = Logger {
                    rec,
                    world,
                    scenes: BTreeSet::new(),
                    next_x: 0.0,
                    answers: Vec::new(),
                };
                let result = logger.run(&rx, &stop_thread);
                // Dropping the stream closes its sink: a file gets its footer here.
                let flushed = logger.rec.flush_blocking().map_err(|e| e.to_string());
                drop(logger);
                closed_thread.store(true, Ordering::SeqCst);
                result.and(flushed)
            })
            .map_err(|e| RecordingError::Thread(e.to_string()))?;
        Ok(Recorder {
            tx: Some(tx),
            handle: Some(handle),
            dropped: Arc::new(AtomicUsize::new(0)),
            stop,
            closed,
            told: false,
            memory,
        })
    }

    /// Queues an item without waiting. Returns a warning the first time items are lost.
    pub fn send(&mut self, item: Item) -> Option<String> {
        let tx = self.tx.as_ref()?;
        match tx.try_send(item) {
            Ok(()) => None,
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                if self.told {
                    return None;
                }
                self.told = true;
                Some(
                    "rerun: the recording falls behind (viewer slow or gone); episodes are being \
                     dropped from it, the session goes on"
                        .into(),
                )
            }
        }
    }

    /// Queues an item, waiting while the queue is full: for offline work (replay, adapt),
    /// where a complete recording matters more than the caller's pace.
    pub fn send_waiting(&mut self, item: Item) -> Option<String> {
        let tx = self.tx.as_ref()?;
        if tx.send(item).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
            if !self.told {
                self.told = true;
                return Some(
                    "rerun: the logging thread stopped; the recording is incomplete".into(),
                );
            }
        }
        None
    }

    /// Items dropped so far.
    pub fn dropped(&self) -> usize {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Flags for Ctrl-C: setting the first makes the logging thread stop and close the
    /// stream; the second turns true once it has (the file is complete).
    pub fn interrupt(&self) -> (Arc<AtomicBool>, Arc<AtomicBool>) {
        (Arc::clone(&self.stop), Arc::clone(&self.closed))
    }

    /// Logs what is queued, flushes and closes the stream. Returns the number of items dropped.
    pub fn finish(mut self) -> Result<usize, RecordingError> {
        self.tx.take();
        if let Some(h) = self.handle.take() {
            h.join()
                .map_err(|_| RecordingError::Thread("panicked".into()))?
                .map_err(RecordingError::Rerun)?;
        }
        Ok(self.dropped())
    }

    /// The messages of a [`Target::Memory`] recording (after [`Recorder::finish`]).
    pub fn memory(&self) -> Option<&rerun::sink::MemorySinkStorage> {
        self.memory.as_ref()
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.tx.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

struct Logger {
    rec: rerun::RecordingStream,
    world: Arc<World>,
    scenes: BTreeSet<usize>,
    /// Where the next new house goes along x, so houses stand side by side, not on top of
    /// each other.
    next_x: f64,
    /// The answers in effect, for the cumulative curves.
    answers: Vec<Answered>,
}

#[derive(Debug, PartialEq)]
struct Answered {
    seq: Option<u64>,
    feedback: Option<Feedback>,
    success: Option<bool>,
    /// Given by the session's predictor, not a person.
    auto: bool,
}

/// Takes back what undoing event `undone` reverted: that answer and the predictor's answers
/// after it.
fn revert(answers: &mut Vec<Answered>, undone: u64) {
    while let Some(a) = answers.pop() {
        if a.seq == Some(undone) {
            break;
        }
    }
}

fn rgb(c: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(c[0], c[1], c[2])
}

impl Logger {
    fn run(&mut self, rx: &Receiver<Item>, stop: &AtomicBool) -> Result<(), String> {
        loop {
            if stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(item) => self.log(item).map_err(|e| e.to_string())?,
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Ok(()),
            }
        }
    }

    fn log(&mut self, item: Item) -> rerun::RecordingStreamResult<()> {
        match item {
            Item::Undo { seq, undone, index } => {
                self.rec.set_time_sequence("event", seq as i64);
                self.rec.set_time_sequence("episode", index as i64);
                self.rec.set_time_sequence("step", 0);
                revert(&mut self.answers, undone);
                self.rec.log(
                    "log/feedback",
                    &rerun::TextLog::new(format!("undo of event {undone}"))
                        .with_level(rerun::TextLogLevel::WARN),
                )?;
                self.log_curves(None)
            }
            Item::Episode(e) => self.log_episode(&e),
        }
    }

    fn log_scene(&mut self, scene_index: usize) -> rerun::RecordingStreamResult<()> {
        if !self.scenes.insert(scene_index) {
            return Ok(());
        }
        let world = Arc::clone(&self.world);
        let scene = &world.scenes[scene_index];
        let top = TopDown::new(scene);
        let (lo, hi) = top
            .floors
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |a, f| {
                (a.0.min(f.bounds[0]), a.1.max(f.bounds[2]))
            });
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 0.0) };
        self.rec.log_static(
            format!("world/{}", scene.id),
            &rerun::Transform3D::from_translation([(self.next_x - lo) as f32, 0.0, 0.0]),
        )?;
        self.next_x += hi - lo + 10.0;
        for floor in &top.floors {
            let base = format!("world/{}/floor_{}", scene.id, floor.floor + 1);
            let mut strips = Vec::new();
            for (a, b, _) in scene.graph.edges() {
                let (pa, pb) = (scene.viewpoints[a].position, scene.viewpoints[b].position);
                if scene.viewpoints[a].floor == floor.floor {
                    strips.push(vec![
                        [pa[0] as f32, pa[1] as f32, pa[2] as f32],
                        [pb[0] as f32, pb[1] as f32, pb[2] as f32],
                    ]);
                }
            }
            self.rec.log_static(
                format!("{base}/graph"),
                &rerun::LineStrips3D::new(strips).with_colors([rgb([150, 150, 150])]),
            )?;
            let points: Vec<[f32; 3]> = floor
                .nodes
                .iter()
                .map(|&(v, _)| {
                    let p = scene.viewpoints[v].position;
                    [p[0] as f32, p[1] as f32, p[2] as f32]
                })
                .collect();
            let labels: Vec<String> = floor
                .nodes
                .iter()
                .map(|&(v, _)| scene.viewpoints[v].id.clone())
                .collect();
            self.rec.log_static(
                format!("{base}/viewpoints"),
                &rerun::Points3D::new(points)
                    .with_radii([0.08])
                    .with_labels(labels)
                    .with_colors([rgb([200, 200, 200])]),
            )?;
        }
        Ok(())
    }

    fn log_episode(&mut self, e: &EpisodeItem) -> rerun::RecordingStreamResult<()> {
        let world = Arc::clone(&self.world);
        let (ep, scene) = world.episode(e.split, e.task);
        self.log_scene(ep.scene)?;
        if let Some(seq) = e.seq {
            self.rec.set_time_sequence("event", seq as i64);
        }
        self.rec.set_time_sequence("episode", e.index as i64);
        self.rec.set_time_sequence("step", 0);
        self.rec.log(
            "log/instruction",
            &rerun::TextLog::new(format!(
                "{} ({}): {}",
                ep.instr_id(e.task.instruction),
                ep.scan,
                ep.instructions[e.task.instruction]
            )),
        )?;
        let pos = |v: Vp| {
            let p = scene.viewpoints[v].position;
            [p[0] as f32, p[1] as f32, p[2] as f32]
        };
        let agent = format!("world/{}/agent", scene.id);
        let expert = format!("world/{}/expert", scene.id);
        let opts = |highlight, vp| PanoramaOptions {
            tile_width: 48,
            tile_height: 36,
            centre_on_heading: true,
            highlight,
            text_scale: 1,
            words: true,
            marker_labels: Vec::new(),
            backdrop: world.skybox(scene, vp),
            // The recording's episodes do not carry the grounded object: not outlined here.
            grounded: None,
        };
        for (t, &vp) in e.path.iter().enumerate() {
            self.rec.set_time_sequence("step", t as i64);
            let so_far: Vec<[f32; 3]> = e.path[..=t].iter().map(|&v| pos(v)).collect();
            self.rec.log(
                format!("{agent}/path"),
                &rerun::LineStrips3D::new([so_far])
                    .with_colors([rgb([240, 200, 0])])
                    .with_radii([0.04]),
            )?;
            self.rec.log(
                format!("{agent}/position"),
                &rerun::Points3D::new([pos(vp)])
                    .with_radii([0.2])
                    .with_colors([rgb([230, 30, 30])]),
            )?;
            let k = (t + 1).min(ep.path.len());
            let expert_so_far: Vec<[f32; 3]> = ep.path[..k].iter().map(|&v| pos(v)).collect();
            self.rec.log(
                format!("{expert}/path"),
                &rerun::LineStrips3D::new([expert_so_far])
                    .with_colors([rgb([0, 200, 220])])
                    .with_radii([0.03]),
            )?;
            let heading = e.headings.get(t).copied().unwrap_or(ep.heading);
            let pano = observe(scene, vp, heading);
            let chosen = e
                .actions
                .get(t)
                .copied()
                .filter(|&a| a < pano.candidates.len());
            let img = render_panorama(scene, &pano, &opts(chosen, vp));
            if let Ok(png) = img.encode_png() {
                self.rec
                    .log("panorama", &rerun::EncodedImage::from_file_contents(png))?;
            }
        }
        let last = e.path.len().saturating_sub(1) as i64;
        self.rec.set_time_sequence("step", last);
        let label = Feedback::word(e.feedback);
        let who = e.annotator.as_deref().unwrap_or("oracle");
        let truth = match e.success {
            Some(true) => ", ground truth: success",
            Some(false) => ", ground truth: fail",
            None => "",
        };
        self.rec.log(
            "log/feedback",
            &rerun::TextLog::new(format!("{label} by {who}{truth}")).with_level(
                if e.feedback == Some(Feedback::Fail) {
                    rerun::TextLogLevel::WARN
                } else {
                    rerun::TextLogLevel::INFO
                },
            ),
        )?;
        self.answers.push(Answered {
            seq: e.seq,
            feedback: e.feedback,
            success: e.success,
            auto: e.seq.is_some() && e.annotator.as_deref() == Some(crate::session::PREDICTOR),
        });
        self.log_curves(Some(e))
    }

    fn log_curves(&mut self, e: Option<&EpisodeItem>) -> rerun::RecordingStreamResult<()> {
        for (path, auto) in [("curves/sr_feedback", false), ("curves/sr_predictor", true)] {
            let labels: Vec<Feedback> = self
                .answers
                .iter()
                .filter(|a| a.auto == auto)
                .filter_map(|a| a.feedback)
                .collect();
            if !labels.is_empty() {
                let ok = labels.iter().filter(|f| **f == Feedback::Success).count();
                self.rec.log(
                    path,
                    &rerun::Scalars::single(100.0 * ok as f64 / labels.len() as f64),
                )?;
            }
        }
        let truths: Vec<bool> = self.answers.iter().filter_map(|a| a.success).collect();
        if !truths.is_empty() {
            let ok = truths.iter().filter(|t| **t).count();
            self.rec.log(
                "curves/sr_ground_truth",
                &rerun::Scalars::single(100.0 * ok as f64 / truths.len() as f64),
            )?;
        }
        if let Some(e) = e {
            self.rec
                .log("curves/weight_l1", &rerun::Scalars::single(e.weight_l1))?;
            self.rec.log(
                "curves/grad_norm",
                &rerun::Scalars::single(e.grad_norm as f64),
            )?;
            self.rec.log(
                "curves/reversed_fraction",
                &rerun::Scalars::single(e.reversed_fraction as f64),
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::synth::{SynthConfig, generate};

    fn item(world: &World, index: usize) -> Item {
        let split = Split::ValUnseen;
        let task = world.tasks(split)[index % world.tasks(split).len()];
        let ep = world.episode(split, task).0;
        Item::Episode(Box::new(EpisodeItem {
            index,
            seq: Some(index as u64 + 1),
            split,
            task,
            path: ep.path.clone(),
            headings: vec![ep.heading; ep.path.len()],
            actions: vec![0; ep.path.len()],
            feedback: Some(Feedback::Success),
            annotator: Some("test".into()),
            success: Some(true),
            grad_norm: 1.0,
            reversed_fraction: 0.05,
            weight_l1: 10.0,
        }))
    }

    #[test]
    fn an_undo_takes_back_the_predictors_answers_with_the_persons() {
        let a = |seq: u64, auto: bool| Answered {
            seq: Some(seq),
            feedback: Some(Feedback::Fail),
            success: Some(false),
            auto,
        };
        let mut answers = vec![a(1, false), a(2, false), a(3, true), a(4, true)];
        revert(&mut answers, 2);
        assert_eq!(answers, vec![a(1, false)]);
    }

    #[test]
    fn items_become_messages_and_sending_never_waits() {
        let world = Arc::new(generate("compact", 3, &SynthConfig::compact()).unwrap());
        let mut rec = Recorder::start(&Target::Memory, Arc::clone(&world)).unwrap();
        let storage = rec.memory().cloned().unwrap();
        assert_eq!(rec.send_waiting(item(&world, 0)), None);
        rec.send_waiting(Item::Undo {
            seq: 2,
            undone: 1,
            index: 0,
        });
        let t0 = std::time::Instant::now();
        while storage.num_msgs() < 10 && t0.elapsed() < Duration::from_secs(30) {
            std::thread::sleep(Duration::from_millis(20));
        }
        assert!(storage.num_msgs() >= 10, "{} messages", storage.num_msgs());
        // Far more than the queue holds, sent at once: the logging thread (rendering a
        // panorama per step) cannot keep up, so items are dropped — but `send` returns at once.
        let t0 = std::time::Instant::now();
        let warnings: Vec<String> = (0..5000)
            .filter_map(|i| rec.send(item(&world, i)))
            .collect();
        assert!(
            t0.elapsed() < Duration::from_secs(2),
            "send waited: {:?}",
            t0.elapsed()
        );
        assert_eq!(warnings.len(), 1, "told once: {warnings:?}");
        assert!(rec.dropped() >= 5000 - QUEUE - 1);
        // Ctrl-C: the thread closes the stream without working through the queue.
        let (stop, closed) = rec.interrupt();
        stop.store(true, Ordering::SeqCst);
        rec.finish().unwrap();
        assert!(closed.load(Ordering::SeqCst));
    }
}
