//! `feedtta experiment NAME`: the paper's analyses on the synthetic benchmark, written as
//! markdown tables (with the command above each) into `docs/results.md`, and their curves as
//! CSV and SVG next to it.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use feedtta::learn::adapt::AdaptReport;
use feedtta::learn::experiment::catalogue::{NAMES, base_config, default_flags, variants};
use feedtta::learn::experiment::tables::{
    budget_axes, budget_variant, delta_held, delta_sr, table_for,
};
use feedtta::learn::experiment::{VariantResult, run_variants};
use feedtta::plot;

use super::args::{UsageError, load_policy, load_world};

/// Experiments run on `synth:7` unless told otherwise (the world the paper's tables here
/// were reproduced on).
#[derive(Debug, Args)]
#[command(mut_arg("world", |a| a.default_value("synth:7")))]
pub struct ExperimentArgs {
    /// One of: methods, regularizers, feedback-accuracy, first-k, interval, forgetting, dense,
    /// order, grid, path-length, exploration, budget, annotators, or all.
    pub name: String,
    #[command(flatten)]
    pub world: super::args::WorldArgs,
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
            // Exactly the newline the section ends with: text written by hand after the
            // last section (the real-scan prose) keeps its blank line.
            old[b + end.len()..]
                .strip_prefix('\n')
                .unwrap_or(&old[b + end.len()..])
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
        plot::document(
            &format!("{name}: cumulative SR over the stream"),
            "cumulative SR (%)",
            &sr,
        ),
    )?;
    std::fs::write(
        dir.join(format!("{name}_weight_l1.svg")),
        plot::document(
            &format!("{name}: change of the adapted weights' L1 norm"),
            "Δ L1",
            &l1,
        ),
    )?;
    Ok(())
}

/// The budget experiment's plot (held-out gain against labels used, one line per rule) and
/// every run's figures as CSV.
fn gains(dir: &Path, name: &str, results: &[VariantResult]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut csv =
        String::from("variant,seed,labels_used,heldout_sr_gain,stream_sr_gain,predictor_auroc\n");
    for v in results {
        for (seed, r) in &v.reports {
            let _ = writeln!(
                csv,
                "\"{}\",{seed},{},{:.4},{:.4},{}",
                v.variant.label,
                r.labels_used,
                delta_held(r),
                delta_sr(r),
                r.predictor
                    .auroc
                    .map_or_else(String::new, |a| format!("{a:.4}"))
            );
        }
    }
    std::fs::write(dir.join(format!("{name}.csv")), csv)?;
    let (rules, budgets) = budget_axes(results);
    let series: Vec<(String, Vec<f64>)> = rules
        .iter()
        .map(|rule| {
            let ys = budgets
                .iter()
                .map(|b| {
                    budget_variant(results, rule, b).map_or(f64::NAN, |v| v.stat(delta_held).mean)
                })
                .collect();
            (rule.clone(), ys)
        })
        .collect();
    let ticks: Vec<String> = budgets
        .iter()
        .map(|b| b.trim_end_matches(" labels").to_string())
        .collect();
    std::fs::write(
        dir.join(format!("{name}_gain.svg")),
        plot::categories(
            &format!("{name}: held-out SR gain against labels used"),
            "labels used",
            &ticks,
            "Δ held-out SR (points)",
            &series,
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
        variants(n, &base).map_err(|e| UsageError(e.to_string()))?;
    }
    let world = load_world(&args.world.spec)?;
    let (model, params, _, _) = load_policy(&world, &args.world.spec, args.policy.as_deref())?;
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
        let table = table_for(name, &results);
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
            format!("--world {}", args.world.spec)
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
            "budget" => {
                body += ", and per rule `--budget N` (left out for all labels) with:\n\n";
                for v in vs.iter().filter(|v| v.label.ends_with(", all labels")) {
                    let rule = v.label.trim_end_matches(", all labels");
                    let _ = writeln!(body, "- {rule}: `{}`", v.flags);
                }
                body += "\n";
            }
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
        if name == "budget" {
            let _ = writeln!(
                body,
                "\nPlot: `results/{label}_gain.svg` (Δ held-out SR against labels used, mean over seeds); every run in `results/{label}.csv`.\n"
            );
            gains(&dir, label, &results)?;
        } else if name != "grid" {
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
