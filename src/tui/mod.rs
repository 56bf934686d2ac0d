//! The terminal annotator (ratatui): a front end on the session engine, laid out like
//! ratatui's component template. [`app::App`] holds the state and turns keys into
//! [`crate::session::Command`]s; [`worker::Worker`] runs the session (and so the learner)
//! on its own thread and answers with a [`view::View`]; [`ui::draw`] renders from `&App`.
//! The terminal itself (raw mode, the event loop) belongs to the binary.

pub mod app;
pub mod keys;
pub mod pano;
pub mod ui;
pub mod view;
pub mod worker;

pub use app::{App, Outgoing};
pub use keys::{Intent, KeyMap};
pub use view::View;
pub use worker::{Reply, Request, Worker};
