//! A new session's directory is built aside and renamed into place (issue 36): a creation or
//! a branch cut short (kill -9, a full disk) leaves at most a `.making-*` directory beside
//! the sessions, never a half-made one under the session's name, so a name is taken whole
//! or not at all and no later session inherits another's files.
//!
//! The builder holds the aside directory's lock while it works; [`set_aside_half_made`]
//! (a server runs it as it starts) removes the aside directories nobody holds, and moves
//! away what an older build could leave under a session's name (a log or a policy copy
//! without session.json), keeping it for its owner to look at.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use super::{CONFIG_FILE, SessionError, store};

const ASIDE: &str = ".making-";
const HALF_MADE: &str = ".half-made-";

/// A session's directory being built aside; removed when dropped unless [`Aside::finish`]
/// moved it into place.
pub(super) struct Aside {
    pub(super) dir: PathBuf,
    lock: Option<std::fs::File>,
    done: bool,
}

impl Aside {
    /// An empty directory beside `dir` (in the same folder, so the rename is one step),
    /// locked.
    pub(super) fn new(dir: &Path) -> Result<Aside, SessionError> {
        static N: AtomicU64 = AtomicU64::new(0);
        let parent = dir
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(store::io(parent))?;
        let name = dir
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let aside = parent.join(format!(
            "{ASIDE}{name}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::SeqCst)
        ));
        std::fs::create_dir(&aside).map_err(store::io(&aside))?;
        let mut a = Aside {
            dir: aside,
            lock: None,
            done: false,
        };
        a.lock = Some(store::lock(&a.dir)?);
        Ok(a)
    }

    /// Renames the directory to `dir` and gives its lock, still held (it moved with the
    /// directory): refused, and nothing changed, when a session (or anything but an empty
    /// directory) is there already.
    pub(super) fn finish(mut self, dir: &Path) -> Result<std::fs::File, SessionError> {
        if dir.join(CONFIG_FILE).exists() {
            return Err(SessionError::Exists(dir.to_path_buf()));
        }
        // A directory renamed onto an empty one replaces it; onto one with anything in it,
        // fails (ENOTEMPTY or EEXIST): of two builders of one name, one wins whole.
        match std::fs::rename(&self.dir, dir) {
            Ok(()) => {
                self.done = true;
                self.lock
                    .take()
                    .ok_or_else(|| SessionError::BadSetting("the lock was given already".into()))
            }
            Err(e)
                if dir.is_dir()
                    || matches!(
                        e.kind(),
                        std::io::ErrorKind::DirectoryNotEmpty | std::io::ErrorKind::AlreadyExists
                    ) =>
            {
                Err(SessionError::Exists(dir.to_path_buf()))
            }
            Err(e) => Err(store::io(dir)(e)),
        }
    }
}

impl Drop for Aside {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Cleans what creations and branches cut short left in the sessions folder `root`:
/// aside directories whose builder is gone are removed; a directory under a session's name
/// holding files but no session.json is renamed `.half-made-NAME-SECONDS` (its files kept,
/// its name free again). Says what it did, one line each.
pub fn set_aside_half_made(root: &Path) -> Result<Vec<String>, SessionError> {
    let rd = match std::fs::read_dir(root) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(store::io(root)(e)),
    };
    let mut said = Vec::new();
    for entry in rd.filter_map(Result::ok) {
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if !path.is_dir() || name.starts_with(HALF_MADE) {
            continue;
        }
        if name.starts_with(ASIDE) {
            // Held: its builder is still at work (another process on the same folder).
            if store::lock(&path).is_ok() {
                std::fs::remove_dir_all(&path).map_err(store::io(&path))?;
                said.push(format!(
                    "removed {}: a session being made when its maker stopped",
                    path.display()
                ));
            }
            continue;
        }
        if path.join(CONFIG_FILE).exists() || super::validate_name(&name).is_err() {
            continue;
        }
        // Only what a session writes marks a folder as one cut short: a folder of the
        // user's own in the sessions directory is left alone.
        let session_like = [
            store::LOCK_FILE,
            super::EVENTS_FILE,
            store::POLICY_FILE,
            &format!("{}.tmp", store::POLICY_FILE),
        ]
        .iter()
        .any(|f| path.join(f).exists());
        if !session_like {
            continue;
        }
        let secs = super::now_ms() / 1000;
        let to = root.join(format!("{HALF_MADE}{name}-{secs}"));
        std::fs::rename(&path, &to).map_err(store::io(&path))?;
        said.push(format!(
            "moved {} to {}: it held a session's files but no session.json (a creation cut \
             short); the name `{name}` is free again",
            path.display(),
            to.display()
        ));
    }
    said.sort();
    Ok(said)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn root(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("feedtta-making-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn an_aside_dropped_unfinished_leaves_nothing_and_a_taken_name_stays_whole() {
        let r = root("aside");
        let a = Aside::new(&r.join("s1")).unwrap();
        std::fs::write(a.dir.join(super::super::EVENTS_FILE), "x").unwrap();
        drop(a);
        assert_eq!(std::fs::read_dir(&r).unwrap().count(), 0);
        // A session there already: refused, and its files untouched.
        std::fs::create_dir(r.join("s2")).unwrap();
        std::fs::write(r.join("s2").join(CONFIG_FILE), "{}").unwrap();
        let a = Aside::new(&r.join("s2")).unwrap();
        assert!(matches!(
            a.finish(&r.join("s2")),
            Err(SessionError::Exists(_))
        ));
        assert_eq!(std::fs::read_dir(&r).unwrap().count(), 1);
        assert_eq!(
            std::fs::read_to_string(r.join("s2").join(CONFIG_FILE)).unwrap(),
            "{}"
        );
        let a = Aside::new(&r.join("s3")).unwrap();
        a.finish(&r.join("s3")).unwrap();
        assert!(r.join("s3").join(store::LOCK_FILE).exists());
    }

    #[test]
    fn what_a_creation_cut_short_left_is_set_aside_and_nothing_else_is() {
        let r = root("cut");
        // An aside nobody holds, one still held, a half-made session, a user's own
        // folder, an empty one and a whole session.
        std::fs::create_dir(r.join(".making-a-1-0")).unwrap();
        std::fs::write(r.join(".making-a-1-0").join(store::POLICY_FILE), "p").unwrap();
        let held = Aside::new(&r.join("b")).unwrap();
        std::fs::create_dir(r.join("h1")).unwrap();
        std::fs::write(r.join("h1").join(super::super::EVENTS_FILE), "{}\n").unwrap();
        std::fs::create_dir(r.join("notes")).unwrap();
        std::fs::write(r.join("notes").join("todo.txt"), "mine").unwrap();
        std::fs::create_dir(r.join("empty")).unwrap();
        std::fs::create_dir(r.join("whole")).unwrap();
        std::fs::write(r.join("whole").join(CONFIG_FILE), "{}").unwrap();
        std::fs::write(r.join("whole").join(store::LOCK_FILE), "").unwrap();
        let said = set_aside_half_made(&r).unwrap();
        assert_eq!(said.len(), 2, "{said:?}");
        assert!(!r.join(".making-a-1-0").exists());
        assert!(held.dir.exists(), "a builder at work keeps its directory");
        assert!(!r.join("h1").exists());
        let moved: Vec<String> = std::fs::read_dir(&r)
            .unwrap()
            .filter_map(Result::ok)
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(".half-made-h1-"))
            .collect();
        assert_eq!(moved.len(), 1);
        assert_eq!(
            std::fs::read_to_string(r.join(&moved[0]).join(super::super::EVENTS_FILE)).unwrap(),
            "{}\n",
            "its files are kept"
        );
        for kept in ["notes", "empty", "whole"] {
            assert!(r.join(kept).exists(), "{kept}");
        }
        drop(held);
    }
}
