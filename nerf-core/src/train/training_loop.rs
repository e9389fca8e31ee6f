//! The one training loop: the image, scene and stereo trainers are each a [`TrainTask`] (what
//! one step draws, renders and optimises; how a validation scores; where events go) driven by
//! [`train_loop`], which owns everything they share:
//!
//! - steps until `train.steps`, or until `train.max_seconds` of training time (validation
//!   excluded) have passed ([`StopReason`]);
//! - the divergence guard after every backward pass: a step whose loss or a gradient is not
//!   finite changes nothing, and `train.divergence` stops the fit or rolls back to the last
//!   good state (the last checkpoint, or the start) at half the learning rate
//!   (`train/divergence.rs`);
//! - validation when `eval.every`/`eval.at_seconds` say and at the last step, for a task that
//!   validates;
//! - a report every `train.log_every` steps, at the first, at validations and at the last;
//! - a checkpoint every `train.checkpoint_every` steps (which becomes the good state) and one at
//!   the end;
//! - an observer's `Break` at any event stops the fit with [`FitError::Stopped`];
//! - [`request_stop`] (nerf-cli's Ctrl-C) stops it after the step under way, with a checkpoint
//!   of that step, and [`FitError::Interrupted`].

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::config::{EvalSection, TrainSection};
use crate::train::divergence::DivergenceGuard;
use crate::train::report::{FitError, StepReport, StopReason};

/// Set by [`request_stop`], read after every step.
static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);

/// Asks the running training loop to stop after its current step, writing a checkpoint of it
/// first. One atomic store: safe to call from a signal handler.
pub fn request_stop() {
    STOP_REQUESTED.store(true, Ordering::SeqCst);
}

/// Withdraws a [`request_stop`] not yet acted on (before a new fit starts).
pub fn clear_stop_request() {
    STOP_REQUESTED.store(false, Ordering::SeqCst);
}

/// A trainer's resumable state as the loop sees it: a rollback restores a clone.
pub trait LoopState: Clone {
    /// Completed steps.
    fn step(&self) -> usize;
    /// The multiplier on the scheduled learning rate (halved by each rollback).
    fn lr_scale(&self) -> f64;
    fn set_lr_scale(&mut self, lr_scale: f64);
    /// Seconds trained before this state over every attempt of the run, for a state that
    /// keeps them (the scene fit's, for `train.lr_decay_seconds`); 0 for one that does not.
    fn train_seconds(&self) -> f64 {
        0.0
    }
    fn set_train_seconds(&mut self, _seconds: f64) {}
}

/// The state of a trainer whose model keeps nothing beside its weights (the image and stereo
/// trainers): the model, its optimiser, the batch generator, the steps done and the
/// learning-rate scale.
#[derive(Debug, Clone)]
pub struct StepState<M, O> {
    pub model: M,
    pub optim: O,
    pub rng: nerf_data::Rng,
    pub step: usize,
    pub lr_scale: f64,
}

/// [`LoopState`] for a state type with the fields `step: usize` and `lr_scale: f64`, and, when
/// named after the type, the `f64` field that keeps its training seconds.
macro_rules! impl_loop_state {
    (impl<$($g:ident: $bound:path),*> $t:ty $(, $seconds:ident)?) => {
        impl<$($g: $bound),*> $crate::train::training_loop::LoopState for $t {
            fn step(&self) -> usize {
                self.step
            }
            fn lr_scale(&self) -> f64 {
                self.lr_scale
            }
            fn set_lr_scale(&mut self, lr_scale: f64) {
                self.lr_scale = lr_scale;
            }
            $(
                fn train_seconds(&self) -> f64 {
                    self.$seconds
                }
                fn set_train_seconds(&mut self, seconds: f64) {
                    self.$seconds = seconds;
                }
            )?
        }
    };
    ($t:ty $(, $seconds:ident)?) => {
        $crate::train::training_loop::impl_loop_state!(impl<> $t $(, $seconds)?);
    };
}
pub(crate) use impl_loop_state;

impl_loop_state!(impl<M: Clone, O: Clone> StepState<M, O>);

/// What one step did.
#[derive(Debug, Clone, PartialEq)]
pub enum StepOutcome {
    /// The optimiser step was applied and counted: the batch's loss and PSNR, the learning
    /// rate, and the work done (rays or pixels, for the throughput).
    Done { loss: f64, psnr: f64, lr: f64, work: usize },
    /// The loss or a gradient was not finite ([`divergence`](crate::train::divergence::divergence)):
    /// nothing was applied.
    Diverged { reason: String, lr: f64 },
}

/// One trainer: its step, its validation and its events.
pub trait TrainTask {
    type State: LoopState;

    /// One step from `state`: draw a batch, forward, loss, backward, check for divergence,
    /// then (if healthy) the optimiser step, counted in the state it returns. The state is
    /// passed by value so that the optimiser owns the only handle on the weights it updates.
    fn step(&mut self, state: Self::State) -> Result<(Self::State, StepOutcome), FitError>;

    /// Whether the task validates (a held-out split or pixels).
    fn validates(&self) -> bool;

    /// PSNR and SSIM of the validation (called only when [`validates`](Self::validates)).
    fn validate(&mut self, state: &Self::State) -> (f64, Option<f64>);

    /// After each applied step, before validation (live viewers).
    fn weights(&mut self, _state: &Self::State) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }

    /// A logged step.
    fn report(&mut self, report: StepReport) -> ControlFlow<()>;

    /// A checkpoint is due.
    fn checkpoint(&mut self, _state: &Self::State) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }

    /// Whether to stop after the step just done, with a checkpoint of it: by default, whether
    /// [`request_stop`] was called since the loop last asked (the request is taken).
    fn stop_requested(&mut self) -> bool {
        STOP_REQUESTED.swap(false, Ordering::SeqCst)
    }

    /// Training went back to the state at `to_step` at `lr_scale`.
    fn rollback(&mut self, _at_step: usize, _to_step: usize, _lr_scale: f64, _reason: String) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }

    /// The run's training seconds so far (earlier attempts' included), told before each step:
    /// a schedule by the clock reads them.
    fn clock(&mut self, _train_seconds: f64) {}
}

/// What the loop measured.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopRun {
    pub train_seconds: f64,
    pub eval_seconds: f64,
    /// Rays or pixels of the applied steps.
    pub work: usize,
    /// The training PSNR of the last applied step (NaN before one).
    pub last_psnr: f64,
    /// The validation (PSNR, SSIM) of the last step, when the loop made one (a task that
    /// validates always does at the last step it trains): what the state scores as it ends,
    /// so that a trainer need not validate it again.
    pub last_validation: Option<(f64, Option<f64>)>,
    pub stop: StopReason,
    pub rollbacks: usize,
}

impl LoopRun {
    /// Work per training second.
    pub fn throughput(&self) -> f64 {
        self.work as f64 / self.train_seconds.max(1e-9)
    }
}

/// Runs `task` from `state` until `train.steps` (see the module doc); returns the final state.
pub fn train_loop<T: TrainTask>(
    t: &TrainSection,
    eval: &EvalSection,
    task: &mut T,
    mut state: T::State,
) -> Result<(T::State, LoopRun), FitError> {
    let mut good = state.clone();
    let mut guard = DivergenceGuard::new(t.divergence);
    let (mut train_seconds, mut eval_seconds, mut work) = (0.0, 0.0, 0usize);
    let mut last_psnr = f64::NAN;
    let mut last_validation = None;
    let mut stop = StopReason::Steps;
    let mut next_eval = 0;
    let stopped = |step| Err(FitError::Stopped { step });
    // The seconds of earlier attempts (a resume), which a state may carry.
    let before = state.train_seconds();
    while state.step() < t.steps {
        let started = Instant::now();
        let step = state.step();
        task.clock(before + train_seconds);
        let (next, outcome) = task.step(state)?;
        state = next;
        let (loss, psnr, lr) = match outcome {
            StepOutcome::Done { loss, psnr, lr, work: w } => {
                work += w;
                (loss, psnr, lr)
            }
            StepOutcome::Diverged { reason, lr } => {
                let lr_scale = guard.roll_back(reason.clone(), step + 1, lr, good.lr_scale())?;
                good.set_lr_scale(lr_scale);
                state = good.clone();
                if task.rollback(step + 1, state.step(), lr_scale, reason).is_break() {
                    return stopped(step);
                }
                continue;
            }
        };
        train_seconds += started.elapsed().as_secs_f64();
        state.set_train_seconds(before + train_seconds);
        last_psnr = psnr;
        let done = state.step();
        if task.weights(&state).is_break() {
            return stopped(done);
        }
        let last = done == t.steps || (t.max_seconds > 0.0 && train_seconds >= t.max_seconds);
        if last && done < t.steps {
            stop = StopReason::MaxSeconds;
        }
        let validating = task.validates() && (eval.due(done, train_seconds, &mut next_eval) || last);
        let (val_psnr, val_ssim) = if validating {
            let e = Instant::now();
            let (p, s) = task.validate(&state);
            eval_seconds += e.elapsed().as_secs_f64();
            last_validation = last.then_some((p, s));
            (Some(p), s)
        } else {
            (None, None)
        };
        if validating || done.is_multiple_of(t.log_every.max(1)) || done == 1 || last {
            let report = StepReport {
                step: done,
                total_steps: t.steps,
                elapsed_s: train_seconds,
                loss,
                psnr,
                lr,
                val_psnr,
                val_ssim,
                samples_per_s: work as f64 / train_seconds.max(1e-9),
                samples_per_ray: None,
            };
            if task.report(report).is_break() {
                return stopped(done);
            }
        }
        if task.stop_requested() {
            if task.checkpoint(&state).is_break() {
                return stopped(done);
            }
            return Err(FitError::Interrupted { step: done });
        }
        if !last && t.checkpoint_every > 0 && done.is_multiple_of(t.checkpoint_every) {
            if task.checkpoint(&state).is_break() {
                return stopped(done);
            }
            good = state.clone();
        }
        if last {
            break;
        }
    }
    if task.checkpoint(&state).is_break() {
        return stopped(state.step());
    }
    let rollbacks = guard.rollbacks;
    Ok((state, LoopRun { train_seconds, eval_seconds, work, last_psnr, last_validation, stop, rollbacks }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{DivergencePolicy, RunConfig};

    /// A task whose loss is `1/(step+1)` except at the steps `diverge_at` (once each), which
    /// records every event: the loop's bookkeeping without a model.
    #[derive(Default)]
    struct Script {
        diverge_at: Vec<usize>,
        events: Vec<String>,
        stop_at_report: Option<usize>,
    }

    #[derive(Clone, Debug, PartialEq)]
    struct Counter {
        step: usize,
        lr_scale: f64,
    }

    impl_loop_state!(Counter);

    impl TrainTask for Script {
        type State = Counter;
        fn step(&mut self, mut s: Counter) -> Result<(Counter, StepOutcome), FitError> {
            let lr = s.lr_scale;
            if let Some(i) = self.diverge_at.iter().position(|d| *d == s.step) {
                self.diverge_at.remove(i);
                return Ok((s, StepOutcome::Diverged { reason: "the loss is NaN".into(), lr }));
            }
            s.step += 1;
            let outcome = StepOutcome::Done { loss: 1.0 / s.step as f64, psnr: s.step as f64, lr, work: 10 };
            Ok((s, outcome))
        }
        fn validates(&self) -> bool {
            true
        }
        fn validate(&mut self, s: &Counter) -> (f64, Option<f64>) {
            self.events.push(format!("val {}", s.step));
            (s.step as f64, None)
        }
        fn report(&mut self, r: StepReport) -> ControlFlow<()> {
            self.events.push(format!("report {} lr {}", r.step, r.lr));
            if self.stop_at_report == Some(r.step) { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
        }
        fn checkpoint(&mut self, s: &Counter) -> ControlFlow<()> {
            self.events.push(format!("checkpoint {}", s.step));
            ControlFlow::Continue(())
        }
        fn rollback(&mut self, at: usize, to: usize, lr_scale: f64, _: String) -> ControlFlow<()> {
            self.events.push(format!("rollback {at} to {to} at {lr_scale}"));
            ControlFlow::Continue(())
        }
    }

    fn sections(steps: usize, log_every: usize, checkpoint_every: usize, every: usize) -> (TrainSection, EvalSection) {
        let mut c = RunConfig::default();
        c.train.steps = steps;
        c.train.log_every = log_every;
        c.train.checkpoint_every = checkpoint_every;
        c.train.divergence = DivergencePolicy::Rollback;
        c.eval.every = every;
        c.eval.at_seconds = vec![];
        (c.train, c.eval)
    }

    #[test]
    fn reports_validations_and_checkpoints_fall_where_the_config_says() {
        let (t, e) = sections(6, 4, 3, 5);
        let mut task = Script::default();
        let (s, run) = train_loop(&t, &e, &mut task, Counter { step: 0, lr_scale: 1.0 }).expect("fit");
        assert_eq!(
            task.events,
            [
                "report 1 lr 1",
                "checkpoint 3",
                "report 4 lr 1",
                "val 5",
                "report 5 lr 1",
                "val 6",
                "report 6 lr 1",
                "checkpoint 6"
            ]
        );
        assert_eq!((s.step, run.work, run.stop, run.rollbacks), (6, 60, StopReason::Steps, 0));
        assert_eq!(run.last_psnr, 6.0);
        assert_eq!(run.last_validation, Some((6.0, None)), "the last step's validation is handed on");
    }

    #[test]
    fn a_divergence_goes_back_to_the_last_checkpoint_at_half_the_rate_and_the_fourth_stops() {
        let (t, e) = sections(6, 100, 2, 0);
        let mut task = Script { diverge_at: vec![3, 3, 2], ..Script::default() };
        let (s, run) = train_loop(&t, &e, &mut task, Counter { step: 0, lr_scale: 1.0 }).expect("fit");
        let rollbacks: Vec<&String> = task.events.iter().filter(|e| e.starts_with("rollback")).collect();
        // Step 3 diverges once, then step 4 twice: each time back to the checkpoint at 2, at
        // half the rate of the time before.
        assert_eq!(rollbacks, ["rollback 3 to 2 at 0.5", "rollback 4 to 2 at 0.25", "rollback 4 to 2 at 0.125"]);
        assert_eq!((s.step, s.lr_scale, run.rollbacks), (6, 0.125, 3));
        assert!(task.events.contains(&"report 6 lr 0.125".to_owned()), "{:?}", task.events);
        // Before the first checkpoint, the good state is the start.
        let mut task = Script { diverge_at: vec![1, 1, 1, 1], ..Script::default() };
        let err = train_loop(&t, &e, &mut task, Counter { step: 0, lr_scale: 1.0 }).expect_err("a fourth");
        assert!(matches!(err, FitError::Diverged { step: 2, .. }), "{err:?}");
        assert!(task.events.contains(&"rollback 2 to 0 at 0.5".to_owned()), "{:?}", task.events);
    }

    /// The global request (a signal handler's) is left alone here, where tests run in
    /// parallel: the task asks to stop itself; nerf-cli's tests send the fit a real SIGINT.
    #[test]
    fn a_stop_request_checkpoints_the_step_under_way_and_interrupts() {
        let (t, e) = sections(10, 100, 0, 0);
        /// Asks to stop after step 3.
        struct StopAt3(Script, usize);
        impl TrainTask for StopAt3 {
            type State = Counter;
            fn step(&mut self, s: Counter) -> Result<(Counter, StepOutcome), FitError> {
                self.1 = s.step + 1;
                self.0.step(s)
            }
            fn stop_requested(&mut self) -> bool {
                self.1 == 3
            }
            fn validates(&self) -> bool {
                false
            }
            fn validate(&mut self, s: &Counter) -> (f64, Option<f64>) {
                self.0.validate(s)
            }
            fn report(&mut self, r: StepReport) -> ControlFlow<()> {
                self.0.report(r)
            }
            fn checkpoint(&mut self, s: &Counter) -> ControlFlow<()> {
                self.0.checkpoint(s)
            }
        }
        let mut task = StopAt3(Script::default(), 0);
        let err = train_loop(&t, &e, &mut task, Counter { step: 0, lr_scale: 1.0 }).expect_err("interrupted");
        assert!(matches!(err, FitError::Interrupted { step: 3 }), "{err:?}");
        assert_eq!(task.0.events.last().map(String::as_str), Some("checkpoint 3"), "{:?}", task.0.events);
    }

    #[test]
    fn an_observers_break_stops_the_fit_at_that_step() {
        let (t, e) = sections(10, 2, 0, 0);
        let mut task = Script { stop_at_report: Some(4), ..Script::default() };
        let err = train_loop(&t, &e, &mut task, Counter { step: 0, lr_scale: 1.0 }).expect_err("stopped");
        assert!(matches!(err, FitError::Stopped { step: 4 }), "{err:?}");
    }
}
