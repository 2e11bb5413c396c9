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

use crate::param::ParamError;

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
/// with the point of `body2` that was there in the drawn pose, or (MJCF's `site1`, `site2`)
/// two sites coincide, each point given in its body's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Connect {
    /// The first body.
    pub body1: usize,
    /// The second body.
    pub body2: usize,
    /// The anchor on the first body (its frame, m).
    pub anchor1: DVec2,
    /// The same point on the second body (its frame, m): computed from the drawn pose, or
    /// the second site's position.
    pub anchor2: DVec2,
    /// The two sites of a site connection (indices into [`Mechanism::anchor_sites`]); `None`
    /// for a connection by `body1`, `body2` and `anchor`.
    pub sites: Option<[usize; 2]>,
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
    /// The sites that site connections name (`<connect site1 site2>`), in file order: their
    /// positions are the connections' anchors.
    pub anchor_sites: Vec<Site>,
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

    /// The joints that are neither driven by a motor nor on the way from the world to a body
    /// of a loop connection, in coordinate order: their coordinates are the internal ones
    /// that the outputs leave free (their columns of G and B are zero, so the momentum
    /// `e_jᵀ M v` of each has no constraint reaction and no input in its rate).
    pub fn free_joints(&self) -> Vec<usize> {
        let mut tied = vec![false; self.joints.len()];
        for m in &self.motors {
            tied[m.joint] = true;
        }
        for c in &self.connects {
            for start in [c.body1, c.body2] {
                let mut body = Some(start);
                while let Some(b) = body {
                    for &j in &self.bodies[b].joints {
                        tied[j] = true;
                    }
                    body = self.bodies[b].parent;
                }
            }
        }
        (0..self.joints.len()).filter(|&j| !tied[j]).collect()
    }

    /// Each connection's anchors after a change of the geometry, as MuJoCo takes them when it
    /// compiles a file: a site connection's from its two sites, another's point on body 2
    /// from the drawn pose (every coordinate 0).
    pub fn redraw_connects(&mut self) {
        let drawn = self.frames(&vec![0.0; self.joints.len()]);
        for c in &mut self.connects {
            match c.sites {
                Some([s1, s2]) => {
                    let (a, b) = (&self.anchor_sites[s1], &self.anchor_sites[s2]);
                    (c.body1, c.anchor1, c.body2, c.anchor2) = (a.body, a.pos, b.body, b.pos);
                }
                None => c.anchor2 = drawn[c.body2].local(drawn[c.body1].point(c.anchor1)),
            }
        }
    }

    /// The attribute that `key` = `"ELEMENT.ATTRIBUTE"` names: the element by its name in
    /// the file, the attribute by its MJCF name ([`Attribute::NAMES`]).
    pub fn attribute(&self, key: &str) -> Result<Attribute, AttributeError> {
        let unknown = |why: String| AttributeError {
            key: key.to_string(),
            why,
        };
        let Some((name, attr)) = Attribute::NAMES
            .iter()
            .find_map(|a| Some((key.strip_suffix(a)?.strip_suffix('.')?, *a)))
        else {
            return Err(unknown(format!(
                "not ELEMENT.ATTRIBUTE with an attribute funnelrt changes ({})",
                Attribute::NAMES.join(", ")
            )));
        };
        let body = self.bodies.iter().position(|b| b.name == name);
        let joint = self.joints.iter().position(|j| j.name == name);
        let motor = self.motors.iter().position(|m| m.name == name);
        let site = if self.site.name == name {
            Some(Attribute::SitePos)
        } else {
            self.anchor_sites
                .iter()
                .position(|s| s.name == name)
                .map(Attribute::AnchorSitePos)
        };
        let missing = |kind: &str| unknown(format!("the file has no {kind} named `{name}`"));
        Ok(match attr {
            "pos" => match (body, site) {
                (Some(b), None) => Attribute::BodyPos(b),
                (None, Some(site)) => site,
                (Some(_), Some(_)) => {
                    return Err(unknown(format!(
                        "`{name}` is both a body and the site: rename one in the file"
                    )));
                }
                (None, None) => return Err(missing("<body> or <site>")),
            },
            "inertial.pos" => Attribute::Com(body.ok_or_else(|| missing("<body>"))?),
            "mass" => Attribute::Mass(body.ok_or_else(|| missing("<body>"))?),
            "diaginertia" => Attribute::Inertia(body.ok_or_else(|| missing("<body>"))?),
            "stiffness" => Attribute::Stiffness(joint.ok_or_else(|| missing("<joint>"))?),
            "damping" => Attribute::Damping(joint.ok_or_else(|| missing("<joint>"))?),
            "springref" => Attribute::Springref(joint.ok_or_else(|| missing("<joint>"))?),
            _ => Attribute::Gear(motor.ok_or_else(|| missing("<motor>"))?),
        })
    }

    /// The value `attribute` has in this mechanism (a point for [`Attribute::takes_point`],
    /// else a number): what a relative change (a sweep's draw, the coverage scan) is taken of.
    pub fn value(&self, attribute: Attribute) -> AttributeValue {
        use AttributeValue::{Number, Point};
        match attribute {
            Attribute::BodyPos(b) => Point(self.bodies[b].placement.origin),
            Attribute::Com(b) => Point(self.bodies[b].com),
            Attribute::SitePos => Point(self.site.pos),
            Attribute::AnchorSitePos(s) => Point(self.anchor_sites[s].pos),
            Attribute::Mass(b) => Number(self.bodies[b].mass),
            Attribute::Inertia(b) => Number(self.bodies[b].inertia),
            Attribute::Stiffness(j) => Number(self.joints[j].stiffness),
            Attribute::Damping(j) => Number(self.joints[j].damping),
            Attribute::Springref(j) => Number(self.joints[j].springref),
            Attribute::Gear(m) => Number(self.motors[m].gear),
        }
    }

    /// The physical parameters a relative change can move, as `"ELEMENT.ATTRIBUTE"` keys in
    /// file order: each body's mass and moment of inertia, each joint's stiffness and damping
    /// where they are not 0 (a relative change of 0 changes nothing), and each body's position
    /// in its parent (its link length) where it is not the origin; elements without a name
    /// have no key. The coverage scan moves each of them alone.
    pub fn scanned_keys(&self) -> Vec<String> {
        let mut keys = Vec::new();
        for b in self.bodies.iter().filter(|b| !b.name.is_empty()) {
            keys.push(format!("{}.mass", b.name));
            keys.push(format!("{}.diaginertia", b.name));
            if b.placement.origin != DVec2::ZERO {
                keys.push(format!("{}.pos", b.name));
            }
        }
        for j in self.joints.iter().filter(|j| !j.name.is_empty()) {
            for (attr, value) in [("stiffness", j.stiffness), ("damping", j.damping)] {
                if value != 0.0 {
                    keys.push(format!("{}.{attr}", j.name));
                }
            }
        }
        keys
    }

    /// Sets `attribute` to `value` (a point for [`Attribute::takes_point`], else a number),
    /// checked against its range; `field` names it in the error. A changed geometry redraws
    /// the connections ([`Self::redraw_connects`]).
    pub fn set(
        &mut self,
        attribute: Attribute,
        value: AttributeValue,
        field: &str,
    ) -> Result<(), ParamError> {
        let number = |allowed: &'static str, ok: fn(f64) -> bool| match value {
            AttributeValue::Number(x) if ok(x) => Ok(x),
            AttributeValue::Number(x) => Err(ParamError::new(field, x, allowed)),
            AttributeValue::Point(_) => Err(ParamError::new(field, f64::NAN, allowed)),
        };
        let point = || match value {
            AttributeValue::Point(p) if p.is_finite() => Ok(p),
            AttributeValue::Point(p) => Err(ParamError::new(
                field,
                if p.x.is_finite() { p.y } else { p.x },
                "a finite point [x, y] or [x, y, 0] (m)",
            )),
            AttributeValue::Number(x) => Err(ParamError::new(
                field,
                x,
                "a point [x, y] or [x, y, 0] (m), not a number",
            )),
        };
        let positive = |x: f64| x.is_finite() && x > 0.0;
        let nonnegative = |x: f64| x.is_finite() && x >= 0.0;
        match attribute {
            Attribute::BodyPos(b) => self.bodies[b].placement.origin = point()?,
            Attribute::Com(b) => self.bodies[b].com = point()?,
            Attribute::SitePos => self.site.pos = point()?,
            Attribute::AnchorSitePos(s) => self.anchor_sites[s].pos = point()?,
            Attribute::Mass(b) => self.bodies[b].mass = number("> 0 and finite (kg)", positive)?,
            Attribute::Inertia(b) => {
                self.bodies[b].inertia = number("> 0 and finite (kg m^2, about z)", positive)?
            }
            Attribute::Stiffness(j) => {
                self.joints[j].stiffness = number(">= 0 and finite", nonnegative)?
            }
            Attribute::Damping(j) => {
                self.joints[j].damping = number(">= 0 and finite", nonnegative)?
            }
            Attribute::Springref(j) => self.joints[j].springref = number("finite", f64::is_finite)?,
            Attribute::Gear(m) => {
                self.motors[m].gear = number("finite and not 0", |x| x.is_finite() && x != 0.0)?
            }
        }
        if matches!(
            attribute,
            Attribute::BodyPos(_) | Attribute::AnchorSitePos(_)
        ) {
            self.redraw_connects();
        }
        Ok(())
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

/// One number of a mechanism that a scenario may change (the true plant's parameters), by the
/// element's name and the attribute's MJCF name: the one typed way to change a mechanism.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Attribute {
    /// `BODY.pos`: the body's position in its parent's frame (a point, m).
    BodyPos(usize),
    /// `BODY.inertial.pos`: the centre of mass in the body's frame (a point, m).
    Com(usize),
    /// `BODY.mass` (kg).
    Mass(usize),
    /// `BODY.diaginertia`: the moment of inertia about z (kg·m², the third entry of MJCF's).
    Inertia(usize),
    /// `JOINT.stiffness`.
    Stiffness(usize),
    /// `JOINT.damping`.
    Damping(usize),
    /// `JOINT.springref`.
    Springref(usize),
    /// `SITE.pos`: the output point in its body's frame (a point, m).
    SitePos,
    /// `SITE.pos` of a site that a connection names: that anchor in its body's frame (a point,
    /// m; index into [`Mechanism::anchor_sites`]).
    AnchorSitePos(usize),
    /// `MOTOR.gear`.
    Gear(usize),
}

impl Attribute {
    /// The attribute names a key may end with (the longest first, so that `inertial.pos` is
    /// not read as `pos`).
    pub const NAMES: [&'static str; 8] = [
        "inertial.pos",
        "pos",
        "mass",
        "diaginertia",
        "stiffness",
        "damping",
        "springref",
        "gear",
    ];

    /// Whether the attribute holds a point (else a number).
    pub fn takes_point(self) -> bool {
        matches!(
            self,
            Self::BodyPos(_) | Self::Com(_) | Self::SitePos | Self::AnchorSitePos(_)
        )
    }
}

/// The value of an [`Attribute`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AttributeValue {
    /// A number.
    Number(f64),
    /// A point in the plane (m).
    Point(DVec2),
}

/// A key that names no attribute of the mechanism.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("`{key}`: {why}")]
pub struct AttributeError {
    /// The key as written.
    pub key: String,
    /// What is wrong with it and what is allowed.
    pub why: String,
}
