//! feedtta: teach a vision-language navigation agent with binary episodic feedback.
//!
//! The engine (world, sim, metrics, render, policy, learn, oracle and session) knows nothing
//! about terminals, HTTP or Rerun. The front ends (tui, web, and the Rerun recording) turn
//! input into the one `session::Command` enum and draw the `session::View` the engine
//! publishes; neither imports the other. docs/architecture.md has the module map.

pub mod eval;
pub mod io;
pub mod learn;
pub mod metrics;
pub mod oracle;
pub mod people;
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
