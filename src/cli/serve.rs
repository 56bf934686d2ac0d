//! `feedtta serve`: the browser annotator.

use std::io::Read;
use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::args::SessionsDir;
use super::args::{UsageError, load_policy, load_world};

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address to listen on. Loopback by default; any other address needs a token, which is
    /// generated (and printed) unless --token gives one.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    #[command(flatten)]
    pub dir: SessionsDir,
    /// Access token for every request (default: a random one, printed with the URL).
    #[arg(long, env = "FEEDTTA_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// World the creation form offers first.
    #[arg(long, default_value = "synth")]
    pub world: String,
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

pub fn serve(a: &ServeArgs) -> anyhow::Result<()> {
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
    let resolver: Box<feedtta::web::PolicyResolver> = Box::new(|world, policy| match policy {
        Some(p) => Ok(PathBuf::from(p)),
        None => {
            let w = load_world(world).map_err(|e| e.to_string())?;
            load_policy(&w, world, None)
                .map(|r| r.3)
                .map_err(|e| format!("{e:#}"))
        }
    });
    a.rerun.check()?;
    let observer: Option<Box<feedtta::web::ObserverFactory>> = a.rerun.wanted().then(|| {
        let rerun = a.rerun.clone();
        let factory: Box<feedtta::web::ObserverFactory> = Box::new(move |session| {
            let name = &session.config().name;
            let args = super::rerun::RerunArgs {
                rerun: rerun.rerun.as_deref().map(|t| recording_path(t, name)),
                rerun_connect: rerun.rerun_connect.clone(),
            };
            match super::rerun::Rec::start(&args, std::sync::Arc::clone(session.world())) {
                Ok(mut rec) => {
                    if let Some(p) = &args.rerun {
                        println!("session {name}: recording to {}", p.display());
                    }
                    let observer: feedtta::session::Observer =
                        Box::new(move |s, e| rec.event(s.world(), e));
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
    let state = feedtta::web::AppState::new(
        root.clone(),
        token.clone(),
        a.world.clone(),
        resolver,
        observer,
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
        println!("Ctrl-C stops the server (answers in flight are finished first)");
        let app = feedtta::web::router(std::sync::Arc::clone(&state));
        let stopper = std::sync::Arc::clone(&state);
        axum::serve(listener, app)
            .with_graceful_shutdown(async move {
                let _ = tokio::signal::ctrl_c().await;
                println!("stopping: finishing requests in flight");
                stopper.stop();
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
