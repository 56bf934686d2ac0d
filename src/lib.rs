//! feedtta: teach a vision-language navigation agent with binary episodic feedback.
//!
//! The engine (world, sim, metrics, render, and later policy, learner and session) knows
//! nothing about terminals, HTTP or Rerun; front ends drive it.

pub mod eval;
pub mod io;
pub mod learn;
pub mod metrics;
pub mod oracle;
pub mod plot;
pub mod policy;
#[cfg(feature = "rerun")]
pub mod recording;
pub mod render;
pub mod session;
pub mod sim;
pub mod tui;
pub mod web;
pub mod world;
