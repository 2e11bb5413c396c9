//! A planar mechanism described body by body, as a mechanism file describes it (issue 26,
//! `docs/mechanisms.md`): a tree of rigid bodies in the x-y plane, each placed in its parent's
//! frame and moved by hinge joints (about z) and slide joints (along an axis in the plane),
//! closed into loops by point connections, with an output point and the joints the motors
//! drive.
//!
//! This is the setup-time description the file reader builds and the models are built from,
//! not a per-cycle model: it holds `Vec`s and evaluates the kinematics with the generalized
//! coordinates in the file's order (every joint's coordinate measured from the pose the file
//! draws, MuJoCo's `qpos0`).

use glam::DVec2;

/// A rigid placement in the plane: the origin of a frame and the angle of its x axis (rad),
/// both in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Origin of the frame (m).
    pub origin: DVec2,
    /// Angle of the frame's x axis from the world's +x (rad).
    pub angle: f64,
}

impl Frame {
    /// The world frame.
    pub const WORLD: Self = Self {
        origin: DVec2::ZERO,
        angle: 0.0,
    };

    /// A point given in this frame, in the world frame.
    pub fn point(&self, local: DVec2) -> DVec2 {
        self.origin + DVec2::from_angle(self.angle).rotate(local)
    }

    /// A world point in this frame's coordinates.
    pub fn local(&self, world: DVec2) -> DVec2 {
        DVec2::from_angle(-self.angle).rotate(world - self.origin)
    }

    /// The frame `placement` (given in this frame) in the world frame.
    pub fn then(&self, placement: Frame) -> Frame {
        Frame {
            origin: self.point(placement.origin),
            angle: self.angle + placement.angle,
        }
    }
}

/// How a joint moves its body relative to the body's placed frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointKind {
    /// A rotation about the z axis through `pivot` (in the body's frame), by the coordinate
    /// (rad), positive counter-clockwise (`sign` = +1) or clockwise (−1, an axis along −z).
    Hinge {
        /// The joint's point in the body's frame (m).
        pivot: DVec2,
        /// +1 for the axis +z, −1 for −z.
        sign: f64,
    },
    /// A translation along the unit `axis` (in the body's frame) by the coordinate (m).
    Slide {
        /// Unit direction of the translation in the body's frame.
        axis: DVec2,
    },
}

/// One joint: its kind and the passive spring-damper acting on its coordinate,
/// τ = −stiffness (q − springref) − damping q̇.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// The joint's name in the file.
    pub name: String,
    /// Hinge or slide, with its geometry.
    pub kind: JointKind,
    /// Spring stiffness (N·m/rad or N/m), ≥ 0.
    pub stiffness: f64,
    /// The coordinate at which the spring is relaxed.
    pub springref: f64,
    /// Damping coefficient (N·m·s/rad or N·s/m), ≥ 0.
    pub damping: f64,
}

/// A rigid body: its placement in its parent's frame, the joints that move it (in order, each
/// one generalized coordinate), and its inertia.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    /// The body's name in the file.
    pub name: String,
    /// Index of the parent body, `None` for a body placed in the world.
    pub parent: Option<usize>,
    /// The body's frame in its parent's frame at every joint coordinate 0.
    pub placement: Frame,
    /// Indices into [`Mechanism::joints`] of the joints that move this body, applied in order.
    pub joints: Vec<usize>,
    /// Mass (kg), > 0.
    pub mass: f64,
    /// Centre of mass in the body's frame (m).
    pub com: DVec2,
    /// Moment of inertia about the z axis through the centre of mass (kg·m²), > 0.
    pub inertia: f64,
}

/// A point connection closing a kinematic loop: `anchor` on `body1` (in its frame) coincides
/// with the point of `body2` that was there in the drawn pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Connect {
    /// The first body.
    pub body1: usize,
    /// The second body.
    pub body2: usize,
    /// The anchor on the first body (its frame, m).
    pub anchor1: DVec2,
    /// The same point on the second body (its frame, m), computed from the drawn pose.
    pub anchor2: DVec2,
}

/// The output point: a point fixed on a body.
#[derive(Clone, Debug, PartialEq)]
pub struct Site {
    /// The site's name in the file.
    pub name: String,
    /// The body carrying it.
    pub body: usize,
    /// Its position in the body's frame (m).
    pub pos: DVec2,
}

/// A motor: the joint it drives and the gear from input to generalized force.
#[derive(Clone, Debug, PartialEq)]
pub struct Motor {
    /// The motor's name in the file.
    pub name: String,
    /// Index into [`Mechanism::joints`] of the driven joint.
    pub joint: usize,
    /// Generalized force per unit input.
    pub gear: f64,
}

/// A planar mechanism: bodies in tree order (a parent before its children), joints in the
/// order of their coordinates, loop connections, the output site, the motors and the in-plane
/// gravity.
#[derive(Clone, Debug, PartialEq)]
pub struct Mechanism {
    /// The mechanism's name.
    pub name: String,
    /// Bodies, a parent before its children.
    pub bodies: Vec<Body>,
    /// Joints; joint `i` owns generalized coordinate `i`.
    pub joints: Vec<Joint>,
    /// Loop-closing point connections (two constraints each).
    pub connects: Vec<Connect>,
    /// The output site.
    pub site: Site,
    /// Motors, one input each.
    pub motors: Vec<Motor>,
    /// Gravity in the plane (m/s²); its z component does no work on a planar mechanism.
    pub gravity: DVec2,
}

impl Mechanism {
    /// Number of generalized coordinates (one per joint).
    pub fn coordinates(&self) -> usize {
        self.joints.len()
    }

    /// Number of holonomic constraints (two per point connection).
    pub fn constraints(&self) -> usize {
        2 * self.connects.len()
    }

    /// The world frame of every body at the coordinates `q` (one per joint).
    ///
    /// # Panics
    /// If `q` does not hold one coordinate per joint.
    pub fn frames(&self, q: &[f64]) -> Vec<Frame> {
        frames(&self.bodies, &self.joints, q)
    }

    /// The output site's world position at `q` (m).
    pub fn site_position(&self, q: &[f64]) -> DVec2 {
        self.frames(q)[self.site.body].point(self.site.pos)
    }

    /// The loop-closure residuals at `q`: for each connection, anchor 1 minus anchor 2 in the
    /// world frame (m); zero where the loops close.
    pub fn closure(&self, q: &[f64]) -> Vec<DVec2> {
        let frames = self.frames(q);
        self.connects
            .iter()
            .map(|c| frames[c.body1].point(c.anchor1) - frames[c.body2].point(c.anchor2))
            .collect()
    }
}

/// The world frame of each of `bodies` (a parent before its children) moved by `joints` at the
/// coordinates `q` (one per joint): the body's placement in its parent's frame, then each of its
/// joints in order.
///
/// # Panics
/// If `q` does not hold one coordinate per joint.
pub fn frames(bodies: &[Body], joints: &[Joint], q: &[f64]) -> Vec<Frame> {
    assert_eq!(q.len(), joints.len(), "one coordinate per joint");
    let mut frames: Vec<Frame> = Vec::with_capacity(bodies.len());
    for body in bodies {
        let parent = body.parent.map_or(Frame::WORLD, |p| frames[p]);
        let mut frame = parent.then(body.placement);
        for &j in &body.joints {
            frame = match joints[j].kind {
                JointKind::Hinge { pivot, sign } => {
                    let angle = sign * q[j];
                    let moved = pivot - DVec2::from_angle(angle).rotate(pivot);
                    frame.then(Frame {
                        origin: moved,
                        angle,
                    })
                }
                JointKind::Slide { axis } => frame.then(Frame {
                    origin: axis * q[j],
                    angle: 0.0,
                }),
            };
        }
        frames.push(frame);
    }
    frames
}
