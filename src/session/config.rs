//! session.json: what a session is (world, split, policy, learner, seeds), written once at
//! creation and read by everything that opens, replays, lists or exports it.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::SessionError;
use super::settings::SessionSettings;
use crate::learn::LearnerConfig;
use crate::learn::LearnerSettings;
use crate::policy::agent::RolloutMode;
use crate::world::Split;

/// What session.json records: everything needed to rebuild the session from its log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionConfig {
    pub schema_version: u32,
    pub name: String,
    /// World spec (`synth:7`).
    pub world: String,
    pub split: Split,
    pub policy: PolicyRecord,
    pub learner: LearnerConfig,
    pub rollout: RolloutMode,
    /// The one seed every generator derives from: the stream order (as `adapt --order
    /// general` with nothing held out), each episode's rollout, and the learner.
    pub seed: u64,
    /// Stream length.
    pub episodes: usize,
    pub checkpoint_every: usize,
    pub created_ms: u64,
    pub created: String,
    /// Another agent's trajectories, labelled instead of the policy's own rollouts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external: Option<ExternalRecord>,
    /// Ground truth (SR by truth, the truth and base curves, a person's accuracy) is shown
    /// while labelling. Off by default, as Prodigy and Label Studio never show gold answers
    /// while one labels: a falling truth curve after an answer tells the person they were
    /// wrong. Without it, truth shows once every episode is answered. Written only when on,
    /// so older sessions keep their bytes.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub show_truth: bool,
    /// Made by `session branch`: from which session, after how many of its events.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub branched_from: Option<BranchRecord>,
}

/// Where a branched session began ([`super::Session::branch`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BranchRecord {
    pub session: String,
    /// Its first `at` events are the source's first `at`.
    pub at: usize,
}

/// The results file an external session shows: where it came from, the copy in the session
/// directory, its digest and how many entries it has.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExternalRecord {
    pub source: String,
    pub file: String,
    pub digest: String,
    pub entries: usize,
}

/// The session's copy of an external results file.
pub const TRAJECTORIES_FILE: &str = "trajectories.json";

/// The initial policy: where it came from, the copy in the session directory, its digest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyRecord {
    /// The name of the file it was copied from, without its directory (the copy is `file`,
    /// the digest identifies it anywhere).
    pub source: String,
    pub file: String,
    pub digest: String,
}

/// Settings of a new session, checked. Its [`Default`] holds the defaults of the session's
/// own settings ([`super::SESSION_SETTINGS`] reads them for their words).
#[derive(Debug, Clone)]
pub struct NewSession {
    pub world: String,
    pub split: Split,
    pub policy: PathBuf,
    pub learner: LearnerConfig,
    pub rollout: RolloutMode,
    pub seed: u64,
    /// Stream length cap (default: every episode of the split once).
    pub episodes: Option<usize>,
    pub checkpoint_every: usize,
    /// Label another agent's episodes from this results file (R2R submission format) instead
    /// of the policy's own; the learner is then off.
    pub trajectories: Option<PathBuf>,
    /// Show ground truth while labelling ([`SessionConfig::show_truth`]).
    pub show_truth: bool,
}

impl Default for NewSession {
    fn default() -> Self {
        NewSession {
            world: String::new(),
            split: Split::DEFAULT,
            policy: PathBuf::new(),
            learner: LearnerConfig::default(),
            rollout: crate::learn::adapt::AdaptConfig::default().rollout,
            seed: crate::learn::seeds::DEFAULT_SEED,
            episodes: None,
            checkpoint_every: super::DEFAULT_CHECKPOINT_EVERY,
            trajectories: None,
            show_truth: false,
        }
    }
}

/// Whether `c` reorders or hides text: the bidirectional controls (a name that reads one
/// way and is another) and the invisible ones (zero-width characters, soft hyphen, tags).
pub(super) fn reorders_or_hides(c: char) -> bool {
    matches!(c,
        '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}' | '\u{200E}' | '\u{200F}' | '\u{061C}'
        | '\u{200B}'..='\u{200D}' | '\u{2060}'..='\u{2064}' | '\u{FEFF}' | '\u{00AD}'
        | '\u{180E}' | '\u{E0000}'..='\u{E007F}')
}

/// Letters that draw nothing: Hangul fillers and the blank Braille pattern. A name made of
/// them (or of spaces) looks empty on every screen.
fn is_blank_letter(c: char) -> bool {
    matches!(
        c,
        '\u{115F}' | '\u{1160}' | '\u{3164}' | '\u{FFA0}' | '\u{2800}'
    )
}

/// What a name looks like, for comparing names: compatibility-decomposed (fullwidth `ｐ` is
/// `p`, a no-break space a space) with its combining marks dropped (`ŕ` is `r`, a struck
/// `p̶` is `p`), small capitals as their letters (`ᴘʀᴇᴅɪᴄᴛᴏʀ`), lower-cased, trimmed, then
/// the UTS 39 skeleton lower-cased (Cyrillic `е` is `e`, `0` is `o`). Two names with one
/// key read the same to a person.
pub fn name_key(name: &str) -> String {
    use unicode_normalization::UnicodeNormalization;
    use unicode_normalization::char::is_combining_mark;
    let folded: String = name
        .nfkd()
        .filter(|c| !is_combining_mark(*c))
        .map(small_capital)
        .collect::<String>()
        .to_lowercase();
    let skeleton: String =
        unicode_security::confusable_detection::skeleton(folded.trim()).collect();
    skeleton.to_lowercase().trim().to_string()
}

/// The letter a small capital stands for (the skeleton leaves most of them as they are).
fn small_capital(c: char) -> char {
    match c {
        '\u{1D00}' => 'a',
        '\u{0299}' => 'b',
        '\u{1D04}' => 'c',
        '\u{1D05}' => 'd',
        '\u{1D07}' => 'e',
        '\u{A730}' => 'f',
        '\u{0262}' => 'g',
        '\u{029C}' => 'h',
        '\u{026A}' => 'i',
        '\u{1D0A}' => 'j',
        '\u{1D0B}' => 'k',
        '\u{029F}' => 'l',
        '\u{1D0D}' => 'm',
        '\u{0274}' => 'n',
        '\u{1D0F}' => 'o',
        '\u{1D18}' => 'p',
        '\u{0280}' => 'r',
        '\u{A731}' => 's',
        '\u{1D1B}' => 't',
        '\u{1D1C}' => 'u',
        '\u{1D20}' => 'v',
        '\u{1D21}' => 'w',
        '\u{028F}' => 'y',
        '\u{1D22}' => 'z',
        c => c,
    }
}

/// Whether `name` reads as [`crate::learn::team::MERGED`], the session's own name for the
/// label several people's answers merge into (`Merged`, `mеrged`, `ｍｅｒｇｅｄ`).
pub fn is_merged_name(name: &str) -> bool {
    name_key(name) == name_key(crate::learn::team::MERGED)
}

/// Whether `name` reads as [`super::PREDICTOR`], the session's own name for the episodes it
/// labels itself (`Predictor`, ` predictor`, `prеdictor` with a Cyrillic `е` all do).
pub fn is_predictor_name(name: &str) -> bool {
    name_key(name) == name_key(super::PREDICTOR)
}

/// Checks a name recorded with events (an annotator, a client id): at most 64 characters,
/// none of them a control, bidirectional or invisible one, at least one visible letter or
/// digit, so it reads as what it is in every export; and not one that reads as
/// [`super::PREDICTOR`] ([`is_predictor_name`]).
pub fn validate_label(what: &str, name: &str) -> Result<(), SessionError> {
    if name.chars().count() > 64 || name.chars().any(|c| c.is_control() || reorders_or_hides(c)) {
        return Err(SessionError::BadSetting(format!(
            "{what}: at most 64 characters, no control, bidirectional or invisible ones"
        )));
    }
    if !name
        .chars()
        .any(|c| c.is_alphanumeric() && !is_blank_letter(c))
    {
        return Err(SessionError::BadSetting(format!(
            "{what}: needs at least one visible letter or digit"
        )));
    }
    if is_predictor_name(name) {
        return Err(SessionError::BadSetting(format!(
            "{what}: `{name}` reads as `{}`, the session's own name for the episodes it labels itself",
            super::PREDICTOR
        )));
    }
    Ok(())
}

/// The session name a directory gives (its last component), checked.
pub fn name_of_dir(dir: &std::path::Path) -> Result<String, SessionError> {
    let name = dir
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default()
        .to_string();
    validate_name(&name)?;
    Ok(name)
}

/// Checks a session name: it becomes a directory name and a URL segment.
pub fn validate_name(name: &str) -> Result<(), SessionError> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(SessionError::BadName(name.to_string()))
    }
}

/// A new session's settings as a person gives them (flags, the browser's form, the JSON
/// API): the one builder `annotate`, `session new` and the web share, so each applies the
/// same defaults and checks. Everything but the policy, which the caller resolves.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NewSessionSettings {
    /// World spec (`synth:7`, `r2r:DIR`).
    pub world: String,
    pub learner: LearnerSettings,
    /// The split, the stream's length, the seed, the rollout and the checkpoint interval
    /// ([`super::SESSION_SETTINGS`]).
    pub session: SessionSettings,
    /// Another agent's results file, labelled with the learner off.
    pub trajectories: Option<PathBuf>,
    /// Show ground truth while labelling ([`SessionConfig::show_truth`]).
    pub show_truth: bool,
}

impl NewSessionSettings {
    /// Checks every setting, so a mistake is told before a policy is trained or loaded.
    pub fn check(&self) -> Result<(), SessionError> {
        self.build(PathBuf::new()).map(drop)
    }

    /// The checked settings of a session starting from `policy`.
    pub fn build(&self, policy: PathBuf) -> Result<NewSession, SessionError> {
        let mut new = NewSession {
            world: self.world.clone(),
            policy,
            learner: self.learner.config()?,
            trajectories: self.trajectories.clone(),
            show_truth: self.show_truth,
            ..NewSession::default()
        };
        self.session.apply_to(&mut new)?;
        Ok(new)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 25, item 8: look-alikes of the predictor's name and names that look empty.
    #[test]
    fn look_alike_and_blank_names_are_refused() {
        for name in [
            "predictor",
            "Predictor",
            " predictor",
            "predictor\u{a0}",
            "pr\u{435}dictor",
            "\u{ff50}\u{ff52}\u{ff45}\u{ff44}\u{ff49}\u{ff43}\u{ff54}\u{ff4f}\u{ff52}",
            "PREDICTOR",
            // Issue 36, item 8: small capitals, a digit, combining marks.
            "\u{1D18}\u{0280}\u{1D07}\u{1D05}\u{026A}\u{1D04}\u{1D1B}\u{1D0F}\u{0280}",
            "predict0r",
            "predicto\u{155}",
            "p\u{336}redictor",
        ] {
            let e = validate_label("annotator", name).unwrap_err().to_string();
            assert!(e.contains("reads as"), "{name:?}: {e}");
        }
        for name in [
            "merged",
            "Merged",
            "m\u{435}rged",
            "\u{ff4d}\u{ff45}\u{ff52}\u{ff47}\u{ff45}\u{ff44}",
        ] {
            assert!(is_merged_name(name), "{name:?}");
        }
        assert!(!is_merged_name("merge") && !is_merged_name("emerged"));
        for name in [
            "\u{3164}",
            "\u{2800}\u{2800}",
            "\u{115F}",
            "   ",
            "\u{3164} \u{2800}",
        ] {
            let e = validate_label("annotator", name).unwrap_err().to_string();
            assert!(e.contains("visible"), "{name:?}: {e}");
        }
        for ok in ["alice", "Bob 2", "李雷", "predictor-2", "no-predictor"] {
            validate_label("annotator", ok).unwrap_or_else(|e| panic!("{ok:?}: {e}"));
        }
    }
}
