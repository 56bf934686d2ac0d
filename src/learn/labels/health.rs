//! Whether the learner is still helping, from what needs no held-out set: the adapted
//! policy's success on gold episodes against the base policy's on the same episodes. An
//! alarm fires when, over the last [`crate::learn::labels::team::TeamConfig::alarm_window`] gold episodes,
//! the adapted policy's SR is below the base policy's by more than the margin; with
//! `--freeze-on-alarm` updates then stop until a person resumes them.
//!
//! Why against the base on the same episodes, not the adapted SR's own fall: gold episodes
//! differ in difficulty, and ten of them swing SR by tens of points; the base policy on the
//! same ten is the fairest "before". The alarm is learner state (undo, checkpoints and replay
//! restore it), re-armed by a resume, and fires at most once per window of gold episodes.

use std::collections::VecDeque;

use crate::learn::core::{LearnError, LearnerState, take};
use crate::learn::labels::team::TeamConfig;

/// The health of one learner.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Health {
    /// (adapted success, base success) on the last gold episodes, oldest first.
    gold: VecDeque<(bool, bool)>,
    /// Stream index of the last alarm.
    alarm_at: Option<usize>,
    /// Gold episodes since the last alarm (the next may fire only after a full window).
    since_alarm: usize,
    frozen: bool,
}

/// What one gold outcome did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Observed {
    pub alarm: bool,
    pub frozen_now: bool,
}

impl Health {
    pub fn frozen(&self) -> bool {
        self.frozen
    }

    pub fn alarm_at(&self) -> Option<usize> {
        self.alarm_at
    }

    /// Adapted and base SR over the window, in percent (`None` until it is full).
    pub fn window_sr(&self, config: &TeamConfig) -> Option<(f64, f64)> {
        let n = self.gold.len();
        (config.alarm_window > 0 && n >= config.alarm_window).then(|| {
            let share = |f: fn(&(bool, bool)) -> bool| {
                100.0 * self.gold.iter().filter(|g| f(g)).count() as f64 / n as f64
            };
            (share(|g| g.0), share(|g| g.1))
        })
    }

    /// One gold episode of stream position `index`: the adapted and the base policy's success.
    pub fn observe(
        &mut self,
        index: usize,
        adapted: bool,
        base: bool,
        config: &TeamConfig,
    ) -> Observed {
        if config.alarm_window == 0 {
            return Observed::default();
        }
        self.gold.push_back((adapted, base));
        while self.gold.len() > config.alarm_window {
            self.gold.pop_front();
        }
        self.since_alarm += 1;
        let Some((a, b)) = self.window_sr(config) else {
            return Observed::default();
        };
        let armed = self.alarm_at.is_none() || self.since_alarm >= config.alarm_window;
        if !armed || a - b >= -f64::from(config.alarm_margin) {
            return Observed::default();
        }
        self.alarm_at = Some(index);
        self.since_alarm = 0;
        let frozen_now = config.freeze_on_alarm && !self.frozen;
        self.frozen |= config.freeze_on_alarm;
        Observed {
            alarm: true,
            frozen_now,
        }
    }

    /// A person resumes updates; the alarm is re-armed for the next full window.
    pub fn resume(&mut self) {
        self.frozen = false;
        self.gold.clear();
    }

    /// `health.gold` (adapted, base as 0/1 pairs) and `health.meta` [alarm at or −1, since
    /// the alarm, frozen]; nothing while nothing was observed, so runs without gold keep
    /// their state's keys.
    pub fn state(&self, out: &mut LearnerState) {
        if *self == Health::default() {
            return;
        }
        let bit = |b: bool| f32::from(u8::from(b));
        out.insert(
            "health.gold".into(),
            self.gold
                .iter()
                .flat_map(|&(a, b)| [bit(a), bit(b)])
                .collect(),
        );
        out.insert(
            "health.meta".into(),
            vec![
                self.alarm_at.map_or(-1.0, |i| i as f32),
                self.since_alarm as f32,
                bit(self.frozen),
            ],
        );
    }

    pub fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        if !state.contains_key("health.meta") {
            *self = Health::default();
            return Ok(());
        }
        let meta = take(state, "health.meta", Some(3))?;
        let gold = take(state, "health.gold", None)?;
        if gold.len() % 2 != 0 {
            return Err(LearnError::BadState(
                "`health.gold` holds an odd number of values".into(),
            ));
        }
        *self = Health {
            gold: gold.chunks(2).map(|p| (p[0] > 0.5, p[1] > 0.5)).collect(),
            alarm_at: (meta[0] >= 0.0).then_some(meta[0] as usize),
            since_alarm: meta[1] as usize,
            frozen: meta[2] > 0.5,
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_alarm_fires_once_per_window_when_gold_sr_falls_below_the_base() {
        let config = TeamConfig {
            gold_rate: 0.1,
            alarm_window: 4,
            alarm_margin: 20.0,
            freeze_on_alarm: true,
            ..TeamConfig::default()
        };
        let mut h = Health::default();
        // As good as the base: no alarm.
        for i in 0..4 {
            assert!(!h.observe(i, i % 2 == 0, i % 2 == 0, &config).alarm);
        }
        // Adapted fails where the base succeeds: 50 % → 0 % against 50 %.
        let fired: Vec<bool> = (4..12)
            .map(|i| h.observe(i, false, i % 2 == 0, &config).alarm)
            .collect();
        assert_eq!(fired.iter().filter(|&&f| f).count(), 2, "{fired:?}");
        assert!(h.frozen());
        let mut state = LearnerState::new();
        h.state(&mut state);
        let mut back = Health::default();
        back.restore(&state).unwrap();
        assert_eq!(back, h);
        h.resume();
        assert!(!h.frozen());
        assert!(
            !h.observe(12, false, true, &config).alarm,
            "re-armed, window refilling"
        );
    }
}
