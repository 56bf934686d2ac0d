//! The server's sessions: the sessions directory and the sessions open on this server, each
//! on its own [`Worker`] (the learner-thread runtime the terminal uses too).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use crate::session::{Observer, Publisher, Session, SessionError, Snapshot, Worker, validate_name};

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
    #[error(
        "too many open sessions ({0} are open, the most this server holds); try again once one closes"
    )]
    TooManyOpen(usize),
}

/// An open-session place held ([`Hub::hold_place`]), given back when dropped.
pub struct Place<'a>(&'a Hub);

impl Drop for Place<'_> {
    fn drop(&mut self) {
        self.0.release();
    }
}

/// One session as the server knows it: open on a worker or not, when it was last used,
/// and where its snapshots are published (kept across closing and reopening, so a page's
/// live-refresh stream does not keep the session open).
struct Slot {
    /// Also the session's own lock: whoever holds it opens or closes the session.
    worker: Mutex<Option<Arc<Worker>>>,
    /// Made when the session is first opened here.
    publish: OnceLock<Publisher>,
    last_used: Mutex<Instant>,
}

impl Slot {
    fn touch(&self) {
        if let Ok(mut t) = self.last_used.lock() {
            *t = Instant::now();
        }
    }
}

/// The sessions directory and the sessions open on this server. Each session has its own
/// lock, so opening one (which may re-execute its log) holds up no other.
pub struct Hub {
    root: PathBuf,
    slots: Mutex<HashMap<String, Arc<Slot>>>,
    observer: Option<Box<ObserverFactory>>,
    /// Sessions open (or being opened) now, and the most allowed: each holds files the
    /// server's open-file budget reserved for it.
    open: AtomicUsize,
    max_open: usize,
}

impl Hub {
    pub fn new(root: PathBuf, observer: Option<Box<ObserverFactory>>, max_open: usize) -> Hub {
        Hub {
            root,
            slots: Mutex::new(HashMap::new()),
            observer,
            open: AtomicUsize::new(0),
            max_open: max_open.max(1),
        }
    }

    /// Takes one of the open-session places, or refuses: before any file is opened, so the
    /// refusal comes before the server runs out of them.
    fn reserve(&self) -> Result<(), HubError> {
        self.open
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| {
                (n < self.max_open).then_some(n + 1)
            })
            .map(|_| ())
            .map_err(HubError::TooManyOpen)
    }

    fn release(&self) {
        self.open.fetch_sub(1, Ordering::SeqCst);
    }

    /// One of the open-session places, held until the guard is dropped: for work that
    /// costs what an open session does without being one (a branch re-executing a log).
    pub fn hold_place(&self) -> Result<Place<'_>, HubError> {
        self.reserve()?;
        Ok(Place(self))
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The directory of session `name`, once the name is checked (no path traversal).
    pub fn dir_of(&self, name: &str) -> Result<PathBuf, HubError> {
        validate_name(name).map_err(|_| HubError::BadName(name.to_string()))?;
        Ok(self.root.join(name))
    }

    /// The slot of `name`, made on first use (the map's lock is held only for this).
    fn slot(&self, name: &str) -> Arc<Slot> {
        let mut slots = self.slots.lock().unwrap_or_else(|p| p.into_inner());
        Arc::clone(slots.entry(name.to_string()).or_insert_with(|| {
            Arc::new(Slot {
                worker: Mutex::new(None),
                publish: OnceLock::new(),
                last_used: Mutex::new(Instant::now()),
            })
        }))
    }

    /// Opens a session with `open` (given the most predictor answers it may give at once)
    /// and puts it on a worker in `slot` (whose lock the caller holds), holding one of the
    /// open-session places: taken before any file is opened, given back if anything fails.
    fn open_into(
        &self,
        slot: &Slot,
        worker: &mut Option<Arc<Worker>>,
        open: impl FnOnce(Option<usize>) -> Result<Session, SessionError>,
    ) -> Result<Arc<Worker>, HubError> {
        self.reserve()?;
        let opened = open(Some(crate::session::SETTLE_CHUNK))
            .map_err(HubError::from)
            .and_then(|session| self.spawn(slot, worker, session));
        if opened.is_err() {
            self.release();
        }
        opened
    }

    /// Puts `session` on a worker in `slot`.
    fn spawn(
        &self,
        slot: &Slot,
        worker: &mut Option<Arc<Worker>>,
        session: Session,
    ) -> Result<Arc<Worker>, HubError> {
        let publish = slot.publish.get_or_init(|| {
            let view = Arc::new(crate::session::View::of(&session));
            Arc::new(tokio::sync::watch::channel(Snapshot { version: 0, view }).0)
        });
        let observer = self.observer.as_ref().and_then(|f| f(&session));
        let w = Arc::new(Worker::spawn_into(session, observer, Arc::clone(publish))?);
        *worker = Some(Arc::clone(&w));
        slot.touch();
        Ok(w)
    }

    /// The open session `name`, opening it first if needed. Blocking (it may re-execute a
    /// log): call from a blocking task. Only requests for the same session wait for it.
    pub fn get(&self, name: &str) -> Result<Arc<Worker>, HubError> {
        let dir = self.dir_of(name)?;
        if !dir.join(crate::session::CONFIG_FILE).exists() {
            return Err(HubError::NotFound(name.to_string()));
        }
        let slot = self.slot(name);
        let mut worker = slot.worker.lock().unwrap_or_else(|p| p.into_inner());
        // A learner thread that ended (it could not reopen its session after a panic) is
        // replaced by opening the session again, which names what is wrong if it still is.
        if worker.as_ref().is_some_and(|w| w.is_stopped())
            && let Some(w) = worker.take()
        {
            w.shutdown();
            self.release();
        }
        if let Some(w) = worker.as_ref() {
            slot.touch();
            return Ok(Arc::clone(w));
        }
        self.open_into(&slot, &mut worker, |limit| {
            let session = Session::open_bounded(&dir, limit)?;
            // As `session open` does: a torn tail set aside is said where the operator looks.
            for w in &session.resume_info().warnings {
                eprintln!("session {name}: {w}");
            }
            Ok(session)
        })
    }

    /// The session `name` if it is open now, without waiting (a session being opened or
    /// closed is not).
    pub fn get_open(&self, name: &str) -> Option<Arc<Worker>> {
        let slot = self
            .slots
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(name)
            .cloned()?;
        let worker = slot.worker.try_lock().ok()?;
        let w = Arc::clone(worker.as_ref().filter(|w| !w.is_stopped())?);
        slot.touch();
        Some(w)
    }

    /// Creates session `name` and opens it. Blocking.
    pub fn create(
        &self,
        name: &str,
        new: &crate::session::NewSession,
    ) -> Result<Arc<Worker>, HubError> {
        let dir = self.dir_of(name)?;
        let slot = self.slot(name);
        let mut worker = slot.worker.lock().unwrap_or_else(|p| p.into_inner());
        self.open_into(&slot, &mut worker, |limit| {
            Session::create_bounded(&dir, new, limit)
        })
    }

    /// A receiver of `name`'s snapshots that does not keep it open (live refresh). Opens
    /// the session once if the server has not seen it yet. Blocking.
    pub fn watch(&self, name: &str) -> Result<tokio::sync::watch::Receiver<Snapshot>, HubError> {
        let known = self
            .slots
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(name)
            .and_then(|s| s.publish.get().map(|p| p.subscribe()));
        match known {
            Some(rx) => Ok(rx),
            None => self.get(name).map(|w| w.subscribe()),
        }
    }

    /// Closes the sessions no request has used for `idle`: queued commands finish first,
    /// then the learner thread ends and the session's lock is released (a terminal may
    /// open it now). A later request opens it again. Returns how many were closed.
    pub fn close_idle(&self, idle: Duration) -> usize {
        let slots = self.all_slots();
        let mut closed = 0;
        for slot in slots {
            let quiet = slot.last_used.lock().is_ok_and(|t| t.elapsed() >= idle);
            if !quiet {
                continue;
            }
            let mut worker = slot.worker.lock().unwrap_or_else(|p| p.into_inner());
            // Not while a request holds it (it is about to send a command).
            if worker.as_ref().is_some_and(|w| Arc::strong_count(w) == 1)
                && let Some(w) = worker.take()
            {
                w.shutdown();
                self.release();
                closed += 1;
            }
        }
        closed
    }

    /// Every slot, copied out so no lock on the map is held while sessions close.
    fn all_slots(&self) -> Vec<Arc<Slot>> {
        self.slots
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .values()
            .cloned()
            .collect()
    }

    /// How many sessions are open now.
    pub fn open_count(&self) -> usize {
        self.open.load(Ordering::SeqCst)
    }

    /// Closes every open session: queued commands finish first.
    pub fn close_all(&self) {
        let slots = self.all_slots();
        for slot in slots {
            let w = slot.worker.lock().unwrap_or_else(|p| p.into_inner()).take();
            if let Some(w) = w {
                w.shutdown();
                self.release();
            }
        }
    }
}
