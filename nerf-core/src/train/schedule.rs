//! Schedules: the learning rate at a step and when validation is due.

use crate::config::{EvalSection, TrainSection};

impl TrainSection {
    /// The learning rate at `step` (0-based): `lr · lr_final_ratio^(step / decay)`, with
    /// `decay = lr_decay_steps`, or `steps − 1` when that is 0 (so the last step has
    /// `lr · lr_final_ratio`).
    pub fn learning_rate(&self, step: usize) -> f64 {
        self.learning_rate_over(step, self.lr_horizon())
    }

    /// The steps over which the learning rate falls by `lr_final_ratio`: `lr_decay_steps`, or
    /// `steps − 1` when that is 0. A scene run records it when it starts, so that a resume
    /// that extends `train.steps` keeps the schedule it began with.
    pub fn lr_horizon(&self) -> usize {
        if self.lr_decay_steps > 0 { self.lr_decay_steps } else { self.steps.saturating_sub(1).max(1) }
    }

    /// The learning rate at `step` on a schedule of `horizon` steps.
    pub fn learning_rate_over(&self, step: usize, horizon: usize) -> f64 {
        self.lr * self.lr_final_ratio.powf(step as f64 / horizon.max(1) as f64)
    }

    /// A scene fit's learning rate at `step` after `seconds` of training: by the clock
    /// (`lr · lr_final_ratio^(seconds / lr_decay_seconds)`) when `lr_decay_seconds > 0`, else
    /// [`learning_rate_over`](Self::learning_rate_over) `horizon` steps.
    pub fn learning_rate_at(&self, step: usize, horizon: usize, seconds: f64) -> f64 {
        if self.lr_decay_seconds > 0.0 {
            self.lr * self.lr_final_ratio.powf(seconds.max(0.0) / self.lr_decay_seconds)
        } else {
            self.learning_rate_over(step, horizon)
        }
    }
}

impl EvalSection {
    /// Whether a validation is due after a step: every `every` steps, or when `train_seconds`
    /// has passed the next of `at_seconds` (`next` indexes it and is advanced).
    pub fn due(&self, step: usize, train_seconds: f64, next: &mut usize) -> bool {
        let mut due = self.every > 0 && step.is_multiple_of(self.every);
        while *next < self.at_seconds.len() && train_seconds >= self.at_seconds[*next] {
            *next += 1;
            due = true;
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_learning_rate_decays_exponentially_to_the_last_step() {
        let t = TrainSection { steps: 11, lr: 1.0, lr_final_ratio: 0.01, ..TrainSection::default() };
        assert_eq!(t.learning_rate(0), 1.0);
        assert!((t.learning_rate(5) - 0.1).abs() < 1e-12);
        assert!((t.learning_rate(10) - 0.01).abs() < 1e-12);
        let fixed = TrainSection { lr_decay_steps: 5, ..t.clone() };
        assert!((fixed.learning_rate(5) - 0.01).abs() < 1e-12);
        // Extending `steps` moves the default horizon; a recorded horizon does not move.
        let longer = TrainSection { steps: 21, ..t.clone() };
        assert_eq!(t.lr_horizon(), 10);
        assert_eq!(longer.lr_horizon(), 20);
        assert_eq!(longer.learning_rate_over(10, t.lr_horizon()), t.learning_rate(10));
    }

    #[test]
    fn a_schedule_by_the_clock_falls_by_the_ratio_over_its_seconds_whatever_the_steps() {
        let t = TrainSection { lr: 1e-2, lr_final_ratio: 0.1, lr_decay_steps: 10, ..TrainSection::default() };
        // By steps unless seconds are set.
        assert_eq!(t.learning_rate_at(10, 10, 900.0), t.learning_rate_over(10, 10));
        let clock = TrainSection { lr_decay_seconds: 900.0, ..t };
        for step in [0, 10, 100_000] {
            assert_eq!(clock.learning_rate_at(step, 10, 0.0), 1e-2);
            assert!((clock.learning_rate_at(step, 10, 450.0) - 1e-2 * 0.1f64.sqrt()).abs() < 1e-15);
            assert!((clock.learning_rate_at(step, 10, 900.0) - 1e-3).abs() < 1e-15);
            assert!((clock.learning_rate_at(step, 10, 1800.0) - 1e-4).abs() < 1e-15);
        }
    }

    #[test]
    fn validation_is_due_every_n_steps_and_at_each_time_point_once() {
        let e = EvalSection { every: 10, at_seconds: vec![1.0, 2.0, 2.5], ..EvalSection::default() };
        let mut next = 0;
        assert!(e.due(10, 0.0, &mut next));
        assert!(!e.due(11, 0.5, &mut next));
        assert!(e.due(12, 2.1, &mut next));
        assert_eq!(next, 2);
        assert!(!e.due(13, 2.2, &mut next));
        assert!(e.due(14, 9.0, &mut next));
        assert_eq!(next, 3);
    }
}
