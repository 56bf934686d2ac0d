//! The people who may use a server's sessions: a key per person, with a role (issue 36).
//!
//! The roster lives beside the sessions, in `SESSIONS/.people.json` (a session name never
//! starts with `.`, so it is never taken for one). It holds each person's name, role, when
//! they were added, and the SHA-256 of their key, never the key: a key is 32 random bytes
//! (hex), shown once, when the person is added. A salt or a slow hash would add nothing for
//! keys this long; what they guard against is a guessed or reused password, which a key is
//! not.
//!
//! Writes go to a temporary file renamed into place under an exclusive lock
//! (`.people.lock`), so two `feedtta user` commands never lose each other's change and a
//! server reading the roster sees the old or the new one, never half of either. A server
//! reads it again whenever the file changes ([`Roster::stamp`]), so a revoked key fails at
//! the next request.
//!
//! Roles are ordered: a reviewer may do everything an annotator may, an admin everything.

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::session::{iso8601, name_key, now_ms, validate_label};

/// The roster's file in a sessions directory.
pub const PEOPLE_FILE: &str = ".people.json";

const LOCK_FILE: &str = ".people.lock";

/// What a person may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Answers episodes, undoes and relabels their own answers, sees their own gold record
    /// (lagged), never the truth.
    Annotator,
    /// Also sees agreement, retracts and reapplies people, relabels anyone's answer (under
    /// their own name), and sees the truth where a session shows it.
    Reviewer,
    /// Also creates, branches and reverts sessions, exports with the truth, and manages
    /// people. The server's token is an admin's.
    Admin,
}

impl Role {
    pub const ALL: [Role; 3] = [Role::Annotator, Role::Reviewer, Role::Admin];

    pub fn name(self) -> &'static str {
        match self {
            Role::Annotator => "annotator",
            Role::Reviewer => "reviewer",
            Role::Admin => "admin",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Role {
    type Err = PeopleError;

    fn from_str(s: &str) -> Result<Role, PeopleError> {
        Role::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| PeopleError::BadRole(s.to_string()))
    }
}

/// One person on the roster.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Person {
    pub name: String,
    pub role: Role,
    /// When they were added (ISO 8601, UTC).
    pub added: String,
    /// SHA-256 of their key, hex.
    key_sha256: String,
}

#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    version: u32,
    people: Vec<Person>,
}

/// What went wrong with the roster.
#[derive(Debug, thiserror::Error)]
pub enum PeopleError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a roster of people ({reason}); fix or remove it")]
    Bad { path: PathBuf, reason: String },
    #[error("role `{0}`: expected annotator, reviewer or admin")]
    BadRole(String),
    #[error("{0}")]
    BadName(String),
    #[error("{}", match name == taken {
        true => format!("`{name}` is already on the roster"),
        false => format!("`{name}` reads as `{taken}`, who is already on the roster"),
    })]
    Taken { name: String, taken: String },
    #[error("nobody named `{0}` is on the roster")]
    Unknown(String),
}

const VERSION: u32 = 1;

/// The roster of a sessions directory.
#[derive(Debug, Clone, Default)]
pub struct Roster {
    people: Vec<Person>,
}

/// What identifies one version of the roster's file: its length and modification time, or
/// nothing when there is none.
pub type Stamp = Option<(u64, std::time::SystemTime)>;

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> PeopleError + '_ {
    move |source| PeopleError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Equal-length byte strings compared without an early exit, so the time taken does not say
/// how much of a guessed token (or key digest) was right. The server's token is compared
/// with it too ([`crate::web`]).
pub fn token_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let diff = a
        .iter()
        .zip(b)
        .fold(0u8, |acc, (x, y)| acc | std::hint::black_box(x ^ y));
    diff == 0
}

/// SHA-256 of `key`, hex.
fn hash(key: &str) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(key.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A key from 32 random bytes (the caller reads them from the operating system).
pub fn key_from(bytes: &[u8; 32]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl Roster {
    /// The roster in `root` (none there: an empty one).
    pub fn load(root: &Path) -> Result<Roster, PeopleError> {
        let path = root.join(PEOPLE_FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Roster::default()),
            Err(e) => return Err(io(&path)(e)),
        };
        let file: File = serde_json::from_str(&text).map_err(|e| PeopleError::Bad {
            path: path.clone(),
            reason: format!("line {}: {e}", e.line()),
        })?;
        if file.version != VERSION {
            return Err(PeopleError::Bad {
                path,
                reason: format!("version {}, this build reads {VERSION}", file.version),
            });
        }
        Ok(Roster {
            people: file.people,
        })
    }

    /// The roster file's stamp now: a server compares it with the one it loaded.
    pub fn stamp(root: &Path) -> Stamp {
        let m = std::fs::metadata(root.join(PEOPLE_FILE)).ok()?;
        Some((m.len(), m.modified().ok()?))
    }

    pub fn people(&self) -> &[Person] {
        &self.people
    }

    /// The person whose key this is. Every entry is compared (in constant time), so how long
    /// it takes says nothing about which one came close.
    pub fn find(&self, key: &str) -> Option<&Person> {
        let h = hash(key);
        let mut found = None;
        for p in &self.people {
            if token_eq(&p.key_sha256, &h) {
                found = Some(p);
            }
        }
        found
    }

    /// The person whose name reads as `name` ([`name_key`]: `Ana`, a Cyrillic `а`), if any.
    pub fn reading_as(&self, name: &str) -> Option<&Person> {
        let key = name_key(name);
        self.people.iter().find(|p| name_key(&p.name) == key)
    }

    /// Adds `name` with `role` and `key` (see [`key_from`]) to the roster in `root`.
    pub fn add(root: &Path, name: &str, role: Role, key: &str) -> Result<Person, PeopleError> {
        validate_label("name", name).map_err(|e| PeopleError::BadName(e.to_string()))?;
        if name.trim() != name || name.chars().any(|c| c == ',' || c == '"') {
            return Err(PeopleError::BadName(format!(
                "name `{name}`: no spaces around it, no `,` or `\"`"
            )));
        }
        if name_key(name) == name_key(crate::learn::team::MERGED) {
            return Err(PeopleError::BadName(format!(
                "name `{name}` reads as `{}`, the session's own name for merged labels",
                crate::learn::team::MERGED
            )));
        }
        Roster::change(root, |r| {
            if let Some(p) = r.reading_as(name) {
                return Err(PeopleError::Taken {
                    name: name.to_string(),
                    taken: p.name.clone(),
                });
            }
            let person = Person {
                name: name.to_string(),
                role,
                added: iso8601(now_ms()),
                key_sha256: hash(key),
            };
            r.people.push(person.clone());
            Ok(person)
        })
    }

    /// Takes `name` off the roster in `root`: their key fails from the server's next request.
    pub fn revoke(root: &Path, name: &str) -> Result<Person, PeopleError> {
        Roster::change(root, |r| {
            let at = r
                .people
                .iter()
                .position(|p| p.name == name)
                .ok_or_else(|| PeopleError::Unknown(name.to_string()))?;
            Ok(r.people.remove(at))
        })
    }

    /// Loads, changes and writes the roster under the lock.
    fn change<T>(
        root: &Path,
        f: impl FnOnce(&mut Roster) -> Result<T, PeopleError>,
    ) -> Result<T, PeopleError> {
        std::fs::create_dir_all(root).map_err(io(root))?;
        let lock_path = root.join(LOCK_FILE);
        let lock = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .map_err(io(&lock_path))?;
        lock.lock().map_err(io(&lock_path))?;
        let mut roster = Roster::load(root)?;
        let out = f(&mut roster)?;
        let path = root.join(PEOPLE_FILE);
        let tmp = root.join(format!("{PEOPLE_FILE}.tmp"));
        let file = File {
            version: VERSION,
            people: roster.people,
        };
        let text = serde_json::to_string_pretty(&file).map_err(|e| PeopleError::Bad {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let write = || -> std::io::Result<()> {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(text.as_bytes())?;
            f.write_all(b"\n")?;
            f.sync_all()?;
            std::fs::rename(&tmp, &path)
        };
        if let Err(e) = write() {
            let _ = std::fs::remove_file(&tmp);
            return Err(io(&path)(e));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn root(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("feedtta-people-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn keys_are_stored_hashed_found_and_revoked() {
        let r = root("add");
        let (ka, kb) = (key_from(&[1; 32]), key_from(&[2; 32]));
        Roster::add(&r, "ana", Role::Annotator, &ka).unwrap();
        Roster::add(&r, "bo", Role::Reviewer, &kb).unwrap();
        let text = std::fs::read_to_string(r.join(PEOPLE_FILE)).unwrap();
        assert!(!text.contains(&ka) && !text.contains(&kb), "no key on disk");
        let roster = Roster::load(&r).unwrap();
        assert_eq!(roster.find(&ka).map(|p| p.role), Some(Role::Annotator));
        assert_eq!(roster.find(&kb).map(|p| p.name.as_str()), Some("bo"));
        assert!(roster.find("nope").is_none());
        let before = Roster::stamp(&r);
        Roster::revoke(&r, "ana").unwrap();
        assert!(Roster::load(&r).unwrap().find(&ka).is_none());
        assert_ne!(Roster::stamp(&r), before, "a server sees the change");
        assert!(matches!(
            Roster::revoke(&r, "ana"),
            Err(PeopleError::Unknown(_))
        ));
    }

    #[test]
    fn a_name_that_reads_as_another_is_refused() {
        let r = root("names");
        Roster::add(&r, "ana", Role::Annotator, &key_from(&[3; 32])).unwrap();
        for bad in ["Ana", "аna", "ａｎａ"] {
            assert!(
                matches!(
                    Roster::add(&r, bad, Role::Admin, &key_from(&[4; 32])),
                    Err(PeopleError::Taken { .. })
                ),
                "{bad}"
            );
        }
        for bad in ["predictor", "Merged", "", " ana2", "a,b"] {
            assert!(
                Roster::add(&r, bad, Role::Admin, &key_from(&[5; 32])).is_err(),
                "{bad}"
            );
        }
        assert_eq!("reviewer".parse::<Role>().unwrap(), Role::Reviewer);
        assert!("root".parse::<Role>().is_err());
    }

    #[test]
    fn a_damaged_roster_is_named_and_left_alone() {
        let r = root("bad");
        std::fs::create_dir_all(&r).unwrap();
        std::fs::write(r.join(PEOPLE_FILE), "{\"version\":1,\n\"people\":[{]}").unwrap();
        let e = Roster::load(&r).unwrap_err().to_string();
        assert!(e.contains(".people.json") && e.contains("line 2"), "{e}");
        assert!(Roster::add(&r, "x", Role::Admin, &key_from(&[6; 32])).is_err());
        assert_eq!(
            std::fs::read_to_string(r.join(PEOPLE_FILE)).unwrap(),
            "{\"version\":1,\n\"people\":[{]}"
        );
    }
}
