//! A session's directory on disk:
//!
//! ```text
//! sessions/NAME/
//!   session.json           what the session is (world, split, policy, learner, seed)
//!   policy.safetensors     the initial policy, copied in (+ .json metadata), so a session
//!                          replays anywhere
//!   events.jsonl           append-only, one event per line, fsync'd before a command returns
//!   events.jsonl.torn      bytes of torn final lines set aside on reopening (if any)
//!   checkpoints/SEQ.safetensors
//!                          the learner's state after event SEQ, every K events
//!   remade/SEQ.jsonl       the answers relabel (retract, reapply) SEQ made again, after
//!                          the first: its log line holds that one and this file's digest
//!   lock                   held (flock) by the process that has the session open
//! ```
//!
//! Nothing is rewritten in place: events are appended; session.json and checkpoints are
//! written once each, atomically (temporary file, fsync, rename). The one exception is a torn
//! final line (a crash mid-append): on reopening for writing it is copied to the side file and
//! only then cut from events.jsonl, and the opener is told.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use super::{Event, SCHEMA_VERSION, SessionConfig, SessionError};
use crate::learn::online::OnlineState;
use crate::policy::checkpoint::{
    Tensor, digest, digest_bytes, read_safetensors, write_atomic, write_safetensors,
};

pub const CONFIG_FILE: &str = "session.json";
pub const EVENTS_FILE: &str = "events.jsonl";
pub const TORN_FILE: &str = "events.jsonl.torn";
pub const POLICY_FILE: &str = "policy.safetensors";
pub const LOCK_FILE: &str = "lock";
pub const CHECKPOINT_DIR: &str = "checkpoints";
pub const REMADE_DIR: &str = "remade";

/// A change re-making more answers than this keeps all but the first in their own file
/// ([`super::Event::remade`]): a relabel near the end of a session stays one line (under
/// 64 KB), one near its start stays small.
const REMADE_IN_LINE_MAX: usize = 8;

/// ... and keeps this many in its line: the answer it changed.
const REMADE_IN_LINE: usize = 1;

pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SessionError + '_ {
    move |source| SessionError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Reads and checks `session.json`.
pub fn read_config(dir: &Path) -> Result<SessionConfig, SessionError> {
    let path = dir.join(CONFIG_FILE);
    if !path.exists() {
        return Err(SessionError::NotFound(dir.to_path_buf()));
    }
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    // The version first, so a newer file gets "unsupported version", not a field error.
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| SessionError::Corrupt {
            path: path.clone(),
            line: e.line(),
            reason: e.to_string(),
        })?;
    let version = value.get("schema_version").and_then(|v| v.as_u64());
    match version {
        Some(v) if v == SCHEMA_VERSION as u64 => {}
        Some(v) => return Err(SessionError::Schema { path, found: v }),
        None => {
            return Err(SessionError::Corrupt {
                path,
                line: 1,
                reason: "no schema_version".into(),
            });
        }
    }
    serde_json::from_str(&text).map_err(|e| SessionError::Corrupt {
        path,
        line: e.line(),
        reason: e.to_string(),
    })
}

pub fn write_config(dir: &Path, config: &SessionConfig) -> Result<(), SessionError> {
    let path = dir.join(CONFIG_FILE);
    let text = serde_json::to_string_pretty(config).map_err(|e| SessionError::Corrupt {
        path: path.clone(),
        line: 0,
        reason: e.to_string(),
    })?;
    write_atomic(&path, (text + "\n").as_bytes())?;
    Ok(())
}

/// The event log as read: complete lines parsed, and a torn tail (bytes after the last
/// newline) if there is one.
#[derive(Debug)]
pub struct Log {
    pub events: Vec<Event>,
    /// Length of the complete lines in bytes.
    pub good_len: u64,
    pub torn: Option<Vec<u8>>,
}

/// Parses events.jsonl. A line that is not an event, or whose sequence number is not the
/// next one, is an error naming the file and line; an unterminated final line is returned
/// as torn (a crash mid-append: the command that wrote it was never acknowledged).
pub fn read_log(dir: &Path) -> Result<Log, SessionError> {
    let path = dir.join(EVENTS_FILE);
    let mut bytes = Vec::new();
    match File::open(&path) {
        Ok(mut f) => {
            f.read_to_end(&mut bytes).map_err(io(&path))?;
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(io(&path)(e)),
    }
    let good_len = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let torn = (good_len < bytes.len()).then(|| bytes[good_len..].to_vec());
    let mut events = Vec::new();
    for (i, line) in bytes[..good_len]
        .split_inclusive(|&b| b == b'\n')
        .enumerate()
    {
        let line = &line[..line.len() - 1];
        let corrupt = |reason: String| SessionError::Corrupt {
            path: path.clone(),
            line: i + 1,
            reason,
        };
        let text = std::str::from_utf8(line).map_err(|_| corrupt("not UTF-8".into()))?;
        let event: Event =
            serde_json::from_str(text).map_err(|e| corrupt(format!("not an event: {e}")))?;
        let want = events.len() as u64 + 1;
        if event.seq != want {
            return Err(corrupt(format!(
                "event has seq {}, expected {want}",
                event.seq
            )));
        }
        let mut event = event;
        if let Some(r) = event.remade.take() {
            event.redo.extend(read_remade(dir, &r).map_err(|e| match e {
                SessionError::Io { .. } | SessionError::Corrupt { .. } => e,
                other => corrupt(other.to_string()),
            })?);
        }
        events.push(event);
    }
    Ok(Log {
        events,
        good_len: good_len as u64,
        torn,
    })
}

/// The answers a [`super::RemadeFile`] holds, checked against its digest and count.
fn read_remade(dir: &Path, r: &super::RemadeFile) -> Result<Vec<Event>, SessionError> {
    // Only a file in remade/ by its bare name: a log line cannot point elsewhere.
    let name = Path::new(&r.file);
    let inside = name.parent() == Some(Path::new(REMADE_DIR))
        && name
            .file_name()
            .is_some_and(|n| !n.to_string_lossy().starts_with('.'));
    let path = dir.join(name);
    if !inside {
        return Err(SessionError::BadFile {
            path: dir.join(EVENTS_FILE),
            reason: format!("re-made answers named outside {REMADE_DIR}/: `{}`", r.file),
        });
    }
    let bytes = std::fs::read(&path).map_err(io(&path))?;
    if digest_bytes(bytes.iter().copied()) != r.digest {
        return Err(SessionError::BadFile {
            path,
            reason: "its digest is not the one its log line records (changed or damaged)".into(),
        });
    }
    let mut out = Vec::with_capacity(r.answers);
    for (i, line) in bytes
        .split(|&b| b == b'\n')
        .filter(|l| !l.is_empty())
        .enumerate()
    {
        let event: Event = std::str::from_utf8(line)
            .ok()
            .and_then(|t| serde_json::from_str(t).ok())
            .ok_or_else(|| SessionError::Corrupt {
                path: path.clone(),
                line: i + 1,
                reason: "not an event".into(),
            })?;
        out.push(event);
    }
    if out.len() != r.answers {
        return Err(SessionError::BadFile {
            path,
            reason: format!("{} answers, its log line says {}", out.len(), r.answers),
        });
    }
    Ok(out)
}

/// The open, locked event log of a session being written.
#[derive(Debug)]
pub struct Store {
    pub dir: PathBuf,
    events: File,
    len: u64,
    /// Held for the session's lifetime; the OS releases it if the process dies.
    _lock: File,
}

/// Takes the session's lock, or says who holds it. Writes nothing when it is held.
pub fn lock(dir: &Path) -> Result<File, SessionError> {
    let path = dir.join(LOCK_FILE);
    let mut f = OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(&path)
        .map_err(io(&path))?;
    match f.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut holder = String::new();
            let _ = f.read_to_string(&mut holder);
            let holder = holder.trim();
            return Err(SessionError::Locked {
                path,
                holder: if holder.is_empty() {
                    "unknown process".into()
                } else {
                    holder.to_string()
                },
            });
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(&path)(e)),
    }
    f.set_len(0).map_err(io(&path))?;
    writeln!(f, "pid {}", std::process::id()).map_err(io(&path))?;
    Ok(f)
}

impl Store {
    /// Opens the log for appending, after the caller validated it. A torn tail is copied to
    /// the side file (fsync'd) before it is cut, so its bytes are never lost.
    pub fn open(dir: &Path, lock: File, log: &Log) -> Result<Store, SessionError> {
        let path = dir.join(EVENTS_FILE);
        if let Some(torn) = &log.torn {
            let side = dir.join(TORN_FILE);
            let mut f = OpenOptions::new()
                .create(true)
                .append(true)
                .open(&side)
                .map_err(io(&side))?;
            f.write_all(torn).map_err(io(&side))?;
            f.write_all(b"\n").map_err(io(&side))?;
            f.sync_all().map_err(io(&side))?;
        }
        let events = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(io(&path))?;
        if log.torn.is_some() {
            events.set_len(log.good_len).map_err(io(&path))?;
            events.sync_all().map_err(io(&path))?;
        }
        let mut store = Store {
            dir: dir.to_path_buf(),
            events,
            len: log.good_len,
            _lock: lock,
        };
        store.seek_end()?;
        Ok(store)
    }

    fn seek_end(&mut self) -> Result<(), SessionError> {
        use std::io::Seek;
        let path = self.dir.join(EVENTS_FILE);
        self.events
            .seek(std::io::SeekFrom::Start(self.len))
            .map_err(io(&path))?;
        Ok(())
    }

    /// Appends one event as one line and fsyncs it. If the write fails half-way, the partial
    /// line is cut again so the next append does not glue onto it.
    pub fn append(&mut self, event: &Event) -> Result<(), SessionError> {
        let path = self.dir.join(EVENTS_FILE);
        let encode = |e: &Event| {
            serde_json::to_vec(e).map_err(|err| SessionError::Corrupt {
                path: path.clone(),
                line: event.seq as usize,
                reason: err.to_string(),
            })
        };
        // Re-made answers past the first go to their own file, written (and synced) before
        // the line that names it: a crash between leaves a file no line names, nothing more.
        let mut side = None;
        let mut line = match event.redo.len() > REMADE_IN_LINE_MAX {
            false => encode(event)?,
            true => {
                let mut bytes = Vec::new();
                for r in &event.redo[REMADE_IN_LINE..] {
                    bytes.extend(encode(r)?);
                    bytes.push(b'\n');
                }
                let file = format!("{REMADE_DIR}/{}.jsonl", event.seq);
                let at = self.dir.join(&file);
                let folder = self.dir.join(REMADE_DIR);
                std::fs::create_dir_all(&folder).map_err(io(&folder))?;
                write_atomic(&at, &bytes).map_err(SessionError::from)?;
                side = Some(at);
                let mut short = event.clone();
                short.redo.truncate(REMADE_IN_LINE);
                short.remade = Some(super::RemadeFile {
                    file,
                    answers: event.redo.len() - REMADE_IN_LINE,
                    digest: digest_bytes(bytes.iter().copied()),
                });
                encode(&short)?
            }
        };
        line.push(b'\n');
        let result = self
            .events
            .write_all(&line)
            .and_then(|()| self.events.sync_data());
        match result {
            Ok(()) => {
                self.len += line.len() as u64;
                Ok(())
            }
            Err(e) => {
                let _ = self.events.set_len(self.len);
                let _ = self.seek_end();
                if let Some(at) = side {
                    let _ = std::fs::remove_file(at);
                }
                Err(io(&path)(e))
            }
        }
    }
}

/// Where a checkpoint sits in the history: after event `seq`, with `depth` answers in
/// effect, the last of them being event `top` (none at depth 0). It is valid for a log
/// whose effective answers are a prefix ending with `top` at position `depth`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CheckpointKey {
    pub seq: u64,
    pub depth: usize,
    pub top: Option<u64>,
}

pub fn checkpoint_path(dir: &Path, seq: u64) -> PathBuf {
    dir.join(CHECKPOINT_DIR)
        .join(format!("{seq:08}.safetensors"))
}

fn state_digest(tensors: &BTreeMap<String, Tensor>) -> String {
    digest_bytes(
        tensors
            .iter()
            .flat_map(|(k, t)| k.bytes().chain(t.data.iter().flat_map(|x| x.to_le_bytes()))),
    )
}

pub fn write_checkpoint(
    dir: &Path,
    key: CheckpointKey,
    state: &OnlineState,
) -> Result<PathBuf, SessionError> {
    let d = dir.join(CHECKPOINT_DIR);
    std::fs::create_dir_all(&d).map_err(io(&d))?;
    let path = checkpoint_path(dir, key.seq);
    let mut tensors = BTreeMap::new();
    tensors.insert(
        "params".to_string(),
        Tensor {
            shape: vec![state.params.len()],
            data: state.params.clone(),
        },
    );
    for (k, v) in &state.learner {
        tensors.insert(
            format!("learner.{k}"),
            Tensor {
                shape: vec![v.len()],
                data: v.clone(),
            },
        );
    }
    let meta = BTreeMap::from([
        ("format".to_string(), "feedtta-session-state".to_string()),
        ("schema_version".to_string(), SCHEMA_VERSION.to_string()),
        ("seq".to_string(), key.seq.to_string()),
        ("depth".to_string(), key.depth.to_string()),
        (
            "top".to_string(),
            key.top.map(|t| t.to_string()).unwrap_or_default(),
        ),
        ("rng_word_pos".to_string(), state.rng_word_pos.to_string()),
        ("params_digest".to_string(), digest(&state.params)),
        ("state_digest".to_string(), state_digest(&tensors)),
    ]);
    write_safetensors(&path, &tensors, &meta)?;
    Ok(path)
}

/// The checkpoints present, by their file names (contents are read and checked only when
/// one is used).
pub fn list_checkpoints(dir: &Path) -> Result<Vec<(u64, PathBuf)>, SessionError> {
    let d = dir.join(CHECKPOINT_DIR);
    let rd = match std::fs::read_dir(&d) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io(&d)(e)),
    };
    let mut out = Vec::new();
    for entry in rd {
        let entry = entry.map_err(io(&d))?;
        let name = entry.file_name();
        let Some(seq) = name
            .to_str()
            .and_then(|n| n.strip_suffix(".safetensors"))
            .and_then(|n| n.parse::<u64>().ok())
        else {
            continue;
        };
        out.push((seq, entry.path()));
    }
    out.sort();
    Ok(out)
}

/// Reads a checkpoint and checks it against itself (its digests) and against the log (the
/// parameter digest the log recorded for the same event).
pub fn read_checkpoint(
    path: &Path,
    expected_params_digest: &str,
) -> Result<(CheckpointKey, OnlineState), SessionError> {
    let bad = |reason: String| SessionError::BadFile {
        path: path.to_path_buf(),
        reason,
    };
    let (tensors, meta) = read_safetensors(path)?;
    let field = |k: &str| {
        meta.get(k)
            .ok_or_else(|| bad(format!("metadata has no `{k}`")))
    };
    if field("format")? != "feedtta-session-state" {
        return Err(bad("not a session checkpoint".into()));
    }
    let version: u64 = field("schema_version")?
        .parse()
        .map_err(|_| bad("bad schema_version".into()))?;
    if version != SCHEMA_VERSION as u64 {
        return Err(SessionError::Schema {
            path: path.to_path_buf(),
            found: version,
        });
    }
    let num = |k: &str| -> Result<u128, SessionError> {
        field(k)?
            .parse::<u128>()
            .map_err(|_| bad(format!("`{k}` is not a number")))
    };
    let top = field("top")?;
    let key = CheckpointKey {
        seq: num("seq")? as u64,
        depth: num("depth")? as usize,
        top: if top.is_empty() {
            None
        } else {
            Some(
                top.parse()
                    .map_err(|_| bad("`top` is not a number".into()))?,
            )
        },
    };
    if state_digest(&tensors) != *field("state_digest")? {
        return Err(bad("contents do not match its state digest".into()));
    }
    let mut params = None;
    let mut learner = BTreeMap::new();
    for (k, t) in tensors {
        if k == "params" {
            params = Some(t.data);
        } else if let Some(name) = k.strip_prefix("learner.") {
            learner.insert(name.to_string(), t.data);
        }
    }
    let params = params.ok_or_else(|| bad("no `params` tensor".into()))?;
    let d = digest(&params);
    if d != *field("params_digest")? {
        return Err(bad("parameters do not match its params_digest".into()));
    }
    if d != expected_params_digest {
        return Err(bad(format!(
            "parameters (digest {d}) do not match those events.jsonl records after event {} \
             ({expected_params_digest}); delete the file to rebuild the state from the log",
            key.seq
        )));
    }
    Ok((
        key,
        OnlineState {
            params,
            learner,
            rng_word_pos: num("rng_word_pos")?,
        },
    ))
}
