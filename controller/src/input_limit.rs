//! The law told the actuator limit (`[plant] input_limit` with `[control] knows_input_limit`,
//! `docs/robustness.md` §2): the command is clamped to |u_i| ≤ u_max by the controller itself,
//! so the recording and the telemetry show what the plant applies, the status says
//! [`ControlStatus::INPUT_SATURATED`] whenever the law asked for more, and a law with
//! integrator states is told to stop them ([`ControlLaw::input_clamped`]).
//!
//! The funnel laws are static in the error apart from filters of measured signals (the rate
//! observer of δy', the momentum observer of the residual of η2', the tip sensor's complementary
//! filter, `docs/funnel-feedback.md` §4): u enters none of them, so they cannot wind up and need
//! no anti-windup; the clamp and the flag are all the limit changes for them. The `ff+lqr` baseline integrates the output error and stops that
//! integral in clamped steps.

use funnelrt_shared::signals::{Command, ControlStatus, Measurement};
use funnelrt_shared::time::Nanos;

use crate::ControlLaw;

/// Clamps every input of `command` to [−limit, limit] (a NaN stays NaN, for the plant to refuse),
/// keeps the split u = u_ff + u_fb with the clamp charged to the feedback part, and sets
/// [`ControlStatus::INPUT_SATURATED`] when any input was beyond the limit. Returns whether it
/// clamped.
///
/// # Allocation
/// None.
pub fn clamp_command<const M: usize>(command: &mut Command<M>, limit: f64) -> bool {
    let mut clamped = false;
    for u in command.u.iter_mut() {
        if u.abs() > limit {
            *u = u.clamp(-limit, limit);
            clamped = true;
        }
    }
    if clamped {
        command.u_fb = command.u - command.u_ff;
        command.status.insert(ControlStatus::INPUT_SATURATED);
    }
    clamped
}

/// A control law that knows the actuator limit: its command clamped, flagged, its integrators
/// told.
pub struct InputLimited<const N: usize, const M: usize> {
    /// The law whose command is limited.
    pub law: Box<dyn ControlLaw<N, M>>,
    /// u_max (N or N·m, > 0).
    pub limit: f64,
}

impl<const N: usize, const M: usize> ControlLaw<N, M> for InputLimited<N, M> {
    /// # Allocation
    /// None (as the law).
    fn step(&mut self, meas: &Measurement<N, M>, out: &mut Command<M>) {
        self.law.step(meas, out);
        if clamp_command(out, self.limit) {
            self.law.input_clamped(out);
        }
    }

    delegate_law_queries!(law);

    /// The law's open-loop command, clamped like every other.
    fn feedforward_at(&mut self, t: Nanos, out: &mut Command<M>) -> bool {
        let written = self.law.feedforward_at(t, out);
        if written {
            clamp_command(out, self.limit);
        }
        written
    }

    fn input_clamped(&mut self, applied: &Command<M>) {
        self.law.input_clamped(applied);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use funnelrt_shared::model::Vector;
    use std::cell::Cell;
    use std::rc::Rc;

    /// A law commanding a fixed (u_ff, u_fb) that counts how often it was told of a clamp.
    struct Fixed {
        u_ff: Vector<2>,
        u_fb: Vector<2>,
        told: Rc<Cell<usize>>,
    }

    impl ControlLaw<1, 2> for Fixed {
        fn step(&mut self, _meas: &Measurement<1, 2>, out: &mut Command<2>) {
            *out = Command {
                u: self.u_ff + self.u_fb,
                u_ff: self.u_ff,
                u_fb: self.u_fb,
                ..Command::default()
            };
        }
        fn input_clamped(&mut self, applied: &Command<2>) {
            assert!(applied.status.contains(ControlStatus::INPUT_SATURATED));
            self.told.set(self.told.get() + 1);
        }
    }

    /// Two steps of the fixed law limited to 0.5: the last command and how often the law was
    /// told of a clamp.
    fn limited(u_ff: [f64; 2], u_fb: [f64; 2]) -> (Command<2>, usize) {
        let told = Rc::new(Cell::new(0));
        let mut law = InputLimited {
            law: Box::new(Fixed {
                u_ff: Vector::<2>::from(u_ff),
                u_fb: Vector::<2>::from(u_fb),
                told: Rc::clone(&told),
            }),
            limit: 0.5,
        };
        let mut out = Command::default();
        law.step(&Measurement::default(), &mut out);
        law.step(&Measurement::default(), &mut out);
        (out, told.get())
    }

    #[test]
    fn a_command_beyond_the_limit_is_clamped_flagged_and_charged_to_the_feedback() {
        let (out, told) = limited([0.3, -0.2], [0.4, -0.1]);
        assert!(
            (out.u - Vector::<2>::new(0.5, -0.3)).norm() < 1e-15,
            "{}",
            out.u
        );
        assert_eq!(out.u_ff, Vector::<2>::new(0.3, -0.2));
        assert!((out.u_fb - Vector::<2>::new(0.2, -0.1)).norm() < 1e-15);
        assert!(out.status.contains(ControlStatus::INPUT_SATURATED));
        assert_eq!(told, 2);
    }

    #[test]
    fn a_command_within_the_limit_passes_unchanged_and_unflagged() {
        let (out, told) = limited([0.3, -0.2], [0.1, -0.29]);
        assert_eq!(
            out.u,
            Vector::<2>::new(0.3, -0.2) + Vector::<2>::new(0.1, -0.29)
        );
        assert_eq!(out.status, ControlStatus::OK);
        assert_eq!(told, 0);
    }

    #[test]
    fn a_nan_input_is_passed_on_for_the_plant_to_refuse() {
        let mut c = Command::<2> {
            u: Vector::<2>::new(f64::NAN, 2.0),
            ..Command::default()
        };
        assert!(clamp_command(&mut c, 1.0));
        assert!(c.u[0].is_nan());
        assert_eq!(c.u[1], 1.0);
    }
}
