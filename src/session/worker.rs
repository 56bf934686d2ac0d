//! The runtime every front end shares: a session on its own learner thread. Commands go in
//! one at a time (update, fsync'd append, next rollout); each is answered with
//! [`Applied`] or a [`Refusal`], and a fresh [`Snapshot`] of the [`View`] is published to
//! subscribers after every change, so no UI thread or request handler waits on an update
//! or touches the session.
//!
//! Exactly-once answers: the session refuses an answer for anything but its pending
//! episode (id and sequence number), so of two tabs answering the same episode one wins and
//! the other is told [`Refusal::Stale`] with the episode now pending. A retried request
//! whose reply was lost carries the same client id: the worker recognises the answer it
//! already applied for that client (the client id is logged with the event, so this holds
//! across restarts) and returns the original event again, marked `repeated`, instead of
//! refusing it.

use std::cell::RefCell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Mutex, Once, mpsc};
use std::thread::JoinHandle;

use tokio::sync::{oneshot, watch};

use super::{Command, EpisodeRef, Event, Session, SessionError, View};
use crate::world::World;

/// Called on the learner thread after every applied event (a recording, say); a returned
/// message is passed on as a warning.
pub type Observer = Box<dyn FnMut(&Session, &Event) -> Option<String> + Send>;

/// What a front end asks a session to do.
#[derive(Debug, Clone)]
pub struct Request {
    pub command: Command,
    /// Chosen by the client (one per browser tab); identifies retries of the same request.
    pub client: Option<String>,
    /// The issuer may take back or change only this person's answers (an annotator's own;
    /// see [`Session::changes_whose`]); `None`: anyone's.
    pub only: Option<String>,
}

impl From<Command> for Request {
    fn from(command: Command) -> Request {
        Request {
            command,
            client: None,
            only: None,
        }
    }
}

/// A command that was applied (now, or earlier for a retry).
#[derive(Debug, Clone)]
pub struct Applied {
    pub event: Event,
    /// The request repeated one already applied for the same client; nothing changed.
    pub repeated: bool,
    /// Problems that lost nothing (a checkpoint not written, a recording that failed).
    pub warnings: Vec<String>,
}

/// Why a command was not applied. Nothing changed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum Refusal {
    /// Another answer (another tab, another person, a key pressed twice) got there first.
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
    /// A relabel naming no person's answer in effect.
    #[error("{0}")]
    NotAnAnswer(String),
    /// A command that does not apply (a revert past the end, nothing to retract).
    #[error("{0}")]
    Bad(String),
    /// The command would change another person's answer, and its issuer may change only
    /// their own.
    #[error("{0}")]
    NotYours(String),
    #[error("{0}")]
    Failed(String),
    /// The disk is full: nothing was written, the answer can be sent again later.
    #[error("{0}")]
    NoSpace(String),
    /// The learner hit a bug (a panic) while applying the command. The session was reopened
    /// from its log, so everything acknowledged is kept: `said` tells the person so and
    /// whether this command's answer was recorded; `panic` is what to report (its text and
    /// place, which a server keeps to its console).
    #[error("{said} Please report: {panic}")]
    Recovered { said: String, panic: String },
    #[error("the session's learner thread has stopped")]
    Gone,
}

/// What a command came to.
pub type Outcome = Result<Applied, Refusal>;

/// The published state of a session: its view and a version that grows with every change.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub version: u64,
    pub view: Arc<View>,
}

type Reply = Box<dyn FnOnce(Outcome) + Send>;

/// Where a worker publishes its snapshots. It may outlive the worker: a server keeps one
/// per session, so a page subscribed to it hears of changes whether or not the session is
/// open at the moment (a closed session cannot change).
pub type Publisher = Arc<watch::Sender<Snapshot>>;

/// An open session on its learner thread.
pub struct Worker {
    tx: Mutex<Option<mpsc::Sender<(Request, Reply)>>>,
    publish: Publisher,
    /// Gives the session back when joined; `None` when it could not be reopened after a
    /// panic (the thread then ended).
    thread: Mutex<Option<JoinHandle<Option<Session>>>>,
    world: Arc<World>,
}

/// Learner threads are named this, then the session's name.
const THREAD_PREFIX: &str = "feedtta-learner-";

thread_local! {
    /// The last panic on this learner thread, as the panic hook wrote it (message and place).
    static PANICKED: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Installs (once per process) a panic hook that keeps a learner thread's panic for its
/// worker to report, instead of printing it: printed, it would land over the terminal
/// annotator's screen. Panics on every other thread go to the hook that was there before.
fn keep_learner_panics() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let learner = std::thread::current()
                .name()
                .is_some_and(|n| n.starts_with(THREAD_PREFIX));
            if learner {
                let text = info.to_string().replace('\n', " ");
                PANICKED.with(|p| *p.borrow_mut() = Some(text));
            } else {
                previous(info);
            }
        }));
    });
}

/// What the panic that unwound to the worker said: the hook's text (with the place), else
/// the payload's message.
fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    PANICKED.with(|p| p.borrow_mut().take()).unwrap_or_else(|| {
        payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic without a message".into())
    })
}

/// After a panic while `session` applied a command: the session, in whatever state the
/// panic left it, is dropped (which frees its lock) and opened again from its directory,
/// so its state is exactly what its log says. `Err` says why it could not be reopened.
fn reopen(session: Session) -> Result<Session, String> {
    let dir = session.dir().to_path_buf();
    // The session may be broken mid-update; dropping it only closes files.
    if catch_unwind(AssertUnwindSafe(move || drop(session))).is_err() {
        return Err("closing it panicked too".into());
    }
    let opened = catch_unwind(AssertUnwindSafe(|| {
        Session::open_bounded(&dir, Some(super::SETTLE_CHUNK))
    }));
    match opened {
        Ok(Ok(s)) => Ok(s),
        Ok(Err(e)) => Err(e.to_string()),
        Err(payload) => Err(format!("reopening it panicked: {}", panic_text(&*payload))),
    }
}

/// What a panic while applying a request (`reply`: its requester; none between requests)
/// comes to: the session reopened, with the requester's refusal, or, when nobody asked, a
/// warning for the next reply. `None` when it could not be reopened (the requester is told
/// why, and the thread ends).
fn recover(
    session: Session,
    panic: &str,
    before: usize,
    answered: bool,
    reply: Option<Reply>,
) -> Option<(Session, Option<(Outcome, Reply)>)> {
    match reopen(session) {
        Ok(mut s) => {
            let refusal = recovered(panic, before, &s, answered);
            let handled = match reply {
                Some(reply) => Some((Err(refusal), reply)),
                None => {
                    s.warn(refusal.to_string());
                    None
                }
            };
            Some((s, handled))
        }
        Err(why) => {
            if let Some(reply) = reply {
                reply(Err(Refusal::Failed(format!(
                    "Learner error, and the session could not be reopened ({why}); what its \
                     log holds is kept. Please report: {panic}"
                ))));
            }
            None
        }
    }
}

/// What the person is told after a panic, most important first (a terminal's status line
/// may cut the end): that the session was reopened from its log, whether the answer being
/// applied is in it (compared by the log's length: the panic came before or after its
/// append), then the panic itself, for a bug report.
fn recovered(panic: &str, before: usize, session: &Session, answered: bool) -> Refusal {
    let kept = if !answered {
        ", nothing acknowledged is lost"
    } else if session.events().len() > before {
        " and your answer is in it"
    } else {
        "; your answer was not recorded, answer again"
    };
    Refusal::Recovered {
        said: format!("Learner error: the session was reopened from its log{kept}."),
        panic: panic.to_string(),
    }
}

impl Worker {
    /// Moves `session` to its own thread; its first snapshot is ready when this returns.
    pub fn spawn(session: Session, observer: Option<Observer>) -> std::io::Result<Worker> {
        Worker::start(session, observer, None)
    }

    /// [`Worker::spawn`] publishing into `publish`, whose version goes on from where it is.
    /// The first snapshot replaces the last one without waking subscribers (nothing changed
    /// while the session was closed).
    pub fn spawn_into(
        session: Session,
        observer: Option<Observer>,
        publish: Publisher,
    ) -> std::io::Result<Worker> {
        Worker::start(session, observer, Some(publish))
    }

    fn start(
        session: Session,
        mut observer: Option<Observer>,
        publish: Option<Publisher>,
    ) -> std::io::Result<Worker> {
        let (tx, rx) = mpsc::channel::<(Request, Reply)>();
        let world = Arc::clone(session.world());
        let view = Arc::new(View::of(&session));
        let publish = match publish {
            Some(p) => {
                p.send_if_modified(|s| {
                    s.view = view;
                    false
                });
                p
            }
            None => Arc::new(watch::channel(Snapshot { version: 0, view }).0),
        };
        let publisher = Arc::clone(&publish);
        keep_learner_panics();
        let thread = std::thread::Builder::new()
            .name(format!("{THREAD_PREFIX}{}", session.config().name))
            .spawn(move || {
                let mut session = session;
                let publish = publisher;
                let mut version = publish.borrow().version;
                // Owed predictor answers are given a slice at a time between requests, so
                // no request waits for all of them; after a failure (a full disk) they wait
                // for the next request.
                session.set_settle_limit(Some(super::SETTLE_CHUNK));
                let mut stalled = false;
                loop {
                    let next = if session.owes() && !stalled {
                        match rx.try_recv() {
                            Ok(r) => Some(r),
                            Err(mpsc::TryRecvError::Empty) => None,
                            Err(mpsc::TryRecvError::Disconnected) => break,
                        }
                    } else {
                        match rx.recv() {
                            Ok(r) => Some(r),
                            Err(_) => break,
                        }
                    };
                    let before = session.events().len();
                    let (request, reply) = next.map_or((None, None), |(q, r)| (Some(q), Some(r)));
                    let answered = request.as_ref().is_some_and(|r| {
                        matches!(r.command, Command::Feedback { .. } | Command::Skip { .. })
                    });
                    // The command, then what it logged (its event, the predictor's answers,
                    // or a refused command's owed answers once the disk has room again) to
                    // the observer. A panic in either is a bug; it must not take the session
                    // with it.
                    let ran = catch_unwind(AssertUnwindSafe(|| {
                        let outcome = match request {
                            Some(request) => {
                                stalled = false;
                                Some(apply(&mut session, request))
                            }
                            None => {
                                stalled = session.settle_some(super::SETTLE_CHUNK).is_err();
                                None
                            }
                        };
                        let mut noted = Vec::new();
                        if let Some(o) = observer.as_mut() {
                            for event in &session.events()[before..] {
                                noted.extend(o(&session, event));
                            }
                        }
                        (outcome, noted)
                    }));
                    let (handled, noted) = match ran {
                        Ok((outcome, noted)) => (outcome.zip(reply), noted),
                        Err(payload) => {
                            let panic = panic_text(&*payload);
                            let (s, handled) = recover(session, &panic, before, answered, reply)?;
                            session = s;
                            (handled, Vec::new())
                        }
                    };
                    // Published after every change and every refusal; a retry changed nothing.
                    if !matches!(&handled, Some((Ok(a), _)) if a.repeated) {
                        version += 1;
                        publish.send_replace(Snapshot {
                            version,
                            view: Arc::new(View::of(&session)),
                        });
                    }
                    if let Some((mut outcome, reply)) = handled {
                        if let Ok(applied) = &mut outcome
                            && !applied.repeated
                        {
                            applied.warnings.extend(session.take_warnings());
                            applied.warnings.extend(noted);
                        }
                        // A client that went away does not undo what was applied.
                        reply(outcome);
                    }
                }
                Some(session)
            })?;
        Ok(Worker {
            tx: Mutex::new(Some(tx)),
            publish,
            thread: Mutex::new(Some(thread)),
            world,
        })
    }

    /// Queues a request; `reply` is called on the learner thread with its outcome, after
    /// the new snapshot is published. A worker shut down answers [`Refusal::Gone`] at once.
    pub fn send(&self, request: Request, reply: impl FnOnce(Outcome) + Send + 'static) {
        let reply: Reply = Box::new(reply);
        let queued = match self.tx.lock() {
            Ok(tx) => match tx.as_ref() {
                Some(tx) => tx.send((request, reply)).map_err(|e| e.0.1),
                None => Err(reply),
            },
            Err(_) => Err(reply),
        };
        if let Err(reply) = queued {
            reply(Err(Refusal::Gone));
        }
    }

    /// Sends a request and waits (asynchronously) for its outcome.
    pub async fn submit(&self, request: Request) -> Outcome {
        let (tx, rx) = oneshot::channel();
        self.send(request, move |outcome| {
            let _ = tx.send(outcome);
        });
        rx.await.unwrap_or(Err(Refusal::Gone))
    }

    /// The state as last published.
    pub fn snapshot(&self) -> Snapshot {
        self.publish.borrow().clone()
    }

    /// A receiver that wakes on every change (Server-Sent Events, a second view).
    pub fn subscribe(&self) -> watch::Receiver<Snapshot> {
        self.publish.subscribe()
    }

    pub fn world(&self) -> &Arc<World> {
        &self.world
    }

    /// Lets the thread finish the requests already queued (each acknowledged label is in
    /// the log before its reply), joins it and gives the session back; the session's lock
    /// goes with it when dropped. Later requests are answered [`Refusal::Gone`].
    pub fn shutdown(&self) -> Option<Session> {
        if let Ok(mut tx) = self.tx.lock() {
            tx.take();
        }
        let handle = self.thread.lock().ok().and_then(|mut t| t.take());
        handle.and_then(|h| h.join().ok().flatten())
    }

    /// The learner thread has ended (its session could not be reopened after a panic):
    /// every request is answered [`Refusal::Gone`], and a server opens the session again.
    pub fn is_stopped(&self) -> bool {
        self.thread
            .lock()
            .map(|t| t.as_ref().is_none_or(JoinHandle::is_finished))
            .unwrap_or(true)
    }
}

fn apply(session: &mut Session, request: Request) -> Outcome {
    if let Some(me) = &request.only
        && let Some(owner) = session.changes_whose(&request.command)
        && &owner != me
    {
        let said = match request.command {
            Command::Undo { .. } => format!(
                "the last answer is {owner}'s, and {me} may take back only their own (their \
                 earlier answers can be changed in the history; a reviewer may change anyone's)"
            ),
            _ => format!(
                "that answer is {owner}'s: {me} may change only their own (a reviewer may \
                 change anyone's)"
            ),
        };
        return Err(Refusal::NotYours(said));
    }
    match session.apply_from(request.command.clone(), request.client.clone()) {
        Ok(event) => {
            let event = event.clone();
            Ok(Applied {
                event,
                repeated: false,
                warnings: Vec::new(),
            })
        }
        Err(e) => {
            let seq = request.command.seq();
            // A retry: the same client already had exactly this applied.
            if request.client.is_some()
                && let Some(event) = session.events().iter().find(|e| e.seq == seq)
                && event.client == request.client
                && request.command.matches(event)
            {
                return Ok(Applied {
                    event: event.clone(),
                    repeated: true,
                    warnings: Vec::new(),
                });
            }
            Err(match e {
                SessionError::StaleEpisode { .. }
                | SessionError::StaleUndo { .. }
                | SessionError::AlreadyAnswered { .. } => Refusal::Stale {
                    message: e.to_string(),
                    pending: session.pending().map(|p| p.episode.clone()),
                    next_seq: session.next_seq(),
                },
                SessionError::SessionFinished { .. } => Refusal::Finished(e.to_string()),
                // Nothing is pending for a person yet: the client is shown the state as it
                // is (the predictor at work) and answers when its next episode comes.
                SessionError::PredictorBusy { .. } => Refusal::Stale {
                    message: e.to_string(),
                    pending: None,
                    next_seq: session.next_seq(),
                },
                SessionError::NothingToUndo => Refusal::NothingToUndo,
                SessionError::NotAnAnswer(_) => Refusal::NotAnAnswer(e.to_string()),
                SessionError::BadSetting(_) | SessionError::BadComment(_) => {
                    Refusal::Bad(e.to_string())
                }
                other if other.is_disk_full() => Refusal::NoSpace(other.to_string()),
                other => Refusal::Failed(other.to_string()),
            })
        }
    }
}
