//! Who sent a request, and what they may do (issue 36): the server's token is an admin's;
//! a person's key (see [`crate::people`]) is theirs, with their role.
//!
//! The auth middleware puts a [`Caller`] on every request it lets through; a handler asks
//! it for the role it needs ([`Caller::require`]) and for the name an answer is recorded
//! under ([`Caller::acting`]). A person's key answers only as that person: a body naming
//! someone else is refused. The token may name anyone (a script answering for a simulated
//! team, the load tests): whoever holds it holds the server anyway.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use axum::http::StatusCode;

use super::ApiError;
use crate::people::{Role, Roster, Stamp};

/// The sender of a request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Caller {
    /// The person a key names; `None` for the server's token.
    pub name: Option<String>,
    pub role: Role,
}

impl Caller {
    /// The holder of the server's token.
    pub fn token() -> Caller {
        Caller {
            name: None,
            role: Role::Admin,
        }
    }

    /// Refuses (403, naming the role needed) unless the caller's role is at least `role`.
    pub fn require(&self, role: Role, what: &str) -> Result<(), ApiError> {
        if self.role >= role {
            return Ok(());
        }
        let who = self.name.as_deref().unwrap_or("this key");
        Err(ApiError::new(
            StatusCode::FORBIDDEN,
            format!(
                "{what} needs the {role} role; {who} is {} {}",
                match self.role {
                    Role::Annotator | Role::Admin => "an",
                    Role::Reviewer => "a",
                },
                self.role
            ),
        ))
    }

    /// The name an answer, undo, relabel or vote is recorded under: a key's person (a body
    /// naming another is a 403), else the name the body gives, else "web".
    pub fn acting(&self, named: Option<String>) -> Result<Option<String>, ApiError> {
        let Some(me) = &self.name else {
            return Ok(named.or(Some("web".into())));
        };
        match named {
            Some(n) if &n != me => Err(ApiError::new(
                StatusCode::FORBIDDEN,
                format!(
                    "this key is {me}'s: it cannot act as {n} (a page left open while this \
                     browser signed in as {me}? reload it)"
                ),
            )),
            _ => Ok(Some(me.clone())),
        }
    }

    /// Whose answers alone this caller may undo or relabel: an annotator's own; `None`
    /// (anyone's) for a reviewer or an admin.
    pub fn own_only(&self) -> Option<String> {
        match self.role {
            Role::Annotator => self.name.clone(),
            _ => None,
        }
    }

    /// Whether the truth is kept from this caller on a session that does (`hidden`) or does
    /// not hide it: an annotator never sees it; others where the session shows it.
    pub fn hides_truth(&self, hidden: bool) -> bool {
        hidden || self.role == Role::Annotator
    }

    /// Whether an export for this caller carries the truth and gold: an admin's always, a
    /// reviewer's where the session shows the truth.
    pub fn exports_truth(&self, hidden: bool) -> bool {
        self.role == Role::Admin || (self.role == Role::Reviewer && !hidden)
    }
}

/// The roster as the server last read it, read again whenever its file changes, so a key
/// added or revoked by `feedtta user` counts from the next request.
pub struct Keys {
    root: PathBuf,
    cached: Mutex<(Stamp, Roster)>,
}

impl Keys {
    pub fn new(root: &Path) -> Keys {
        Keys {
            root: root.to_path_buf(),
            cached: Mutex::new((None, Roster::default())),
        }
    }

    /// The person whose key `key` is. A roster that cannot be read lets no key in (and
    /// says why on the console); the token still works.
    pub fn find(&self, key: &str) -> Option<Caller> {
        let stamp = Roster::stamp(&self.root);
        let mut cached = self.cached.lock().unwrap_or_else(|p| p.into_inner());
        if stamp != cached.0 {
            let roster = Roster::load(&self.root).unwrap_or_else(|e| {
                eprintln!("people: {e}; no key is accepted until it is fixed");
                Roster::default()
            });
            *cached = (stamp, roster);
        }
        cached.1.find(key).map(|p| Caller {
            name: Some(p.name.clone()),
            role: p.role,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(role: Role) -> Caller {
        Caller {
            name: Some("ana".into()),
            role,
        }
    }

    #[test]
    fn a_key_answers_only_as_its_person() {
        let a = person(Role::Annotator);
        assert_eq!(a.acting(None).unwrap().as_deref(), Some("ana"));
        assert_eq!(
            a.acting(Some("ana".into())).unwrap().as_deref(),
            Some("ana")
        );
        let e = a.acting(Some("bo".into())).unwrap_err();
        assert_eq!(e.status, StatusCode::FORBIDDEN);
        let t = Caller::token();
        assert_eq!(t.acting(Some("bo".into())).unwrap().as_deref(), Some("bo"));
        assert_eq!(t.acting(None).unwrap().as_deref(), Some("web"));
    }

    #[test]
    fn a_refusal_names_the_role_needed() {
        let e = person(Role::Annotator)
            .require(Role::Admin, "creating a session")
            .unwrap_err();
        assert_eq!(e.status, StatusCode::FORBIDDEN);
        assert_eq!(
            e.body["error"],
            "creating a session needs the admin role; ana is an annotator"
        );
        assert!(person(Role::Reviewer).require(Role::Reviewer, "x").is_ok());
        assert!(Caller::token().require(Role::Admin, "x").is_ok());
    }

    #[test]
    fn truth_is_an_admins_or_where_the_session_shows_it() {
        let (a, r, t) = (
            person(Role::Annotator),
            person(Role::Reviewer),
            Caller::token(),
        );
        assert!(a.hides_truth(false) && !r.hides_truth(false) && r.hides_truth(true));
        assert!(!a.exports_truth(false) && r.exports_truth(false) && !r.exports_truth(true));
        assert!(t.exports_truth(true));
        assert_eq!(a.own_only().as_deref(), Some("ana"));
        assert_eq!(r.own_only(), None);
    }
}
