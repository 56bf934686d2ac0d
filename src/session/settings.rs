//! A new session's own settings (beside the learner's), one row each as the learner's are
//! ([`crate::learn::settings::table`]): the split, the stream's length, the seed, how
//! episodes are rolled out and how often the learner is checkpointed. The CLI's flags of
//! `annotate` and `session new`, the JSON API's fields, the creation form and the index
//! page are all made from [`SESSION_SETTINGS`], so each has one default, spelled once.

use super::{MAX_CHECKPOINT_EVERY, NewSession};
use crate::learn::settings::table::settings_table;
use crate::learn::settings::{Kind, SettingValue};
use crate::policy::agent::RolloutMode;
use crate::world::Split;

/// A split reads both our spelling (`val-seen`) and R2R's file names' (`val_seen`), and
/// writes ours.
impl SettingValue for Split {
    fn read(text: &str, _: Kind) -> Result<Self, String> {
        text.parse()
            .map_err(|e: crate::world::WorldError| e.to_string())
    }

    fn write(&self) -> String {
        self.name().to_string()
    }
}

impl SettingValue for RolloutMode {
    fn read(text: &str, _: Kind) -> Result<Self, String> {
        text.parse()
            .map_err(|e: crate::policy::agent::BadRolloutMode| e.to_string())
    }

    fn write(&self) -> String {
        self.to_string()
    }
}

settings_table! {
    /// A new session's own settings as a person gives them; every one left out keeps its
    /// default (the row's).
    pub struct SessionSettings, applied to NewSession;
    /// Every session setting, in the order `--help` lists them and the form shows them.
    pub const SESSION_SETTINGS;

    split: Split {
        flag: "split", value: "SPLIT", kind: Kind::Choice(&Split::NAMES), form: true,
        label: None,
        help: "The split whose episodes are labelled (`val_seen`, `val_unseen` are read too)",
        bounds: None,
        default: || NewSession::default().split.name().into(),
        apply: |s, n| {
            n.split = s.split.unwrap_or(n.split);
            Ok(())
        },
    }
    episodes: usize {
        flag: "episodes", value: "N", kind: Kind::Count, form: true, label: None,
        help: "Stream length",
        bounds: Some(|| "at least 1".into()),
        default: || "the whole split".into(),
        apply: |s, n| {
            n.episodes = s.episodes.or(n.episodes);
            Ok(())
        },
    }
    seed: u64 {
        flag: "seed", value: "SEED", kind: Kind::Count, form: true, label: None,
        help: "The one seed every generator derives from (the stream's order, each \
               episode's rollout, the learner's draws), recorded in the session",
        bounds: None,
        default: || NewSession::default().seed.to_string(),
        apply: |s, n| {
            n.seed = s.seed.unwrap_or(n.seed);
            Ok(())
        },
    }
    rollout: RolloutMode {
        flag: "rollout", value: "MODE", kind: Kind::Text, form: true, label: None,
        help: "How the policy picks its actions: greedy, or sample:TEMPERATURE",
        bounds: None,
        default: || NewSession::default().rollout.to_string(),
        apply: |s, n| {
            n.rollout = s.rollout.unwrap_or(n.rollout);
            Ok(())
        },
    }
    checkpoint_every: usize {
        flag: "checkpoint-every", value: "K", kind: Kind::Count, form: true,
        label: Some("checkpoint every"),
        help: "Checkpoint the learner's state every K events (undo and reopen start from the \
               last checkpoint)",
        bounds: Some(|| format!("in [1, {MAX_CHECKPOINT_EVERY}]")),
        default: || NewSession::default().checkpoint_every.to_string(),
        apply: |s, n| {
            n.checkpoint_every = s.checkpoint_every.unwrap_or(n.checkpoint_every);
            Ok(())
        },
    }
}

impl SessionSettings {
    /// These settings applied to `new`: what was given replaces its value, the rest stands
    /// (a fresh [`NewSession::default`] holds the defaults the rows' words read).
    pub fn apply_to(&self, new: &mut NewSession) -> Result<(), crate::learn::LearnError> {
        self.apply(new)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_session_setting_round_trips_and_a_split_reads_both_spellings() {
        let mut s = SessionSettings::default();
        for (name, text) in [
            ("split", "val-seen"),
            ("episodes", "40"),
            ("seed", "7"),
            ("rollout", "sample:0.5"),
            ("checkpoint_every", "10"),
        ] {
            s.set(name, text).unwrap();
            assert_eq!(s.get(name).as_deref(), Some(text), "{name}");
        }
        s.set("split", "val_unseen").unwrap();
        assert_eq!(s.split, Some(Split::ValUnseen));
        assert!(s.set("split", "test").is_err());
        assert!(s.set("rollout", "sample:-1").is_err());
        assert!(s.set("seed", "-1").is_err());
        assert_eq!(SESSION_SETTINGS.len(), 5);
        assert_eq!(
            s.flags(),
            "--split val-unseen --episodes 40 --seed 7 --rollout sample:0.5 --checkpoint-every 10"
        );
    }
}
