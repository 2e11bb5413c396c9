//! The intervals in which the controller's law acted on a funnel re-opened after a gap
//! (`docs/faults.md`), read from its log `controller.csv`: the cycles whose answered state's
//! funnel radius, as the law computed it, exceeds the prescribed radius at that state's time.

use std::io::BufRead;
use std::path::Path;

use funnelrt_shared::funnel::ExponentialFunnel;

use crate::record::SuspendedInterval;

/// A radius counts as re-opened when it exceeds the prescribed one by more than this share
/// (far above rounding, far below the re-opened funnel's own end, 1e-3).
const REOPENED_BY: f64 = 1e-6;

/// The suspended intervals of the controller log at `path` against the prescribed `funnel`;
/// an unreadable log has none (the caller says which logs it used).
pub fn suspended_intervals(path: &Path, funnel: &ExponentialFunnel) -> Vec<SuspendedInterval> {
    let Ok(file) = std::fs::File::open(path) else {
        return Vec::new();
    };
    let mut lines = std::io::BufReader::new(file).lines().map_while(Result::ok);
    let header = lines.next().unwrap_or_default();
    let col = |n: &str| header.split(',').position(|h| h == n);
    let (Some(t_col), Some(f_col), Some(seq_col)) =
        (col("state_t_ns"), col("funnel"), col("state_seq"))
    else {
        return Vec::new();
    };
    let mut out: Vec<SuspendedInterval> = Vec::new();
    let mut open = false;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f.get(seq_col).is_none_or(|s| s.is_empty()) {
            continue;
        }
        let t = f.get(t_col).and_then(|s| s.parse::<i64>().ok());
        let radius = f.get(f_col).and_then(|s| s.parse::<f64>().ok());
        let (Some(t), Some(radius)) = (t, radius) else {
            continue;
        };
        let t = t as f64 * 1e-9;
        let prescribed = funnel.radius(t);
        if radius > prescribed * (1.0 + REOPENED_BY) {
            match out.last_mut() {
                Some(last) if open => last.to_s = t,
                _ => out.push(SuspendedInterval {
                    from_s: t,
                    to_s: t,
                    opened_by: radius / prescribed,
                }),
            }
            open = true;
        } else if radius.is_finite() {
            open = false;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_above_the_prescribed_radius_make_one_interval_each_run_of_them() {
        let funnel = ExponentialFunnel {
            eps0: 0.02,
            eps_inf: 0.002,
            tau: 0.2,
        };
        let dir = std::env::temp_dir().join(format!("funnelrt-suspended-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("controller.csv");
        let mut text = String::from("cycle,state_seq,state_t_ns,e_norm,funnel\n");
        for k in 0..10i64 {
            let t = 4.0 + k as f64 * 1e-3;
            let widened = (3..6).contains(&k) || k == 8;
            let radius = funnel.radius(t) * if widened { 3.0 } else { 1.0 };
            text.push_str(&format!(
                "{k},{k},{},0.001,{radius}\n",
                (t * 1e9).round() as i64
            ));
        }
        // A cycle without a state (stale) neither opens nor closes an interval.
        text.push_str("10,,0,NaN,NaN\n");
        std::fs::write(&path, text).unwrap();
        let got = suspended_intervals(&path, &funnel);
        assert_eq!(got.len(), 2, "{got:?}");
        assert!((got[0].from_s - 4.003).abs() < 1e-9 && (got[0].to_s - 4.005).abs() < 1e-9);
        assert!((got[0].opened_by - 3.0).abs() < 1e-6);
        assert!((got[1].from_s - 4.008).abs() < 1e-9 && got[1].to_s == got[1].from_s);
    }
}
