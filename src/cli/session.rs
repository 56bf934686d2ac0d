//! `feedtta session ...`, `feedtta replay` and `feedtta export`: the session engine from the
//! command line.

use feedtta::session::percent;
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, Subcommand};

use super::args::{NewSessionArgs, SessionsDir, UsageError, classify, load_policy, write_json};
use feedtta::session::{self, ScriptLine, Session, SessionError, SessionFiles, Summary};

#[derive(Debug, Args)]
pub struct SessionArgs {
    #[command(subcommand)]
    pub command: SessionCommand,
}

#[derive(Debug, Subcommand)]
pub enum SessionCommand {
    /// Create a session (and, with --script, drive it from a file of decisions).
    New(Box<NewArgs>),
    /// Drive an existing session from a script, continuing where its log stops.
    Run(RunArgs),
    /// List the sessions in the sessions directory.
    List(ListArgs),
    /// Progress, metrics so far, the annotator's agreement and the curves of a session.
    Show(ShowArgs),
    /// A new session from any point of another: its first EVENT events, re-executed and
    /// checked (the source is only read).
    Branch(BranchArgs),
    /// Back to the state after event EVENT, logged as an event (undo takes it back).
    Revert(RevertArgs),
    /// Withhold one annotator's answers from the learner: the learner is rebuilt as if they
    /// had skipped, their answers stay in the log (and so do their later ones, until reapply).
    Retract(RetractArgs),
    /// Apply a retracted annotator's answers again (the learner rebuilt with them).
    Reapply(RetractArgs),
}

#[derive(Debug, Args)]
pub struct BranchArgs {
    /// The session branched from (name or directory).
    pub src: String,
    /// How many of its events the branch starts with (0: none, the initial policy).
    #[arg(long, value_name = "EVENT")]
    pub at: usize,
    /// The new session's name (or directory).
    pub new: String,
    #[command(flatten)]
    pub dir: SessionsDir,
}

#[derive(Debug, Args)]
pub struct RevertArgs {
    /// Session name or directory.
    pub name: String,
    /// The event whose state the session goes back to (0: the start).
    #[arg(long, value_name = "EVENT")]
    pub to: u64,
    /// Who reverts (recorded with the event).
    #[arg(long, default_value = "cli")]
    pub by: String,
    #[command(flatten)]
    pub dir: SessionsDir,
}

#[derive(Debug, Args)]
pub struct RetractArgs {
    /// Session name or directory.
    pub name: String,
    /// The annotator whose answers are withheld (retract) or applied again (reapply).
    #[arg(long)]
    pub annotator: String,
    /// Who asks (recorded with the event).
    #[arg(long, default_value = "cli")]
    pub by: String,
    #[command(flatten)]
    pub dir: SessionsDir,
}

#[derive(Debug, Args)]
pub struct NewArgs {
    /// Session name (letters, digits, `-`, `_`, `.`): its directory under --sessions.
    pub name: String,
    #[command(flatten)]
    pub dir: SessionsDir,
    #[command(flatten)]
    pub new: NewSessionArgs,
    /// Label another agent's episodes: a results file in the R2R submission format
    /// (`[{"instr_id", "trajectory": [[viewpoint, heading, elevation], ...]}]`, REVERIE adds
    /// `predObjId`), shown in file order with the learner off.
    #[arg(long)]
    pub trajectories: Option<PathBuf>,
    #[command(flatten)]
    pub script: ScriptArgs,
}

#[derive(Debug, Clone, Args)]
pub struct ScriptArgs {
    /// File of decisions, one per line: success, fail, skip, unsure[:REASON], undo or gt (see
    /// `session run`).
    #[arg(long)]
    pub script: Option<PathBuf>,
    /// Annotator recorded for script lines that name none.
    #[arg(long, default_value = "script")]
    pub annotator: String,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Session name or directory.
    pub name: String,
    #[command(flatten)]
    pub dir: SessionsDir,
    #[command(flatten)]
    pub script: ScriptArgs,
}

#[derive(Debug, Args)]
pub struct ListArgs {
    #[command(flatten)]
    pub dir: SessionsDir,
    /// Also write the list as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct ShowArgs {
    /// Session name or directory.
    pub name: String,
    #[command(flatten)]
    pub dir: SessionsDir,
    /// Also write the summary (with every curve point) as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: &SessionArgs) -> anyhow::Result<()> {
    match &args.command {
        SessionCommand::New(a) => new(a),
        SessionCommand::Run(a) => {
            let dir = a.dir.resolve(&a.name);
            let mut s = Session::open(&dir).map_err(classify)?;
            report_open(&s);
            drive(&mut s, &a.script)
        }
        SessionCommand::List(a) => list(a),
        SessionCommand::Show(a) => show(a),
        SessionCommand::Branch(a) => branch(a),
        SessionCommand::Revert(a) => {
            let mut s = open_for(&a.dir, &a.name, &a.by)?;
            let command = session::Command::Revert {
                seq: s.next_seq(),
                to: a.to,
                annotator: Some(a.by.clone()),
            };
            rewind(
                &mut s,
                command,
                &format!("reverted to the state after event {}", a.to),
            )
        }
        SessionCommand::Retract(a) | SessionCommand::Reapply(a) => {
            let retract = matches!(args.command, SessionCommand::Retract(_));
            let mut s = open_for(&a.dir, &a.name, &a.by)?;
            session::validate_label("--annotator", &a.annotator)
                .map_err(|e| UsageError(e.to_string()))?;
            let (seq, subject, annotator) = (s.next_seq(), a.annotator.clone(), Some(a.by.clone()));
            let (command, done) = match retract {
                true => (
                    session::Command::Retract {
                        seq,
                        subject,
                        annotator,
                    },
                    format!("retracted {}'s answers", a.annotator),
                ),
                false => (
                    session::Command::Reapply {
                        seq,
                        subject,
                        annotator,
                    },
                    format!("applied {}'s answers again", a.annotator),
                ),
            };
            rewind(&mut s, command, &done)
        }
    }
}

/// Opens session `name` for a rewind issued by `by`.
fn open_for(dir: &SessionsDir, name: &str, by: &str) -> anyhow::Result<Session> {
    session::validate_label("--by", by).map_err(|e| UsageError(e.to_string()))?;
    let s = Session::open(&dir.resolve(name)).map_err(classify)?;
    report_open(&s);
    Ok(s)
}

/// Applies a revert, retract or reapply and says what it did.
fn rewind(s: &mut Session, command: session::Command, done: &str) -> anyhow::Result<()> {
    let e = s.apply(command).map_err(|e| match e {
        e @ SessionError::BadSetting(_) => UsageError(e.to_string()).into(),
        e => classify(e),
    })?;
    let (seq, remade) = (e.seq, e.redo.len());
    let (answered, total) = s.progress();
    println!(
        "event {seq}: {done}{}; {answered} of {total} episodes answered, parameters {}",
        if remade > 0 {
            format!(" ({remade} answers made again)")
        } else {
            String::new()
        },
        s.params_digest()
    );
    Ok(())
}

fn branch(a: &BranchArgs) -> anyhow::Result<()> {
    let src = a.dir.resolve(&a.src);
    if !src.join(session::CONFIG_FILE).exists() {
        return Err(classify(SessionError::NotFound(src)));
    }
    let dir = a.dir.resolve(&a.new);
    let s = Session::branch(&src, a.at, &dir).map_err(|e| match e {
        e @ SessionError::BadSetting(_) => UsageError(e.to_string()).into(),
        e => classify(e),
    })?;
    println!(
        "branched {} at event {} into {}: parameters {}",
        a.src,
        a.at,
        dir.display(),
        s.params_digest()
    );
    Ok(())
}

fn new(a: &NewArgs) -> anyhow::Result<()> {
    session::validate_name(&a.name).map_err(classify)?;
    let settings = feedtta::session::NewSessionSettings {
        trajectories: a.trajectories.clone(),
        ..a.new.settings()
    };
    settings.check().map_err(|e| UsageError(e.to_string()))?;
    // Check the script and its annotator first: a bad one should not leave a new empty
    // session behind.
    session::validate_label("--annotator", &a.script.annotator)
        .map_err(|e| UsageError(e.to_string()))?;
    let script = a
        .script
        .script
        .as_deref()
        .map(session::read_script)
        .transpose()
        .map_err(classify)?;
    let dir = a.dir.resolve(&a.name);
    if dir.join(session::CONFIG_FILE).exists() {
        return Err(classify(SessionError::Exists(dir)));
    }
    // Held until the session exists, which then shares it instead of building it again.
    let world = super::args::load_shared_world(&settings.world)?;
    let policy = match (&a.trajectories, &a.new.policy) {
        // Another agent's episodes need no policy of ours: nothing is rolled out or learned,
        // so an untrained one stands in rather than training a base policy for nothing.
        (Some(_), None) => feedtta::learn::base::untrained_policy()?,
        _ => load_policy(&world, &settings.world, a.new.policy.as_deref())?.3,
    };
    let mut s = Session::create(&dir, &settings.build(policy)?).map_err(classify)?;
    let c = s.config();
    println!(
        "created session {} in {}: {} {} ({} episodes), {} from {} (digest {}), seed {}",
        c.name,
        dir.display(),
        c.world,
        c.split,
        c.episodes,
        c.learner.describe(),
        c.policy.source,
        c.policy.digest,
        c.seed
    );
    match script {
        Some(lines) => run_lines(&mut s, &lines, &a.script.annotator),
        None => Ok(()),
    }
}

fn report_open(s: &Session) {
    let r = s.resume_info();
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    let from = r.checkpoint.map_or("the initial policy".to_string(), |c| {
        format!("the checkpoint after event {c}")
    });
    println!(
        "opened session {}: {} events, state rebuilt from {from} plus {} re-executed answers in {:.1} ms; parameters {}",
        s.config().name,
        r.events,
        r.reexecuted,
        r.millis,
        s.params_digest()
    );
}

fn drive(s: &mut Session, script: &ScriptArgs) -> anyhow::Result<()> {
    let Some(path) = &script.script else {
        return Err(UsageError(
            "give --script FILE (the terminal annotator is `feedtta annotate`)".into(),
        )
        .into());
    };
    let lines = session::read_script(path).map_err(classify)?;
    run_lines(s, &lines, &script.annotator)
}

/// Applies the script's lines past the session's current events, after checking that the
/// events there agree with the lines before. Prints the per-command latency.
fn run_lines(s: &mut Session, lines: &[ScriptLine], annotator: &str) -> anyhow::Result<()> {
    session::validate_label("--annotator", annotator).map_err(|e| UsageError(e.to_string()))?;
    // The predictor's events are the session's own: a line stands for a person's event.
    let done = s.events().iter().filter(|e| !e.is_auto()).count();
    for (line, event) in lines.iter().zip(s.events().iter().filter(|e| !e.is_auto())) {
        if !line.decision.matches(event) {
            return Err(UsageError(format!(
                "script line {} says {:?}, but event {} of the session is {:?}: not the script \
                 this session was driven by",
                line.line, line.decision, event.seq, event.action
            ))
            .into());
        }
    }
    if done > lines.len() {
        return Err(UsageError(format!(
            "the session has {done} events from people, the script only {} decisions",
            lines.len()
        ))
        .into());
    }
    let todo = &lines[done..];
    if done > 0 {
        println!("skipping the first {done} script lines: already in the log");
    }
    let bar = indicatif::ProgressBar::new(todo.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("  {bar:40} {pos}/{len} decisions  eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut micros = Vec::with_capacity(todo.len());
    for line in todo {
        let who = line
            .annotator
            .clone()
            .unwrap_or_else(|| annotator.to_string());
        let command = s.command_for(line.decision, Some(who)).ok_or_else(|| {
            UsageError(format!(
                "script line {}: the session is finished ({} episodes answered)",
                line.line,
                s.progress().1
            ))
        })?;
        let t0 = Instant::now();
        s.apply(command)
            .map_err(|e| anyhow::anyhow!("script line {}: {e}", line.line))?;
        micros.push(t0.elapsed().as_secs_f64() * 1e6);
        for w in s.take_warnings() {
            bar.suspend(|| eprintln!("warning: {w}"));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    if !micros.is_empty() {
        micros.sort_by(f64::total_cmp);
        let q = |f: f64| micros[((micros.len() - 1) as f64 * f).round() as usize] / 1e3;
        println!(
            "applied {} commands: {:.2} ms median, {:.2} ms p99, {:.2} ms max per command \
             (update + fsync'd append + next episode rolled out)",
            micros.len(),
            q(0.5),
            q(0.99),
            q(1.0)
        );
    }
    print_summary(&s.summary(), s.dir());
    println!("parameters {}", s.params_digest());
    Ok(())
}

fn pct(x: Option<f64>) -> String {
    percent(x, "-", "")
}

fn print_summary(sm: &Summary, dir: &Path) {
    println!(
        "session {} ({} {}, {}) in {}",
        sm.name,
        sm.world,
        sm.split,
        sm.learner,
        dir.display()
    );
    println!(
        "  progress        {} / {} answered ({} labelled: {} success, {} fail; {} skipped), {} events, {} undos",
        sm.answered,
        sm.episodes,
        sm.labelled,
        sm.labelled_success,
        sm.labelled - sm.labelled_success,
        sm.skipped,
        sm.events,
        sm.undos
    );
    println!("  feedback SR     {} %", pct(sm.feedback_sr));
    if sm.truth_hidden {
        println!(
            "  ground truth    shown once every episode is answered (the session was created without --show-truth)"
        );
    }
    if let (Some(m), Some(b)) = (&sm.metrics, &sm.base_metrics) {
        println!(
            "  ground truth    SR {:.1} (base {:.1}), SPL {:.1} (base {:.1}), NE {:.2} m, TL {:.2} m",
            m.sr, b.sr, m.spl, b.spl, m.ne, m.tl
        );
    }
    if let Some(r) = &sm.rates {
        println!(
            "  adaptation      ASR {}  PSR {}  CSR {}",
            pct(r.asr),
            pct(r.psr),
            pct(r.csr)
        );
    }
    if let Some(a) = &sm.annotator {
        let line = |x: &session::Agreement| {
            format!(
                "accuracy {} %, precision {} %, recall {} % over {} labels",
                pct(x.accuracy),
                pct(x.precision),
                pct(x.recall),
                x.labels
            )
        };
        println!("  annotator       {}", line(&a.overall));
        println!("    last 50       {}", line(&a.last_50));
    }
    if let Some(h) = &sm.health {
        println!("  plasticity      {}", h.line());
    }
    if let Some(a) = &sm.agreement {
        println!("  agreement       {}", a.line());
    }
    for (i, m) in sm.annotators.iter().enumerate() {
        let what = if i == 0 { "annotators" } else { "" };
        println!("  {what:<14}{}", m.line());
    }
    for (what, text) in sm.predictor_lines() {
        let indent = if what == "reliability" { "    " } else { "  " };
        println!("{indent}{what:<width$}{text}", width = 16 - indent.len());
    }
    for (i, line) in sm.house_lines().iter().enumerate() {
        let what = if i == 0 { "k-th in house" } else { "" };
        println!("  {what:<14}{line}");
    }
    if let Some(u) = sm.update_us_median {
        println!(
            "  updates         {u:.0} us median, last {} us",
            sm.last_update_us.map_or("-".into(), |x| format!("{x:.0}"))
        );
    }
    let c = &sm.curves;
    let n = c.curves.weight_l1.len();
    if n > 0 {
        let predicted = sm.predicted > 0;
        println!(
            "  curves          answer  feedback SR{}  SR (gt)  base SR  weight L1",
            if predicted { "  predictor SR" } else { "" }
        );
        let step = n.div_ceil(10).max(1);
        let mut shown: Vec<usize> = (step - 1..n).step_by(step).collect();
        if shown.last() != Some(&(n - 1)) {
            shown.push(n - 1);
        }
        for i in shown {
            let by_predictor = match predicted {
                true => format!("  {:>12}", pct(c.cumulative_predictor_sr[i])),
                false => String::new(),
            };
            println!(
                "                  {:>6}  {:>11}{by_predictor}  {:>7}  {:>7}  {:>9.3}",
                i + 1,
                pct(c.curves.cumulative_feedback_sr[i]),
                pct(c.curves.cumulative_sr.get(i).copied()),
                pct(c.curves.cumulative_base_sr.get(i).copied()),
                c.curves.weight_l1[i]
            );
        }
    }
}

fn show(a: &ShowArgs) -> anyhow::Result<()> {
    let dir = a.dir.resolve(&a.name);
    let files = SessionFiles::read(&dir).map_err(classify)?;
    if let Some(n) = files.torn {
        eprintln!(
            "warning: the log ends in an unfinished line ({n} bytes): a crash mid-write, or \
             the session is being written right now"
        );
    }
    let sm = files.summary();
    print_summary(&sm, &dir);
    print_notes(&files.history());
    if let Some(p) = &a.json {
        write_json(p, &sm)?;
    }
    Ok(())
}

/// The answers a person said more about: the `unsure` ones (with why) and those with a
/// comment, each as the history shows it.
fn print_notes(history: &[session::HistoryEntry]) {
    let noted: Vec<&session::HistoryEntry> = history
        .iter()
        .filter(|e| e.unsure.is_some() || e.comment.is_some())
        .collect();
    if noted.is_empty() {
        return;
    }
    let unsure = noted.iter().filter(|e| e.unsure.is_some()).count();
    let comments = noted.iter().filter(|e| e.comment.is_some()).count();
    println!("  notes           {unsure} unsure, {comments} with a comment");
    for e in noted {
        println!("                  {}", e.describe());
    }
}

fn list(a: &ListArgs) -> anyhow::Result<()> {
    let root = a.dir.root();
    let all = session::list(&root)?;
    if all.is_empty() {
        println!(
            "no sessions in {} (create one with `feedtta session new NAME`)",
            root.display()
        );
    } else {
        println!(
            "{:<24} {:<12} {:<11} {:>11} {:>7} {:>8}  last change",
            "session", "world", "split", "answered", "events", "fb SR"
        );
    }
    let mut rows = Vec::new();
    for entry in all {
        match entry {
            Ok(f) => {
                let sm = f.summary();
                let last = f.events.last().map_or(f.config.created_ms, |e| e.time_ms);
                println!(
                    "{:<24} {:<12} {:<11} {:>11} {:>7} {:>8}  {}",
                    sm.name,
                    sm.world,
                    sm.split.to_string(),
                    format!("{}/{}", sm.answered, sm.episodes),
                    sm.events,
                    pct(sm.feedback_sr),
                    session::iso8601(last)
                );
                rows.push(serde_json::json!({
                    "name": sm.name,
                    "dir": f.dir.display().to_string(),
                    "world": sm.world,
                    "split": sm.split,
                    "answered": sm.answered,
                    "episodes": sm.episodes,
                    "events": sm.events,
                    "feedback_sr": sm.feedback_sr,
                    "last_change": session::iso8601(last),
                }));
            }
            Err(e) => eprintln!("warning: {e}"),
        }
    }
    if let Some(p) = &a.json {
        write_json(p, &rows)?;
    }
    Ok(())
}
