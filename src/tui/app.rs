//! The annotator's state and how keys and learner replies change it. Nothing here draws or
//! touches a terminal: keys come in as crossterm events, commands go out as
//! [`Command`]s for the worker, and [`super::ui::draw`] renders from `&App`.

use std::sync::Arc;

use ratatui::crossterm::event::{KeyEvent, KeyEventKind};

use super::keys::{Intent, KeyMap};
use super::view::View;
use super::worker::Reply;
use crate::oracle::Feedback;
use crate::render::{PanoramaOptions, RgbImage, TopDown, render_panorama};
use crate::session::Command;
use crate::sim::observe;
use crate::world::World;

/// What a key asks of the outside.
#[derive(Debug, Clone, PartialEq)]
pub enum Outgoing {
    Command(Command),
    Quit,
}

/// Tile width of the panorama rendered for the terminal: a few source pixels per cell.
const PANO_TILE: u32 = 32;

pub struct App {
    pub world: Arc<World>,
    pub keys: KeyMap,
    pub annotator: Option<String>,
    /// Draw with 24-bit colour (else the 256-colour palette).
    pub truecolor: bool,
    /// None until the learner thread has opened the session.
    pub view: Option<View>,
    /// A command is with the learner thread; labels wait for its reply.
    pub busy: bool,
    pub help: bool,
    /// Position on the trajectory (index into the path).
    pub step: usize,
    pub playing: bool,
    /// Expert path and goal drawn.
    pub reveal_shown: bool,
    /// Whether they were shown at all for this episode (recorded with the answer).
    pub revealed: bool,
    pub message: Option<String>,
    /// The panorama at (episode seq, step), rendered once per position.
    pub pano: Option<(u64, usize, RgbImage)>,
    /// The objects seen from that position, by direction relative to the agent, in words
    /// (the cells are too coarse for the picture's labels).
    pub seen: Vec<(String, Vec<String>)>,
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
            busy: false,
            help: false,
            step: 0,
            playing: false,
            reveal_shown: false,
            revealed: false,
            message: None,
            pano: None,
            seen: Vec::new(),
            topdown: None,
        }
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
        if self.help {
            // Any key closes the help; quit still quits.
            self.help = false;
            return (intent == Some(Intent::Quit)).then_some(Outgoing::Quit);
        }
        let intent = intent?;
        self.message = None;
        let last = self.path_len().saturating_sub(1);
        match intent {
            Intent::Quit => return Some(Outgoing::Quit),
            Intent::Help => self.help = true,
            Intent::Prev => {
                self.playing = false;
                self.step = self.step.saturating_sub(1);
            }
            Intent::Next => {
                self.playing = false;
                self.step = (self.step + 1).min(last);
            }
            Intent::First => {
                self.playing = false;
                self.step = 0;
            }
            Intent::Last => {
                self.playing = false;
                self.step = last;
            }
            Intent::Play => {
                if self.step >= last {
                    self.step = 0;
                }
                self.playing = !self.playing && last > 0;
            }
            Intent::Reveal => {
                self.reveal_shown = !self.reveal_shown;
                self.revealed |= self.reveal_shown;
            }
            Intent::Success | Intent::Fail | Intent::Skip => return self.answer(intent),
            Intent::Undo => {
                let view = self.view.as_ref()?;
                if self.busy {
                    self.message = Some("updating… wait for the last answer".into());
                    return None;
                }
                if !view.can_undo {
                    self.message = Some("nothing to undo".into());
                    return None;
                }
                self.busy = true;
                return Some(Outgoing::Command(Command::Undo {
                    seq: view.next_seq,
                    annotator: self.annotator.clone(),
                }));
            }
        }
        self.refresh();
        None
    }

    fn answer(&mut self, intent: Intent) -> Option<Outgoing> {
        let view = self.view.as_ref()?;
        if self.busy {
            self.message = Some("updating… wait for the last answer".into());
            return None;
        }
        let Some(p) = &view.pending else {
            self.message = Some("the session is finished (u undoes the last answer)".into());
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
                revealed_goal: self.revealed,
            },
        };
        self.busy = true;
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
        self.busy = false;
        self.message = message;
        if old != new {
            // A new showing: watch it from the start.
            self.step = 0;
            self.playing = view.pending.as_ref().is_some_and(|p| p.path.len() > 1);
            self.reveal_shown = false;
            self.revealed = false;
        }
        self.view = Some(*view);
        self.refresh();
    }

    /// One animation step while playing.
    pub fn on_tick(&mut self) {
        if !self.playing {
            return;
        }
        let last = self.path_len().saturating_sub(1);
        if self.step < last {
            self.step += 1;
        }
        if self.step >= last {
            self.playing = false;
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
        let chosen = p.steps.get(step).map(|s| s.action);
        let opts = PanoramaOptions {
            tile_width: PANO_TILE,
            tile_height: PANO_TILE * 3 / 4,
            centre_on_heading: true,
            highlight: chosen.filter(|&a| a < pano.candidates.len()),
        };
        self.pano = Some((p.episode.seq, step, render_panorama(scene, &pano, &opts)));
        self.seen = crate::render::describe::seen_from(scene, vp, heading);
    }
}
