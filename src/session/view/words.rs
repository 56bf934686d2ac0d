//! The view in words: the lines both front ends show (the rule, the last answer's echo, the
//! pace, the history, what memory did), from the view model alone.

use super::*;

impl LastAnswer {
    /// What the learner did with the answer: `weights L1 +0.0012 (gradient 0.123)` or `no
    /// update`.
    pub fn effect(&self) -> String {
        let weights = match (self.weight_change, self.grad_norm) {
            (Some(d), Some(g)) => format!("weights L1 {d:+.4} (gradient {g:.3})"),
            _ => "no update".to_string(),
        };
        match self.stop_words() {
            Some(w) => format!("{w}; {weights}"),
            None => weights,
        }
    }

    /// What the update did to stopping where the episode ended, in words that say whether
    /// that went the label's way; for a walk that ran out of steps, that there was no STOP to
    /// change (its STOP probability there says nothing). `None` without a label or a STOP.
    fn stop_words(&self) -> Option<String> {
        let f = self.feedback?;
        if !self.stopped? {
            return Some("it ran out of steps: no STOP to change".into());
        }
        let (b, after) = self.stop?;
        Some(match (f, after) {
            (Feedback::Success, Some(a)) if a >= b => {
                format!("P(STOP here) {b:.2} → {a:.2}, more likely to stop here again")
            }
            (Feedback::Fail, Some(a)) if a <= b => {
                format!("P(STOP here) {b:.2} → {a:.2}, less likely to stop here again")
            }
            // A reversed share of the gradient (SGR) or a shared weight can move it back.
            (_, Some(a)) => format!("P(STOP here) {b:.2} → {a:.2}, against the label"),
            (Feedback::Success, None) => {
                format!("P(STOP here) was {b:.2}; replayed now, it stops elsewhere")
            }
            (Feedback::Fail, None) => {
                format!("P(STOP here) was {b:.2}; replayed now, it walks elsewhere, as a fail asks")
            }
        })
    }

    /// [`LastAnswer::effect`] for one line of figures: `STOP 0.48 → 0.41, L1 +0.0012`,
    /// `out of steps, L1 +0.0012`, or `no update`.
    pub fn effect_compact(&self) -> String {
        let weights = match self.weight_change {
            Some(d) => format!("L1 {d:+.4}"),
            None => "no update".to_string(),
        };
        match (self.feedback, self.stopped, self.stop) {
            (Some(_), Some(false), _) => format!("out of steps, {weights}"),
            (Some(_), Some(true), Some((b, Some(a)))) => format!("STOP {b:.2} → {a:.2}, {weights}"),
            (Some(_), Some(true), Some((b, None))) => {
                format!("STOP was {b:.2}, now walks elsewhere, {weights}")
            }
            _ => weights,
        }
    }

    /// [`LastAnswer::effect`] in a few characters: `STOP 0.48→0.41`, else the weights'
    /// change (the chart's title has the change since the start).
    pub fn effect_short(&self) -> String {
        match (self.stop, self.weight_change, self.stopped) {
            (Some((b, Some(a))), _, Some(true)) => format!("STOP {b:.2}→{a:.2}"),
            (_, Some(d), _) => format!("L1 {d:+.4}"),
            (_, None, _) => "no update".to_string(),
        }
    }

    /// `you said fail to 3233_0 · predictor: 72 % success · then it answered 3 itself (2
    /// labelled)`: the line both front ends show after an answer. "you" when `me` gave it,
    /// else their name: a fresh page never shows another person's answer as yours.
    pub fn describe(&self, me: Option<&str>) -> String {
        let unsure;
        let said = match (self.feedback, self.unsure) {
            (Some(Feedback::Success), _) => "said success to",
            (Some(Feedback::Fail), _) => "said fail to",
            (None, Some(r)) => {
                unsure = format!("were unsure ({}) about", r.label());
                &unsure
            }
            (None, None) => "skipped",
        };
        let who = match self.annotator.as_deref() {
            Some(a) if Some(a) != me => a,
            _ if me.is_some() => "you",
            _ => "someone",
        };
        let mut out = format!("{who} {said} {}", self.episode_id);
        if let Some(g) = self.guess {
            out += &format!(" · predictor: {:.0} % success", 100.0 * g);
        }
        if self.predicted_after > 0 {
            out += &format!(
                " · then it answered {} itself ({} labelled)",
                self.predicted_after, self.labelled_after
            );
        }
        out
    }
}

impl PendingView {
    /// The success rule as both front ends put it under the instruction: the goal's rule,
    /// how this walk counts if it ran out of steps, and what the scan does not know.
    pub fn rule_parts(&self) -> Vec<&'static str> {
        let mut parts = vec![self.rule];
        if self.ending() == Ending::StepLimit {
            parts.push(crate::world::STEP_LIMIT_RULE);
        }
        if !self.rooms_known {
            parts.push(super::ROOMS_UNKNOWN);
        }
        parts
    }

    /// The object the agent points at where the walk ends (an index into `scene`'s
    /// objects): what the panorama outlines at the last step. `None` elsewhere.
    pub fn grounded_at(&self, scene: &crate::world::Scene, step: usize) -> Option<usize> {
        let id = self.predicted_object.as_ref()?;
        (step + 1 == self.path.len())
            .then(|| scene.objects.iter().position(|o| &o.id == id))
            .flatten()
    }

    /// The number people know viewpoint `vp` by in this episode ([`PendingView::places`]).
    pub fn place(&self, vp: Vp) -> Option<usize> {
        self.places.iter().position(|&v| v == vp).map(|k| k + 1)
    }

    /// The panorama markers' numbers at path step `t`: each candidate's place number.
    pub fn marker_labels(&self, scene: &crate::world::Scene, t: usize) -> Vec<String> {
        let Some(&here) = self.path.get(t) else {
            return Vec::new();
        };
        scene
            .graph
            .neighbours(here)
            .iter()
            .map(|&(v, _)| self.place(v).map_or("?".to_string(), |k| k.to_string()))
            .collect()
    }

    /// `place 4`, or what a viewpoint off this episode is called.
    pub fn place_name(&self, vp: Vp) -> String {
        match self.place(vp) {
            Some(k) => format!("place {k}"),
            None => "a place not on this episode".to_string(),
        }
    }

    /// How the episode ended ([`Ending`]).
    pub fn ending(&self) -> Ending {
        if !self.frontiers.is_empty() {
            return Ending::BestStop;
        }
        let last = self.path.len().saturating_sub(1);
        match self.decision_at(last).map(|d| &self.steps[d]) {
            Some(s) if s.action + 1 == s.probs.len() => Ending::Stopped,
            _ if self.steps.is_empty() => Ending::External,
            _ => Ending::StepLimit,
        }
    }

    /// The path step of highest entropy: the paper's "uncertainty zone" (appendix E).
    pub fn uncertain_step(&self) -> Option<usize> {
        self.steps
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.entropy.total_cmp(&b.1.entropy))
            .map(|(t, s)| s.at.unwrap_or(t))
    }

    /// The decision made at path step `t`, if one was (the graph policy walks some steps
    /// without deciding).
    pub fn decision_at(&self, t: usize) -> Option<usize> {
        match self.steps.first().and_then(|s| s.at) {
            None => (t < self.steps.len()).then_some(t),
            Some(_) => self.steps.iter().position(|s| s.at == Some(t)),
        }
    }

    /// The panorama candidate (neighbour index at `path[t]`) the path leaves by, if it moves:
    /// the local policy's action there, or the graph policy's next hop on its route.
    pub fn taken(&self, scene: &crate::world::Scene, t: usize) -> Option<usize> {
        let (&here, &next) = (self.path.get(t)?, self.path.get(t + 1)?);
        scene
            .graph
            .neighbours(here)
            .iter()
            .position(|&(nb, _)| nb == next)
    }

    /// The graph policy's options at path step `t` with their probabilities: the frontier
    /// viewpoints, then STOP's probability. `None` where no graph decision was made.
    pub fn frontier_at(&self, t: usize) -> Option<(&[Vp], &[f32])> {
        let d = self.decision_at(t)?;
        let f = self.frontiers.get(d)?;
        Some((f, &self.steps[d].probs))
    }
}

impl Pace {
    /// `13 labels, 2 skips · 14 min · 55 an hour · about 2 h 10 min for the 120 left`.
    pub fn describe(&self) -> String {
        let plural =
            |n: usize, one: &str, many: &str| format!("{n} {}", if n == 1 { one } else { many });
        let mut out = format!(
            "{}, {}",
            plural(self.labels, "label", "labels"),
            plural(self.skips, "skip", "skips")
        );
        if self.labels + self.skips > 0 {
            out += &format!(" · {}", duration(self.elapsed_ms));
        }
        if let Some(r) = self.per_hour {
            out += &format!(" · {r:.0} an hour");
        }
        match self.eta_ms {
            Some(ms) if self.to_ask > 0 => {
                out += &format!(" · about {} for the {} left", duration(ms), self.to_ask)
            }
            _ => {}
        }
        out
    }
}

/// `45 s`, `14 min`, `2 h 10 min`.
pub fn duration(ms: u64) -> String {
    let s = ms / 1000;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min", s / 60),
        _ => format!("{} h {} min", s / 3600, s % 3600 / 60),
    }
}

impl HistoryEntry {
    /// The instruction the answer judged (empty for a line without its record).
    pub fn instruction(&self) -> &str {
        self.record.as_ref().map_or("", |r| r.instruction.as_str())
    }

    /// Waiting to be judged again: the verdict given on the walk it no longer takes
    /// ([`super::StaleVerdict`]); `feedback` is then `None`.
    pub fn stale(&self) -> Option<Feedback> {
        self.record.as_ref()?.stale.as_ref().map(|s| s.feedback)
    }

    /// `success`, `fail`, `skip`, `unsure`, or `passed` (the predictor's skip).
    pub fn answer(&self) -> &'static str {
        match self.feedback {
            _ if self.stale().is_some() => "judge again",
            None if self.auto => "passed",
            None if self.unsure.is_some() => "unsure",
            answer => Feedback::word(answer),
        }
    }

    /// The answer with its reason: `unsure (broken episode)`, `judge again (success of
    /// its old walk)`, else [`HistoryEntry::answer`].
    pub fn verdict(&self) -> String {
        if let Some(f) = self.stale() {
            return format!("judge again ({} of its old walk)", Feedback::word(Some(f)));
        }
        match self.unsure.filter(|_| self.feedback.is_none()) {
            Some(r) => format!("unsure ({})", r.label()),
            None => self.answer().to_string(),
        }
    }

    /// `12 · 3183_1 · success · alice`, then `· “the comment”` when there is one.
    pub fn describe(&self) -> String {
        let mut out = format!(
            "{} · {} · {} · {}{}",
            self.index + 1,
            self.episode_id,
            self.verdict(),
            self.annotator.as_deref().unwrap_or("someone"),
            if self.redone && self.stale().is_none() {
                " (applied again)"
            } else {
                ""
            }
        );
        if let Some(c) = &self.comment {
            out += &format!(" · “{c}”");
        }
        out
    }
}

/// Each remembered episode that shaped a decision, once, in words; a place is named by its
/// number in this episode (`places`, [`PendingView::places`]), else by its room, else as
/// one the agent walked before.
pub fn memory_lines(
    scene: &crate::world::Scene,
    shaped: &[crate::policy::recall::Shaped],
    places: &[Vp],
) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for s in shaped {
        let name = match places.iter().position(|&v| v == s.viewpoint) {
            Some(k) => format!("place {}", k + 1),
            None => match scene.region_of(s.viewpoint) {
                Some(r) => format!("a {} walked before", r.kind),
                None => "a place walked before".to_string(),
            },
        };
        let line = s.describe(&name);
        if !out.contains(&line) {
            out.push(line);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn answered(feedback: Feedback, stop: (f32, Option<f32>), stopped: bool) -> LastAnswer {
        LastAnswer {
            episode_id: "1_0".into(),
            annotator: None,
            feedback: Some(feedback),
            guess: None,
            predicted_after: 0,
            labelled_after: 0,
            weight_change: Some(0.01),
            grad_norm: Some(0.5),
            stop: Some(stop),
            stopped: Some(stopped),
            unsure: None,
        }
    }

    /// Issue 37: "STOP 0.00 → 0.00" after every step-limit ending, and "now it walks
    /// elsewhere" after a success, said little; the words now follow the label.
    #[test]
    fn the_echo_agrees_with_the_label_and_says_nothing_of_stop_at_the_step_limit() {
        let e = answered(Feedback::Success, (0.0, Some(0.0)), false).effect();
        assert!(
            e.starts_with("it ran out of steps: no STOP to change"),
            "{e}"
        );
        assert!(!e.contains("0.00 →"), "{e}");
        assert_eq!(
            answered(Feedback::Fail, (0.0, Some(0.0)), false).effect_short(),
            "L1 +0.0100"
        );
        let e = answered(Feedback::Success, (0.4, Some(0.5)), true).effect();
        assert!(
            e.contains("0.40 → 0.50, more likely to stop here again"),
            "{e}"
        );
        let e = answered(Feedback::Fail, (0.4, Some(0.3)), true).effect();
        assert!(e.contains("less likely to stop here again"), "{e}");
        let e = answered(Feedback::Success, (0.4, Some(0.3)), true).effect();
        assert!(e.contains("against the label"), "{e}");
        let e = answered(Feedback::Success, (0.4, None), true).effect();
        assert!(
            e.contains("it stops elsewhere") && !e.contains("as a fail asks"),
            "{e}"
        );
        let e = answered(Feedback::Fail, (0.4, None), true).effect();
        assert!(e.contains("as a fail asks"), "{e}");
    }

    #[test]
    fn the_pace_says_labels_and_skips_apart_and_when_the_asking_ends() {
        let mut p = Pace {
            labels: 13,
            skips: 1,
            elapsed_ms: 14 * 60_000 + 5_000,
            per_hour: Some(55.0),
            to_ask: 120,
            eta_ms: Some(120 * 3_600_000 / 55),
        };
        assert_eq!(
            p.describe(),
            "13 labels, 1 skip · 14 min · 55 an hour · about 2 h 10 min for the 120 left"
        );
        p.to_ask = 0;
        assert_eq!(p.describe(), "13 labels, 1 skip · 14 min · 55 an hour");
        assert_eq!(duration(59_999), "59 s");
        assert_eq!(duration(3_600_000), "1 h 0 min");
    }
}
