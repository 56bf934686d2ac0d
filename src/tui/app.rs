//! The annotator's state and how keys and learner replies change it. Nothing here draws or
//! touches a terminal: keys come in as crossterm events, commands go out as
//! [`Command`]s for the worker, and [`super::ui::draw`] renders from `&App`.

use std::sync::Arc;

use ratatui::crossterm::event::{KeyEvent, KeyEventKind, KeyModifiers};

use super::keys::{Intent, KeyMap};
use crate::oracle::Feedback;
use crate::render::describe::InView;
use crate::render::panorama::{TileLabel, tile_labels};
use crate::render::{PanoramaOptions, RgbImage, TopDown, render_panorama};
use crate::session::{
    Command, HistoryEntry, MAX_COMMENT_CHARS, Outcome, PendingView, UnsureReason, View,
};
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
    /// Choosing why the answer is `unsure`: `selected` indexes [`UnsureReason::ALL`].
    Unsure { selected: usize, playing: bool },
    /// Writing [`App::comment`]; `unsure` says the reason chooser comes back after.
    Comment {
        playing: bool,
        unsure: Option<usize>,
    },
}

/// Which episode the screen shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Showing<'a> {
    /// The pending episode (or, with none, the predictor at work or the end).
    Pending,
    /// An answer waiting to be judged again ([`View::judge_again`]): `left` of them, this
    /// the oldest. Shown before the next episode; a label key judges it.
    JudgeAgain {
        entry: &'a HistoryEntry,
        left: usize,
    },
    /// An earlier answer opened from the history to watch again before changing it.
    Rewatch(&'a HistoryEntry),
}

/// An earlier answer on screen instead of the pending episode: its `seq`, and the history's
/// choice to go back to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rewatch {
    pub seq: u64,
    pub selected: usize,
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
        grounded: None,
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
    /// An earlier answer opened from the history ([`Showing::Rewatch`]).
    pub rewatch: Option<Rewatch>,
    /// The episode drawn ([`App::showing`]): the pending one, or an answer's walk rebuilt
    /// from its record. Made once per reply or choice, not per frame.
    pub shown: Option<PendingView>,
    /// The command that opens this session again, as the help says it (the binary's edge
    /// knows the folder; `None`: the help names the session only).
    pub resume: Option<String>,
    /// What the person wrote about the pending episode: it goes with their answer, and is
    /// dropped when another episode shows.
    pub comment: String,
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
            comment: String::new(),
            rewatch: None,
            shown: None,
            resume: None,
        }
    }

    /// Which episode the screen shows: one opened from the history, else the oldest answer
    /// waiting to be judged again, else the pending one.
    pub fn showing(&self) -> Showing<'_> {
        let Some(view) = &self.view else {
            return Showing::Pending;
        };
        if let Some(r) = self.rewatch
            && let Some(e) = view.history.iter().find(|e| e.seq == r.seq)
        {
            return Showing::Rewatch(e);
        }
        let mut queue = view.judge_again();
        match queue.next() {
            Some(entry) => Showing::JudgeAgain {
                entry,
                left: 1 + queue.count(),
            },
            None => Showing::Pending,
        }
    }

    /// Makes [`App::shown`] the episode [`App::showing`] names; a different one than before
    /// is watched from its start.
    fn reshow(&mut self) {
        let id =
            |p: &Option<PendingView>| p.as_ref().map(|p| (p.episode.seq, p.episode.id.clone()));
        let before = id(&self.shown);
        let shown = match (self.showing(), &self.view) {
            (_, None) => None,
            (Showing::Pending, Some(v)) => v.pending.clone(),
            (Showing::JudgeAgain { entry, .. } | Showing::Rewatch(entry), Some(v)) => {
                PendingView::of_answer(&self.world, v, entry)
            }
        };
        self.shown = shown;
        if id(&self.shown) != before {
            // A new showing: watch it from the start, over any overlay (playback never
            // closes one).
            self.step = 0;
            let play = self.shown.as_ref().is_some_and(|p| p.path.len() > 1);
            self.mode = match (self.mode, play) {
                (Mode::Help { .. }, playing) => Mode::Help { playing },
                (Mode::History { selected, .. }, playing) => Mode::History { selected, playing },
                (_, true) => Mode::Playing,
                (_, false) => Mode::Watching,
            };
            self.reveal = Reveal::Hidden;
            self.show_guess = false;
            self.comment.clear();
        }
    }

    pub fn busy(&self) -> bool {
        self.awaiting.is_some()
    }

    pub fn playing(&self) -> bool {
        matches!(
            self.mode,
            Mode::Playing
                | Mode::Help { playing: true }
                | Mode::History { playing: true, .. }
                | Mode::Unsure { playing: true, .. }
                | Mode::Comment { playing: true, .. }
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
        self.shown.as_ref().map_or(0, |p| p.path.len())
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
        if let Mode::Unsure { selected, playing } = self.mode {
            return self.on_unsure_key(key, intent, selected, playing);
        }
        if let Mode::Comment { playing, unsure } = self.mode {
            // Letters are the comment's; only ctrl-c still quits.
            if intent == Some(Intent::Quit) && key.modifiers.contains(KeyModifiers::CONTROL) {
                return Some(Outgoing::Quit);
            }
            self.on_comment_key(key, playing, unsure);
            return None;
        }
        // From an answer watched again, Esc or the history key goes back to the history.
        let back =
            key.code == ratatui::crossterm::event::KeyCode::Esc || intent == Some(Intent::History);
        if back && let Some(r) = self.rewatch.take() {
            self.mode = Mode::History {
                selected: r.selected,
                playing: false,
            };
            self.reshow();
            self.refresh();
            return None;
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
            Intent::Success | Intent::Fail | Intent::Skip => return self.answer(intent, None),
            Intent::Unsure | Intent::Comment => {
                let playing = self.playing();
                self.mode = match intent {
                    Intent::Unsure => Mode::Unsure {
                        selected: 0,
                        playing,
                    },
                    _ => Mode::Comment {
                        playing,
                        unsure: None,
                    },
                };
            }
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
        if key.code == KeyCode::Enter {
            let seq = self.view.as_ref()?.history.get(selected)?.seq;
            self.rewatch = Some(Rewatch { seq, selected });
            self.mode = Mode::Watching;
            self.reshow();
            self.refresh();
            return None;
        }
        let feedback = match intent {
            Some(Intent::Quit) => return Some(Outgoing::Quit),
            Some(Intent::Success) => Some(Feedback::Success),
            Some(Intent::Fail) => Some(Feedback::Fail),
            Some(Intent::Skip) => None,
            // Esc, r or any other key closes the history; none answers the episode behind.
            _ => {
                close(self);
                return None;
            }
        };
        let view = self.view.as_ref()?;
        let entry = view.history.get(selected)?.clone();
        close(self);
        self.relabel(&entry, feedback)
    }

    /// A label key on an earlier answer (from the history, a rewatch, the judge-again
    /// queue): that answer changed to `feedback`.
    fn relabel(&mut self, entry: &HistoryEntry, feedback: Option<Feedback>) -> Option<Outgoing> {
        let view = self.view.as_ref()?;
        if self.busy() {
            self.message = Some("updating… wait for the last answer".into());
            return None;
        }
        if entry.auto {
            self.message =
                Some("the predictor's answer: change the person's answer before it instead".into());
            return None;
        }
        // One waiting to be judged again takes any answer, even the one it had.
        if entry.feedback == feedback && entry.stale().is_none() {
            self.message = Some("that is already its answer".into());
            return None;
        }
        let command = Command::Relabel {
            seq: view.next_seq,
            target: entry.seq,
            feedback,
            annotator: self.annotator.clone(),
        };
        self.send(command)
    }

    /// Keys over the reason chooser: a digit or enter answers `unsure` with that reason, the
    /// comment key writes a comment first, esc (any other key) closes without answering.
    fn on_unsure_key(
        &mut self,
        key: KeyEvent,
        intent: Option<Intent>,
        selected: usize,
        playing: bool,
    ) -> Option<Outgoing> {
        use ratatui::crossterm::event::KeyCode;
        let n = UnsureReason::ALL.len();
        let back = match playing {
            true => Mode::Playing,
            false => Mode::Watching,
        };
        let chosen = match key.code {
            KeyCode::Up => {
                self.mode = Mode::Unsure {
                    selected: selected.saturating_sub(1),
                    playing,
                };
                return None;
            }
            KeyCode::Down => {
                self.mode = Mode::Unsure {
                    selected: (selected + 1).min(n - 1),
                    playing,
                };
                return None;
            }
            KeyCode::Enter => selected,
            KeyCode::Char(c @ '1'..='9') if (c as usize - '1' as usize) < n => {
                c as usize - '1' as usize
            }
            _ if intent == Some(Intent::Comment) => {
                self.mode = Mode::Comment {
                    playing,
                    unsure: Some(selected),
                };
                return None;
            }
            _ => {
                self.mode = back;
                return (intent == Some(Intent::Quit)).then_some(Outgoing::Quit);
            }
        };
        self.mode = back;
        self.answer(Intent::Unsure, Some(UnsureReason::ALL[chosen]))
    }

    /// Keys while writing the comment: characters and backspace edit it, enter keeps it,
    /// esc drops it.
    fn on_comment_key(&mut self, key: KeyEvent, playing: bool, unsure: Option<usize>) {
        use ratatui::crossterm::event::KeyCode;
        let done = match key.code {
            KeyCode::Enter => true,
            KeyCode::Esc => {
                self.comment.clear();
                true
            }
            KeyCode::Backspace => {
                self.comment.pop();
                false
            }
            // The session refuses control characters; they are not typed in.
            KeyCode::Char(c) if !c.is_control() => {
                if self.comment.chars().count() < MAX_COMMENT_CHARS {
                    self.comment.push(c);
                }
                false
            }
            _ => false,
        };
        if done {
            self.mode = match (unsure, playing) {
                (Some(selected), _) => Mode::Unsure { selected, playing },
                (None, true) => Mode::Playing,
                (None, false) => Mode::Watching,
            };
        }
    }

    /// The comment to send with an answer, if one was written.
    fn comment_for_answer(&self) -> Option<String> {
        let c = self.comment.trim();
        (!c.is_empty()).then(|| c.to_string())
    }

    fn answer(&mut self, intent: Intent, unsure: Option<UnsureReason>) -> Option<Outgoing> {
        let feedback = match intent {
            Intent::Success => Some(Feedback::Success),
            Intent::Fail => Some(Feedback::Fail),
            _ => None,
        };
        match self.showing() {
            Showing::Pending => {}
            Showing::JudgeAgain { entry, .. } => {
                let entry = entry.clone();
                return self.relabel(&entry, feedback);
            }
            // Changed from where it was watched; the history opens again on it.
            Showing::Rewatch(entry) => {
                let entry = entry.clone();
                let out = self.relabel(&entry, feedback);
                if out.is_some()
                    && let Some(r) = self.rewatch.take()
                {
                    self.mode = Mode::History {
                        selected: r.selected,
                        playing: false,
                    };
                }
                return out;
            }
        }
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
        let comment = self.comment_for_answer();
        let command = match intent {
            Intent::Skip | Intent::Unsure => Command::Skip {
                episode,
                annotator,
                unsure,
                comment,
            },
            _ => Command::Feedback {
                episode,
                feedback: if intent == Intent::Success {
                    Feedback::Success
                } else {
                    Feedback::Fail
                },
                annotator,
                revealed_goal: self.revealed(),
                comment,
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
        self.awaiting = None;
        self.message = message;
        self.view = Some(*view);
        // An answer opened to watch again that is no longer in effect (undone) closes.
        if let Some(r) = self.rewatch
            && !self
                .view
                .as_ref()
                .is_some_and(|v| v.history.iter().any(|e| e.seq == r.seq))
        {
            self.rewatch = None;
        }
        self.reshow();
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
            // The end of the walk stops the playing, never the overlay over it.
            self.mode = match self.mode {
                Mode::Help { .. } => Mode::Help { playing: false },
                Mode::History { selected, .. } => Mode::History {
                    selected,
                    playing: false,
                },
                _ => Mode::Watching,
            };
        }
        self.refresh();
    }

    /// Brings the cached pictures up to date with the state (drawing reads them only).
    fn refresh(&mut self) {
        let Some(p) = self.shown.as_ref() else {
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
            grounded: p.grounded_at(scene, step),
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
