//! Forward integration of the internal dynamics for minimum-phase models (`docs/feedforward.md`
//! §2): the classical 4th-order Runge–Kutta method on the uniform table grid, with an error
//! estimate from a second run at half the step (Richardson: the difference is 15/16 of the
//! coarse run's error).

use funnelrt_shared::model::Vector;

/// Integrates z' = F(t, z) from z(t0) = z0 with `steps` steps of size h; returns z at every
/// grid point (steps + 1 values). Stops at the first error of F.
pub fn rk4<const D: usize, E>(
    mut rate: impl FnMut(f64, &Vector<D>) -> Result<Vector<D>, (f64, E)>,
    t0: f64,
    z0: Vector<D>,
    h: f64,
    steps: usize,
    substeps: usize,
) -> Result<Vec<Vector<D>>, (f64, E)> {
    let mut out = Vec::with_capacity(steps + 1);
    let mut z = z0;
    out.push(z);
    let hs = h / substeps as f64;
    for k in 0..steps {
        for j in 0..substeps {
            let t = t0 + k as f64 * h + j as f64 * hs;
            let k1 = rate(t, &z)?;
            let k2 = rate(t + 0.5 * hs, &(z + k1 * (0.5 * hs)))?;
            let k3 = rate(t + 0.5 * hs, &(z + k2 * (0.5 * hs)))?;
            let k4 = rate(t + hs, &(z + k3 * hs))?;
            z += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (hs / 6.0);
        }
        out.push(z);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rk4_is_fourth_order_on_a_damped_oscillator() {
        // z'' = −4 z − 2 z' (the A1 zero dynamics), exact solution by eigen-decomposition.
        let f = |_t: f64, z: &Vector<2>| -> Result<Vector<2>, (f64, ())> {
            Ok(Vector::<2>::new(z[1], -4.0 * z[0] - 2.0 * z[1]))
        };
        let w = 3.0_f64.sqrt();
        let exact = |t: f64| (-t).exp() * ((w * t).cos() + (w * t).sin() / w);
        let err = |steps: usize| {
            let z = rk4(
                f,
                0.0,
                Vector::<2>::new(1.0, 0.0),
                2.0 / steps as f64,
                steps,
                1,
            )
            .unwrap();
            (z[steps][0] - exact(2.0)).abs()
        };
        let order = (err(40) / err(80)).log2();
        assert!((3.8..4.2).contains(&order), "observed order {order}");
    }
}
