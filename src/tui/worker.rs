//! The learner thread: it owns the session, applies commands one at a time (update, fsync'd
//! append, next rollout) and hands back a fresh [`View`], so the UI never waits on an update.

use std::sync::mpsc;
use std::thread::JoinHandle;

use super::view::View;
use crate::session::{Command, Event, Session};

/// Called on the learner thread after every applied event (a recording, say); a returned
/// message is shown to the annotator.
pub type Observer = Box<dyn FnMut(&Session, &Event) -> Option<String> + Send>;

pub enum Request {
    Apply(Command),
}

#[derive(Debug)]
pub enum Reply {
    /// The state after the session opened or a command was applied.
    View(Box<View>),
    /// A command was refused or failed; nothing changed. The view is current.
    Error { message: String, view: Box<View> },
}

pub struct Worker {
    tx: Option<mpsc::Sender<Request>>,
    handle: Option<JoinHandle<Session>>,
}

impl Worker {
    /// Moves `session` to its own thread. `notify` is called from that thread with the
    /// initial view and after every request.
    pub fn spawn(
        mut session: Session,
        mut observer: Option<Observer>,
        notify: impl Fn(Reply) + Send + 'static,
    ) -> std::io::Result<Worker> {
        let (tx, rx) = mpsc::channel::<Request>();
        let handle = std::thread::Builder::new()
            .name("feedtta-learner".into())
            .spawn(move || {
                notify(Reply::View(Box::new(View::of(&session))));
                for request in rx {
                    match request {
                        Request::Apply(command) => {
                            let reply = match session.apply(command) {
                                Ok(event) => {
                                    let event = event.clone();
                                    let mut warnings = session.take_warnings();
                                    if let Some(w) =
                                        observer.as_mut().and_then(|o| o(&session, &event))
                                    {
                                        warnings.push(w);
                                    }
                                    let view = Box::new(View::of(&session));
                                    match warnings.is_empty() {
                                        true => Reply::View(view),
                                        false => Reply::Error {
                                            message: warnings.join("; "),
                                            view,
                                        },
                                    }
                                }
                                Err(e) => Reply::Error {
                                    message: e.to_string(),
                                    view: Box::new(View::of(&session)),
                                },
                            };
                            notify(reply);
                        }
                    }
                }
                session
            })?;
        Ok(Worker {
            tx: Some(tx),
            handle: Some(handle),
        })
    }

    pub fn send(&self, request: Request) -> bool {
        self.tx.as_ref().is_some_and(|tx| tx.send(request).is_ok())
    }

    /// Lets the thread finish the requests already sent (so every acknowledged label is in
    /// the log) and gives the session back.
    pub fn shutdown(mut self) -> Option<Session> {
        self.tx.take();
        self.handle.take().and_then(|h| h.join().ok())
    }
}
