//! The annotator's state and how keys and learner replies change it. Nothing here draws or
//! touches a terminal: keys come in as crossterm events, commands go out as
//! [`Command`]s for the worker, and [`super::ui::draw`] renders from `&App`.

use std::sync::Arc;

use ratatui::crossterm::event::{KeyEvent, KeyEventKind};

use super::keys::{Intent, KeyMap};
use crate::oracle::Feedback;
use crate::render::describe::InView;
use crate::render::panorama::{TileLabel, tile_labels};
use crate::render::{PanoramaOptions, RgbImage, TopDown, render_panorama};
use crate::session::{Command, Outcome, View};
use crate::sim::observe;
use crate::world::World;

/// What a key asks of the outside.
#[derive(Debug, Clone, PartialEq)]
pub enum Outgoing {
    Command(Command),
    Quit,
}

/// What the learner thread said, with the state as it published it.
#[derive(Debug)]
pub enum Reply {
    /// The state after the session opened or a command was applied.
    View(Box<View>),
    /// A command was refused or failed (nothing changed), or it was applied with a warning.
    /// The view is current.
    Error { message: String, view: Box<View> },
}

impl Reply {
    pub fn new(outcome: &Outcome, view: View) -> Reply {
        let view = Box::new(view);
        match outcome {
            Ok(a) if a.warnings.is_empty() => Reply::View(view),
            Ok(a) => Reply::Error {
                message: a.warnings.join("; "),
                view,
            },
            Err(e) => Reply::Error {
                message: e.to_string(),
                view,
            },
        }
    }
}

/// What the screen is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Showing one step of the trajectory.
    Watching,
    /// Stepping through the trajectory on a timer.
    Playing,
    /// The help screen over either; `playing` says which resumes.
    Help { playing: bool },
    /// The answers so far over either, `selected` (an index into [`View::history`]) to be
    /// changed by a label key.
    History { selected: usize, playing: bool },
}

/// Whether the expert path and goal are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reveal {
    Hidden,
    Shown,
    /// Shown earlier for this episode and hidden again (still recorded with the answer).
    HiddenAgain,
}

/// Tile width of the panorama rendered for the terminal: a few source pixels per cell.
const PANO_TILE: u32 = 32;

/// The panorama as the terminal renders it (no direction highlighted).
pub fn pano_options() -> PanoramaOptions {
    PanoramaOptions {
        tile_width: PANO_TILE,
        tile_height: PANO_TILE * 3 / 4,
        centre_on_heading: true,
        highlight: None,
        text_scale: 1,
        // The names and heading marks are written over the picture as text.
        words: false,
        marker_labels: Vec::new(),
        backdrop: None,
    }
}

pub struct App {
    pub world: Arc<World>,
    pub keys: KeyMap,
    pub annotator: Option<String>,
    /// Draw with 24-bit colour (else the 256-colour palette).
    pub truecolor: bool,
    /// None until the learner thread has opened the session.
    pub view: Option<View>,
    /// The command with the learner thread; labels wait for its reply.
    pub awaiting: Option<Command>,
    pub mode: Mode,
    /// Position on the trajectory (index into the path).
    pub step: usize,
    /// The expert path and goal of this episode.
    pub reveal: Reveal,
    /// Whether the predictor's guess for this episode is shown before the answer: off at
    /// every new episode, so the person judges first unless they ask.
    pub show_guess: bool,
    /// The panorama's full 360° even where the forward half would fit larger (what lies
    /// behind can decide a label).
    pub all_around: bool,
    pub message: Option<String>,
    /// The panorama at (episode seq, step), rendered once per position.
    pub pano: Option<(u64, usize, RgbImage)>,
    /// The objects' names at their places in that panorama, written over it as text.
    pub pano_labels: Vec<TileLabel>,
    /// The objects seen from that position, by direction relative to the agent, in words
    /// (the cells are too coarse for the picture's labels).
    pub in_view: InView,
    /// The top-down geometry of the pending episode's scene.
    pub topdown: Option<(usize, TopDown)>,
}

impl App {
    pub fn new(world: Arc<World>, keys: KeyMap, annotator: Option<String>, truecolor: bool) -> App {
        App {
            world,
            keys,
            annotator,
            truecolor,
            view: None,
            awaiting: None,
            mode: Mode::Watching,
            step: 0,
            reveal: Reveal::Hidden,
            show_guess: false,
            all_around: false,
            message: None,
            pano: None,
            pano_labels: Vec::new(),
            in_view: InView::default(),
            topdown: None,
        }
    }

    pub fn busy(&self) -> bool {
        self.awaiting.is_some()
    }

    pub fn playing(&self) -> bool {
        matches!(
            self.mode,
            Mode::Playing | Mode::Help { playing: true } | Mode::History { playing: true, .. }
        )
    }

    /// Whether the goal was shown at all for this episode (recorded with the answer).
    pub fn revealed(&self) -> bool {
        self.reveal != Reveal::Hidden
    }

    fn pause(&mut self) {
        self.mode = Mode::Watching;
    }

    fn path_len(&self) -> usize {
        self.view
            .as_ref()
            .and_then(|v| v.pending.as_ref())
            .map_or(0, |p| p.path.len())
    }

    /// Handles one key; returns what the caller must do (send a command, quit).
    pub fn on_key(&mut self, key: KeyEvent) -> Option<Outgoing> {
        if key.kind == KeyEventKind::Release {
            return None;
        }
        let intent = self.keys.intent(&key);
        if let Mode::Help { playing } = self.mode {
            // Any key closes the help; quit still quits.
            self.mode = if playing {
                Mode::Playing
            } else {
                Mode::Watching
            };
            return (intent == Some(Intent::Quit)).then_some(Outgoing::Quit);
        }
        if let Mode::History { selected, playing } = self.mode {
            return self.on_history_key(key, intent, selected, playing);
        }
        let intent = intent?;
        self.message = None;
        let last = self.path_len().saturating_sub(1);
        match intent {
            Intent::Quit => return Some(Outgoing::Quit),
            Intent::Help => {
                self.mode = Mode::Help {
                    playing: self.playing(),
                }
            }
            Intent::Prev => {
                self.pause();
                self.step = self.step.saturating_sub(1);
            }
            Intent::Next => {
                self.pause();
                self.step = (self.step + 1).min(last);
            }
            Intent::First => {
                self.pause();
                self.step = 0;
            }
            Intent::Last => {
                self.pause();
                self.step = last;
            }
            Intent::Play => {
                if self.step >= last {
                    self.step = 0;
                }
                self.mode = if !self.playing() && last > 0 {
                    Mode::Playing
                } else {
                    Mode::Watching
                };
            }
            Intent::Reveal => {
                self.reveal = match self.reveal {
                    Reveal::Shown => Reveal::HiddenAgain,
                    Reveal::Hidden | Reveal::HiddenAgain => Reveal::Shown,
                };
            }
            Intent::Guess => self.show_guess = !self.show_guess,
            Intent::Around => self.all_around = !self.all_around,
            Intent::History => {
                let n = self.view.as_ref().map_or(0, |v| v.history.len());
                if n == 0 {
                    self.message = Some("no answers yet".into());
                    return None;
                }
                self.mode = Mode::History {
                    selected: n - 1,
                    playing: self.playing(),
                };
            }
            Intent::Success | Intent::Fail | Intent::Skip => return self.answer(intent),
            Intent::Resume => {
                let view = self.view.as_ref()?;
                if !view.health.as_ref().is_some_and(|h| h.frozen) {
                    self.message = Some("updates are not frozen".into());
                    return None;
                }
                return self.send(Command::Resume {
                    seq: view.next_seq,
                    annotator: self.annotator.clone(),
                });
            }
            Intent::Undo => {
                let view = self.view.as_ref()?;
                if self.busy() {
                    self.message = Some("updating… wait for the last answer".into());
                    return None;
                }
                if !view.can_undo {
                    self.message = Some("nothing to undo".into());
                    return None;
                }
                return self.send(Command::Undo {
                    seq: view.next_seq,
                    annotator: self.annotator.clone(),
                });
            }
        }
        self.refresh();
        None
    }

    /// Keys over the history: move the choice, change the chosen answer, or close.
    fn on_history_key(
        &mut self,
        key: KeyEvent,
        intent: Option<Intent>,
        selected: usize,
        playing: bool,
    ) -> Option<Outgoing> {
        use ratatui::crossterm::event::KeyCode;
        let n = self.view.as_ref().map_or(0, |v| v.history.len());
        let close = |app: &mut App| {
            app.mode = if playing {
                Mode::Playing
            } else {
                Mode::Watching
            };
        };
        let moved = match key.code {
            KeyCode::Up => Some(selected.saturating_sub(1)),
            KeyCode::Down => Some((selected + 1).min(n.saturating_sub(1))),
            KeyCode::PageUp => Some(selected.saturating_sub(10)),
            KeyCode::PageDown => Some((selected + 10).min(n.saturating_sub(1))),
            _ => None,
        };
        if let Some(selected) = moved {
            self.mode = Mode::History { selected, playing };
            return None;
        }
        let feedback = match intent {
            Some(Intent::Quit) => return Some(Outgoing::Quit),
            Some(Intent::Success) => Some(Feedback::Success),
            Some(Intent::Fail) => Some(Feedback::Fail),
            Some(Intent::Skip) => None,
            _ => {
                close(self);
                return None;
            }
        };
        let view = self.view.as_ref()?;
        let entry = view.history.get(selected)?;
        if self.busy() {
            self.message = Some("updating… wait for the last answer".into());
            return None;
        }
        if entry.auto {
            self.message =
                Some("the predictor's answer: change the person's answer before it instead".into());
            return None;
        }
        if entry.feedback == feedback {
            self.message = Some("that is already its answer".into());
            return None;
        }
        let command = Command::Relabel {
            seq: view.next_seq,
            target: entry.seq,
            feedback,
            annotator: self.annotator.clone(),
        };
        close(self);
        self.send(command)
    }

    fn answer(&mut self, intent: Intent) -> Option<Outgoing> {
        let view = self.view.as_ref()?;
        if self.busy() {
            self.message = Some("updating… wait for the last answer".into());
            return None;
        }
        let Some(p) = &view.pending else {
            self.message = Some(match view.predictor_busy {
                true => "the predictor is still answering; your next episode comes when it is done"
                    .into(),
                false => "the session is finished (u undoes the last answer)".into(),
            });
            return None;
        };
        let episode = p.episode.clone();
        let annotator = self.annotator.clone();
        let command = match intent {
            Intent::Skip => Command::Skip { episode, annotator },
            _ => Command::Feedback {
                episode,
                feedback: if intent == Intent::Success {
                    Feedback::Success
                } else {
                    Feedback::Fail
                },
                annotator,
                revealed_goal: self.revealed(),
            },
        };
        self.send(command)
    }

    fn send(&mut self, command: Command) -> Option<Outgoing> {
        self.awaiting = Some(command.clone());
        Some(Outgoing::Command(command))
    }

    /// A reply from the learner thread.
    pub fn on_reply(&mut self, reply: Reply) {
        let (view, message) = match reply {
            Reply::View(v) => (v, None),
            Reply::Error { message, view } => (view, Some(message)),
        };
        let old = self
            .view
            .as_ref()
            .and_then(|v| v.pending.as_ref())
            .map(|p| p.episode.seq);
        let new = view.pending.as_ref().map(|p| p.episode.seq);
        self.awaiting = None;
        self.message = message;
        if old != new {
            // A new showing: watch it from the start.
            self.step = 0;
            let play = view.pending.as_ref().is_some_and(|p| p.path.len() > 1);
            self.mode = match (self.mode, play) {
                (Mode::Help { .. }, playing) => Mode::Help { playing },
                (_, true) => Mode::Playing,
                (_, false) => Mode::Watching,
            };
            self.reveal = Reveal::Hidden;
            self.show_guess = false;
        }
        self.view = Some(*view);
        self.refresh();
    }

    /// One animation step while playing.
    pub fn on_tick(&mut self) {
        if !self.playing() {
            return;
        }
        let last = self.path_len().saturating_sub(1);
        if self.step < last {
            self.step += 1;
        }
        if self.step >= last {
            self.mode = match self.mode {
                Mode::Help { .. } => Mode::Help { playing: false },
                _ => Mode::Watching,
            };
        }
        self.refresh();
    }

    /// Brings the cached pictures up to date with the state (drawing reads them only).
    fn refresh(&mut self) {
        let Some(p) = self.view.as_ref().and_then(|v| v.pending.as_ref()) else {
            self.pano = None;
            return;
        };
        let scene = &self.world.scenes[p.scene];
        if self.topdown.as_ref().map(|t| t.0) != Some(p.scene) {
            self.topdown = Some((p.scene, TopDown::new(scene)));
        }
        let step = self.step.min(p.path.len().saturating_sub(1));
        if self.pano.as_ref().map(|(s, t, _)| (*s, *t)) == Some((p.episode.seq, step)) {
            return;
        }
        let (Some(&vp), Some(&heading)) = (p.path.get(step), p.headings.get(step)) else {
            return;
        };
        let pano = observe(scene, vp, heading);
        let opts = PanoramaOptions {
            highlight: p.taken(scene, step).filter(|_| !p.steps.is_empty()),
            marker_labels: p.marker_labels(scene, step),
            backdrop: self.world.skybox(scene, vp),
            ..pano_options()
        };
        self.pano = Some((p.episode.seq, step, render_panorama(scene, &pano, &opts)));
        if let Some(images) = &self.world.images {
            let unread = images.take_warnings();
            if !unread.is_empty() {
                self.message = Some(unread.join("; "));
            }
        }
        self.pano_labels = tile_labels(scene, &pano, opts.centre_on_heading);
        self.in_view = InView::at(scene, vp, heading);
    }
}
