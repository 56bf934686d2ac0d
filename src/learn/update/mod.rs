//! The test-time learners behind one trait ([`learner::Learner`]): FeedTTA with SGR, GD or GS
//! (the paper's), the dense-reward baseline, Tent, FSTTA and ATENA, and what only they use:
//! the regularisers and the reuse of earlier labels (`--replay`).

mod atena;
mod dense;
mod feedtta;
mod fstta;
pub mod learner;
pub mod reuse;
pub mod sgr;
mod tent;

pub use atena::Atena;
pub use dense::DenseReinforce;
pub use feedtta::FeedTta;
pub use fstta::Fstta;
pub use tent::Tent;

use crate::learn::core::config::{LearnerConfig, Method};
use crate::policy::Model;
use learner::{Frozen, Learner};

/// The learner `config` describes, over `model`'s parameters.
pub fn build(config: &LearnerConfig, model: &Model) -> Box<dyn Learner> {
    let n = model.num_params();
    match config.method {
        Method::None => Box::new(Frozen),
        Method::Feedtta => Box::new(FeedTta::new(config, n)),
        Method::Dense => Box::new(DenseReinforce::new(config, n)),
        Method::Tent => Box::new(Tent::new(config, n)),
        Method::Fstta => Box::new(Fstta::new(config, model)),
        Method::Atena => Box::new(Atena::new(config, n)),
    }
}
