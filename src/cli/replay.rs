//! `feedtta replay` and `feedtta export`: a recorded session re-executed and checked, and its
//! labels written as a feedback dataset.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

use super::args::{UsageError, classify, write_json};
use feedtta::session::{self, ExportFormat, SessionFiles};

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The session directory (sessions/NAME).
    pub dir: PathBuf,
    #[command(flatten)]
    pub rerun: super::rerun::RerunArgs,
    /// Also write the replay report as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The session directory (sessions/NAME).
    pub dir: PathBuf,
    /// jsonl or csv.
    #[arg(long, default_value = "jsonl")]
    pub format: String,
    /// Output file (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn replay(a: &ReplayArgs) -> anyhow::Result<()> {
    a.rerun.check()?;
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("  {bar:40} {pos}/{len} events  eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    // The world is only known once the session is read; the recording starts on the first
    // event.
    let mut rec: Option<super::rerun::Rec> = None;
    let mut rec_error = None;
    let mut on_event = |world: &feedtta::world::World, e: &feedtta::session::Event| {
        if !a.rerun.wanted() || rec_error.is_some() {
            return;
        }
        if rec.is_none() {
            match super::rerun::Rec::start(&a.rerun, std::sync::Arc::new(world.clone())) {
                Ok(r) => {
                    r.close_on_ctrl_c();
                    rec = Some(r);
                }
                Err(e) => {
                    rec_error = Some(e);
                    return;
                }
            }
        }
        if let Some(w) = rec.as_mut().and_then(|r| r.event_waiting(world, e)) {
            eprintln!("warning: {w}");
        }
    };
    let report = session::replay(
        &a.dir,
        &mut |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
        Some(&mut on_event),
    );
    bar.finish_and_clear();
    if let Some(e) = rec_error {
        return Err(e);
    }
    if let Some(r) = rec {
        r.finish()?;
    }
    let report = report.map_err(classify)?;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    // The kinds of event beyond answers and undos, named only when the log has them.
    let more: String = [
        (report.relabels, "relabels"),
        (report.rewinds, "reverts, retracts, reapplies and resumes"),
        (report.votes, "votes"),
    ]
    .iter()
    .filter(|(n, _)| *n > 0)
    .map(|(n, what)| format!(", {n} {what}"))
    .collect();
    println!(
        "replayed {}: {} events ({} answers, {} undos{more}); every trajectory and parameter \
         digest matches; final parameters {} ({:.2} s)",
        a.dir.display(),
        report.events,
        report.answers,
        report.undos,
        report.final_params_digest,
        report.seconds
    );
    if let Some(p) = &a.json {
        write_json(p, &report)?;
    }
    Ok(())
}

pub fn export(a: &ExportArgs) -> anyhow::Result<()> {
    let format: ExportFormat = a.format.parse().map_err(UsageError)?;
    let files = SessionFiles::read(&a.dir).map_err(classify)?;
    let n = match &a.out {
        Some(path) => {
            let mut buf = Vec::new();
            let n = session::export(&files, format, true, &mut buf)?;
            feedtta::policy::checkpoint::write_atomic(path, &buf)?;
            eprintln!("wrote {n} labelled episodes to {}", path.display());
            n
        }
        None => {
            let stdout = std::io::stdout();
            let mut lock = stdout.lock();
            let n = session::export(&files, format, true, &mut lock)?;
            lock.flush()?;
            n
        }
    };
    let _ = n;
    Ok(())
}
