//! The relative-degree checks along the reference: a model whose input loses its authority
//! on the way (S = cos x crosses zero) is refused with the time interval and the matrix named,
//! never a table of huge or NaN inputs.

use funnelrt_controller::feedforward::{FeedforwardError, GeneratorOptions, generate_for};
use funnelrt_controller::internal::InternalCoordinates;
use funnelrt_shared::model::{Matrix, Model, Vector};
use funnelrt_shared::reference::Reference;
use funnelrt_shared::table::TableIdentity;

/// q = (x, s), M = I, f = (0, −s − s'), B = (cos x, 0)ᵀ, y = x + s/2: S = cos x.
struct FadingInput;

impl Model<2, 0, 1> for FadingInput {
    fn mass_matrix(&self, _q: &Vector<2>, out: &mut Matrix<2, 2>) {
        *out = Matrix::<2, 2>::identity();
    }
    fn forces(&self, q: &Vector<2>, v: &Vector<2>, out: &mut Vector<2>) {
        *out = Vector::<2>::new(0.0, -q[1] - v[1]);
    }
    fn constraints(&self, _q: &Vector<2>, _out: &mut Vector<0>) {}
    fn constraint_jacobian(&self, _q: &Vector<2>, _out: &mut Matrix<0, 2>) {}
    fn constraint_curvature(&self, _q: &Vector<2>, _v: &Vector<2>, _out: &mut Vector<0>) {}
    fn input_matrix(&self, q: &Vector<2>, out: &mut Matrix<2, 1>) {
        *out = Matrix::<2, 1>::new(q[0].cos(), 0.0);
    }
    fn output(&self, q: &Vector<2>, out: &mut Vector<1>) {
        out[0] = q[0] + 0.5 * q[1];
    }
    fn output_jacobian(&self, _q: &Vector<2>, out: &mut Matrix<1, 2>) {
        *out = Matrix::<1, 2>::new(1.0, 0.5);
    }
    fn output_curvature(&self, _q: &Vector<2>, _v: &Vector<2>, out: &mut Vector<1>) {
        out[0] = 0.0;
    }
    fn energy(&self, q: &Vector<2>, v: &Vector<2>) -> f64 {
        0.5 * v.norm_squared() + 0.5 * q[1] * q[1]
    }
}

fn generate(displacement: f64) -> Result<usize, FeedforwardError> {
    let coords = InternalCoordinates::<2, 1> {
        position: Matrix::<1, 2>::new(0.0, 1.0),
        offset: Vector::<1>::zeros(),
        momentum: Matrix::<1, 2>::new(0.0, 1.0),
    };
    let reference = Reference::RestToRest {
        start: Vector::<1>::zeros(),
        displacement: Vector::<1>::new(displacement),
        t_start: 1.0,
        t_end: 3.0,
    };
    let identity = TableIdentity {
        model: "fading-input".into(),
        model_hash: "0".into(),
        reference_hash: "0".into(),
        horizon: [0.0, 4.0],
    };
    generate_for::<_, 2, 0, 1, 1, 2>(
        &FadingInput,
        coords,
        reference,
        [0.0, 4.0],
        Vector::<2>::zeros(),
        "fading".into(),
        identity,
        1e-3,
        &GeneratorOptions::default(),
        &mut |_| {},
    )
    .map(|g| g.table.len())
}

#[test]
fn a_gain_that_crosses_zero_along_the_reference_is_refused_with_the_time_and_the_matrix() {
    // x stays below π/2 for a displacement of 1: fine.
    assert_eq!(generate(1.0).unwrap(), 4001);
    // A displacement of 2.5 drives x through π/2, where S = cos x = 0.
    let err = generate(2.5).unwrap_err();
    let msg = err.to_string();
    println!("{msg}");
    let FeedforwardError::SingularCrossing {
        matrix, t_before, ..
    } = err
    else {
        panic!("wrong error: {msg}")
    };
    assert_eq!(matrix, "S");
    assert!((1.0..3.0).contains(&t_before), "{msg}");
    assert!(msg.contains("det S changes sign"), "{msg}");
}
