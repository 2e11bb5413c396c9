//! The kinematics of a planar tree at one state, from one walk over its bodies
//! (`docs/mechanisms.md`, "The model"): every body frame's origin, rotation, angular rate,
//! velocity and velocity-quadratic ("bias") acceleration, and every joint's axis point (a hinge)
//! or world direction (a slide). A point fixed in a body then has its position, velocity, bias
//! and Jacobian without walking again: a hinge k with sign s_k through the world point a_k moves
//! a point p downstream of it with the column s_k (p − a_k)⊥, a slide with its direction u_k;
//! their rates are s_k (ṗ − ȧ_k)⊥ and ω_k u_k⊥ (ω_k the rate of the frame the slide moves in).
//!
//! Scratch: the walk lives on the caller's stack, in fixed arrays (at most [`MAX_BODIES`]
//! bodies), and allocates nothing.

use glam::DVec2;

use super::Vector;
use crate::mechanism::{JointKind, Mechanism};

/// The most bodies a file model holds: the walk keeps every body's frame in a fixed array on
/// the stack (a larger file is refused when its model is built).
pub const MAX_BODIES: usize = 8;

/// r⊥: `r` turned by +90°.
pub(super) fn perp(r: DVec2) -> DVec2 {
    DVec2::new(-r.y, r.x)
}

/// A body frame's kinematics: world origin, its velocity and bias acceleration, the frame's
/// angle, rotation (cos, sin) and angular rate. Velocities and biases are zero in a walk
/// without velocities.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct FrameKin {
    origin: DVec2,
    velocity: DVec2,
    bias: DVec2,
    angle: f64,
    rotation: DVec2,
    rate: f64,
}

/// A joint's kinematics: a hinge's axis point (world position, velocity, bias acceleration);
/// a slide's world direction and the angular rate of the frame it moves in.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct JointKin {
    /// A hinge's axis point (m).
    pub point: DVec2,
    /// Its velocity (m/s).
    pub velocity: DVec2,
    /// Its bias acceleration (m/s²).
    pub bias: DVec2,
    /// A slide's unit direction in the world.
    pub direction: DVec2,
    /// The angular rate of the frame a slide moves in (rad/s).
    pub frame_rate: f64,
}

/// A point fixed in a body: position, velocity, bias acceleration (the acceleration at
/// v' = 0), and the Jacobian J and its rate J̇ as columns (zero outside the body's path).
#[derive(Clone, Copy, Debug)]
pub(super) struct PointKin<const N: usize> {
    pub position: DVec2,
    pub velocity: DVec2,
    pub bias: DVec2,
    pub jacobian: [DVec2; N],
    pub jacobian_rate: [DVec2; N],
}

/// Every body frame and joint of a mechanism at one state (q, v); with `VEL` false only the
/// positions (velocities and biases zero).
#[derive(Clone, Copy, Debug)]
pub(super) struct Walk<const N: usize> {
    bodies: [FrameKin; MAX_BODIES],
    /// Per joint, by coordinate index.
    pub joints: [JointKin; N],
}

/// The world frame: at rest, unrotated.
const WORLD: FrameKin = FrameKin {
    origin: DVec2::ZERO,
    velocity: DVec2::ZERO,
    bias: DVec2::ZERO,
    angle: 0.0,
    rotation: DVec2::X,
    rate: 0.0,
};

impl<const N: usize> Walk<N> {
    /// Storage for [`Self::fill`] (every frame zero).
    pub fn zeroed() -> Self {
        Self {
            bodies: [FrameKin::default(); MAX_BODIES],
            joints: [JointKin::default(); N],
        }
    }

    /// The walk over `mechanism` (bodies in tree order, at most [`MAX_BODIES`], and `N` joints,
    /// of the kinds `kinds`) at (q, v), written in place (the walk is a kilobyte: returned by
    /// value it was copied at every evaluation): one sin/cos per body whose angle a hinge or a
    /// placement changes, and one more per hinge off its body's origin or slide behind a turned
    /// placement.
    ///
    /// # Allocation
    /// None.
    pub fn fill<const VEL: bool>(
        &mut self,
        mechanism: &Mechanism,
        kinds: &[JointKind; N],
        q: &Vector<N>,
        v: &Vector<N>,
    ) {
        let walk = self;
        for (b, body) in mechanism.bodies.iter().enumerate() {
            let parent = body.parent.map_or(WORLD, |p| walk.bodies[p]);
            let r = parent.rotation.rotate(body.placement.origin);
            let mut f = FrameKin {
                origin: parent.origin + r,
                angle: parent.angle + body.placement.angle,
                rotation: parent.rotation,
                rate: parent.rate,
                ..FrameKin::default()
            };
            if VEL {
                f.velocity = parent.velocity + parent.rate * perp(r);
                f.bias = parent.bias - parent.rate * parent.rate * r;
            }
            // Whether `f.rotation` is the rotation of `f.angle`.
            let mut current = body.placement.angle == 0.0;
            for &j in &body.joints {
                match kinds[j] {
                    JointKind::Hinge { pivot, sign } if pivot == DVec2::ZERO => {
                        walk.joints[j] = JointKin {
                            point: f.origin,
                            velocity: f.velocity,
                            bias: f.bias,
                            ..JointKin::default()
                        };
                        f.angle += sign * q[j];
                        if VEL {
                            f.rate += sign * v[j];
                        }
                        current = false;
                    }
                    JointKind::Hinge { pivot, sign } => {
                        if !current {
                            f.rotation = DVec2::from_angle(f.angle);
                        }
                        let rc = f.rotation.rotate(pivot);
                        let mut axis = JointKin {
                            point: f.origin + rc,
                            ..JointKin::default()
                        };
                        if VEL {
                            axis.velocity = f.velocity + f.rate * perp(rc);
                            axis.bias = f.bias - f.rate * f.rate * rc;
                        }
                        walk.joints[j] = axis;
                        // The new origin is the axis point moved by −pivot in the turned frame.
                        f.angle += sign * q[j];
                        f.rotation = DVec2::from_angle(f.angle);
                        current = true;
                        let back = f.rotation.rotate(-pivot);
                        f.origin = axis.point + back;
                        if VEL {
                            f.rate += sign * v[j];
                            f.velocity = axis.velocity + f.rate * perp(back);
                            f.bias = axis.bias - f.rate * f.rate * back;
                        }
                    }
                    JointKind::Slide { axis } => {
                        if !current {
                            f.rotation = DVec2::from_angle(f.angle);
                            current = true;
                        }
                        let u = f.rotation.rotate(axis);
                        walk.joints[j] = JointKin {
                            direction: u,
                            frame_rate: f.rate,
                            ..JointKin::default()
                        };
                        let d = u * q[j];
                        f.origin += d;
                        if VEL {
                            // The offset turns with the frame and grows along the slide
                            // (Coriolis 2 ω u⊥ ṡ).
                            f.velocity += f.rate * perp(d) + u * v[j];
                            f.bias += -f.rate * f.rate * d + 2.0 * f.rate * perp(u) * v[j];
                        }
                    }
                }
            }
            if !current {
                f.rotation = DVec2::from_angle(f.angle);
            }
            walk.bodies[b] = f;
        }
    }

    /// The point `local` (body frame) of `body`, whose path from the world passes the joints
    /// `path` (ascending); with `VEL`, its velocity and bias too, and with `RATE` as well J̇
    /// (zero otherwise: the mass matrix, the forces and the constraint terms do not read it).
    ///
    /// # Allocation
    /// None.
    pub fn point<const VEL: bool, const RATE: bool>(
        &self,
        kinds: &[JointKind; N],
        body: usize,
        path: &[usize],
        local: DVec2,
    ) -> PointKin<N> {
        let f = &self.bodies[body];
        let r = f.rotation.rotate(local);
        let mut out = PointKin {
            position: f.origin + r,
            velocity: DVec2::ZERO,
            bias: DVec2::ZERO,
            jacobian: [DVec2::ZERO; N],
            jacobian_rate: [DVec2::ZERO; N],
        };
        if VEL {
            out.velocity = f.velocity + f.rate * perp(r);
            out.bias = f.bias - f.rate * f.rate * r;
        }
        for &k in path {
            let joint = &self.joints[k];
            match kinds[k] {
                JointKind::Hinge { sign, .. } => {
                    out.jacobian[k] = sign * perp(out.position - joint.point);
                    if VEL && RATE {
                        out.jacobian_rate[k] = sign * perp(out.velocity - joint.velocity);
                    }
                }
                JointKind::Slide { .. } => {
                    out.jacobian[k] = joint.direction;
                    if VEL && RATE {
                        out.jacobian_rate[k] = joint.frame_rate * perp(joint.direction);
                    }
                }
            }
        }
        out
    }

    /// The world position of the point `local` of `body` (no Jacobian).
    pub fn position(&self, body: usize, local: DVec2) -> DVec2 {
        let f = &self.bodies[body];
        f.origin + f.rotation.rotate(local)
    }
}
