//! Keys: what each does, the defaults, and the config file that remaps them.
//!
//! The file (`keys.conf`, see [`config_path`]) has one line per action, `action = keys`,
//! keys separated by spaces: a character, or one of `left right up down space enter esc tab
//! backspace home end pageup pagedown`. A line replaces that action's default keys; actions
//! not named keep theirs. `#` starts a comment.
//!
//! ```text
//! success = s y
//! fail = f n
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Intent {
    Success,
    Fail,
    Skip,
    Unsure,
    Comment,
    Undo,
    Reveal,
    Guess,
    Around,
    History,
    Resume,
    Prev,
    Next,
    Play,
    First,
    Last,
    Help,
    Quit,
}

impl Intent {
    pub const ALL: [Intent; 18] = [
        Intent::Success,
        Intent::Fail,
        Intent::Skip,
        Intent::Unsure,
        Intent::Comment,
        Intent::Undo,
        Intent::Reveal,
        Intent::Guess,
        Intent::Around,
        Intent::History,
        Intent::Resume,
        Intent::Prev,
        Intent::Next,
        Intent::Play,
        Intent::First,
        Intent::Last,
        Intent::Help,
        Intent::Quit,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Intent::Success => "success",
            Intent::Fail => "fail",
            Intent::Skip => "skip",
            Intent::Unsure => "unsure",
            Intent::Comment => "comment",
            Intent::Undo => "undo",
            Intent::Reveal => "reveal",
            Intent::Guess => "guess",
            Intent::Around => "around",
            Intent::History => "history",
            Intent::Resume => "resume",
            Intent::Prev => "prev",
            Intent::Next => "next",
            Intent::Play => "play",
            Intent::First => "first",
            Intent::Last => "last",
            Intent::Help => "help",
            Intent::Quit => "quit",
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            Intent::Success => "label the episode a success (the learner updates)",
            Intent::Fail => "label it a failure (the learner updates)",
            Intent::Skip => "pass it without a label",
            Intent::Unsure => "unsure: pass it and say why (can't tell, broken, ...)",
            Intent::Comment => "write a comment that goes with your answer",
            Intent::Undo => "undo the last answer and its update",
            Intent::Reveal => "reveal the expert path and the goal (recorded)",
            Intent::Guess => "show / hide the success predictor's guess before answering",
            Intent::Around => "the panorama's full 360° / the forward half, larger",
            Intent::History => "the answers so far: watch one again, change it",
            Intent::Resume => "resume the updates the plasticity alarm froze",
            Intent::Prev => "previous step",
            Intent::Next => "next step",
            Intent::Play => "play / pause the trajectory",
            Intent::First => "first step",
            Intent::Last => "last step",
            Intent::Help => "this help",
            Intent::Quit => "quit (the session resumes where it stopped)",
        }
    }

    fn defaults(self) -> &'static [KeyCode] {
        use KeyCode::*;
        match self {
            Intent::Success => &[Char('s'), Char('y')],
            Intent::Fail => &[Char('f'), Char('n')],
            Intent::Skip => &[Char('k')],
            Intent::Unsure => &[Char('x')],
            Intent::Comment => &[Char('c')],
            Intent::Undo => &[Char('u')],
            Intent::Reveal => &[Char('g')],
            Intent::Guess => &[Char('p')],
            Intent::Around => &[Char('v')],
            Intent::History => &[Char('r')],
            Intent::Resume => &[Char('R')],
            Intent::Prev => &[Left, Char('h')],
            Intent::Next => &[Right, Char('l')],
            Intent::Play => &[Char(' ')],
            Intent::First => &[Home],
            Intent::Last => &[End],
            Intent::Help => &[Char('?')],
            Intent::Quit => &[Char('q')],
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{}:{line}: {reason}", path.display())]
pub struct KeyConfigError {
    pub path: PathBuf,
    pub line: usize,
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct KeyMap {
    keys: BTreeMap<Intent, Vec<KeyCode>>,
    /// Where the map was read from (or would be): the help screen shows it.
    pub path: PathBuf,
}

/// `$FEEDTTA_CONFIG_DIR/keys.conf`, else `$XDG_CONFIG_HOME/feedtta/keys.conf`, else
/// `~/.config/feedtta/keys.conf`.
pub fn config_path() -> PathBuf {
    if let Some(d) = std::env::var_os("FEEDTTA_CONFIG_DIR") {
        return PathBuf::from(d).join("keys.conf");
    }
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))
        .unwrap_or_else(|| PathBuf::from("."));
    base.join("feedtta").join("keys.conf")
}

fn parse_key(word: &str) -> Option<KeyCode> {
    Some(match word {
        "left" => KeyCode::Left,
        "right" => KeyCode::Right,
        "up" => KeyCode::Up,
        "down" => KeyCode::Down,
        "space" => KeyCode::Char(' '),
        "enter" => KeyCode::Enter,
        "esc" => KeyCode::Esc,
        "tab" => KeyCode::Tab,
        "backspace" => KeyCode::Backspace,
        "home" => KeyCode::Home,
        "end" => KeyCode::End,
        "pageup" => KeyCode::PageUp,
        "pagedown" => KeyCode::PageDown,
        w if w.chars().count() == 1 => KeyCode::Char(w.chars().next()?),
        _ => return None,
    })
}

pub fn key_name(k: KeyCode) -> String {
    match k {
        KeyCode::Char(' ') => "space".into(),
        KeyCode::Char(c) => c.to_string(),
        KeyCode::Left => "←".into(),
        KeyCode::Right => "→".into(),
        KeyCode::Up => "↑".into(),
        KeyCode::Down => "↓".into(),
        KeyCode::Home => "home".into(),
        KeyCode::End => "end".into(),
        KeyCode::Enter => "enter".into(),
        KeyCode::Esc => "esc".into(),
        other => format!("{other:?}").to_lowercase(),
    }
}

impl KeyMap {
    pub fn defaults(path: PathBuf) -> KeyMap {
        KeyMap {
            keys: Intent::ALL
                .iter()
                .map(|&i| (i, i.defaults().to_vec()))
                .collect(),
            path,
        }
    }

    /// The defaults with the lines of `text` applied.
    pub fn parse(text: &str, path: &Path) -> Result<KeyMap, KeyConfigError> {
        let mut map = KeyMap::defaults(path.to_path_buf());
        for (i, raw) in text.lines().enumerate() {
            let err = |reason: String| KeyConfigError {
                path: path.to_path_buf(),
                line: i + 1,
                reason,
            };
            let line = raw.split('#').next().unwrap_or_default().trim();
            if line.is_empty() {
                continue;
            }
            let (name, keys) = line
                .split_once('=')
                .ok_or_else(|| err("expected `action = keys`".into()))?;
            let name = name.trim();
            let intent = Intent::ALL
                .into_iter()
                .find(|i| i.name() == name)
                .ok_or_else(|| {
                    let all: Vec<&str> = Intent::ALL.iter().map(|i| i.name()).collect();
                    err(format!(
                        "unknown action `{name}` (one of {})",
                        all.join(", ")
                    ))
                })?;
            let codes = keys
                .split_whitespace()
                .map(|w| parse_key(w).ok_or_else(|| err(format!("unknown key `{w}`"))))
                .collect::<Result<Vec<_>, _>>()?;
            if codes.is_empty() {
                return Err(err(format!("no keys for `{name}`")));
            }
            map.keys.insert(intent, codes);
        }
        Ok(map)
    }

    /// The file at [`config_path`] if there is one, else the defaults.
    pub fn load() -> Result<KeyMap, KeyConfigError> {
        let path = config_path();
        match std::fs::read_to_string(&path) {
            Ok(text) => KeyMap::parse(&text, &path),
            Err(_) => Ok(KeyMap::defaults(path)),
        }
    }

    pub fn intent(&self, key: &KeyEvent) -> Option<Intent> {
        if key.modifiers.contains(KeyModifiers::CONTROL) && key.code == KeyCode::Char('c') {
            return Some(Intent::Quit);
        }
        Intent::ALL
            .into_iter()
            .find(|i| self.keys.get(i).is_some_and(|ks| ks.contains(&key.code)))
    }

    /// The keys of `intent`, as shown: `s/y`.
    pub fn label(&self, intent: Intent) -> String {
        self.keys
            .get(&intent)
            .map(|ks| {
                ks.iter()
                    .map(|k| key_name(*k))
                    .collect::<Vec<_>>()
                    .join("/")
            })
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_lines_replace_defaults_and_errors_name_the_line() {
        let p = Path::new("keys.conf");
        let m = KeyMap::parse("# mine\nsuccess = a enter\n", p).unwrap();
        let key = |c| KeyEvent::new(c, KeyModifiers::NONE);
        assert_eq!(m.intent(&key(KeyCode::Char('a'))), Some(Intent::Success));
        assert_eq!(m.intent(&key(KeyCode::Enter)), Some(Intent::Success));
        assert_eq!(m.intent(&key(KeyCode::Char('s'))), None);
        assert_eq!(m.intent(&key(KeyCode::Char('f'))), Some(Intent::Fail));
        assert_eq!(m.label(Intent::Success), "a/enter");
        let e = KeyMap::parse("fail = n\nfly = x\n", p).unwrap_err();
        assert_eq!(e.line, 2);
        assert!(e.to_string().starts_with("keys.conf:2:"), "{e}");
        assert!(KeyMap::parse("undo = nosuchkey\n", p).is_err());
        assert!(KeyMap::parse("undo\n", p).is_err());
    }
}
