//! What makes each label count: which episodes are asked about ([`query`]), the success
//! predictor that guesses the rest ([`predictor`]), and the team: gold episodes and
//! annotator weights ([`team`]), merging several people's answers ([`agreement`]) and the
//! plasticity alarm ([`health`]).

pub mod agreement;
pub mod health;
pub mod predictor;
pub mod query;
pub mod team;
