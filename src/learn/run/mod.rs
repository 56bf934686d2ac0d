//! Running a learner over a stream: the online loop a session and `adapt` share
//! ([`online`]), the stream ([`stream`]), the headless runner and its scoring ([`adapt`],
//! [`evaluate`]), the simulated team ([`sim_team`]) and the curves a run draws ([`curves`]).

pub mod adapt;
pub mod curves;
pub mod evaluate;
pub mod online;
mod sim_team;
pub mod stream;
