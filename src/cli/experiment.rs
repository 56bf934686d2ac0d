//! `feedtta experiment NAME`: the paper's analyses on the synthetic benchmark, written as
//! markdown tables (with the command above each) into `docs/results.md`, and their curves as
//! CSV and SVG next to it.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use feedtta::learn::adapt::{AdaptConfig, AdaptReport, Order};
use feedtta::learn::experiment::{Variant, VariantResult, run_variants, svg_plot};
use feedtta::learn::{Method, RegKind};
use feedtta::oracle::OracleSpec;

use super::args::{UsageError, load_policy, load_world};

pub const NAMES: &[&str] = &[
    "methods",
    "regularizers",
    "feedback-accuracy",
    "first-k",
    "interval",
    "forgetting",
    "dense",
    "order",
    "grid",
    "path-length",
    "exploration",
];

#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// One of: methods, regularizers, feedback-accuracy, first-k, interval, forgetting, dense,
    /// order, grid, path-length, exploration, or all.
    pub name: String,
    #[arg(long, default_value = "synth:7")]
    pub world: String,
    #[command(flatten)]
    pub data: super::args::DataArgs,
    /// Comma-separated seeds.
    #[arg(long, default_value = "1,2,3")]
    pub seeds: String,
    /// Stream length cap per run (default: the whole stream).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Markdown file the tables go to (curves go to `<dir>/results/`).
    #[arg(long, default_value = "docs/results.md")]
    pub out: PathBuf,
    /// Worker threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Policy to adapt (default: the world's cached base policy, trained once if missing);
    /// a policy trained on another world gives the cross-task runs of the paper's Table 11.
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Section name in --out [default: NAME]: several worlds' tables side by side.
    #[arg(long)]
    pub label: Option<String>,
    /// The command line's world and data flags as typed, for the tables' captions (set
    /// before the flags are folded into an absolute spec).
    #[arg(skip)]
    pub as_typed: String,
}

/// The default FeedTTA+SGR run (`feedtta adapt`'s defaults), which every variant modifies.
fn base_config(episodes: Option<usize>) -> AdaptConfig {
    AdaptConfig {
        episodes,
        ..AdaptConfig::default()
    }
}

/// The `adapt` flags that spell out `config`'s learner settings, for the tables' captions.
fn default_flags(config: &AdaptConfig) -> String {
    let l = &config.learner;
    format!(
        "--rollout {} --lr {} --gamma {} --clip {} --reg {} --p {} --alpha {} --oracle {}",
        config.rollout,
        l.lr,
        l.gamma,
        l.max_grad_norm.unwrap_or(0.0),
        serde_json::to_value(l.reg.kind)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default(),
        l.reg.p,
        l.reg.alpha,
        config.oracle
    )
}

fn variant(
    label: &str,
    flags: &str,
    base: &AdaptConfig,
    edit: impl FnOnce(&mut AdaptConfig),
) -> anyhow::Result<Variant> {
    let mut config = base.clone();
    edit(&mut config);
    config.learner = config
        .learner
        .check()
        .map_err(|e| anyhow::anyhow!("{label}: {e}"))?;
    Ok(Variant {
        label: label.to_string(),
        flags: flags.to_string(),
        config,
    })
}

fn variants(name: &str, base: &AdaptConfig) -> anyhow::Result<Vec<Variant>> {
    let method = |m: Method| {
        move |c: &mut AdaptConfig| {
            c.learner.method = m;
            if m != Method::Feedtta && m != Method::Dense {
                c.learner.reg.kind = RegKind::None;
            }
        }
    };
    let reg = |k: RegKind, alpha: f32| {
        move |c: &mut AdaptConfig| {
            c.learner.reg.kind = k;
            c.learner.reg.alpha = alpha;
        }
    };
    let oracle = |o: OracleSpec| move |c: &mut AdaptConfig| c.oracle = o;
    let mut v = Vec::new();
    match name {
        "methods" => {
            v.push(variant(
                "none",
                "--method none",
                base,
                method(Method::None),
            )?);
            // Entropy minimisation needs a smaller step: 1e-4 was the best of 1e-5, 1e-4 and
            // 1e-3 for both on synth:7 (at FeedTTA's 3e-3 they collapse).
            let entropy_lr = |m: Method| {
                move |c: &mut AdaptConfig| {
                    method(m)(c);
                    c.learner.lr = 1e-4;
                }
            };
            v.push(variant(
                "tent",
                "--method tent --lr 0.0001",
                base,
                entropy_lr(Method::Tent),
            )?);
            v.push(variant(
                "fstta",
                "--method fstta --lr 0.0001",
                base,
                entropy_lr(Method::Fstta),
            )?);
            v.push(variant(
                "feedtta + sgr",
                "--method feedtta --reg sgr",
                base,
                |_| {},
            )?);
        }
        "regularizers" => {
            v.push(variant(
                "none",
                "--reg none",
                base,
                reg(RegKind::None, 0.0),
            )?);
            v.push(variant(
                "gd (alpha 0)",
                "--reg gd",
                base,
                reg(RegKind::Gd, 0.0),
            )?);
            v.push(variant(
                "gs (alpha +0.2)",
                "--reg gs --alpha 0.2",
                base,
                reg(RegKind::Gs, 0.2),
            )?);
            v.push(variant(
                "sgr (alpha -0.2)",
                "--reg sgr --alpha -0.2",
                base,
                |_| {},
            )?);
        }
        "feedback-accuracy" => {
            for a in [0.5, 0.6, 0.7, 0.8, 0.9, 1.0] {
                let spec = if a == 1.0 {
                    OracleSpec::Gt
                } else {
                    OracleSpec::Noisy { accuracy: a }
                };
                v.push(variant(
                    &format!("{:.0} %", a * 100.0),
                    &format!("--oracle {spec}"),
                    base,
                    oracle(spec.clone()),
                )?);
            }
        }
        "first-k" => {
            for f in [0.1, 0.2, 0.4, 0.6, 0.8, 1.0] {
                let spec = OracleSpec::FirstK { fraction: f };
                v.push(variant(
                    &format!("first {:.0} %", f * 100.0),
                    &format!("--oracle {spec}"),
                    base,
                    oracle(spec.clone()),
                )?);
            }
        }
        "interval" => {
            for k in [1, 2, 4, 10, 20, 100] {
                let spec = OracleSpec::Interval { every: k };
                v.push(variant(
                    &format!("every {k}"),
                    &format!("--oracle {spec}"),
                    base,
                    oracle(spec.clone()),
                )?);
            }
        }
        "forgetting" => {
            v.push(variant("feedtta + sgr", "--eval-seen", base, |c| {
                c.eval_seen = true
            })?);
        }
        "dense" => {
            v.push(variant(
                "binary feedback (feedtta + sgr)",
                "--method feedtta",
                base,
                |_| {},
            )?);
            v.push(variant(
                "dense distance reward",
                "--method dense",
                base,
                method(Method::Dense),
            )?);
        }
        "order" => {
            v.push(variant("general", "--order general", base, |c| {
                c.order = Order::General
            })?);
            v.push(variant("continual", "--order continual", base, |c| {
                c.order = Order::Continual
            })?);
            v.push(variant("per-scene", "--order per-scene", base, |c| {
                c.order = Order::PerScene
            })?);
        }
        "grid" => {
            for p in [0.01, 0.05, 0.1, 0.2, 0.3] {
                for alpha in [-0.01, -0.025, -0.05, -0.075, -0.1, -0.2, -0.3] {
                    v.push(variant(
                        &format!("p {p} alpha {alpha}"),
                        &format!("--p {p} --alpha {alpha}"),
                        base,
                        |c| {
                            c.learner.reg.p = p;
                            c.learner.reg.alpha = alpha;
                        },
                    )?);
                }
            }
        }
        "path-length" | "exploration" => {
            v.push(variant("feedtta + sgr", "", base, |_| {})?);
        }
        _ => {
            return Err(UsageError(format!(
                "unknown experiment `{name}` (expected one of {} or all)",
                NAMES.join(", ")
            ))
            .into());
        }
    }
    Ok(v)
}

fn delta_sr(r: &AdaptReport) -> f64 {
    r.metrics.sr - r.base_metrics.sr
}
fn delta_held(r: &AdaptReport) -> f64 {
    r.heldout_metrics.sr - r.heldout_base_metrics.sr
}

fn standard_table(results: &[VariantResult]) -> String {
    let mut t = String::from(
        "| variant | stream SR | Δ stream SR | stream SPL | stream ASR | held-out SR | Δ held-out SR | held-out ASR |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    if let Some(first) = results.first() {
        let _ = writeln!(
            t,
            "| base policy | {} | | {} | | {} | | |",
            first.stat(|r| r.base_metrics.sr),
            first.stat(|r| r.base_metrics.spl),
            first.stat(|r| r.heldout_base_metrics.sr)
        );
    }
    for v in results {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            v.variant.label,
            v.stat(|r| r.metrics.sr),
            v.stat(delta_sr),
            v.stat(|r| r.metrics.spl),
            v.stat(|r| r.metrics.asr.unwrap_or(f64::NAN)),
            v.stat(|r| r.heldout_metrics.sr),
            v.stat(delta_held),
            v.stat(|r| r.heldout_metrics.asr.unwrap_or(f64::NAN)),
        );
    }
    t
}

fn forgetting_table(results: &[VariantResult]) -> String {
    let mut t = String::from(
        "| variant | val-seen SR, base | val-seen SR, after adapting on val-unseen | change | val-seen SPL, base | after |\n| --- | --- | --- | --- | --- | --- |\n",
    );
    for v in results {
        let seen = |r: &AdaptReport| r.seen_metrics.as_ref().map(|m| m.sr).unwrap_or(f64::NAN);
        let base = |r: &AdaptReport| {
            r.seen_base_metrics
                .as_ref()
                .map(|m| m.sr)
                .unwrap_or(f64::NAN)
        };
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} |",
            v.variant.label,
            v.stat(base),
            v.stat(seen),
            v.stat(|r| seen(r) - base(r)),
            v.stat(|r| r
                .seen_base_metrics
                .as_ref()
                .map(|m| m.spl)
                .unwrap_or(f64::NAN)),
            v.stat(|r| r.seen_metrics.as_ref().map(|m| m.spl).unwrap_or(f64::NAN)),
        );
    }
    t
}

fn grid_table(results: &[VariantResult]) -> String {
    let ps = [0.01, 0.05, 0.1, 0.2, 0.3];
    let alphas = [-0.01, -0.025, -0.05, -0.075, -0.1, -0.2, -0.3];
    let mut t = String::from(
        "Held-out SR gain over the base (mean over seeds); rows p, columns alpha.\n\n| p / alpha |",
    );
    for a in alphas {
        let _ = write!(t, " {a} |");
    }
    t += "\n| --- |";
    t += &" --- |".repeat(alphas.len());
    t += "\n";
    for (i, p) in ps.iter().enumerate() {
        let _ = write!(t, "| {p} |");
        for j in 0..alphas.len() {
            let v = &results[i * alphas.len() + j];
            let _ = write!(t, " {:+.2} |", v.stat(delta_held).mean);
        }
        t += "\n";
    }
    t
}

fn path_length_table(results: &[VariantResult]) -> String {
    let edges = [0.0, 8.0, 12.0, 16.0, 20.0, f64::INFINITY];
    let mut t = String::from(
        "| ground-truth path length | episodes per run | SR base | SR adapted |\n| --- | --- | --- | --- |\n",
    );
    for w in edges.windows(2) {
        let (lo, hi) = (w[0], w[1]);
        let label = if hi.is_infinite() {
            format!("≥ {lo} m")
        } else {
            format!("{lo}–{hi} m")
        };
        let v = &results[0];
        let rate = |r: &AdaptReport, base: bool| {
            let eps: Vec<_> = r
                .per_episode
                .iter()
                .filter(|e| e.gt_path_length >= lo && e.gt_path_length < hi)
                .collect();
            let hits = eps
                .iter()
                .filter(|e| if base { e.base_success } else { e.success })
                .count();
            100.0 * hits as f64 / eps.len().max(1) as f64
        };
        let count = v.stat(|r| {
            r.per_episode
                .iter()
                .filter(|e| e.gt_path_length >= lo && e.gt_path_length < hi)
                .count() as f64
        });
        let _ = writeln!(
            t,
            "| {label} | {:.0} | {} | {} |",
            count.mean,
            v.stat(|r| rate(r, true)),
            v.stat(|r| rate(r, false))
        );
    }
    t
}

fn exploration_table(results: &[VariantResult]) -> String {
    let mut t = String::from(
        "| transition (base → adapted) | episodes per run | TL base | TL adapted | TL increase |\n| --- | --- | --- | --- | --- |\n",
    );
    let v = &results[0];
    for (label, from, to) in [
        ("fail → success", false, true),
        ("success → success", true, true),
        ("success → fail", true, false),
        ("fail → fail", false, false),
    ] {
        let pick = |r: &AdaptReport| {
            r.per_episode
                .iter()
                .filter(|e| e.base_success == from && e.success == to)
                .cloned()
                .collect::<Vec<_>>()
        };
        let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len().max(1) as f64;
        let _ = writeln!(
            t,
            "| {label} | {:.0} | {} | {} | {} |",
            v.stat(|r| pick(r).len() as f64).mean,
            v.stat(|r| mean(&pick(r).iter().map(|e| e.base_tl).collect::<Vec<_>>())),
            v.stat(|r| mean(&pick(r).iter().map(|e| e.tl).collect::<Vec<_>>())),
            v.stat(|r| mean(&pick(r).iter().map(|e| e.tl - e.base_tl).collect::<Vec<_>>())),
        );
    }
    t
}

/// Curves keep every this many episodes (and the last), to keep the files small.
const CURVE_STRIDE: usize = 10;

/// Replaces (or appends) the section of `name` in the markdown file.
fn write_section(path: &Path, name: &str, body: &str) -> anyhow::Result<()> {
    let begin = format!("<!-- experiment:{name} -->");
    let end = format!("<!-- /experiment:{name} -->");
    let old = match std::fs::read_to_string(path) {
        Ok(s) => s,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::from(
            "# Results on the synthetic benchmark\n\nEvery table is written by the command above it (`feedtta experiment NAME`); mean ± standard deviation over the seeds listed. SR, SPL and ASR in percent.\n",
        ),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let section = format!("{begin}\n{body}{end}\n");
    let new = match (old.find(&begin), old.find(&end)) {
        (Some(a), Some(b)) if b > a => format!(
            "{}{}{}",
            &old[..a],
            section,
            &old[b + end.len()..].trim_start_matches('\n')
        ),
        _ => format!(
            "{}\n{}",
            old.trim_end_matches('\n').to_string() + "\n",
            section
        ),
    };
    feedtta::policy::checkpoint::write_atomic(path, new.as_bytes())?;
    Ok(())
}

fn curves(dir: &Path, name: &str, results: &[VariantResult]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut csv = String::from("variant,seed,episode,cumulative_sr,weight_l1\n");
    let mut sr = Vec::new();
    let mut l1 = Vec::new();
    for v in results {
        for (seed, r) in &v.reports {
            let n = r.curves.cumulative_sr.len();
            for (i, (s, w)) in r
                .curves
                .cumulative_sr
                .iter()
                .zip(&r.curves.weight_l1)
                .enumerate()
            {
                if (i + 1) % CURVE_STRIDE == 0 || i + 1 == n {
                    let _ = writeln!(
                        csv,
                        "\"{}\",{seed},{},{s:.4},{w:.4}",
                        v.variant.label,
                        i + 1
                    );
                }
            }
        }
        let n = v
            .reports
            .iter()
            .map(|(_, r)| r.curves.cumulative_sr.len())
            .min()
            .unwrap_or(0);
        let mean = |f: &dyn Fn(&AdaptReport) -> &Vec<f64>| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    v.reports.iter().map(|(_, r)| f(r)[i]).sum::<f64>() / v.reports.len() as f64
                })
                .collect()
        };
        sr.push((v.variant.label.clone(), mean(&|r| &r.curves.cumulative_sr)));
        let base_l1 = v
            .reports
            .first()
            .and_then(|(_, r)| r.curves.weight_l1.first().copied())
            .unwrap_or(0.0);
        l1.push((
            v.variant.label.clone(),
            mean(&|r| &r.curves.weight_l1)
                .into_iter()
                .map(|x| x - base_l1)
                .collect(),
        ));
    }
    std::fs::write(dir.join(format!("{name}.csv")), csv)?;
    std::fs::write(
        dir.join(format!("{name}_sr.svg")),
        svg_plot(
            &format!("{name}: cumulative SR over the stream"),
            "cumulative SR (%)",
            &sr,
        ),
    )?;
    std::fs::write(
        dir.join(format!("{name}_weight_l1.svg")),
        svg_plot(
            &format!("{name}: change of the adapted weights' L1 norm"),
            "Δ L1",
            &l1,
        ),
    )?;
    Ok(())
}

pub fn experiment(args: &ExperimentArgs) -> anyhow::Result<()> {
    let seeds: Vec<u64> = args
        .seeds
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<u64>()
                .map_err(|_| UsageError(format!("bad seed `{s}` in --seeds")))
        })
        .collect::<Result<_, _>>()?;
    let names: Vec<&str> = if args.name == "all" {
        NAMES.to_vec()
    } else {
        vec![args.name.as_str()]
    };
    let base = base_config(args.episodes);
    // Validate every name before any work.
    for n in &names {
        variants(n, &base)?;
    }
    let world = load_world(&args.world)?;
    let (model, params, _, _) = load_policy(&world, &args.world, args.policy.as_deref())?;
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let dir = args
        .out
        .parent()
        .map(|p| p.join("results"))
        .unwrap_or_else(|| PathBuf::from("results"));
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    for name in names {
        let vs = variants(name, &base)?;
        let bar = indicatif::ProgressBar::new((vs.len() * seeds.len()) as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "  {name:<18} {{bar:30}} {{pos}}/{{len}} runs  eta {{eta}}"
            ))
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        let started = std::time::Instant::now();
        let results = run_variants(&world, &model, &params, &vs, &seeds, threads, &|done, _| {
            bar.set_position(done as u64)
        })?;
        bar.finish_and_clear();
        let table = match name {
            "forgetting" => forgetting_table(&results),
            "grid" => grid_table(&results),
            "path-length" => path_length_table(&results),
            "exploration" => exploration_table(&results),
            _ => standard_table(&results),
        };
        let episodes = args
            .episodes
            .map(|n| format!(" --episodes {n}"))
            .unwrap_or_default();
        let seeds_flag = if args.seeds == "1,2,3" {
            String::new()
        } else {
            format!(" --seeds {}", args.seeds)
        };
        let label = args.label.as_deref().unwrap_or(name);
        let world_flags = if args.as_typed.is_empty() {
            format!("--world {}", args.world)
        } else {
            args.as_typed.clone()
        };
        let policy_flag = args
            .policy
            .as_ref()
            .map(|p| format!(" --policy {}", p.display()))
            .unwrap_or_default();
        let label_flag = args
            .label
            .as_ref()
            .map(|l| format!(" --label {l}"))
            .unwrap_or_default();
        let mut body = format!(
            "## {label}\n\n```sh\nfeedtta experiment {name} {world_flags}{policy_flag}{seeds_flag}{episodes}{label_flag}\n```\n\nSeeds {}; each run is `feedtta adapt {world_flags}{policy_flag} --seed S` with the defaults `{}`",
            args.seeds,
            default_flags(&base)
        );
        match name {
            "grid" => body += ", and `--p P --alpha A` for each cell.\n\n",
            _ if vs.iter().all(|v| v.flags.is_empty()) => body += ".\n\n",
            _ => {
                body += ", and per variant:\n\n";
                for v in &vs {
                    let _ = writeln!(body, "- {}: `{}`", v.label, v.flags);
                }
                body += "\n";
            }
        }
        body += &table;
        if name != "grid" {
            let _ = writeln!(
                body,
                "\nCurves: `results/{label}.csv` (every {CURVE_STRIDE}th episode), `results/{label}_sr.svg`, `results/{label}_weight_l1.svg`.\n"
            );
            curves(&dir, label, &results)?;
        }
        write_section(&args.out, label, &body)?;
        println!(
            "{name}: {} runs in {:.0} s",
            vs.len() * seeds.len(),
            started.elapsed().as_secs_f64()
        );
        println!("{table}");
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
