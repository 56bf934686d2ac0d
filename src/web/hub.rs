//! The server's sessions: each open session lives on its own learner thread, which applies
//! commands one at a time and publishes a fresh [`View`] after each, so no request handler
//! ever waits on an update or touches a session directly.
//!
//! Exactly-once answers: the session refuses an answer for anything but its pending episode
//! (id and sequence number), so of two tabs answering the same episode one wins and the other
//! is told [`Refusal::Stale`] with the episode now pending. A retried request whose response
//! was lost carries the same client id: the worker recognises the answer it already applied
//! for that client and returns the original event again instead of refusing it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, mpsc};
use std::thread::JoinHandle;

use tokio::sync::{oneshot, watch};

use crate::session::{Action, Command, EpisodeRef, Event, Session, SessionError, validate_name};
use crate::tui::view::View;
use crate::tui::worker::Observer;

/// Makes the observer of a session as the server opens it (a Rerun recording, say): called
/// once per session on its learner thread's behalf; `None` observes nothing.
pub type ObserverFactory = dyn Fn(&Session) -> Option<Observer> + Send + Sync;

/// What a client asks a session to do.
#[derive(Debug, Clone)]
pub struct Request {
    pub command: Command,
    /// Chosen by the page (one per tab); identifies retries of the same request.
    pub client: Option<String>,
}

/// A command that was applied (now, or earlier for a retry).
#[derive(Debug, Clone)]
pub struct Applied {
    pub event: Event,
    /// The request repeated one already applied for the same client; nothing changed.
    pub repeated: bool,
}

/// Why a command was not applied. Nothing changed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum Refusal {
    /// Another answer (another tab, another person) got there first.
    #[error("{message}")]
    Stale {
        message: String,
        pending: Option<EpisodeRef>,
        next_seq: u64,
    },
    #[error("{0}")]
    Finished(String),
    #[error("nothing to undo")]
    NothingToUndo,
    #[error("{0}")]
    Failed(String),
    #[error("the session's learner thread has stopped")]
    Gone,
}

/// The published state of a session: its view and a version that grows with every change.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub version: u64,
    pub view: Arc<View>,
}

type Job = (Request, oneshot::Sender<Result<Applied, Refusal>>);

/// An open session on its learner thread.
pub struct Live {
    tx: Mutex<Option<mpsc::Sender<Job>>>,
    snapshot: watch::Receiver<Snapshot>,
    thread: Mutex<Option<JoinHandle<()>>>,
    world: Arc<crate::world::World>,
}

impl Live {
    fn spawn(mut session: Session, mut observer: Option<Observer>) -> std::io::Result<Live> {
        let (tx, rx) = mpsc::channel::<Job>();
        let world = Arc::clone(session.world());
        let (publish, snapshot) = watch::channel(Snapshot {
            version: 0,
            view: Arc::new(View::of(&session)),
        });
        let thread = std::thread::Builder::new()
            .name(format!("feedtta-web-{}", session.config().name))
            .spawn(move || {
                // Answers applied since the server opened the session, by event seq: the
                // client that sent each, for recognising retries.
                let mut clients: HashMap<u64, String> = HashMap::new();
                let mut version = 0;
                for (request, reply) in rx {
                    let result = apply(&mut session, &mut clients, request);
                    // Problems that lost nothing (a checkpoint not written, say).
                    for w in session.take_warnings() {
                        eprintln!("session {}: {w}", session.config().name);
                    }
                    if let (Ok(a), Some(o)) = (&result, observer.as_mut())
                        && !a.repeated
                        && let Some(warning) = o(&session, &a.event)
                    {
                        // The server's console is where its operator looks.
                        eprintln!("session {}: {warning}", session.config().name);
                    }
                    if matches!(&result, Ok(a) if !a.repeated) {
                        version += 1;
                        publish.send_replace(Snapshot {
                            version,
                            view: Arc::new(View::of(&session)),
                        });
                    }
                    // A client that went away does not undo what was applied.
                    let _ = reply.send(result);
                }
            })?;
        Ok(Live {
            tx: Mutex::new(Some(tx)),
            snapshot,
            thread: Mutex::new(Some(thread)),
            world,
        })
    }

    /// Sends a request to the learner thread and waits (asynchronously) for its answer.
    pub async fn submit(&self, request: Request) -> Result<Applied, Refusal> {
        let (reply, answer) = oneshot::channel();
        {
            let tx = self.tx.lock().map_err(|_| Refusal::Gone)?;
            let tx = tx.as_ref().ok_or(Refusal::Gone)?;
            tx.send((request, reply)).map_err(|_| Refusal::Gone)?;
        }
        answer.await.map_err(|_| Refusal::Gone)?
    }

    pub fn snapshot(&self) -> Snapshot {
        self.snapshot.borrow().clone()
    }

    /// A receiver that wakes on every change (for Server-Sent Events).
    pub fn subscribe(&self) -> watch::Receiver<Snapshot> {
        self.snapshot.clone()
    }

    pub fn world(&self) -> &Arc<crate::world::World> {
        &self.world
    }

    /// Lets the thread finish the commands already queued (each acknowledged label is in
    /// the log before its reply), then joins it; the session's lock is released with it.
    pub fn close(&self) {
        if let Ok(mut tx) = self.tx.lock() {
            tx.take();
        }
        let handle = self.thread.lock().ok().and_then(|mut t| t.take());
        if let Some(h) = handle {
            let _ = h.join();
        }
    }
}

fn same_command(event: &Event, command: &Command) -> bool {
    match command {
        Command::Feedback {
            episode, feedback, ..
        } => {
            event.seq == episode.seq
                && event.episode_id == episode.id
                && event.action.feedback() == Some(*feedback)
        }
        Command::Skip { episode, .. } => {
            event.seq == episode.seq
                && event.episode_id == episode.id
                && event.action == Action::Skip
        }
        Command::Undo { seq, .. } => event.seq == *seq && event.action == Action::Undo,
    }
}

fn apply(
    session: &mut Session,
    clients: &mut HashMap<u64, String>,
    request: Request,
) -> Result<Applied, Refusal> {
    match session.apply(request.command.clone()) {
        Ok(event) => {
            let event = event.clone();
            if let Some(c) = &request.client {
                clients.insert(event.seq, c.clone());
            }
            Ok(Applied {
                event,
                repeated: false,
            })
        }
        Err(e) => {
            let seq = match &request.command {
                Command::Feedback { episode, .. } | Command::Skip { episode, .. } => episode.seq,
                Command::Undo { seq, .. } => *seq,
            };
            // A retry: the same client already had exactly this applied.
            if let Some(client) = &request.client
                && clients.get(&seq) == Some(client)
                && let Some(event) = session.events().iter().find(|e| e.seq == seq)
                && same_command(event, &request.command)
            {
                return Ok(Applied {
                    event: event.clone(),
                    repeated: true,
                });
            }
            Err(match e {
                SessionError::StaleEpisode { .. } | SessionError::StaleUndo { .. } => {
                    Refusal::Stale {
                        message: e.to_string(),
                        pending: session.pending().map(|p| p.episode.clone()),
                        next_seq: session.next_seq(),
                    }
                }
                SessionError::SessionFinished { .. } => Refusal::Finished(e.to_string()),
                SessionError::NothingToUndo => Refusal::NothingToUndo,
                other => Refusal::Failed(other.to_string()),
            })
        }
    }
}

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
    open: Mutex<HashMap<String, Arc<Live>>>,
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

    fn spawn(&self, session: Session) -> Result<Live, HubError> {
        let observer = self.observer.as_ref().and_then(|f| f(&session));
        Ok(Live::spawn(session, observer)?)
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
    pub fn get(&self, name: &str) -> Result<Arc<Live>, HubError> {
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
    ) -> Result<Arc<Live>, HubError> {
        let dir = self.dir_of(name)?;
        let mut open = self.open.lock().unwrap_or_else(|p| p.into_inner());
        let live = Arc::new(self.spawn(Session::create(&dir, new)?)?);
        open.insert(name.to_string(), Arc::clone(&live));
        Ok(live)
    }

    /// Closes every open session: queued commands finish first.
    pub fn close_all(&self) {
        let open: Vec<Arc<Live>> = {
            let mut map = self.open.lock().unwrap_or_else(|p| p.into_inner());
            map.drain().map(|(_, l)| l).collect()
        };
        for l in open {
            l.close();
        }
    }
}
