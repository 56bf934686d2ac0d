//! The server's sessions: the sessions directory and the sessions open on this server, each
//! on its own [`Worker`] (the learner-thread runtime the terminal uses too).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use crate::session::{Observer, Session, SessionError, Worker, validate_name};

/// Makes the observer of a session as the server opens it (a Rerun recording, say): called
/// once per session on its learner thread's behalf; `None` observes nothing.
pub type ObserverFactory = dyn Fn(&Session) -> Option<Observer> + Send + Sync;

/// Why a session could not be opened or created.
#[derive(Debug, thiserror::Error)]
pub enum HubError {
    #[error("invalid session name `{0}` (letters, digits, `-`, `_`, `.`; at most 64)")]
    BadName(String),
    #[error("no session `{0}`")]
    NotFound(String),
    #[error(transparent)]
    Session(#[from] SessionError),
    #[error("could not start the learner thread: {0}")]
    Thread(#[from] std::io::Error),
}

/// The sessions directory and the sessions open on this server.
pub struct Hub {
    root: PathBuf,
    open: Mutex<HashMap<String, Arc<Worker>>>,
    observer: Option<Box<ObserverFactory>>,
}

impl Hub {
    pub fn new(root: PathBuf, observer: Option<Box<ObserverFactory>>) -> Hub {
        Hub {
            root,
            open: Mutex::new(HashMap::new()),
            observer,
        }
    }

    fn spawn(&self, session: Session) -> Result<Worker, HubError> {
        let observer = self.observer.as_ref().and_then(|f| f(&session));
        Ok(Worker::spawn(session, observer)?)
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The directory of session `name`, once the name is checked (no path traversal).
    pub fn dir_of(&self, name: &str) -> Result<PathBuf, HubError> {
        validate_name(name).map_err(|_| HubError::BadName(name.to_string()))?;
        Ok(self.root.join(name))
    }

    /// The open session `name`, opening it first if needed. Blocking (it may re-execute a
    /// log): call from a blocking task.
    pub fn get(&self, name: &str) -> Result<Arc<Worker>, HubError> {
        let dir = self.dir_of(name)?;
        let mut open = self.open.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(l) = open.get(name) {
            return Ok(Arc::clone(l));
        }
        if !dir.join(crate::session::CONFIG_FILE).exists() {
            return Err(HubError::NotFound(name.to_string()));
        }
        let live = Arc::new(self.spawn(Session::open(&dir)?)?);
        open.insert(name.to_string(), Arc::clone(&live));
        Ok(live)
    }

    /// Creates session `name` and opens it. Blocking.
    pub fn create(
        &self,
        name: &str,
        new: &crate::session::NewSession,
    ) -> Result<Arc<Worker>, HubError> {
        let dir = self.dir_of(name)?;
        let mut open = self.open.lock().unwrap_or_else(|p| p.into_inner());
        let live = Arc::new(self.spawn(Session::create(&dir, new)?)?);
        open.insert(name.to_string(), Arc::clone(&live));
        Ok(live)
    }

    /// Closes every open session: queued commands finish first.
    pub fn close_all(&self) {
        let open: Vec<Arc<Worker>> = {
            let mut map = self.open.lock().unwrap_or_else(|p| p.into_inner());
            map.drain().map(|(_, l)| l).collect()
        };
        for l in open {
            l.shutdown();
        }
    }
}
