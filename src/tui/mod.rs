//! The terminal annotator (ratatui): a front end on the session engine, laid out like
//! ratatui's component template. [`app::App`] holds the state and turns keys into
//! [`crate::session::Command`]s for the session's [`crate::session::Worker`], whose
//! published [`crate::session::View`] it draws; [`ui::draw`] renders from `&App`. The
//! terminal itself (raw mode, the event loop) belongs to the binary.

pub mod app;
pub mod keys;
pub mod pano;
pub mod ui;

pub use app::{App, Mode, Outgoing, Reply, Reveal};
pub use keys::{Intent, KeyMap};
