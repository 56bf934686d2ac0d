//! `feedtta serve`: the browser annotator.

use std::io::Read;
use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use std::time::Duration;

use feedtta::learn::base::{
    BaseError, BaseSettings, Trainings, base_policy_path, train_base_until,
};
use feedtta::web::ServeOptions;
use feedtta::web::listen::{Budget, Limits};

use super::args::SessionsDir;
use super::args::{TrainingPrinter, UsageError, load_world};

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address to listen on. Loopback by default; any other address needs a token, which is
    /// generated (and printed) unless --token gives one.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    #[command(flatten)]
    pub dir: SessionsDir,
    /// The admin's access token (default: a random one, printed with the URL). People get
    /// keys of their own with roles: `feedtta user add NAME --role annotator|reviewer|admin`
    /// (kept in SESSIONS/.people.json, read again whenever it changes).
    #[arg(long, env = "FEEDTTA_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// World the creation form offers first.
    #[arg(long, default_value = "synth")]
    pub world: String,
    /// Folder real-scan worlds (`r2r:DIR`, `reverie:DIR`) and further policies may be read
    /// from on a request's behalf; without it the server offers synthetic worlds and the
    /// policies of its sessions directory and cache only.
    #[arg(long, value_name = "DIR")]
    pub data_dir: Option<PathBuf>,
    /// Never train a base policy on a request (a world without a cached one is refused;
    /// `feedtta pretrain --world W` caches it).
    #[arg(long)]
    pub no_train: bool,
    /// Close a session after this many seconds without a request, releasing its lock (0:
    /// keep every session open until the server stops).
    #[arg(long, default_value_t = 600, value_name = "SECONDS")]
    pub idle_close: u64,
    /// Connections served at once (also bounded by the open-file limit, after the open
    /// sessions' files).
    #[arg(long, default_value_t = 512)]
    pub max_connections: usize,
    /// Of those, connections that have not yet made a request with a key or the token; beyond it the
    /// oldest of them is closed (default: a quarter of --max-connections).
    #[arg(long, value_name = "N")]
    pub max_unproven: Option<usize>,
    /// Sessions open at once (each holds 2 files; also bounded by the open-file limit).
    /// Opening or creating one more is answered 503 until one closes (see --idle-close).
    #[arg(long, default_value_t = 256)]
    pub max_open_sessions: usize,
    /// Sessions created (or branched) per minute; more are answered 429.
    #[arg(long, default_value_t = 60, value_name = "N")]
    pub creates_per_minute: usize,
    /// Relabels, retracts and reapplies per session per minute (each re-makes every later
    /// answer); more are answered 429.
    #[arg(long, default_value_t = 30, value_name = "N")]
    pub relabels_per_minute: usize,
    /// Worlds whose base policy may wait to be trained (one trains at a time); a request
    /// for one more is answered 503.
    #[arg(long, default_value_t = 4, value_name = "N")]
    pub max_trainings_queued: usize,
    /// Live-refresh streams open at once; more are refused (pages work without them)
    /// [default: 128, or half the connections when the open-file limit allows fewer].
    #[arg(long, value_name = "N")]
    pub max_streams: Option<usize>,
    /// Seconds a client may take to send a request's headers, and again its body.
    #[arg(long, default_value_t = 10, value_name = "SECONDS")]
    pub header_timeout: u64,
    /// Seconds a kept-alive connection may stay idle between requests (more than 15, the
    /// live-refresh stream's heartbeat).
    #[arg(long, default_value_t = 60, value_name = "SECONDS")]
    pub idle_timeout: u64,
    /// Record every session the server opens: `--rerun FILE.rrd` writes one recording per
    /// session, `FILE-<session>.rrd`; `--rerun-connect` streams each to a running viewer.
    #[command(flatten)]
    pub rerun: super::rerun::RerunArgs,
}

/// The recording file of one session under `--rerun FILE.rrd`: `FILE-<session>.rrd`.
fn recording_path(template: &std::path::Path, session: &str) -> PathBuf {
    let stem = template
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "feedtta".into());
    template.with_file_name(format!("{stem}-{session}.rrd"))
}

/// 128 random bits from the operating system, as hex: the token when none is given.
fn generate_token() -> anyhow::Result<String> {
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .context("reading /dev/urandom for a token (or give --token)")?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Ctrl-C or SIGTERM (what systemd and container runtimes send): both stop the server the
/// same graceful way.
async fn stop_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

pub fn serve(a: &ServeArgs) -> anyhow::Result<()> {
    // The form's default world is read by the one parser too: a typo is said now, not at
    // the first creation.
    feedtta::world::spec::WorldSpec::parse(&a.world)
        .map_err(|e| UsageError(format!("--world: {e}")))?;
    let token = match &a.token {
        Some(t) => {
            anyhow::ensure!(
                t.len() >= 16 && t.chars().all(|c| c.is_ascii_graphic() && c != ';'),
                UsageError("--token: at least 16 printable characters, no `;`".into())
            );
            t.clone()
        }
        None => generate_token()?,
    };
    let root = a.dir.root();
    std::fs::create_dir_all(&root).with_context(|| format!("creating {}", root.display()))?;
    // What creations and branches cut short (kill -9, a full disk) left: no name stays
    // half-taken.
    for line in feedtta::session::set_aside_half_made(&root)? {
        println!("{line}");
    }
    match feedtta::people::Roster::load(&root) {
        Ok(r) if r.people().is_empty() => {}
        Ok(r) => println!(
            "{} people with keys on the roster (`feedtta user list --sessions {}`)",
            r.people().len(),
            root.display()
        ),
        Err(e) => eprintln!("warning: {e}; no person's key is accepted until it is fixed"),
    }
    // One training at a time (it takes both cores), shared by every request waiting for
    // that world, and at most --max-trainings-queued worlds waiting.
    let trainings = std::sync::Arc::new(Trainings::bounded(1, a.max_trainings_queued));
    let allow_training = !a.no_train;
    let trainer = std::sync::Arc::clone(&trainings);
    let resolver: Box<feedtta::web::PolicyResolver> = Box::new(move |world, policy, gone| {
        use feedtta::learn::base::TrainingRefused;
        use feedtta::web::Unresolved;
        if let Some(p) = policy {
            return Ok(PathBuf::from(p));
        }
        let path = base_policy_path(world);
        if !path.exists() && !allow_training {
            return Err(Unresolved::Refused(format!(
                "no cached base policy for {world}, and this server does not train one (`feedtta pretrain --world {world}` caches it)"
            )));
        }
        trainer.once(&path, std::sync::Arc::clone(gone), |stop| {
            let refused = |e: anyhow::Error| Unresolved::Refused(format!("{e:#}"));
            let w = load_world(world).map_err(refused)?;
            println!("no cached base policy for {world}: training it for a request");
            // Trained and cached only: the session being created loads its copy.
            let mut printer = TrainingPrinter::new(world);
            let settings = BaseSettings::default();
            match train_base_until(&w, world, &settings, &path, &mut |t| printer.show(t), stop) {
                Ok(()) => Ok(()),
                Err(BaseError::Cancelled) => {
                    println!(
                        "training for {world} stopped: nobody waits for it any more, or the server is stopping"
                    );
                    Err(TrainingRefused::Cancelled.into())
                }
                Err(e) => Err(refused(e.into())),
            }
        })?;
        Ok(path)
    });
    a.rerun.check()?;
    let observer: Option<Box<feedtta::web::ObserverFactory>> = a.rerun.wanted().then(|| {
        let rerun = a.rerun.clone();
        // A session closed while idle and opened again records to a new file, so the first
        // recording is not overwritten: FILE-<session>.rrd, then FILE-<session>-2.rrd, ...
        let opened = std::sync::Mutex::new(std::collections::HashMap::<String, usize>::new());
        let factory: Box<feedtta::web::ObserverFactory> = Box::new(move |session| {
            let name = &session.config().name;
            let n = {
                let mut opened = opened.lock().unwrap_or_else(|p| p.into_inner());
                let n = opened.entry(name.clone()).or_insert(0);
                *n += 1;
                *n
            };
            let file = match n {
                1 => name.clone(),
                n => format!("{name}-{n}"),
            };
            let args = super::rerun::RerunArgs {
                rerun: rerun.rerun.as_deref().map(|t| recording_path(t, &file)),
                rerun_connect: rerun.rerun_connect.clone(),
            };
            match super::rerun::Rec::start(&args, std::sync::Arc::clone(session.world())) {
                Ok(mut rec) => {
                    if let Some(p) = &args.rerun {
                        println!("session {name}: recording to {}", p.display());
                    }
                    let observer: feedtta::session::Observer =
                        Box::new(move |s, e| rec.event(s.world(), e, s.truth_hidden()));
                    Some(observer)
                }
                Err(e) => {
                    eprintln!("session {name}: no recording: {e:#}");
                    None
                }
            }
        });
        factory
    });
    let budget = Budget::here(a.max_connections, a.max_open_sessions);
    let options = ServeOptions {
        data_dir: a.data_dir.clone(),
        allow_training,
        idle_close: (a.idle_close > 0).then(|| Duration::from_secs(a.idle_close)),
        limits: Limits {
            max_connections: budget.connections,
            max_unproven: a
                .max_unproven
                .unwrap_or_else(|| Limits::unproven_for(budget.connections))
                .clamp(1, budget.connections.saturating_sub(1).max(1)),
            head_timeout: Duration::from_secs(a.header_timeout.max(1)),
            idle_timeout: Duration::from_secs(a.idle_timeout.max(16)),
        },
        max_streams: a
            .max_streams
            .unwrap_or_else(|| 128.min(budget.connections / 2)),
        max_open_sessions: budget.open_sessions,
        creates_per_minute: a.creates_per_minute.max(1),
        relabels_per_minute: a.relabels_per_minute.max(1),
    };
    anyhow::ensure!(
        options.max_streams < options.limits.max_connections,
        UsageError(format!(
            "--max-streams ({}) must leave connections for requests (at most {} here)",
            options.max_streams, options.limits.max_connections
        ))
    );
    let state = feedtta::web::AppState::with_options(
        root.clone(),
        token.clone(),
        a.world.clone(),
        resolver,
        observer,
        options.clone(),
    );
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(a.addr)
            .await
            .with_context(|| format!("binding {}", a.addr))?;
        let addr = listener.local_addr()?;
        println!("feedtta serving {} on http://{addr}/", root.display());
        println!("open: http://{addr}/?token={token}");
        if !addr.ip().is_loopback() {
            println!("listening beyond this machine: every request needs the token above");
        }
        println!("Ctrl-C (or SIGTERM) stops the server (answers in flight are finished first)");
        if let Some(idle) = options.idle_close {
            let reaper = std::sync::Arc::clone(&state);
            tokio::spawn(async move {
                let every = (idle / 4).clamp(Duration::from_millis(100), Duration::from_secs(30));
                loop {
                    tokio::time::sleep(every).await;
                    let hub = std::sync::Arc::clone(&reaper);
                    // Closing drains a session's queue and joins its thread: off the runtime.
                    let _ = tokio::task::spawn_blocking(move || hub.hub.close_idle(idle)).await;
                }
            });
        }
        feedtta::web::serve(listener, std::sync::Arc::clone(&state), async move {
            stop_signal().await;
            println!("stopping: finishing requests in flight");
            // A training in progress stops at its next batch rather than hold the exit.
            trainings.stop();
        })
        .await
        .context("serving")?;
        anyhow::Ok(())
    })?;
    // Every queued command is applied (and fsync'd) before the sessions close.
    state.hub.close_all();
    println!("stopped; every acknowledged label is on disk");
    Ok(())
}
