//! The reader of planar MJCF files (MuJoCo's XML model format), the subset of
//! `docs/mechanisms.md`: `worldbody`, nested `body` (`pos`, rotation about z by `euler` or
//! `axisangle`), `joint` (hinge about ±z, slide along an in-plane axis, `pos`, `stiffness`,
//! `springref`, `damping`), `inertial` (required: `pos`, `mass`, `diaginertia`), `site` (the
//! output point, or a connection's anchor), `equality/connect` (kinematic loops, by `body1`,
//! `body2` and `anchor` or by `site1` and `site2`), `actuator/motor` (`joint`, `gear`),
//! `option/gravity` and `compiler/angle`. The same file loads in MuJoCo unchanged.
//!
//! Every error names the file, the line and column, the element and attribute, and what is
//! allowed. The XML itself is parsed by `roxmltree` (a maintained, read-only, dependency-free
//! parser that keeps each node's position in the text).

use std::path::Path;

use funnelrt_model::mechanism::{Body, Connect, Frame, Joint, JointKind, Mechanism, Motor, Site};
use glam::DVec2;
use roxmltree::{Document, Node};

/// Tolerance for "in the plane": components out of the plane up to this size count as zero.
const PLANAR_TOL: f64 = 1e-12;

/// A mechanism file that cannot be read: where and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{file}:{line}:{column}: {message}")]
pub struct MjcfError {
    /// The file as given.
    pub file: String,
    /// Line of the offending element or attribute (1-based).
    pub line: u32,
    /// Column (1-based).
    pub column: u32,
    /// What is wrong and what is allowed, in words.
    pub message: String,
}

/// Reads the mechanism file at `path`.
pub fn read(path: &Path) -> Result<Mechanism, MjcfError> {
    let text = std::fs::read_to_string(path).map_err(|e| MjcfError {
        file: path.display().to_string(),
        line: 0,
        column: 0,
        message: format!("cannot read the file ({e})"),
    })?;
    parse(&text, &path.display().to_string())
}

/// Parses the text of a mechanism file; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<Mechanism, MjcfError> {
    let doc = Document::parse(text).map_err(|e| {
        let pos = e.pos();
        MjcfError {
            file: file.to_string(),
            line: pos.row,
            column: pos.col,
            message: format!("not well-formed XML: {e}"),
        }
    })?;
    Reader {
        doc: &doc,
        file,
        radians: false,
    }
    .mechanism()
}

/// The elements of the subset, each with the attributes it may carry.
const SUBSET: &[(&str, &[&str])] = &[
    ("mujoco", &["model"]),
    ("compiler", &["angle"]),
    ("option", &["gravity", "timestep", "integrator"]),
    ("worldbody", &[]),
    ("body", &["name", "pos", "euler", "axisangle"]),
    (
        "joint",
        &[
            "name",
            "type",
            "axis",
            "pos",
            "stiffness",
            "springref",
            "damping",
        ],
    ),
    ("inertial", &["pos", "mass", "diaginertia"]),
    ("site", &["name", "pos", "size", "rgba"]),
    ("equality", &[]),
    (
        "connect",
        &["name", "body1", "body2", "anchor", "site1", "site2"],
    ),
    ("actuator", &[]),
    ("motor", &["name", "joint", "gear"]),
];

struct Reader<'a, 'input> {
    doc: &'a Document<'input>,
    file: &'a str,
    radians: bool,
}

impl<'a, 'input> Reader<'a, 'input> {
    fn error(&self, node: Node, message: String) -> MjcfError {
        self.error_at(node.range().start, message)
    }

    /// An error at byte `start` of the text (an element's or an attribute's).
    fn error_at(&self, start: usize, message: String) -> MjcfError {
        let pos = self.doc.text_pos_at(start);
        MjcfError {
            file: self.file.to_string(),
            line: pos.row,
            column: pos.col,
            message,
        }
    }

    /// Refuses an element outside the subset, or an attribute its element does not take.
    fn check_subset(&self, node: Node) -> Result<(), MjcfError> {
        let name = node.tag_name().name();
        let Some((_, attributes)) = SUBSET.iter().find(|(e, _)| *e == name) else {
            let supported: Vec<&str> = SUBSET.iter().map(|(e, _)| *e).collect();
            return Err(self.error(
                node,
                format!(
                    "element <{name}> is not in the planar subset funnelrt reads (supported: {})",
                    supported.join(", ")
                ),
            ));
        };
        for attribute in node.attributes() {
            if !attributes.contains(&attribute.name()) {
                return Err(self.error_at(
                    attribute.range().start,
                    format!(
                        "attribute `{}` of <{name}> is not in the subset (supported: {})",
                        attribute.name(),
                        if attributes.is_empty() {
                            "none".to_string()
                        } else {
                            attributes.join(", ")
                        }
                    ),
                ));
            }
        }
        Ok(())
    }

    fn numbers<const K: usize>(
        &self,
        node: Node,
        attribute: &str,
    ) -> Result<Option<[f64; K]>, MjcfError> {
        let Some(text) = node.attribute(attribute) else {
            return Ok(None);
        };
        let bad = || {
            self.error(
                node,
                format!(
                    "attribute `{attribute}` of <{}> = \"{text}\": allowed {K} finite numbers",
                    node.tag_name().name()
                ),
            )
        };
        let mut out = [0.0; K];
        let mut parts = text.split_whitespace();
        for slot in &mut out {
            *slot = parts
                .next()
                .and_then(|p| p.parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(bad)?;
        }
        if parts.next().is_some() {
            return Err(bad());
        }
        Ok(Some(out))
    }

    fn number(&self, node: Node, attribute: &str, default: f64) -> Result<f64, MjcfError> {
        Ok(self.numbers::<1>(node, attribute)?.map_or(default, |[v]| v))
    }

    fn nonnegative(&self, node: Node, attribute: &str) -> Result<f64, MjcfError> {
        let v = self.number(node, attribute, 0.0)?;
        if v < 0.0 {
            return Err(self.error(
                node,
                format!(
                    "attribute `{attribute}` of <{}> = {v}: allowed ≥ 0",
                    node.tag_name().name()
                ),
            ));
        }
        Ok(v)
    }

    /// A position in the plane (`z` must be 0).
    fn planar_point(&self, node: Node, attribute: &str) -> Result<DVec2, MjcfError> {
        let Some([x, y, z]) = self.numbers::<3>(node, attribute)? else {
            return Ok(DVec2::ZERO);
        };
        if z.abs() > PLANAR_TOL {
            return Err(self.error(
                node,
                format!(
                    "attribute `{attribute}` of <{}> has z = {z}: a planar mechanism lies in z = 0",
                    node.tag_name().name()
                ),
            ));
        }
        Ok(DVec2::new(x, y))
    }

    fn angle(&self, value: f64) -> f64 {
        if self.radians {
            value
        } else {
            value.to_radians()
        }
    }

    /// The body's rotation about z from `euler` (0 0 a) or `axisangle` (0 0 ±1 a).
    fn rotation(&self, node: Node) -> Result<f64, MjcfError> {
        let euler = self.numbers::<3>(node, "euler")?;
        let axisangle = self.numbers::<4>(node, "axisangle")?;
        match (euler, axisangle) {
            (Some(_), Some(_)) => Err(self.error(
                node,
                "<body> takes one of `euler` and `axisangle`, not both".to_string(),
            )),
            (Some([a, b, c]), None) => {
                if a.abs() > PLANAR_TOL || b.abs() > PLANAR_TOL {
                    return Err(self.error(
                        node,
                        format!(
                            "attribute `euler` of <body> = ({a}, {b}, {c}): a planar body turns \
                             about z only (allowed \"0 0 angle\")"
                        ),
                    ));
                }
                Ok(self.angle(c))
            }
            (None, Some([x, y, z, a])) => {
                let norm = (x * x + y * y + z * z).sqrt();
                if norm == 0.0 || x.abs() > PLANAR_TOL * norm || y.abs() > PLANAR_TOL * norm {
                    return Err(self.error(
                        node,
                        format!(
                            "attribute `axisangle` of <body> has the axis ({x}, {y}, {z}): a \
                             planar body turns about z only (allowed \"0 0 ±1 angle\")"
                        ),
                    ));
                }
                Ok(z.signum() * self.angle(a))
            }
            (None, None) => Ok(0.0),
        }
    }

    fn mechanism(mut self) -> Result<Mechanism, MjcfError> {
        let root = self.doc.root_element();
        if root.tag_name().name() != "mujoco" {
            return Err(self.error(
                root,
                format!(
                    "the root element is <{}>: an MJCF file starts with <mujoco>",
                    root.tag_name().name()
                ),
            ));
        }
        for node in root.descendants().filter(Node::is_element) {
            self.check_subset(node)?;
        }
        let mut gravity = DVec2::new(0.0, 0.0);
        let mut worldbody = None;
        let mut equality = None;
        let mut actuator = None;
        for node in elements(root) {
            match node.tag_name().name() {
                "compiler" => match node.attribute("angle") {
                    None | Some("degree") => self.radians = false,
                    Some("radian") => self.radians = true,
                    Some(other) => {
                        return Err(self.error(
                            node,
                            format!(
                                "attribute `angle` of <compiler> = \"{other}\": allowed \
                                 \"degree\" (MuJoCo's default) or \"radian\""
                            ),
                        ));
                    }
                },
                "option" => {
                    if let Some([x, y, _]) = self.numbers::<3>(node, "gravity")? {
                        gravity = DVec2::new(x, y);
                    }
                }
                "worldbody" => worldbody = Some(node),
                "equality" => equality = Some(node),
                "actuator" => actuator = Some(node),
                other => {
                    return Err(self.error(
                        node,
                        format!("<{other}> belongs inside another element, not under <mujoco>"),
                    ));
                }
            }
        }
        // Without a <worldbody> MuJoCo loads an empty model; funnelrt needs bodies.
        let Some(worldbody) = worldbody else {
            return Err(self.error(root, "the file has no <worldbody>".to_string()));
        };
        let mut tree = Tree::default();
        for node in elements(worldbody) {
            match node.tag_name().name() {
                "body" => self.body(node, None, &mut tree)?,
                "site" => {
                    return Err(self.error(
                        node,
                        "a <site> in <worldbody> does not move: put the output site on a body"
                            .to_string(),
                    ));
                }
                other => {
                    return Err(self.error(node, format!("<{other}> does not go in <worldbody>")));
                }
            }
        }
        let mut connects = self.connects(equality, &tree)?;
        // The sites a connection names are its anchors (renumbered in file order); the one
        // other site is the output.
        let named = |i: usize| {
            connects
                .iter()
                .any(|c| c.sites.is_some_and(|s| s.contains(&i)))
        };
        let mut number = vec![None; tree.sites.len()];
        let (mut anchor_sites, mut outputs) = (Vec::new(), Vec::new());
        for (i, site) in std::mem::take(&mut tree.sites).into_iter().enumerate() {
            if named(i) {
                number[i] = Some(anchor_sites.len());
                anchor_sites.push(site);
            } else {
                outputs.push(site);
            }
        }
        for c in &mut connects {
            c.sites = c.sites.map(|s| s.map(|i| number[i].expect("a named site")));
        }
        let site = match outputs.len() {
            1 => outputs.pop().unwrap(),
            0 => {
                return Err(self.error(
                    worldbody,
                    "the file has no <site> for the output: one site on a body that no \
                     <connect> names marks the output point"
                        .to_string(),
                ));
            }
            n => {
                return Err(self.error(
                    worldbody,
                    format!(
                        "the file has {n} sites that no <connect> names: exactly one marks the \
                         output point"
                    ),
                ));
            }
        };
        let motors = self.motors(actuator, &tree)?;
        if motors.is_empty() {
            return Err(self.error(
                root,
                "the file has no <actuator><motor>: at least one joint must be driven".to_string(),
            ));
        }
        let mut mechanism = Mechanism {
            name: root.attribute("model").unwrap_or_default().to_string(),
            bodies: tree.bodies,
            joints: tree.joints,
            connects,
            site,
            anchor_sites,
            motors,
            gravity,
        };
        mechanism.redraw_connects();
        Ok(mechanism)
    }

    /// The element children of `parent` (none without one), each of which must be a
    /// `<child>`: `<equality>` holds only connections, `<actuator>` only motors.
    fn only<'b>(
        &self,
        parent: Option<Node<'b, 'input>>,
        child: &str,
    ) -> Result<Vec<Node<'b, 'input>>, MjcfError> {
        let Some(parent) = parent else {
            return Ok(Vec::new());
        };
        elements(parent)
            .map(|node| {
                if node.tag_name().name() == child {
                    Ok(node)
                } else {
                    Err(self.error(
                        node,
                        format!(
                            "<{}> in <{}> is not in the subset (supported: {child})",
                            node.tag_name().name(),
                            parent.tag_name().name()
                        ),
                    ))
                }
            })
            .collect()
    }

    /// The loop connections of `<equality>`: by `body1`, `body2` and `anchor` (the anchor's
    /// point on body 2 is taken from the drawn pose by [`Mechanism::redraw_connects`], as
    /// MuJoCo does), or by `site1` and `site2` (the sites' indices in `tree.sites`; the
    /// anchors are set from them by [`Mechanism::redraw_connects`]).
    fn connects(&self, equality: Option<Node>, tree: &Tree) -> Result<Vec<Connect>, MjcfError> {
        let mut connects = Vec::new();
        for node in self.only(equality, "connect")? {
            if node.attribute("site1").is_some() || node.attribute("site2").is_some() {
                connects.push(self.site_connect(node, tree)?);
                continue;
            }
            let body1 = self.body_ref(node, "body1", &tree.bodies)?;
            let body2 = self.body_ref(node, "body2", &tree.bodies)?;
            if body1 == body2 {
                return Err(self.error(
                    node,
                    "<connect> joins a body to itself: body1 and body2 must differ".to_string(),
                ));
            }
            if node.attribute("anchor").is_none() {
                return Err(self.error(node, "<connect> needs `anchor`".to_string()));
            }
            let anchor1 = self.planar_point(node, "anchor")?;
            connects.push(Connect {
                body1,
                body2,
                anchor1,
                anchor2: DVec2::ZERO,
                sites: None,
            });
        }
        Ok(connects)
    }

    /// A connection of two sites (`site1`, `site2`; no `body1`, `body2` or `anchor`).
    fn site_connect(&self, node: Node, tree: &Tree) -> Result<Connect, MjcfError> {
        if let Some(other) = ["body1", "body2", "anchor"]
            .into_iter()
            .find(|a| node.attribute(*a).is_some())
        {
            return Err(self.error(
                node,
                format!(
                    "<connect> with `site1`/`site2` takes no `{other}`: a connection is either \
                     body1, body2 and anchor, or site1 and site2"
                ),
            ));
        }
        let site = |attribute: &str| -> Result<usize, MjcfError> {
            let Some(name) = node.attribute(attribute) else {
                return Err(self.error(node, format!("<connect> needs `{attribute}`")));
            };
            tree.sites
                .iter()
                .position(|s| s.name == name)
                .ok_or_else(|| {
                    self.error(
                    node,
                    format!(
                        "attribute `{attribute}` names site \"{name}\", which the file does not \
                         define"
                    ),
                )
                })
        };
        let (s1, s2) = (site("site1")?, site("site2")?);
        let (a, b) = (&tree.sites[s1], &tree.sites[s2]);
        if a.body == b.body {
            return Err(self.error(
                node,
                "<connect> joins a body to itself: site1 and site2 must be on different bodies"
                    .to_string(),
            ));
        }
        Ok(Connect {
            body1: a.body,
            body2: b.body,
            anchor1: a.pos,
            anchor2: b.pos,
            sites: Some([s1, s2]),
        })
    }

    /// The motors of `<actuator>`, at least one.
    fn motors(&self, actuator: Option<Node>, tree: &Tree) -> Result<Vec<Motor>, MjcfError> {
        let mut motors = Vec::new();
        for node in self.only(actuator, "motor")? {
            let Some(joint_name) = node.attribute("joint") else {
                return Err(self.error(node, "<motor> needs `joint`".to_string()));
            };
            let Some(joint) = tree.joints.iter().position(|j| j.name == joint_name) else {
                return Err(self.error(
                    node,
                    format!(
                        "<motor> drives joint \"{joint_name}\", which the file does not define"
                    ),
                ));
            };
            let gear = self.number(node, "gear", 1.0)?;
            if gear == 0.0 {
                return Err(self.error(
                    node,
                    "attribute `gear` of <motor> = 0: allowed ≠ 0".to_string(),
                ));
            }
            motors.push(Motor {
                name: node.attribute("name").unwrap_or_default().to_string(),
                joint,
                gear,
            });
        }
        Ok(motors)
    }

    fn body_ref(&self, node: Node, attribute: &str, bodies: &[Body]) -> Result<usize, MjcfError> {
        let Some(name) = node.attribute(attribute) else {
            return Err(self.error(
                node,
                format!("<{}> needs `{attribute}`", node.tag_name().name()),
            ));
        };
        bodies.iter().position(|b| b.name == name).ok_or_else(|| {
            self.error(
                node,
                format!(
                    "attribute `{attribute}` names body \"{name}\", which the file does not define"
                ),
            )
        })
    }

    fn body(&self, node: Node, parent: Option<usize>, tree: &mut Tree) -> Result<(), MjcfError> {
        let index = tree.bodies.len();
        let name = node
            .attribute("name")
            .map_or_else(|| format!("body{index}"), str::to_string);
        let placement = Frame {
            origin: self.planar_point(node, "pos")?,
            angle: self.rotation(node)?,
        };
        let mut joints = Vec::new();
        let mut inertial = None;
        for child in elements(node) {
            match child.tag_name().name() {
                "joint" => {
                    joints.push(tree.joints.len());
                    let joint = self.joint(child, tree.joints.len())?;
                    tree.joints.push(joint);
                }
                "inertial" => inertial = Some(self.inertial(child)?),
                "site" => tree.sites.push(Site {
                    name: child.attribute("name").unwrap_or_default().to_string(),
                    body: index,
                    pos: self.planar_point(child, "pos")?,
                }),
                "body" => {}
                other => return Err(self.error(child, format!("<{other}> does not go in <body>"))),
            }
        }
        let Some((mass, com, inertia)) = inertial else {
            return Err(self.error(
                node,
                format!(
                    "body \"{name}\" has no <inertial>: funnelrt needs each body's mass, centre of \
                     mass and inertia given (it does not derive them from geoms)"
                ),
            ));
        };
        tree.bodies.push(Body {
            name,
            parent,
            placement,
            joints,
            mass,
            com,
            inertia,
        });
        for child in elements(node).filter(|c| c.tag_name().name() == "body") {
            self.body(child, Some(index), tree)?;
        }
        Ok(())
    }

    fn joint(&self, node: Node, index: usize) -> Result<Joint, MjcfError> {
        let axis = self.numbers::<3>(node, "axis")?.unwrap_or([0.0, 0.0, 1.0]);
        let norm = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
        if norm == 0.0 {
            return Err(self.error(node, "attribute `axis` of <joint> is zero".to_string()));
        }
        let [x, y, z] = axis.map(|c| c / norm);
        let kind = match node.attribute("type").unwrap_or("hinge") {
            "hinge" => {
                if x.abs() > PLANAR_TOL || y.abs() > PLANAR_TOL {
                    return Err(self.error(
                        node,
                        format!(
                            "hinge axis ({}, {}, {}) is not along z: a planar hinge turns about \
                             \"0 0 1\" or \"0 0 -1\"",
                            axis[0], axis[1], axis[2]
                        ),
                    ));
                }
                JointKind::Hinge {
                    pivot: self.planar_point(node, "pos")?,
                    sign: z.signum(),
                }
            }
            "slide" => {
                if z.abs() > PLANAR_TOL {
                    return Err(self.error(
                        node,
                        format!(
                            "slide axis ({}, {}, {}) leaves the plane: a planar slide has z = 0",
                            axis[0], axis[1], axis[2]
                        ),
                    ));
                }
                JointKind::Slide {
                    axis: DVec2::new(x, y),
                }
            }
            other => {
                return Err(self.error(
                    node,
                    format!(
                        "joint type \"{other}\" is not planar: allowed \"hinge\" (about z) or \
                         \"slide\" (in the plane)"
                    ),
                ));
            }
        };
        let springref = self.number(node, "springref", 0.0)?;
        Ok(Joint {
            name: node
                .attribute("name")
                .map_or_else(|| format!("joint{index}"), str::to_string),
            springref: match kind {
                JointKind::Hinge { .. } => self.angle(springref),
                JointKind::Slide { .. } => springref,
            },
            kind,
            stiffness: self.nonnegative(node, "stiffness")?,
            damping: self.nonnegative(node, "damping")?,
        })
    }

    fn inertial(&self, node: Node) -> Result<(f64, DVec2, f64), MjcfError> {
        let mass = self.number(node, "mass", 0.0)?;
        if mass <= 0.0 {
            return Err(self.error(
                node,
                format!("attribute `mass` of <inertial> = {mass}: allowed > 0 (kg)"),
            ));
        }
        let Some([_, _, izz]) = self.numbers::<3>(node, "diaginertia")? else {
            return Err(self.error(
                node,
                "<inertial> needs `diaginertia` (the third value is the inertia about z)"
                    .to_string(),
            ));
        };
        if izz <= 0.0 {
            return Err(self.error(
                node,
                format!("the z inertia of <inertial> = {izz}: allowed > 0 (kg m^2)"),
            ));
        }
        Ok((mass, self.planar_point(node, "pos")?, izz))
    }
}

/// The element children of `node`.
fn elements<'b, 'input>(node: Node<'b, 'input>) -> impl Iterator<Item = Node<'b, 'input>> {
    node.children().filter(Node::is_element)
}

/// What the body walk collects.
#[derive(Default)]
struct Tree {
    bodies: Vec<Body>,
    joints: Vec<Joint>,
    sites: Vec<Site>,
}
