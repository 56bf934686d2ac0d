//! `feedtta annotate` (and a bare `feedtta`): the terminal annotator. Opens or creates the
//! session, moves it to the learner thread, and runs the event loop: keys, resizes and
//! learner replies come in on one channel; the screen is redrawn after each of them only.

use std::io::IsTerminal;
use std::sync::mpsc;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use ratatui::crossterm::event::{self, Event};

use super::args::SessionsDir;
use super::args::{NewSessionArgs, UsageError, load_policy, load_shared_world};
use feedtta::session::{self, Session, SessionError};
use feedtta::session::{Outcome, Refusal, Worker};
use feedtta::tui::{App, KeyMap, Outgoing, Reply, ui};

#[derive(Debug, Clone, Args)]
pub struct AnnotateArgs {
    /// Session to open, created with the settings below if it does not exist.
    #[arg(long, default_value = "default")]
    pub session: String,
    #[command(flatten)]
    pub dir: SessionsDir,
    #[command(flatten)]
    pub new: NewSessionArgs,
    /// Name recorded with each label [default: $USER, else $LOGNAME, else `annotator`].
    #[arg(long)]
    pub annotator: Option<String>,
    #[command(flatten)]
    pub rerun: super::rerun::RerunArgs,
}

impl AnnotateArgs {
    /// What a bare `feedtta` runs: the default session on the default world.
    pub fn defaults() -> AnnotateArgs {
        use clap::Parser;
        #[derive(Parser)]
        struct Wrapper {
            #[command(flatten)]
            args: AnnotateArgs,
        }
        Wrapper::parse_from(["feedtta"]).args
    }
}

enum AppEvent {
    Input(Event),
    /// Boxed: an outcome carries its event, far larger than a key.
    Worker(Box<Outcome>),
}

/// How long a step shows while a trajectory plays.
const PLAY_STEP: Duration = Duration::from_millis(450);

pub fn annotate(a: &AnnotateArgs) -> anyhow::Result<()> {
    if !std::io::stdout().is_terminal() {
        return Err(UsageError(
            "feedtta annotate draws on a terminal, and standard output is not one; \
             to label without a screen use `feedtta session new NAME --script FILE`"
                .into(),
        )
        .into());
    }
    let keys = KeyMap::load().map_err(|e| UsageError(e.to_string()))?;
    session::validate_name(&a.session).map_err(|e| UsageError(e.to_string()))?;
    let dir = a.dir.resolve(&a.session);
    let session = if dir.join(session::CONFIG_FILE).exists() {
        println!("opening session {} ({})", a.session, dir.display());
        Session::open(&dir).map_err(|e| match e {
            SessionError::Locked { .. } => UsageError(e.to_string()).into(),
            e => anyhow::Error::from(e),
        })?
    } else {
        let settings = a.new.settings();
        settings.check().map_err(|e| UsageError(e.to_string()))?;
        let world = load_shared_world(&settings.world)?;
        let (_, _, _, policy) = load_policy(&world, &settings.world, a.new.policy.as_deref())?;
        println!("creating session {} ({})", a.session, dir.display());
        let session = Session::create(&dir, &settings.build(policy)?)?;
        drop(world);
        session
    };
    for w in &session.resume_info().warnings {
        eprintln!("warning: {w}");
    }
    // Every event names who answered: `--annotator`, else the login name, else
    // `annotator` (never none, which reads as null in the log).
    let annotator = match &a.annotator {
        Some(name) => {
            session::validate_label("--annotator", name).map_err(|e| UsageError(e.to_string()))?;
            name.clone()
        }
        None => ["USER", "LOGNAME"]
            .iter()
            .filter_map(|v| std::env::var(v).ok())
            .find(|n| !n.is_empty() && session::validate_label("--annotator", n).is_ok())
            .unwrap_or_else(|| "annotator".to_string()),
    };
    let annotator = Some(annotator);
    let truecolor =
        std::env::var("COLORTERM").is_ok_and(|c| c.contains("truecolor") || c.contains("24bit"));
    let mut app = App::new(session.world().clone(), keys, annotator, truecolor);
    // The help's resume line names the folder too (a new user's `--sessions` was left out).
    app.resume = dir.parent().filter(|d| !d.as_os_str().is_empty()).map(|d| {
        format!(
            "feedtta annotate --sessions {} --session {}",
            d.display(),
            a.session
        )
    });
    let name = session.config().name.clone();
    let (tx, rx) = mpsc::channel::<AppEvent>();
    // The recording is fed from the learner thread, after each event is safe in the log.
    let mut rec = super::rerun::Rec::start(&a.rerun, session.world().clone())?;
    let observer: feedtta::session::Observer =
        Box::new(move |s, e| rec.event(s.world(), e, s.truth_hidden()));
    let worker = Worker::spawn(session, Some(observer)).context("starting the learner thread")?;
    app.on_reply(Reply::View(Box::new((*worker.snapshot().view).clone())));
    // Blocking reads on their own thread, so the loop waits on one channel for everything.
    let input = tx.clone();
    std::thread::Builder::new()
        .name("feedtta-input".into())
        .spawn(move || {
            while let Ok(ev) = event::read() {
                if input.send(AppEvent::Input(ev)).is_err() {
                    break;
                }
            }
        })
        .context("starting the input thread")?;
    let mut terminal = ratatui::try_init().context("setting up the terminal")?;
    let result = run_loop(&mut terminal, &mut app, &worker, &tx, &rx);
    ratatui::restore();
    // Finishes what was sent: every label the screen acknowledged is in the log.
    let session = worker.shutdown();
    result?;
    if let Some(s) = session {
        let (done, total) = s.progress();
        println!(
            "session {name}: {done} / {total} answered, {} events in {}; `feedtta annotate --session {name}` continues",
            s.events().len(),
            s.dir().join(session::EVENTS_FILE).display()
        );
    }
    if let Some(p) = &a.rerun.rerun {
        println!("rerun recording: {}", p.display());
    }
    Ok(())
}

fn run_loop(
    terminal: &mut ratatui::DefaultTerminal,
    app: &mut App,
    worker: &Worker,
    tx: &mpsc::Sender<AppEvent>,
    rx: &mpsc::Receiver<AppEvent>,
) -> anyhow::Result<()> {
    loop {
        terminal.draw(|f| ui::draw(f, app))?;
        let ev = if app.playing() {
            match rx.recv_timeout(PLAY_STEP) {
                Ok(ev) => Some(ev),
                Err(mpsc::RecvTimeoutError::Timeout) => None,
                Err(mpsc::RecvTimeoutError::Disconnected) => return Ok(()),
            }
        } else {
            match rx.recv() {
                Ok(ev) => Some(ev),
                Err(_) => return Ok(()),
            }
        };
        match ev {
            None => app.on_tick(),
            // The snapshot is published before the outcome is sent, so it is at least as new.
            Some(AppEvent::Worker(outcome)) => {
                anyhow::ensure!(
                    !matches!(*outcome, Err(Refusal::Gone)),
                    "the learner thread stopped (its last message said why); every answer it \
                     acknowledged is in the log, and `feedtta annotate --session {}` reopens it",
                    worker.snapshot().view.session
                );
                app.on_reply(Reply::new(&outcome, (*worker.snapshot().view).clone()))
            }
            Some(AppEvent::Input(Event::Key(key))) => match app.on_key(key) {
                Some(Outgoing::Quit) => return Ok(()),
                Some(Outgoing::Command(c)) => {
                    let tx = tx.clone();
                    worker.send(c.into(), move |outcome| {
                        let _ = tx.send(AppEvent::Worker(Box::new(outcome)));
                    });
                }
                None => {}
            },
            // Resizes (and anything else) just redraw.
            Some(AppEvent::Input(_)) => {}
        }
    }
}
