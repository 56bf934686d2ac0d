//! `feedtta adapt`: a policy adapted online on a stream of episodes with simulated
//! feedback, scored as the paper's tables are.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::args::{LearnerArgs, SourceArgs, UsageError, load_policy, load_world, parse_rollout};
use feedtta::learn::base::cache_dir;

#[derive(Debug, Args)]
pub struct AdaptArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    #[command(flatten)]
    pub learner: LearnerArgs,
    /// gt, noisy:ACCURACY, inverted, first-k:FRACTION, interval:K, llm (see --llm-*), or a
    /// simulated team taking turns: team:A,B,... of those (team:gt,gt,inverted).
    #[arg(long, default_value = "gt")]
    pub oracle: String,
    #[command(flatten)]
    pub llm: LlmArgs,
    /// general, continual or per-scene.
    #[arg(long, default_value = "general")]
    pub order: String,
    /// greedy or sample:TEMPERATURE [default: sample:0.5].
    #[arg(long)]
    pub rollout: Option<String>,
    /// Stream length (default: every stream episode once).
    #[arg(long)]
    pub episodes: Option<usize>,
    #[arg(long, default_value_t = feedtta::learn::seeds::DEFAULT_SEED)]
    pub seed: u64,
    /// Write the report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also write wall-clock medians into the JSON (they make it differ run to run).
    #[arg(long)]
    pub timing: bool,
    /// After the stream, score the adapted policy on val-seen beside the base (forgetting).
    #[arg(long)]
    pub eval_seen: bool,
    /// Draw the per-house learning curve (SR of the k-th episode in its house) as SVG here.
    #[arg(long, value_name = "FILE.svg")]
    pub house_curve: Option<PathBuf>,
    #[command(flatten)]
    pub rerun: super::rerun::RerunArgs,
}

/// The language-model oracle (`--oracle llm`): an OpenAI-compatible chat-completions server.
#[derive(Debug, Clone, Args)]
pub struct LlmArgs {
    /// Server base URL (`.../v1`; `/chat/completions` is appended unless present).
    #[arg(long)]
    pub llm_url: Option<String>,
    /// Model name the server knows.
    #[arg(long)]
    pub llm_model: Option<String>,
    /// Environment variable holding the API key (the key itself never goes on the command line).
    #[arg(long, value_name = "VAR")]
    pub llm_key_env: Option<String>,
    /// Send the final panorama as an image (true) or a text description of it (false).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub llm_vision: bool,
    /// Directory of prompt files replacing the built-in ones (see prompts/README.md).
    #[arg(long)]
    pub llm_prompts: Option<PathBuf>,
    /// Answer cache [default: the feedtta cache directory, `llm/`].
    #[arg(long)]
    pub llm_cache: Option<PathBuf>,
    /// Seconds to wait for one answer.
    #[arg(long, default_value_t = 60.0)]
    pub llm_timeout: f64,
    /// Retries after a failed request (with exponential backoff from 0.5 s).
    #[arg(long, default_value_t = 3)]
    pub llm_retries: u32,
}

impl LlmArgs {
    pub fn config(&self) -> feedtta::oracle::llm::LlmConfig {
        feedtta::oracle::llm::LlmConfig {
            url: self.llm_url.clone().unwrap_or_default(),
            model: self.llm_model.clone().unwrap_or_default(),
            key_env: self.llm_key_env.clone(),
            vision: self.llm_vision,
            prompts: self.llm_prompts.clone(),
            cache: Some(
                self.llm_cache
                    .clone()
                    .unwrap_or_else(|| cache_dir().join("llm")),
            ),
            timeout_secs: self.llm_timeout,
            retries: self.llm_retries,
            ..Default::default()
        }
    }
}

fn print_row(name: &str, r: &feedtta::learn::adapt::TableRow) {
    let opt = |x: Option<f64>| x.map(|v| format!("{v:.2}")).unwrap_or_else(|| "-".into());
    println!(
        "  {name:<22} {:>5} {:>6.2} {:>6.2} {:>6.2} {:>6.2} {:>6.2} {:>6} {:>6} {:>6} {:>6} {:>6}",
        r.episodes,
        r.tl,
        r.ne,
        r.sr,
        r.osr,
        r.spl,
        opt(r.rgs),
        opt(r.rgspl),
        opt(r.asr),
        opt(r.psr),
        opt(r.csr)
    );
}

pub fn adapt(args: &AdaptArgs) -> anyhow::Result<()> {
    use feedtta::learn::adapt::{AdaptConfig, Order, run_adapt_observed};
    use feedtta::oracle::OracleSpec;
    use feedtta::policy::agent::Agent;

    let usage = |e: String| -> anyhow::Error { UsageError(e).into() };
    let defaults = AdaptConfig::default();
    let split = args.source.split.split;
    let learner = args.learner.config()?;
    let mut oracle: OracleSpec = args
        .oracle
        .parse()
        .map_err(|e: feedtta::oracle::OracleError| usage(e.to_string()))?;
    let specs: Vec<&mut OracleSpec> = match &mut oracle {
        OracleSpec::Team { members } => members.iter_mut().collect(),
        one => vec![one],
    };
    for spec in specs {
        if let OracleSpec::Llm(c) = spec {
            *c = args.llm.config();
            // Fail now on a missing URL, model or key, not after the policy is loaded.
            feedtta::oracle::llm::LlmOracle::new(c.clone()).map_err(|e| usage(e.to_string()))?;
        }
    }
    let order: Order = args.order.parse().map_err(usage)?;
    let members = match &oracle {
        OracleSpec::Team { members } => members.len(),
        _ => 1,
    };
    if learner.team.overlap > members {
        return Err(usage(format!(
            "--overlap {}: must lie in [1, {members}] (the team's size; give --oracle team:A,B,...)",
            learner.team.overlap
        )));
    }
    let rollout = parse_rollout(args.rollout.as_deref(), defaults.rollout)?;
    if oracle == OracleSpec::Human {
        return Err(usage(
            feedtta::oracle::OracleError::NeedsFrontEnd.to_string(),
        ));
    }
    let world = load_world(&args.source.world.spec)?;
    let (model, params, meta, policy_path) = load_policy(
        &world,
        &args.source.world.spec,
        args.source.policy.as_deref(),
    )?;
    let config = AdaptConfig {
        split,
        learner,
        oracle,
        order,
        rollout,
        episodes: args.episodes,
        seed: args.seed,
        eval_seen: args.eval_seen,
        ..defaults
    };
    let record = serde_json::json!({
        "world": args.source.world.spec,
        "split": split,
        "policy": policy_path.display().to_string(),
        "policy_digest": meta.param_digest,
        "method": config.learner.method.name(),
        "reg": config.learner.reg.kind,
        "p": config.learner.reg.p,
        "alpha": config.learner.reg.alpha,
        "lr": config.learner.lr,
        "optimizer": config.learner.optimizer,
        "max_grad_norm": config.learner.max_grad_norm,
        "gamma": config.learner.gamma,
        "oracle": config.oracle.to_string(),
        "order": args.order,
        "rollout": config.rollout.to_string(),
        "episodes": config.episodes,
        "seed": config.seed,
        "baseline": args.learner.settings.baseline,
        "heldout_fraction": config.heldout_fraction,
        "adaptable_parameters": model.num_adaptable(),
    });
    let mut record = record;
    if !config.learner.labels.is_default()
        && let Some(map) = record.as_object_mut()
    {
        // Only when set, so the paper's runs keep their records byte for byte.
        map.insert(
            "labels".into(),
            serde_json::to_value(config.learner.labels)?,
        );
    }
    if let Some(map) = record.as_object_mut() {
        // The same for memory and place inputs (absent: off).
        if let Some(w) = config.learner.memory {
            map.insert("memory".into(), serde_json::json!({ "weight": w }));
        }
        if config.learner.places {
            map.insert("places".into(), true.into());
        }
        if config.learner.map {
            map.insert("map".into(), true.into());
        }
        if !config.learner.team.is_default() {
            map.insert("team".into(), serde_json::to_value(config.learner.team)?);
        }
    }
    let mut agent = Agent::new(model, world.lexicon.clone(), feedtta::sim::DEFAULT_STEP_CAP);
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("  {bar:40} {pos}/{len} episodes  eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let world = std::sync::Arc::new(world);
    let mut rec = super::rerun::Rec::start(&args.rerun, world.clone())?;
    rec.close_on_ctrl_c();
    let mut report = run_adapt_observed(
        &world,
        &mut agent,
        &params,
        &config,
        record,
        true,
        &mut |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
        &mut |step| {
            if let Some(w) = rec.adapt_step(step) {
                bar.suspend(|| eprintln!("warning: {w}"));
            }
        },
    )?;
    bar.finish_and_clear();
    rec.finish()?;
    println!(
        "{} on {} {} ({} order, {} rollouts, oracle {}), seed {}",
        config.learner.method.name(),
        args.source.world.spec,
        split,
        args.order,
        config.rollout,
        config.oracle,
        args.seed
    );
    println!(
        "  {:<22} {:>5} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6}",
        "", "N", "TL", "NE", "SR", "OSR", "SPL", "RGS", "RGSPL", "ASR", "PSR", "CSR"
    );
    print_row("stream: base", &report.base_metrics);
    if let Some(g) = &report.base_greedy_metrics {
        print_row("stream: base (greedy)", g);
    }
    print_row("stream: adapted", &report.metrics);
    print_row("held-out: base", &report.heldout_base_metrics);
    print_row("held-out: adapted", &report.heldout_metrics);
    if let (Some(b), Some(a)) = (&report.seen_base_metrics, &report.seen_metrics) {
        print_row("val-seen: base", b);
        print_row("val-seen: adapted", a);
    }
    let q = &report.oracle_quality;
    let pc = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.1} %"));
    println!(
        "  oracle {}: accuracy {}, recall {}, precision {} over {} judged episodes; {} without feedback",
        q.oracle,
        pc(q.agreement.accuracy),
        pc(q.agreement.recall),
        pc(q.agreement.precision),
        q.agreement.labels,
        q.no_feedback
    );
    if q.stats.calls + q.stats.cached > 0 {
        println!(
            "  model calls {}, cached answers {}, answers neither Yes nor No {}",
            q.stats.calls, q.stats.cached, q.stats.invalid_answers
        );
    }
    let self_labelled = report
        .per_episode
        .iter()
        .filter(|e| e.self_label.is_some())
        .count();
    let labels = config.learner.labels.describe();
    println!(
        "  labels: {} asked of {} episodes{}; {self_labelled} self-labelled",
        report.labels_used,
        report.per_episode.len(),
        if labels.is_empty() {
            String::new()
        } else {
            format!(" ({labels})")
        },
    );
    println!(
        "  success predictor vs ground truth over {} episodes: {}",
        report.predictor.judged,
        report.predictor.describe()
    );
    let bins: Vec<String> = report
        .house_curve
        .bins
        .iter()
        .map(|b| {
            let sr = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.0}"));
            format!("{} {}/{}", b.label(), sr(b.sr), sr(b.base_sr))
        })
        .collect();
    println!(
        "  SR of the k-th episode in its house (adapted/base): {}",
        bins.join(" · ")
    );
    for a in &report.annotators {
        let pc = |x: Option<f64>| x.map_or("-".into(), |v| format!("{:.0} %", v * 100.0));
        println!(
            "  annotator {:<14} {:>4} labels, gold {} right of {}, weight {:.2}{}; true accuracy {}",
            a.name,
            a.labels,
            pc(a.gold_accuracy),
            a.gold_answers,
            a.weight,
            a.quarantined_at
                .map(|q| format!(", quarantined at their label {q}"))
                .unwrap_or_default(),
            pc(a.accuracy),
        );
    }
    if let Some(h) = &report.health {
        let last = h
            .gold_sr
            .iter()
            .rev()
            .find_map(|g| Some((g.adapted_sr?, g.base_sr?)));
        println!(
            "  plasticity alarm: {} over {} gold episodes{}{}",
            match h.alarms.len() {
                0 => "never fired".to_string(),
                n => format!(
                    "fired {n} time{} (first at episode {})",
                    if n == 1 { "" } else { "s" },
                    h.alarms[0] + 1
                ),
            },
            h.gold_sr.len(),
            h.frozen_at
                .map(|f| format!(", updates frozen from episode {}", f + 1))
                .unwrap_or_default(),
            last.map(|(a, b)| format!("; last window: gold SR {a:.0} against the base's {b:.0}"))
                .unwrap_or_default(),
        );
    }
    if let Some(o) = &report.overlap {
        let f = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.2}"));
        println!(
            "  overlap {} ({}): {} episodes, merged labels {} % right, {} without a label; Fleiss' κ {}",
            o.k,
            o.merge,
            o.items,
            o.merged_accuracy.map_or("-".into(), |a| format!("{a:.1}")),
            o.no_label,
            f(o.fleiss_kappa)
        );
        for p in &o.pairs {
            println!(
                "    κ {} / {}: {} over {} episodes",
                p.a,
                p.b,
                f(p.kappa),
                p.items
            );
        }
    }
    if let Some(m) = &report.memory {
        println!(
            "  memory: {} episodes in {} houses, {} viewpoints walked, {} state values",
            m.episodes, m.houses, m.viewpoints, m.state_values
        );
    }
    if let Some(m) = &report.map {
        println!(
            "  map: {} walks in {} houses, {} places stood at, {} state values",
            m.walks, m.houses, m.places, m.state_values
        );
    }
    if let Some(path) = &args.house_curve {
        // Named without the data's path: the SVG goes into documents people share.
        let world = feedtta::world::spec::WorldSpec::parse(&args.source.world.spec)
            .map_or_else(|_| "world".to_string(), |w| w.label());
        let title = format!("{world} {split}: SR of the k-th episode in its house");
        std::fs::write(path, report.house_curve.svg(&title))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let t = &report.timing;
    println!(
        "  timing: rollout {} us, update {} us (medians)",
        t.rollout_us_median
            .map(|x| format!("{x:.0}"))
            .unwrap_or_else(|| "-".into()),
        t.update_us_median
            .map(|x| format!("{x:.0}"))
            .unwrap_or_else(|| "-".into())
    );
    if let Some(path) = &args.json {
        if !args.timing {
            report.timing.rollout_us_median = None;
            report.timing.update_us_median = None;
        }
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
