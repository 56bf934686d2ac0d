//! The terminal annotator without a terminal: every screen as a snapshot (ratatui's
//! TestBackend, insta), keys turned into session commands, the learner thread, and the real
//! binary driven through tmux.

mod common;
use common::{scratch, shipped_policy as policy, succeeded};

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use feedtta::learn::LearnerConfig;
use feedtta::learn::adapt::AdaptConfig;
use feedtta::oracle::Feedback;
use feedtta::session::{
    Action, Command, NewSession, Session, SessionFiles, UnsureReason, View, Worker,
};
use feedtta::tui::{App, KeyMap, Mode, Outgoing, Reply, ui};
use feedtta::world::Split;
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

/// A session on synth:7 with the shipped policy, seed 1, as most screens here use.
fn settings(episodes: usize, learner: LearnerConfig) -> NewSession {
    NewSession {
        world: "synth:7".into(),
        split: Split::ValUnseen,
        policy: policy(),
        learner,
        rollout: AdaptConfig::default().rollout,
        seed: 1,
        episodes: Some(episodes),
        checkpoint_every: 25,
        trajectories: None,
        show_truth: true,
    }
}

fn session(name: &str, episodes: usize) -> Session {
    Session::create(&tmp(name), &settings(episodes, LearnerConfig::default())).unwrap()
}

/// The view with its one wall-clock figure fixed, so snapshots are stable.
fn view_of(s: &Session) -> View {
    let mut v = View::of(s);
    v.last_update_us = v.last_update_us.map(|_| 123.0);
    // The pace is wall-clock time: fixed, as the update time is.
    v.pace.elapsed_ms = 90_000 * (v.pace.labels + v.pace.skips) as u64;
    v.pace.per_hour = (v.pace.labels + v.pace.skips >= 2).then_some(40.0);
    v.pace.eta_ms = v
        .pace
        .per_hour
        .map(|r| (v.pace.to_ask as f64 / r * 3.6e6) as u64);
    v
}

fn app_for(s: &Session) -> App {
    let mut app = App::new(
        s.world().clone(),
        KeyMap::defaults(PathBuf::from("~/.config/feedtta/keys.conf")),
        Some("tester".into()),
        true,
    );
    app.on_reply(Reply::View(Box::new(view_of(s))));
    app
}

fn key(c: char) -> KeyEvent {
    KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE)
}

fn screen(app: &App, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| ui::draw(f, app)).unwrap();
    t.backend().to_string()
}

/// Applies a key's command to the session directly (what the worker does), then hands the
/// new view back to the app.
fn press(app: &mut App, s: &mut Session, c: char) -> Option<Outgoing> {
    let out = app.on_key(key(c));
    if let Some(Outgoing::Command(cmd)) = &out {
        let reply = match s.apply(cmd.clone()) {
            Ok(_) => Reply::View(Box::new(view_of(s))),
            Err(e) => Reply::Error {
                message: e.to_string(),
                view: Box::new(view_of(s)),
            },
        };
        app.on_reply(reply);
    }
    out
}

#[test]
fn screens_snapshot() {
    let mut s = session("snap", 3);
    let mut app = app_for(&s);
    // Two labels in, so the curves have points; then scrub to the fourth step.
    press(&mut app, &mut s, 'f');
    press(&mut app, &mut s, 's');
    for _ in 0..3 {
        app.on_key(KeyEvent::new(KeyCode::Right, KeyModifiers::NONE));
    }
    insta::assert_snapshot!("annotating_120x40", screen(&app, 120, 40));
    insta::assert_snapshot!("annotating_80x24", screen(&app, 80, 24));
    insta::assert_snapshot!("annotating_100x30", screen(&app, 100, 30));
    insta::assert_snapshot!("annotating_200x55", screen(&app, 200, 55));
    app.on_key(key('g'));
    insta::assert_snapshot!("revealed_goal_120x40", screen(&app, 120, 40));
    app.on_key(key('?'));
    insta::assert_snapshot!("help_120x40", screen(&app, 120, 40));
    app.on_key(key('x'));
    assert!(
        !matches!(app.mode, Mode::Help { .. }),
        "any key closes the help"
    );
    insta::assert_snapshot!("too_small_70x20", screen(&app, 70, 20));
    press(&mut app, &mut s, 'k');
    assert!(s.pending().is_none());
    insta::assert_snapshot!("finished_120x40", screen(&app, 120, 40));
}

#[test]
fn keys_become_commands_naming_the_shown_episode() {
    let mut s = session("keys", 5);
    let mut app = app_for(&s);
    let shown = s.pending().unwrap().episode.clone();
    app.on_key(key('g')); // reveal: recorded with the answer
    match press(&mut app, &mut s, 'y') {
        Some(Outgoing::Command(Command::Feedback {
            episode,
            feedback,
            annotator,
            revealed_goal,
            comment,
        })) => {
            assert_eq!(episode, shown);
            assert_eq!(comment, None, "nothing was written");
            assert_eq!(feedback, feedtta::oracle::Feedback::Success);
            assert_eq!(annotator.as_deref(), Some("tester"));
            assert!(revealed_goal);
        }
        other => panic!("{other:?}"),
    }
    assert!(!app.revealed(), "a new episode starts hidden");
    assert!(matches!(
        press(&mut app, &mut s, 'n'),
        Some(Outgoing::Command(Command::Feedback { .. }))
    ));
    assert!(matches!(
        press(&mut app, &mut s, 'k'),
        Some(Outgoing::Command(Command::Skip { .. }))
    ));
    assert!(matches!(
        press(&mut app, &mut s, 'u'),
        Some(Outgoing::Command(Command::Undo { seq: 4, .. }))
    ));
    let actions: Vec<Action> = s.events().iter().map(|e| e.action).collect();
    assert_eq!(
        actions,
        [Action::Success, Action::Fail, Action::Skip, Action::Undo]
    );
    // While a command is with the learner, a second label is held back, not sent.
    assert!(app.on_key(key('s')).is_some());
    assert!(app.busy());
    assert_eq!(app.on_key(key('f')), None);
    assert!(app.message.as_deref().unwrap().contains("updating"));
    assert_eq!(app.on_key(key('q')), Some(Outgoing::Quit));
    // Scrubbing stays within the trajectory.
    let mut app = app_for(&s);
    let n = s.pending().unwrap().rollout.path.len();
    for _ in 0..n + 3 {
        app.on_key(KeyEvent::new(KeyCode::Right, KeyModifiers::NONE));
    }
    assert_eq!(app.step, n - 1);
    app.on_key(KeyEvent::new(KeyCode::Home, KeyModifiers::NONE));
    assert_eq!(app.step, 0);
}

/// Issue 37, item 8: `x` asks why (a small choice), `c` writes a comment that goes with the
/// answer, and the history shows both.
#[test]
fn unsure_asks_for_a_reason_and_a_comment_goes_with_the_answer() {
    let mut s = session("unsure", 4);
    let mut app = app_for(&s);
    let shown = s.pending().unwrap().episode.clone();
    assert_eq!(app.on_key(key('x')), None, "the reason is asked first");
    assert!(matches!(app.mode, Mode::Unsure { selected: 0, .. }));
    insta::assert_snapshot!("unsure_reasons_100x30", screen(&app, 100, 30));
    // The comment key from the chooser, then back to it with the comment kept.
    app.on_key(key('c'));
    assert!(matches!(app.mode, Mode::Comment { .. }));
    for c in "door is missing".chars() {
        assert_eq!(app.on_key(key(c)), None, "letters are the comment's, q too");
    }
    app.on_key(KeyEvent::new(KeyCode::Backspace, KeyModifiers::NONE));
    app.on_key(key('g'));
    insta::assert_snapshot!("comment_100x30", screen(&app, 100, 30));
    app.on_key(KeyEvent::new(KeyCode::Enter, KeyModifiers::NONE));
    assert!(
        matches!(app.mode, Mode::Unsure { .. }),
        "back to the reasons"
    );
    app.on_key(KeyEvent::new(KeyCode::Down, KeyModifiers::NONE));
    match press_enter(&mut app, &mut s) {
        Some(Outgoing::Command(Command::Skip {
            episode,
            unsure,
            comment,
            ..
        })) => {
            assert_eq!(episode, shown);
            assert_eq!(unsure, Some(UnsureReason::BrokenEpisode));
            assert_eq!(comment.as_deref(), Some("door is missing"));
        }
        other => panic!("{other:?}"),
    }
    assert!(
        app.comment.is_empty(),
        "the next episode starts without one"
    );
    let e = s.events().last().unwrap();
    assert_eq!(e.action, Action::Skip);
    assert_eq!(e.unsure(), Some(UnsureReason::BrokenEpisode));
    assert_eq!(e.comment(), Some("door is missing"));
    // A comment on a label; a digit picks a reason at once; esc cancels without answering.
    app.on_key(key('c'));
    for c in "close call".chars() {
        app.on_key(key(c));
    }
    app.on_key(KeyEvent::new(KeyCode::Enter, KeyModifiers::NONE));
    assert!(screen(&app, 100, 30).contains("comment with your answer: close call"));
    press(&mut app, &mut s, 's');
    assert_eq!(s.events().last().unwrap().comment(), Some("close call"));
    app.on_key(key('x'));
    app.on_key(KeyEvent::new(KeyCode::Esc, KeyModifiers::NONE));
    assert!(matches!(app.mode, Mode::Watching | Mode::Playing));
    assert_eq!(s.events().len(), 2, "esc answered nothing");
    app.on_key(key('x'));
    press(&mut app, &mut s, '1');
    assert_eq!(
        s.events().last().unwrap().unsure(),
        Some(UnsureReason::CantTell)
    );
    app.on_key(key('r'));
    insta::assert_snapshot!("history_with_notes_100x30", screen(&app, 100, 30));
}

/// [`press`] for enter.
fn press_enter(app: &mut App, s: &mut Session) -> Option<Outgoing> {
    let out = app.on_key(KeyEvent::new(KeyCode::Enter, KeyModifiers::NONE));
    if let Some(Outgoing::Command(cmd)) = &out {
        s.apply(cmd.clone()).unwrap();
        app.on_reply(Reply::View(Box::new(view_of(s))));
    }
    out
}

#[test]
fn the_learner_thread_applies_commands_and_answers_with_views() {
    let s = session("worker", 5);
    let worker = Worker::spawn(s, None).unwrap();
    let first = worker.snapshot().view;
    let p = first.pending.clone().unwrap();
    let fail = Command::Feedback {
        episode: p.episode.clone(),
        feedback: feedtta::oracle::Feedback::Fail,
        annotator: None,
        revealed_goal: false,
        comment: None,
    };
    let (tx, rx) = std::sync::mpsc::channel();
    for _ in 0..2 {
        let tx = tx.clone();
        worker.send(fail.clone().into(), move |outcome| {
            let _ = tx.send(outcome);
        });
    }
    let reply = |rx: &std::sync::mpsc::Receiver<_>, worker: &Worker| {
        let outcome = rx.recv_timeout(Duration::from_secs(60)).unwrap();
        Reply::new(&outcome, (*worker.snapshot().view).clone())
    };
    match reply(&rx, &worker) {
        Reply::View(v) => assert_eq!(v.progress.0, 1),
        Reply::Error { message, .. } => panic!("{message}"),
    }
    // The same answer twice (a key pressed twice before the reply): refused, not re-applied.
    match reply(&rx, &worker) {
        Reply::Error { message, view } => {
            assert!(message.contains("not the pending episode"), "{message}");
            assert_eq!(view.progress.0, 1);
        }
        Reply::View(_) => panic!("applied twice"),
    }
    let s = worker.shutdown().unwrap();
    assert_eq!(s.events().len(), 1);
    let _ = Arc::strong_count(s.world());
}

/// Issue 34: a panic on the learner thread (here its observer's) is said on the status line,
/// and the annotator goes on with the session reopened from its log.
#[test]
fn a_failing_learner_is_said_and_the_session_goes_on() {
    let s = session("panicking", 5);
    let mut app = app_for(&s);
    let mut seen = 0;
    let observer: feedtta::session::Observer = Box::new(move |_, _| {
        seen += 1;
        assert!(seen != 1, "a bug on the learner thread");
        None
    });
    let worker = Worker::spawn(s, Some(observer)).unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let press = |app: &mut App, c: char| {
        let Some(Outgoing::Command(cmd)) = app.on_key(key(c)) else {
            panic!("`{c}` sends a command");
        };
        let tx = tx.clone();
        worker.send(cmd.into(), move |outcome| {
            let _ = tx.send(outcome);
        });
        let outcome = rx.recv_timeout(Duration::from_secs(60)).unwrap();
        app.on_reply(Reply::new(&outcome, (*worker.snapshot().view).clone()));
    };
    press(&mut app, 's');
    let shown = screen(&app, 120, 40);
    assert!(
        shown.contains(
            "Learner error: the session was reopened from its log and your answer is in it."
        ),
        "{shown}"
    );
    press(&mut app, 'f');
    assert_eq!(app.message, None, "the next answer is applied as usual");
    let s = worker.shutdown().unwrap();
    assert_eq!(s.events().len(), 2);
}

fn tmux(socket: &str, args: &[&str]) -> std::process::Output {
    std::process::Command::new("tmux")
        .arg("-L")
        .arg(socket)
        .args(args)
        .output()
        .unwrap()
}

fn pane(socket: &str) -> String {
    // -J joins wrapped lines: a long message still matches.
    let out = tmux(socket, &["capture-pane", "-p", "-J", "-t", "t"]);
    let mut text = String::from_utf8_lossy(&out.stdout).into_owned();
    if !out.status.success() {
        text += &String::from_utf8_lossy(&out.stderr);
    }
    text
}

fn wait_for(socket: &str, what: &str) -> String {
    let t0 = Instant::now();
    loop {
        let p = pane(socket);
        if p.contains(what) {
            return p;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(90),
            "waited for `{what}`; the pane shows:\n{p}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The annotator in tmux; without `annotator`, with no login name in the environment.
fn start(socket: &str, dir: &Path, annotator: Option<&str>) {
    let who = match annotator {
        Some(name) => format!("--annotator {name}"),
        None => String::new(),
    };
    let cmd = format!(
        "{}{} annotate --session e2e --sessions {} --world synth:7 --episodes 20 --seed 1 {who} --policy {}; sleep 60",
        if annotator.is_none() {
            "env -u USER -u LOGNAME "
        } else {
            ""
        },
        env!("CARGO_BIN_EXE_feedtta"),
        dir.display(),
        policy().display()
    );
    // A tmux server that is still shutting down can refuse the client once; try again.
    let mut out = None;
    for _ in 0..5 {
        let o = tmux(
            socket,
            &[
                "new-session",
                "-d",
                "-s",
                "t",
                "-x",
                "120",
                "-y",
                "40",
                &cmd,
            ],
        );
        let ok = o.status.success();
        out = Some(o);
        if ok {
            break;
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    let out = out.unwrap();
    succeeded(&out);
}

/// The real binary in a real terminal (tmux): fail, success, undo, quit; the log has exactly
/// those events, and a reopened session shows the undone episode again.
#[test]
fn the_binary_in_tmux_labels_undoes_quits_and_resumes() {
    if std::process::Command::new("tmux")
        .arg("-V")
        .output()
        .is_err()
    {
        assert!(
            std::env::var_os("FEEDTTA_REQUIRE_TMUX").is_none(),
            "tmux is required here"
        );
        eprintln!("skipped: no tmux");
        return;
    }
    let socket = format!("feedtta-test-{}", std::process::id());
    let dir = tmp("e2e");
    start(&socket, &dir, Some("e2e"));
    wait_for(&socket, "episode 1/20");
    tmux(&socket, &["send-keys", "-t", "t", "f"]);
    wait_for(&socket, "episode 2/20");
    tmux(&socket, &["send-keys", "-t", "t", "s"]);
    wait_for(&socket, "episode 3/20");
    tmux(&socket, &["send-keys", "-t", "t", "u"]);
    // The undo names what it removed.
    wait_for(&socket, "event 3: undo — removed e2e's success on");
    tmux(&socket, &["send-keys", "-t", "t", "q"]);
    let after = wait_for(&socket, "continues");
    assert!(after.contains("1 / 20 answered, 3 events"), "{after}");
    tmux(&socket, &["kill-server"]);
    let f = SessionFiles::read(&dir.join("e2e")).unwrap();
    let actions: Vec<Action> = f.events.iter().map(|e| e.action).collect();
    assert_eq!(actions, [Action::Fail, Action::Success, Action::Undo]);
    assert_eq!(f.events[0].annotator.as_deref(), Some("e2e"));
    let undone = f.events[1].episode_id.clone();
    // Reopened (on a fresh tmux server: the old one may still be shutting down, and a
    // client that reaches it gets "server exited unexpectedly"): the undone episode is
    // pending again. Without --annotator and without a login name, the label is still
    // someone's: `annotator`, never null.
    let socket = format!("{socket}-reopened");
    start(&socket, &dir, None);
    let p = wait_for(&socket, "episode 2/20");
    assert!(p.contains(&undone), "{p}");
    tmux(&socket, &["send-keys", "-t", "t", "s"]);
    wait_for(&socket, "episode 3/20");
    tmux(&socket, &["send-keys", "-t", "t", "q"]);
    wait_for(&socket, "continues");
    tmux(&socket, &["kill-server"]);
    let f = SessionFiles::read(&dir.join("e2e")).unwrap();
    assert_eq!(f.events.len(), 4);
    assert_eq!(f.events[3].annotator.as_deref(), Some("annotator"));
}

#[test]
fn without_a_terminal_annotate_says_so_and_exits_2() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_feedtta"))
        .args(["annotate", "--sessions"])
        .arg(tmp("no-tty"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not one"));
}

fn tmp(name: &str) -> PathBuf {
    scratch("tui", name)
}

/// The predictor's guess is hidden until the person asks for it (`p`), hidden again at the
/// next episode, and echoed after every answer; in a session with a budget the episodes it
/// answered itself are counted, not shown, and undo still reverts the person's answer.
#[test]
fn the_guess_shows_on_request_and_after_the_answer() {
    let learner = feedtta::learn::LearnerSettings {
        budget: Some(3),
        ..Default::default()
    };
    let mut s = Session::create(&tmp("guess"), &settings(12, learner.config().unwrap())).unwrap();
    let mut app = app_for(&s);
    let guess = s.pending().unwrap().judged.guess;
    let line = format!("predictor's guess: {:.0} % success", 100.0 * guess);
    assert!(!screen(&app, 120, 40).contains("predictor's guess:"));
    app.on_key(key('p'));
    assert!(screen(&app, 120, 40).contains(&line), "{line}");
    press(&mut app, &mut s, 'f');
    let shown = screen(&app, 160, 40);
    assert!(
        !shown.contains("predictor's guess:"),
        "hidden at the next episode"
    );
    assert!(
        shown.contains(&format!(
            "you said fail to {}",
            s.answers().next().unwrap().episode_id
        )),
        "{shown}"
    );
    assert!(shown.contains(&format!("predictor: {:.0} % success", 100.0 * guess)));
    // The budget of 3 is spent after three answers: the predictor answers the rest.
    press(&mut app, &mut s, 's');
    press(&mut app, &mut s, 'f');
    assert!(s.pending().is_none());
    let view = app.view.as_ref().unwrap();
    assert_eq!((view.labelled, view.predicted), (3, 9));
    assert!(screen(&app, 160, 40).contains("(+9 by predictor)"));
    assert!(view.last_answer.as_ref().unwrap().predicted_after > 0);
    press(&mut app, &mut s, 'u');
    assert_eq!(s.summary().labelled, 2);
    assert!(s.pending().unwrap().judged.ask);
}

/// The instruction rows of the screen with every underlined (highlighted) run in `[ ]`.
fn instruction_marked(app: &App, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| ui::draw(f, app)).unwrap();
    let buf = t.backend().buffer().clone();
    let mut out = String::new();
    for y in 2..5 {
        let mut inside = false;
        for x in 0..w {
            let cell = &buf[(x, y)];
            let marked = cell.modifier.contains(ratatui::style::Modifier::UNDERLINED);
            if marked != inside {
                out.push(if marked { '[' } else { ']' });
                inside = marked;
            }
            out.push_str(cell.symbol());
        }
        if inside {
            out.push(']');
        }
        out.push('\n');
    }
    out
}

/// The words of the instruction that name something in view at the step shown stand out,
/// and move with the scrubber (issue 17: a reading aid, not a verdict).
#[test]
fn instruction_words_naming_what_is_in_view_are_highlighted() {
    let mut s = session("words", 40);
    // The first episode whose instruction names something the agent saw on the way.
    let (mut app, step) = loop {
        let app = app_for(&s);
        let p = s.pending().unwrap();
        let scene = &s.world().scenes[s.world().episodes(Split::ValUnseen)[p.task.episode].scene];
        let instruction = s.world().episodes(Split::ValUnseen)[p.task.episode].instructions
            [p.task.instruction]
            .clone();
        let headings: Vec<f64> = p
            .rollout
            .trajectory
            .trajectory
            .iter()
            .map(|t| t.1)
            .collect();
        let hit = (0..p.rollout.path.len()).find(|&t| {
            let v = feedtta::render::describe::InView::at(scene, p.rollout.path[t], headings[t]);
            feedtta::render::describe::mark_words(&instruction, &v.words)
                .iter()
                .any(|w| w.1)
        });
        if let Some(t) = hit {
            break (app, t);
        }
        let c = s
            .command_for(feedtta::session::Decision::Skip, None)
            .unwrap();
        s.apply(c).unwrap();
    };
    app.on_key(KeyEvent::new(KeyCode::Home, KeyModifiers::NONE));
    for _ in 0..step {
        app.on_key(KeyEvent::new(KeyCode::Right, KeyModifiers::NONE));
    }
    let marked = instruction_marked(&app, 120, 40);
    assert!(marked.contains('['), "{marked}");
    insta::assert_snapshot!("instruction_marked_120x40", marked);
}

/// A graph policy's session: the map shows the frontier with the options' probabilities and
/// the line under the scrubber names the likeliest frontier nodes.
/// A session on synth:7 with an untrained graph policy (its frontier and place names).
fn graph_session(name: &str) -> Session {
    use feedtta::policy::checkpoint::{CheckpointMeta, save};
    use feedtta::policy::{Model, ModelConfig, PolicyKind};
    use rand::SeedableRng;
    let dir = tmp(name);
    std::fs::create_dir_all(&dir).unwrap();
    let model = Model::new(ModelConfig {
        kind: PolicyKind::Graph,
        ..ModelConfig::default()
    })
    .unwrap();
    let params = model.init_params(&mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
    let checkpoint = dir.join("graph.safetensors");
    save(
        &checkpoint,
        &model,
        &params,
        &CheckpointMeta::new(&model, &params, "synth:7"),
    )
    .unwrap();
    Session::create(
        &dir.join("session"),
        &NewSession {
            policy: checkpoint,
            ..settings(5, LearnerConfig::default())
        },
    )
    .unwrap()
}

#[test]
fn a_graph_policy_shows_its_frontier() {
    let s = graph_session("graph-frontier");
    let app = app_for(&s);
    let shown = screen(&app, 120, 40);
    assert!(shown.contains("frontier nodes + STOP"), "{shown}");
    insta::assert_snapshot!("graph_policy_120x40", shown);
    insta::assert_snapshot!("graph_policy_80x24", screen(&app, 80, 24));
    insta::assert_snapshot!("graph_policy_100x30", screen(&app, 100, 30));
    insta::assert_snapshot!("graph_policy_200x55", screen(&app, 200, 55));
}

/// Issue 25: while the predictor gives its owed answers in the background (`budget: 0`, a
/// slice at a time), the screen says so and how far it is, instead of an episode to answer
/// or "finished"; a key for an answer is told to wait.
#[test]
fn the_predictor_at_work_is_shown() {
    let learner = feedtta::learn::LearnerSettings {
        budget: Some(0),
        ..Default::default()
    }
    .config()
    .unwrap();
    let s = Session::create_bounded(&tmp("predicting"), &settings(40, learner), Some(4)).unwrap();
    assert!(s.owes());
    let mut app = app_for(&s);
    let shown = screen(&app, 120, 40);
    assert!(shown.contains("predictor at work"), "{shown}");
    assert!(shown.contains("4 of 40 answered"), "{shown}");
    insta::assert_snapshot!("predictor_at_work_120x40", shown);
    assert!(app.on_key(key('s')).is_none());
    assert!(screen(&app, 120, 40).contains("the predictor is still answering"));
}

/// Issue 23: when memory shaped a decision of the episode on screen, the screen says so in
/// words, under the instruction (which remembered episode, what was said, for which word).
#[test]
fn a_decision_shaped_by_memory_is_shown() {
    let learner = feedtta::learn::LearnerSettings {
        memory: Some("on".into()),
        ..Default::default()
    }
    .config()
    .unwrap();
    let mut s = Session::create(&tmp("remembering"), &settings(80, learner)).unwrap();
    let mut app = app_for(&s);
    let mut shaped = None;
    for _ in 0..80 {
        let v = view_of(&s);
        let Some(p) = &v.pending else { break };
        if !p.memory.is_empty() {
            shaped = Some(p.memory.clone());
            break;
        }
        press(&mut app, &mut s, 's');
    }
    let lines = shaped.expect("memory shaped some episode within 80");
    assert!(lines[0].starts_with("remembered: success"), "{lines:?}");
    let app = app_for(&s);
    let shown = screen(&app, 120, 40);
    assert!(shown.contains("remembered: success"), "{shown}");
    insta::assert_snapshot!("memory_shaped_120x40", shown);
}

/// Issue 34: when the map sent the agent toward a place where it saw what the instruction
/// names, the screen says so: which place, what was seen there, in which episode. The map
/// needs no label: every answer here is a skip.
#[test]
fn a_decision_shaped_by_the_map_is_shown() {
    let learner = feedtta::learn::LearnerSettings {
        map: Some("on".into()),
        ..Default::default()
    }
    .config()
    .unwrap();
    let mut s = Session::create(&tmp("mapping"), &settings(80, learner)).unwrap();
    let mut app = app_for(&s);
    let mut shaped = None;
    for _ in 0..80 {
        let v = view_of(&s);
        let Some(p) = &v.pending else { break };
        if let Some(line) = p.memory.iter().find(|l| l.starts_with("map: ")) {
            shaped = Some(line.clone());
            break;
        }
        press(&mut app, &mut s, 'k');
    }
    let line = shaped.expect("the map shaped some episode within 80");
    assert!(
        line.contains(": saw ") && line.contains(", episode "),
        "{line}"
    );
    let app = app_for(&s);
    let shown = screen(&app, 120, 40);
    assert!(shown.contains("map: "), "{shown}");
    // The remembered map is drawn apart from this walk, and the map's title says how.
    let v = view_of(&s);
    let p = v.pending.as_ref().unwrap();
    assert!(!p.remembered.is_empty());
    assert!(p.remembered.iter().all(|[a, b]| a < b));
    assert!(shown.contains("violet: remembered"), "{shown}");
    // In a small terminal the key keeps its words; the title gives way.
    let small = screen(&app, 80, 24);
    assert!(small.contains("violet: remembered"), "{small}");
}

/// Issue 26: `r` lists the answers so far; ↑ chooses an earlier one and a label key changes
/// it, through the worker's one command path, and the status says what changed.
#[test]
fn an_earlier_label_is_changed_from_the_history() {
    let mut s = session("history", 6);
    let mut app = app_for(&s);
    for c in ['s', 'f', 'k'] {
        press(&mut app, &mut s, c);
    }
    assert_eq!(press(&mut app, &mut s, 'r'), None);
    insta::assert_snapshot!("history_120x40", screen(&app, 120, 40));
    app.on_key(KeyEvent::new(KeyCode::Up, KeyModifiers::NONE));
    // The second answer (fail) becomes a success.
    let out = press(&mut app, &mut s, 's');
    match out {
        Some(Outgoing::Command(Command::Relabel {
            target, feedback, ..
        })) => assert_eq!((target, feedback), (2, Some(Feedback::Success))),
        other => panic!("{other:?}"),
    }
    let last = s.events().last().unwrap();
    assert_eq!(last.action, Action::Relabel);
    assert_eq!(last.redo.len(), 2);
    let shown = screen(&app, 120, 40);
    assert!(shown.contains("changed tester's fail on"), "{shown}");
    assert!(!shown.contains("history: "), "the history closed: {shown}");
}

/// Issue 24: with gold episodes the SR chart draws gold SR over the alarm's window (the
/// plasticity signal), and the progress bar carries the person's own gold record.
#[test]
fn gold_sr_is_drawn_on_the_chart() {
    let mut learner = LearnerConfig::default();
    learner.team.gold_rate = 0.5;
    learner.team.alarm_window = 2;
    let mut s = Session::create(&tmp("tui-gold"), &settings(40, learner)).unwrap();
    for _ in 0..16 {
        let c = s.command_for(feedtta::session::Decision::Truth, Some("tester".into()));
        s.apply(c.unwrap()).unwrap();
    }
    assert!(s.summary().curves.gold_sr.iter().any(Option::is_some));
    let app = app_for(&s);
    let text = screen(&app, 200, 55);
    assert!(text.contains("gold SR (window)"), "{text}");
    assert!(text.contains("weight 1.00"), "{text}");
}

/// Issue 37: the history stays open while the next episode plays (it closed by itself, and
/// the next `f`, meant for an earlier answer, labelled the episode behind it); a key typed
/// in it changes the chosen answer or closes it, never answers the pending episode.
#[test]
fn the_history_stays_open_through_playback_and_never_answers_the_episode_behind() {
    let mut s = session("history-open", 8);
    let mut app = app_for(&s);
    for c in ['s', 'f', 's', 'f'] {
        press(&mut app, &mut s, c);
    }
    // The new episode plays; the history opens over it.
    assert!(app.playing());
    assert_eq!(press(&mut app, &mut s, 'r'), None);
    for _ in 0..60 {
        app.on_tick();
    }
    assert!(matches!(app.mode, Mode::History { .. }), "{:?}", app.mode);
    // A reply that brings another episode (a second window answered) keeps it open too.
    let c = s.command_for(feedtta::session::Decision::Skip, Some("other".into()));
    s.apply(c.unwrap()).unwrap();
    app.on_reply(Reply::View(Box::new(view_of(&s))));
    for _ in 0..60 {
        app.on_tick();
    }
    assert!(matches!(app.mode, Mode::History { .. }), "{:?}", app.mode);
    let shown = screen(&app, 120, 40);
    // Each entry with its instruction.
    let first = s.answers().next().unwrap();
    let words: Vec<&str> = first
        .record
        .as_ref()
        .unwrap()
        .instruction
        .split_whitespace()
        .take(3)
        .collect();
    assert!(shown.contains(&words.join(" ")), "{shown}");
    app.on_key(KeyEvent::new(KeyCode::Up, KeyModifiers::NONE));
    let pending = s.next_seq();
    match press(&mut app, &mut s, 'f') {
        Some(Outgoing::Command(Command::Relabel { target, .. })) => assert_eq!(target, 3),
        other => panic!("the key answered something else: {other:?}"),
    }
    assert!(
        s.events()
            .iter()
            .all(|e| e.seq < pending || e.action == Action::Relabel)
    );
}

/// Issue 37: Enter on an answer in the history opens its episode to watch again (its own
/// walk, from its record); a label key there changes it and the history opens again.
#[test]
fn an_answer_is_watched_again_from_the_history_before_it_is_changed() {
    let mut s = session("rewatch", 6);
    let mut app = app_for(&s);
    for c in ['s', 'f', 'k'] {
        press(&mut app, &mut s, c);
    }
    press(&mut app, &mut s, 'r');
    app.on_key(KeyEvent::new(KeyCode::Up, KeyModifiers::NONE));
    app.on_key(KeyEvent::new(KeyCode::Enter, KeyModifiers::NONE));
    let second = s.answers().nth(1).unwrap().clone();
    let shown = app.shown.as_ref().expect("an episode shown");
    assert_eq!(shown.episode.id, second.episode_id);
    let r = second.record.as_ref().unwrap();
    assert_eq!(shown.path.len(), r.trajectory.trajectory.len());
    assert_eq!(shown.steps, r.steps);
    let text = screen(&app, 120, 40);
    assert!(text.contains("answer 2 again"), "{text}");
    assert!(text.contains("fail by tester"), "{text}");
    // Esc goes back to the history on the same answer.
    app.on_key(KeyEvent::new(KeyCode::Esc, KeyModifiers::NONE));
    assert!(
        matches!(app.mode, Mode::History { selected: 1, .. }),
        "{:?}",
        app.mode
    );
    app.on_key(KeyEvent::new(KeyCode::Enter, KeyModifiers::NONE));
    match press(&mut app, &mut s, 's') {
        Some(Outgoing::Command(Command::Relabel {
            target, feedback, ..
        })) => assert_eq!((target, feedback), (2, Some(Feedback::Success))),
        other => panic!("{other:?}"),
    }
    assert!(
        matches!(app.mode, Mode::History { selected: 1, .. }),
        "{:?}",
        app.mode
    );
    assert!(app.rewatch.is_none());
}

/// Issue 37: answers whose episodes walk elsewhere after a change wait to be judged again,
/// shown before the next episode with what was said of the old walk; a label key judges
/// the new walk (a relabel of that answer).
#[test]
fn answers_waiting_to_be_judged_again_are_shown_first() {
    let learner = LearnerConfig {
        lr: 0.05,
        ..LearnerConfig::default()
    };
    let mut n = settings(14, learner);
    n.seed = 3;
    let mut s = Session::create(&tmp("judge-again-tui"), &n).unwrap();
    let mut app = app_for(&s);
    for c in "sfssfssfssfs".chars() {
        press(&mut app, &mut s, c);
    }
    press(&mut app, &mut s, 'r');
    for _ in 0..11 {
        app.on_key(KeyEvent::new(KeyCode::Up, KeyModifiers::NONE));
    }
    press(&mut app, &mut s, 'f');
    let queued: Vec<u64> = s.judge_again().iter().map(|e| e.seq).collect();
    assert!(!queued.is_empty());
    app.on_key(KeyEvent::new(KeyCode::Esc, KeyModifiers::NONE));
    let first = s.judge_again()[0].clone();
    assert_eq!(app.shown.as_ref().unwrap().episode.id, first.episode_id);
    let text = screen(&app, 120, 40);
    assert!(
        text.contains(&format!("judge again: {} waiting", queued.len())),
        "{text}"
    );
    insta::assert_snapshot!("judge_again_120x40", text);
    match press(&mut app, &mut s, 'k') {
        Some(Outgoing::Command(Command::Relabel {
            target, feedback, ..
        })) => assert_eq!((target, feedback), (queued[0], None)),
        other => panic!("{other:?}"),
    }
    assert!(!s.judge_again().iter().any(|e| e.seq == queued[0]));
}

/// The rows of a drawn screen where text runs into the edge of its frame (the screen's
/// edge or a box's side): the last cell before the edge a letter or a digit, and the one
/// before it too, so a word was (or may have been) cut there. Pictures (braille, blocks,
/// box lines) are not text.
fn cut_lines(app: &App, w: u16, h: u16) -> Vec<String> {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| ui::draw(f, app)).unwrap();
    let buf = t.backend().buffer().clone();
    let edge = |c: &str| matches!(c, "│" | "┌" | "┐" | "└" | "┘" | "├" | "┤" | "┬" | "┴");
    let letter = |c: &str| c.chars().next().is_some_and(|c| c.is_alphanumeric());
    let digit = |c: &str| c.chars().next().is_some_and(|c| c.is_ascii_digit());
    // With an overlay open, only its inside: what it covers is cut by it, not by a rule.
    let rows: Vec<Vec<&str>> = (0..h)
        .map(|y| (0..w).map(|x| buf[(x, y)].symbol()).collect())
        .collect();
    let overlay = rows.iter().enumerate().find_map(|(y, r)| {
        let line = r.concat();
        let x0 = r
            .iter()
            .zip(r.iter().skip(1))
            .position(|(a, b)| *a == "┌" && *b == " ")
            .filter(|_| line.contains("┌ history") || line.contains("┌ help"))?;
        let x1 = (x0 + 1..r.len()).find(|&x| r[x] == "┐")?;
        let y1 = (y + 1..rows.len()).find(|&y1| rows[y1][x0] == "└")?;
        Some((x0, x1, y, y1))
    });
    let mut out = Vec::new();
    for y in 0..h {
        let row = &rows[y as usize];
        for x in 1..w as usize {
            if let Some((x0, x1, y0, y1)) = overlay
                && !((y as usize) > y0 && (y as usize) < y1 && x > x0 && x < x1)
            {
                continue;
            }
            let screen_edge = x + 1 == w as usize;
            let at_edge = screen_edge || edge(row[x + 1]);
            // A chart's axis numbers stand against its axis by design.
            let text = |c: &str| letter(c) && (screen_edge || !digit(c));
            if at_edge && text(row[x]) && letter(row[x - 1]) {
                out.push(format!(
                    "row {y} col {x}: …{}",
                    row[x.saturating_sub(40)..].concat()
                ));
            }
        }
    }
    out
}

/// Issue 37: at 80×24, 100×30 and 120×40, on synth and with a graph policy, and in the
/// history and help overlays, no line of text is cut against its frame: each wraps or is
/// shortened by rule (whole parts dropped from the end, a word cut with `…`), and the
/// learner line, the ETA and the status stay in view.
#[test]
fn no_line_is_cut_mid_word_at_the_usual_sizes() {
    let mut s = session("no-cut", 6);
    let mut app = app_for(&s);
    for c in ['s', 'f'] {
        press(&mut app, &mut s, c);
    }
    let mut cut = Vec::new();
    for (w, h) in [(80, 24), (100, 30), (120, 40)] {
        cut.extend(
            cut_lines(&app, w, h)
                .into_iter()
                .map(|l| format!("{w}x{h} {l}")),
        );
        let text = screen(&app, w, h);
        assert!(text.contains("min for the"), "{w}x{h}: the ETA\n{text}");
    }
    // Where the walk ends: the caption says how, and what the agent points at.
    app.on_key(KeyEvent::new(KeyCode::End, KeyModifiers::NONE));
    for (w, h) in [(80, 24), (100, 30), (120, 40)] {
        cut.extend(
            cut_lines(&app, w, h)
                .into_iter()
                .map(|l| format!("end {w}x{h} {l}")),
        );
    }
    press(&mut app, &mut s, 'r');
    for (w, h) in [(80, 24), (100, 30), (120, 40)] {
        cut.extend(
            cut_lines(&app, w, h)
                .into_iter()
                .map(|l| format!("history {w}x{h} {l}")),
        );
    }
    // An answer watched again: its banner fits too.
    app.on_key(KeyEvent::new(KeyCode::Enter, KeyModifiers::NONE));
    for (w, h) in [(80, 24), (100, 30), (120, 40)] {
        cut.extend(
            cut_lines(&app, w, h)
                .into_iter()
                .map(|l| format!("rewatch {w}x{h} {l}")),
        );
    }
    app.on_key(KeyEvent::new(KeyCode::Esc, KeyModifiers::NONE));
    app.on_key(KeyEvent::new(KeyCode::Esc, KeyModifiers::NONE));
    app.on_key(key('?'));
    for (w, h) in [(80, 24), (100, 30), (120, 40)] {
        cut.extend(
            cut_lines(&app, w, h)
                .into_iter()
                .map(|l| format!("help {w}x{h} {l}")),
        );
        let text = screen(&app, w, h);
        assert!(
            text.contains("Any key closes this help."),
            "{w}x{h}: the help's end\n{text}"
        );
    }
    let mut g = graph_session("no-cut-graph");
    let mut app = app_for(&g);
    press(&mut app, &mut g, 'f');
    for (w, h) in [(80, 24), (100, 30), (120, 40)] {
        cut.extend(
            cut_lines(&app, w, h)
                .into_iter()
                .map(|l| format!("graph {w}x{h} {l}")),
        );
    }
    app.on_key(KeyEvent::new(KeyCode::End, KeyModifiers::NONE));
    for (w, h) in [(80, 24), (100, 30), (120, 40)] {
        cut.extend(
            cut_lines(&app, w, h)
                .into_iter()
                .map(|l| format!("graph end {w}x{h} {l}")),
        );
    }
    assert!(cut.is_empty(), "cut lines:\n{}", cut.join("\n"));
}
