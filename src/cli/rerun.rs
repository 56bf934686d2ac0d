//! `--rerun FILE.rrd` and `--rerun-connect [ADDR]` for `annotate`, `adapt` and `replay`. Built
//! without the `rerun` feature, the flags stay (so scripts parse the same) and say how to get
//! it.

use std::path::PathBuf;
use std::sync::Arc;

use clap::Args;

#[cfg(not(feature = "rerun"))]
use super::args::UsageError;
use feedtta::learn::adapt::AdaptStep;
use feedtta::world::World;

#[derive(Debug, Clone, Default, Args)]
pub struct RerunArgs {
    /// Save a Rerun recording of the episodes, panoramas, labels and curves to this .rrd file.
    #[arg(long, value_name = "FILE.rrd")]
    pub rerun: Option<PathBuf>,
    /// Stream the recording to a running Rerun viewer
    /// [default ADDR: rerun+http://127.0.0.1:9876/proxy].
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = "rerun+http://127.0.0.1:9876/proxy",
        conflicts_with = "rerun"
    )]
    pub rerun_connect: Option<String>,
}

impl RerunArgs {
    pub fn wanted(&self) -> bool {
        self.rerun.is_some() || self.rerun_connect.is_some()
    }

    /// Fails at once when a recording is asked of a build without Rerun.
    pub fn check(&self) -> anyhow::Result<()> {
        #[cfg(not(feature = "rerun"))]
        if self.wanted() {
            return Err(UsageError(NO_RERUN.into()).into());
        }
        Ok(())
    }
}

#[cfg(not(feature = "rerun"))]
const NO_RERUN: &str = "this feedtta was built without Rerun support: rebuild with the default \
     features (`cargo build --release`) or add `--features rerun`";

/// A recording in progress, or none.
pub struct Rec {
    #[cfg(feature = "rerun")]
    inner: Option<feedtta::recording::Recorder>,
    /// Whose skyboxes the panoramas were drawn from: their unreadable files are said at the end.
    #[cfg(feature = "rerun")]
    world: Arc<World>,
    what: String,
}

#[cfg(feature = "rerun")]
mod imp {
    use super::*;
    use feedtta::recording::{Item, Recorder, Target};
    use std::sync::atomic::{AtomicBool, Ordering};

    static INTERRUPTED: AtomicBool = AtomicBool::new(false);

    extern "C" fn on_sigint(_: libc::c_int) {
        INTERRUPTED.store(true, Ordering::SeqCst);
    }

    impl Rec {
        pub fn start(args: &RerunArgs, world: Arc<World>) -> anyhow::Result<Rec> {
            let (target, what) = match (&args.rerun, &args.rerun_connect) {
                (Some(p), _) => (Target::Save(p.clone()), p.display().to_string()),
                (None, Some(url)) => (Target::Connect(url.clone()), url.clone()),
                (None, None) => {
                    return Ok(Rec {
                        inner: None,
                        world,
                        what: String::new(),
                    });
                }
            };
            let rec = Recorder::start(&target, Arc::clone(&world))?;
            Ok(Rec {
                inner: Some(rec),
                world,
                what,
            })
        }

        /// Queues a session event without waiting (the annotator); returns a warning the first
        /// time episodes are dropped. While the session withholds ground truth
        /// (`truth_hidden`), the live recording carries none either.
        pub fn event(
            &mut self,
            world: &World,
            event: &feedtta::session::Event,
            truth_hidden: bool,
        ) -> Option<String> {
            let mut item = Item::of_event(world, event)?;
            if let (Item::Episode(e), true) = (&mut item, truth_hidden) {
                e.success = None;
            }
            self.inner.as_mut()?.send(item)
        }

        /// Queues a session event, waiting for room (replay: the recording is complete).
        pub fn event_waiting(
            &mut self,
            world: &World,
            event: &feedtta::session::Event,
        ) -> Option<String> {
            let item = Item::of_event(world, event)?;
            self.inner.as_mut()?.send_waiting(item)
        }

        /// Queues one episode of `adapt`'s stream, waiting for room (the run is offline).
        pub fn adapt_step(&mut self, s: &AdaptStep<'_>) -> Option<String> {
            let r = s.rollout;
            let item = Item::Episode(Box::new(feedtta::recording::EpisodeItem {
                index: s.index,
                seq: None,
                split: s.split,
                task: s.task,
                path: r.path.clone(),
                headings: r.trajectory.trajectory.iter().map(|p| p.1).collect(),
                actions: r.actions.clone(),
                feedback: s.feedback,
                annotator: None,
                success: Some(s.success),
                grad_norm: s.stats.grad_norm,
                reversed_fraction: s.stats.reversed_fraction,
                weight_l1: s.weight_l1,
            }));
            self.inner.as_mut()?.send_waiting(item)
        }

        /// On Ctrl-C, close the recording (so a saved file is complete) before exiting with
        /// 130, the shell's code for an interrupt.
        pub fn close_on_ctrl_c(&self) {
            let Some(r) = &self.inner else {
                return;
            };
            let (stop, closed) = r.interrupt();
            // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
            unsafe {
                libc::signal(
                    libc::SIGINT,
                    on_sigint as extern "C" fn(libc::c_int) as libc::sighandler_t,
                );
            }
            let _ = std::thread::Builder::new()
                .name("feedtta-sigint".into())
                .spawn(move || {
                    while !INTERRUPTED.load(Ordering::SeqCst) {
                        std::thread::sleep(std::time::Duration::from_millis(50));
                    }
                    stop.store(true, Ordering::SeqCst);
                    for _ in 0..100 {
                        if closed.load(Ordering::SeqCst) {
                            break;
                        }
                        std::thread::sleep(std::time::Duration::from_millis(50));
                    }
                    eprintln!("interrupted; the recording was closed");
                    std::process::exit(130);
                });
        }

        /// Logs what is queued and closes the recording; says where it went.
        pub fn finish(self) -> anyhow::Result<()> {
            if let Some(r) = self.inner {
                let dropped = r.finish()?;
                if dropped > 0 {
                    eprintln!("rerun: {dropped} episodes were dropped from the recording");
                }
                for w in self.world.images.iter().flat_map(|i| i.take_warnings()) {
                    eprintln!("rerun: {w}");
                }
                eprintln!("rerun recording: {}", self.what);
            }
            Ok(())
        }
    }
}

#[cfg(not(feature = "rerun"))]
impl Rec {
    pub fn start(args: &RerunArgs, _: Arc<World>) -> anyhow::Result<Rec> {
        args.check()?;
        Ok(Rec {
            what: String::new(),
        })
    }

    pub fn event(&mut self, _: &World, _: &feedtta::session::Event, _: bool) -> Option<String> {
        None
    }

    pub fn event_waiting(&mut self, _: &World, _: &feedtta::session::Event) -> Option<String> {
        None
    }

    pub fn adapt_step(&mut self, _: &AdaptStep<'_>) -> Option<String> {
        None
    }

    pub fn close_on_ctrl_c(&self) {}

    pub fn finish(self) -> anyhow::Result<()> {
        let _ = self.what;
        Ok(())
    }
}
