//! The recording of a run: one row per control sample, preallocated before the loop, and the
//! figures of `docs/benchmark-systems.md` ("What every run reports") computed from it.
//!
//! Columns of `run.csv`: `t, q1..qn, v1..vn, u1..um, uff1..uffm, ufb1..ufbm, y1..ym,
//! yref1..yrefm, e_norm, funnel`. q, v and y are the plant's TRUE state and output
//! (y = h_plant(q)); u is what the controller commanded (disturbances act inside the plant and
//! are not part of it); e_norm = ‖y − y_ref‖₂ is the true output error; funnel = 1/ϕ(t), the
//! allowed ‖e‖. Numbers are written with Rust's `Display` for f64: the shortest decimal that
//! reads back to the same bits, never in exponent notation.

use std::fmt::Write as _;
use std::io::{self, Write};
use std::path::Path;

use funnelrt_shared::model::Vector;
use funnelrt_shared::signals::{Command, ControlStatus};
use serde::Serialize;

/// One control sample as the recording stores it. The recording judges the run by the TRUE
/// output against the reference at t_k, a figure no law can compute (it sees only the
/// measurement, possibly noisy or delayed); the error the law itself measured travels in the
/// command's [`Tracking`](funnelrt_shared::signals::Tracking) to the telemetry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample<'a, const N: usize, const M: usize> {
    /// Sample time t_k (s).
    pub t: f64,
    /// True coordinates.
    pub q: &'a Vector<N>,
    /// True velocities.
    pub v: &'a Vector<N>,
    /// The command computed at t_k.
    pub command: &'a Command<M>,
    /// True output h_plant(q).
    pub y: &'a Vector<M>,
    /// Reference y_ref(t_k).
    pub y_ref: &'a Vector<M>,
    /// Funnel radius 1/ϕ(t_k).
    pub funnel: f64,
    /// ‖g(q)‖₂ of the true state (m), not written to the CSV, summarized.
    pub g_norm: f64,
    /// ‖G(q)v‖₂ of the true state (m/s), not written to the CSV, summarized.
    pub gv_norm: f64,
}

/// Where the simulation loop puts each sample: the full [`Recording`] of `simulate`, or the
/// running figures of one draw of `sweep`.
pub trait SampleSink<const N: usize, const M: usize> {
    /// Takes one sample.
    ///
    /// # Allocation
    /// None (implementations preallocate).
    fn push_sample(&mut self, s: &Sample<'_, N, M>);
}

impl<const N: usize, const M: usize> SampleSink<N, M> for Recording<N, M> {
    fn push_sample(&mut self, s: &Sample<'_, N, M>) {
        self.push(s);
    }
}

/// Rows of a run in one preallocated buffer, plus the constraint drift seen on the way.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording<const N: usize, const M: usize> {
    data: Vec<f64>,
    capacity_rows: usize,
    max_g: f64,
    max_gv: f64,
    saturated_steps: u64,
    breach_steps: u64,
    input_saturated_steps: u64,
    first_input_saturation: Option<f64>,
}

/// Number of CSV columns for `N` coordinates and `M` inputs.
pub const fn columns(n: usize, m: usize) -> usize {
    1 + 2 * n + 5 * m + 2
}

impl<const N: usize, const M: usize> Recording<N, M> {
    /// Column offsets inside a row.
    const U: usize = 1 + 2 * N;
    const UFB: usize = Self::U + 2 * M;
    const E: usize = 1 + 2 * N + 5 * M;
    /// Row width.
    pub const WIDTH: usize = columns(N, M);

    /// An empty recording with room for `rows` samples (allocates once, here).
    pub fn with_capacity(rows: usize) -> Self {
        Self {
            data: Vec::with_capacity(rows * Self::WIDTH),
            capacity_rows: rows,
            max_g: 0.0,
            max_gv: 0.0,
            saturated_steps: 0,
            breach_steps: 0,
            input_saturated_steps: 0,
            first_input_saturation: None,
        }
    }

    /// Appends one sample. Returns `false` (and records nothing) when the preallocated room is
    /// used up, so the buffer never grows inside the loop.
    ///
    /// # Allocation
    /// None.
    pub fn push(&mut self, s: &Sample<'_, N, M>) -> bool {
        if self.rows() >= self.capacity_rows {
            return false;
        }
        let e_norm = (s.y - s.y_ref).norm();
        self.data.push(s.t);
        self.data.extend_from_slice(s.q.as_slice());
        self.data.extend_from_slice(s.v.as_slice());
        self.data.extend_from_slice(s.command.u.as_slice());
        self.data.extend_from_slice(s.command.u_ff.as_slice());
        self.data.extend_from_slice(s.command.u_fb.as_slice());
        self.data.extend_from_slice(s.y.as_slice());
        self.data.extend_from_slice(s.y_ref.as_slice());
        self.data.push(e_norm);
        self.data.push(s.funnel);
        // NaN-propagating maxima: a non-finite residual must show in the summary.
        self.max_g = nan_max(self.max_g, s.g_norm);
        self.max_gv = nan_max(self.max_gv, s.gv_norm);
        let status = s.command.status;
        self.saturated_steps += u64::from(status.contains(ControlStatus::GAIN_SATURATED));
        self.breach_steps += u64::from(status.contains(ControlStatus::FUNNEL_BREACH));
        if status.contains(ControlStatus::INPUT_SATURATED) {
            self.input_saturated_steps += 1;
            self.first_input_saturation.get_or_insert(s.t);
        }
        true
    }

    /// Number of rows recorded.
    pub fn rows(&self) -> usize {
        self.data.len() / Self::WIDTH
    }

    /// Row `k` as a slice of [`Self::WIDTH`] numbers.
    pub fn row(&self, k: usize) -> &[f64] {
        &self.data[k * Self::WIDTH..(k + 1) * Self::WIDTH]
    }

    /// The CSV header line (without newline).
    pub fn header() -> String {
        let mut h = String::from("t");
        for (prefix, count) in [
            ("q", N),
            ("v", N),
            ("u", M),
            ("uff", M),
            ("ufb", M),
            ("y", M),
            ("yref", M),
        ] {
            for i in 1..=count {
                let _ = write!(h, ",{prefix}{i}");
            }
        }
        h.push_str(",e_norm,funnel");
        h
    }

    /// Writes the recording as CSV (header and one line per row).
    pub fn write_csv(&self, out: &mut impl Write) -> io::Result<()> {
        writeln!(out, "{}", Self::header())?;
        let mut line = String::with_capacity(Self::WIDTH * 24);
        for k in 0..self.rows() {
            line.clear();
            for (i, x) in self.row(k).iter().enumerate() {
                if i > 0 {
                    line.push(',');
                }
                let _ = write!(line, "{x}");
            }
            line.push('\n');
            out.write_all(line.as_bytes())?;
        }
        Ok(())
    }

    /// Writes `run.csv` into `dir`.
    pub fn write_csv_file(&self, dir: &Path) -> io::Result<()> {
        let mut file = io::BufWriter::new(std::fs::File::create(dir.join("run.csv"))?);
        self.write_csv(&mut file)?;
        file.flush()
    }

    /// Time series of column `col` (for plots).
    pub fn column(&self, col: usize) -> impl Iterator<Item = f64> + '_ {
        (0..self.rows()).map(move |k| self.row(k)[col])
    }

    /// Column index of the first input u1.
    pub fn u_column() -> usize {
        Self::U
    }
    /// Column index of the first feedforward input uff1.
    pub fn uff_column() -> usize {
        Self::U + M
    }
    /// Column index of the first feedback input ufb1.
    pub fn ufb_column() -> usize {
        Self::UFB
    }
    /// Column index of e_norm (funnel is the next one).
    pub fn e_column() -> usize {
        Self::E
    }

    /// The figures of `docs/benchmark-systems.md` ("What every run reports") over the recorded
    /// rows. `deadline_misses` is reported
    /// as given (0 in-process).
    pub fn summary(&self, meta: &RunMeta, deadline_misses: u64) -> Summary {
        let (mut max_e, mut sum_e2, mut min_margin) = (0.0_f64, 0.0, f64::INFINITY);
        let mut first_exit = None;
        let (mut max_u, mut max_ufb, mut max_ufb_late, mut sum_ufb2) = (0.0_f64, 0.0_f64, 0.0, 0.0);
        let mut max_abs_u = 0.0_f64;
        let rows = self.rows();
        for k in 0..rows {
            let r = self.row(k);
            let t = r[0];
            let (e, radius) = (r[Self::E], r[Self::E + 1]);
            let u = norm(&r[Self::U..Self::U + M]);
            let ufb = norm(&r[Self::UFB..Self::UFB + M]);
            max_e = nan_max(max_e, e);
            sum_e2 += e * e;
            let margin = 1.0 - e / radius;
            if first_exit.is_none() && (margin <= 0.0 || margin.is_nan()) {
                first_exit = Some(t);
            }
            min_margin = if margin.is_nan() {
                f64::NAN
            } else {
                min_margin.min(margin)
            };
            max_u = nan_max(max_u, u);
            for &ui in &r[Self::U..Self::U + M] {
                max_abs_u = nan_max(max_abs_u, ui.abs());
            }
            max_ufb = nan_max(max_ufb, ufb);
            if t > LATE_FEEDBACK_AFTER {
                max_ufb_late = nan_max(max_ufb_late, ufb);
            }
            sum_ufb2 += ufb * ufb;
        }
        let n = rows.max(1) as f64;
        Summary {
            scenario: meta.scenario.clone(),
            controller: meta.controller.clone(),
            rate_hz: meta.rate_hz,
            samples: rows as u64,
            deadline_misses,
            max_e,
            rms_e: (sum_e2 / n).sqrt(),
            min_margin: if rows == 0 { f64::NAN } else { min_margin },
            max_u,
            max_abs_u,
            max_ufb,
            max_ufb_late,
            rms_ufb: (sum_ufb2 / n).sqrt(),
            max_g: self.max_g,
            max_gv: self.max_gv,
            gain_saturations: self.saturated_steps,
            funnel_breaches: self.breach_steps,
            input_saturations: self.input_saturated_steps,
            first_input_saturation: self.first_input_saturation,
            first_exit,
            first_breach: None,
            certificate: None,
            funnel_suspended: Vec::new(),
            completed: true,
            error: None,
        }
    }
}

/// `max_ufb_late` counts samples after this time (s): the first milliseconds correct the
/// initial offset and dominate `max_ufb` (`docs/benchmark-systems.md`).
pub const LATE_FEEDBACK_AFTER: f64 = 0.2;

fn norm(x: &[f64]) -> f64 {
    x.iter().map(|a| a * a).sum::<f64>().sqrt()
}

fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// What a summary names besides the figures.
#[derive(Clone, Debug, PartialEq)]
pub struct RunMeta {
    /// Scenario name.
    pub scenario: String,
    /// Controller choice as written on the command line.
    pub controller: String,
    /// Control rate (Hz).
    pub rate_hz: f64,
}

/// `summary.json`: the figures `docs/benchmark-systems.md` asks of every run. Errors are ‖·‖₂
/// of the TRUE output error e = h_plant(q) − y_ref (m); inputs in N·m (or N); NaN is written
/// as `null`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Controller (`none`, `ff`, `fb`, `ff+fb`).
    pub controller: String,
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Number of control samples recorded.
    pub samples: u64,
    /// Control deadlines missed (0 in-process: the simulation has no deadlines).
    pub deadline_misses: u64,
    /// max_t ‖e(t)‖ (m).
    pub max_e: f64,
    /// RMS over samples of ‖e‖ (m).
    pub rms_e: f64,
    /// min_t (1 − ϕ(t)‖e(t)‖): positive while the error stays inside the funnel.
    pub min_margin: f64,
    /// max_t ‖u(t)‖.
    pub max_u: f64,
    /// max over t and i of |u_i(t)|, the figure an actuator limit |u_i| ≤ u_max is compared with.
    pub max_abs_u: f64,
    /// max_t ‖u_fb(t)‖.
    pub max_ufb: f64,
    /// max ‖u_fb(t)‖ over t > 0.2 s.
    pub max_ufb_late: f64,
    /// RMS over samples of ‖u_fb‖.
    pub rms_ufb: f64,
    /// max_t ‖g(q)‖₂ (m), position constraint drift.
    pub max_g: f64,
    /// max_t ‖G(q) v‖₂ (m/s), velocity constraint drift.
    pub max_gv: f64,
    /// Control steps whose status had `GAIN_SATURATED` (the funnel gain α at its cap).
    pub gain_saturations: u64,
    /// Control steps whose status had `FUNNEL_BREACH` (ϕ‖e‖ ≥ 1 measured by the law).
    pub funnel_breaches: u64,
    /// Control steps whose status had `INPUT_SATURATED` (the law's command clamped to the
    /// actuator limit it was told).
    pub input_saturations: u64,
    /// The first sample time (s) with `INPUT_SATURATED`, if any.
    pub first_input_saturation: Option<f64>,
    /// The first sample time (s) at which the true error was on or outside the funnel
    /// (margin ≤ 0 or NaN), if any.
    pub first_exit: Option<f64>,
    /// The first control step at which the law measured one of its own funnel variables on or
    /// outside its funnel (time, level, |e|); set by the runner from the law.
    pub first_breach: Option<funnelrt_controller::funnel::FirstBreach>,
    /// The law's setup certificate (a-priori level bounds, sampled-data criterion), if it has
    /// one; set by the runner from the law.
    pub certificate: Option<serde_json::Value>,
    /// The intervals in which the law acted on a funnel re-opened after a gap instead of the
    /// prescribed one (`docs/faults.md`; from the controller's log, `run` only), in s of plant
    /// time; empty when the prescribed funnel was never suspended.
    pub funnel_suspended: Vec<SuspendedInterval>,
    /// Whether the run reached the end of its horizon.
    pub completed: bool,
    /// Why it stopped early, if it did.
    pub error: Option<String>,
}

/// An interval [from, to] (s, plant time, both ends answered states) in which the prescribed
/// funnel was suspended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SuspendedInterval {
    /// Time of the first state answered with the re-opened funnel (s).
    pub from_s: f64,
    /// Time of the last state answered with it (s).
    pub to_s: f64,
    /// The re-opened radius at `from_s` against the prescribed one there (≥ 1).
    pub opened_by: f64,
}

/// The exit code of `funnelrt simulate` and `funnelrt run` for a run that completed but left
/// the funnel (the true error on or outside it at some sample, or a level of the funnel law
/// measured on or outside its funnel): distinct from 1 (the run failed or did not complete) and
/// from 2 (bad command line).
pub const EXIT_LEFT_FUNNEL: u8 = 3;

/// A run that completed but left the funnel, in one line that says when and by how much
/// ([`Summary::left_funnel`]); `main` turns it into [`EXIT_LEFT_FUNNEL`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct LeftFunnel(pub String);

impl Summary {
    /// Whether the completed run left the funnel, as one line saying when and by how much;
    /// `None` when it held (or did not complete: that is a failure of its own).
    pub fn left_funnel(&self) -> Option<LeftFunnel> {
        if !self.completed {
            return None;
        }
        let exit = self.first_exit.map(|t| {
            format!(
                "the error left the funnel at t = {t:.3} s, min margin {:.3} (max ‖e‖ {:.3e} m)",
                self.min_margin, self.max_e
            )
        });
        let level = self.first_breach.map(|b| {
            format!(
                "the law's level {} first reached |e| = {:.3} (≥ 1: outside its funnel) at t = {:.3} s",
                b.level, b.value, b.t
            )
        });
        let parts: Vec<String> = exit.into_iter().chain(level).collect();
        if parts.is_empty() {
            None
        } else {
            Some(LeftFunnel(format!(
                "the run completed but left the funnel: {}",
                parts.join("; ")
            )))
        }
    }

    /// Writes `summary.json` into `dir` (pretty-printed, newline-terminated).
    pub fn write_file(&self, dir: &Path) -> io::Result<()> {
        let mut text = serde_json::to_string_pretty(self).map_err(io::Error::other)?;
        text.push('\n');
        std::fs::write(dir.join("summary.json"), text)
    }

    /// The summary in words, a few lines for a person (`summary.json` holds every figure):
    /// whether the error stayed inside the funnel, the error and input figures, and what the
    /// law flagged.
    pub fn describe(&self) -> String {
        let verdict = match (self.first_exit, self.completed) {
            (None, true) => "held the funnel".to_string(),
            (Some(t), _) => format!("left the funnel at t = {t:.3} s"),
            (None, false) => "inside the funnel until it stopped".to_string(),
        };
        let mut text = format!(
            "{}, {} at {} Hz: {}, {} samples{}\n",
            self.scenario,
            self.controller,
            self.rate_hz,
            verdict,
            self.samples,
            if self.completed {
                String::new()
            } else {
                format!(
                    "; stopped early: {}",
                    self.error.as_deref().unwrap_or("unknown reason")
                )
            }
        );
        text += &format!(
            "  error:  max |e| {:.3e}, RMS |e| {:.3e}, min margin {:.4}\n",
            self.max_e, self.rms_e, self.min_margin
        );
        text += &format!(
            "  input:  max |u| {:.4}, max |u_fb| {:.4} ({:.4} after 0.2 s), RMS |u_fb| {:.4}\n",
            self.max_u, self.max_ufb, self.max_ufb_late, self.rms_ufb
        );
        text += &format!(
            "  law:    {} gain saturations, {} funnel breaches, {} input saturations; \
             {} deadline misses\n",
            self.gain_saturations,
            self.funnel_breaches,
            self.input_saturations,
            self.deadline_misses
        );
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> RunMeta {
        RunMeta {
            scenario: "S".into(),
            controller: "c".into(),
            rate_hz: 10.0,
        }
    }

    /// A 1-coordinate, 1-input recording with rows at t = 0, 0.1, …: e, radius and u_fb given.
    fn recording(rows: &[(f64, f64, f64, f64)]) -> Recording<1, 1> {
        let mut rec = Recording::<1, 1>::with_capacity(rows.len());
        for &(t, e, radius, ufb) in rows {
            let command = Command {
                u: Vector::<1>::new(ufb + 1.0),
                u_ff: Vector::<1>::new(1.0),
                u_fb: Vector::<1>::new(ufb),
                ..Command::default()
            };
            assert!(rec.push(&Sample {
                t,
                q: &Vector::<1>::new(0.5),
                v: &Vector::<1>::new(-0.5),
                command: &command,
                y: &Vector::<1>::new(e),
                y_ref: &Vector::<1>::zeros(),
                funnel: radius,
                g_norm: t * 1e-15,
                gv_norm: 0.0,
            }));
        }
        rec
    }

    #[test]
    fn the_summary_figures_follow_their_definitions() {
        let rec = recording(&[
            (0.0, 0.010, 0.02, 4.0),
            (0.1, -0.004, 0.01, -3.0),
            (0.2, 0.003, 0.004, 2.0),
            (0.3, 0.001, 0.002, -1.0),
        ]);
        let s = rec.summary(&meta(), 0);
        assert_eq!(s.samples, 4);
        assert_eq!(s.max_e, 0.010);
        let rms_e = ((0.01f64.powi(2) + 0.004f64.powi(2) + 0.003f64.powi(2) + 1e-6) / 4.0).sqrt();
        assert!((s.rms_e - rms_e).abs() < 1e-15);
        // Margins 0.5, 0.6, 0.25, 0.5: the smallest is at t = 0.2.
        assert!((s.min_margin - 0.25).abs() < 1e-12, "{}", s.min_margin);
        assert_eq!(s.max_ufb, 4.0);
        assert_eq!(s.max_ufb_late, 1.0, "only t > 0.2 s counts");
        assert!((s.rms_ufb - (30.0f64 / 4.0).sqrt()).abs() < 1e-15);
        assert_eq!(s.max_u, 5.0);
        assert_eq!(s.max_g, 0.3e-15);
        assert!(s.completed && s.error.is_none());
    }

    #[test]
    fn a_non_finite_error_shows_in_the_summary_instead_of_vanishing_in_a_maximum() {
        let rec = recording(&[(0.0, 0.001, 0.02, 0.0), (0.1, f64::NAN, 0.02, 0.0)]);
        let s = rec.summary(&meta(), 0);
        assert!(s.max_e.is_nan() && s.min_margin.is_nan());
        let json = serde_json::to_string(&s).unwrap();
        assert!(json.contains("\"max_e\":null"), "{json}");
    }

    #[test]
    fn the_csv_reads_back_bit_for_bit_and_the_buffer_never_grows() {
        let values = [0.1 + 0.2, 1.0 / 3.0, 1e-300, -2.5e17, 5e-324];
        let rows: Vec<_> = values.iter().map(|&x| (x, x, 1.0, x)).collect();
        let mut rec = recording(&rows);
        let mut out = Vec::new();
        rec.write_csv(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next(),
            Some("t,q1,v1,u1,uff1,ufb1,y1,yref1,e_norm,funnel")
        );
        for (k, line) in lines.enumerate() {
            let parsed: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            let stored = rec.row(k);
            assert_eq!(parsed.len(), stored.len());
            for (a, b) in parsed.iter().zip(stored) {
                assert_eq!(a.to_bits(), b.to_bits(), "{line}");
            }
            assert!(!line.contains('e'), "plain decimals: {line}");
        }
        let command = Command::<1>::default();
        let full = rec.push(&Sample {
            t: 9.0,
            q: &Vector::<1>::zeros(),
            v: &Vector::<1>::zeros(),
            command: &command,
            y: &Vector::<1>::zeros(),
            y_ref: &Vector::<1>::zeros(),
            funnel: 1.0,
            g_norm: 0.0,
            gv_norm: 0.0,
        });
        assert!(!full, "a full recording refuses rows rather than growing");
        assert_eq!(rec.rows(), values.len());
    }
}
