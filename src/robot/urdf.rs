//! Loading a URDF into a [`KinematicChain`]: the chain of movable joints
//! from the root link to a tip link, with fixed joints merged and every
//! movable joint off the chain locked, its subtree merged rigidly into the
//! chain link it hangs from (what Pinocchio's `buildReducedModel` does).
//!
//! Parsing is `urdf-rs`'s; this module owns the reduction and every check a
//! user's file needs, each failing with one line that names the file and the
//! joint or link.
//!
//! Conventions: the base is fixed at the root link, gravity is −9.81 m/s²
//! along the root's z axis, `<limit>` gives position, effort and velocity
//! limits, `<dynamics damping friction>` gives viscous and symmetric Coulomb
//! friction, and there is no armature (URDF has none: it comes from the
//! `[robot]` table).

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::path::Path;

use nalgebra::{Matrix3, Matrix4, Rotation3, Vector3};

use super::chain::{ChainJoint, JointKind, KinematicChain, MAX_JOINTS};
use super::dynamics::parallel_axis;
use crate::io::printable;

/// What to build from a URDF beyond its own content.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UrdfOptions {
    /// The link that ends the chain; `None` picks the end of the longest
    /// chain of movable joints.
    pub tip: Option<String>,
    /// Values for movable joints off the chain (others are locked at 0, a
    /// mimic joint at multiplier·q + offset of its master's value).
    pub locked: BTreeMap<String, f64>,
}

/// A URDF that cannot become a chain: one line naming the file and the
/// element.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfError {
    /// The file (or source name) read.
    pub source: String,
    /// What is wrong, naming the joint or link.
    pub reason: String,
}

impl fmt::Display for UrdfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Names and values quoted from the file may hold control characters.
        write!(
            f,
            "{}: {}",
            printable(&self.source),
            printable(&self.reason)
        )
    }
}

impl std::error::Error for UrdfError {}

/// A chain built from a URDF, and what was done to get it.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadedUrdf {
    /// The reduced chain.
    pub chain: KinematicChain,
    /// Movable joints off the chain and the values they were locked at.
    pub locked: Vec<(String, f64)>,
}

/// Reads and reduces the URDF at `path`.
pub fn load_urdf(path: &Path, opts: &UrdfOptions) -> Result<LoadedUrdf, UrdfError> {
    let source = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| UrdfError {
        source: source.clone(),
        reason: format!("cannot read: {e}"),
    })?;
    urdf_from_str(&text, &source, opts)
}

/// Reduces URDF text; `source` names it in errors.
pub fn urdf_from_str(
    text: &str,
    source: &str,
    opts: &UrdfOptions,
) -> Result<LoadedUrdf, UrdfError> {
    let fail = |reason: String| UrdfError {
        source: source.to_string(),
        reason,
    };
    if text.contains("<xacro:") {
        return Err(fail(
            "this is a xacro file, not a URDF: expand it first (`xacro FILE > robot.urdf`)".into(),
        ));
    }
    let robot = urdf_rs::read_from_string(text).map_err(|e| {
        let msg = e.to_string();
        let line = msg.lines().next().unwrap_or("").trim().to_string();
        fail(format!("not a valid URDF: {line}"))
    })?;
    Reducer::new(&robot, opts)
        .and_then(|r| r.reduce())
        .map_err(fail)
}

/// A rigid transform as rotation and translation.
#[derive(Clone, Copy, Debug)]
struct Rigid {
    rot: Matrix3<f64>,
    pos: Vector3<f64>,
}

impl Rigid {
    const IDENTITY: Rigid = Rigid {
        rot: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        pos: Vector3::new(0.0, 0.0, 0.0),
    };

    fn from_pose(pose: &urdf_rs::Pose) -> Rigid {
        let [r, p, y] = pose.rpy.0;
        // URDF's rpy is fixed-axis roll, pitch, yaw: Rz(y) Ry(p) Rx(r).
        let rot = if r == 0.0 && p == 0.0 && y == 0.0 {
            Matrix3::identity()
        } else {
            *Rotation3::from_euler_angles(r, p, y).matrix()
        };
        Rigid {
            rot,
            pos: Vector3::from(pose.xyz.0),
        }
    }

    fn then(&self, other: &Rigid) -> Rigid {
        Rigid {
            rot: self.rot * other.rot,
            pos: self.pos + self.rot * other.pos,
        }
    }

    fn rotation(rot: Matrix3<f64>) -> Rigid {
        Rigid {
            rot,
            pos: Vector3::zeros(),
        }
    }

    fn matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.pos);
        m
    }
}

/// A rotation whose z column is the unit vector `a` (exact for the
/// coordinate axes, which almost every URDF uses).
fn align_z(a: &Vector3<f64>) -> Matrix3<f64> {
    let helper = if a.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let x = (helper - a * helper.dot(a)).normalize();
    let y = a.cross(&x);
    Matrix3::from_columns(&[x, y, *a])
}

/// Mass, centre of mass and inertia about it, accumulated in one frame.
#[derive(Clone, Copy, Debug)]
struct Body {
    mass: f64,
    /// Σ m c.
    first_moment: Vector3<f64>,
    /// Σ (I_c + parallel axis about the frame origin).
    inertia_origin: Matrix3<f64>,
    /// Whether any merged link had an `<inertial>` with mass or inertia.
    has_inertia: bool,
}

impl Body {
    const EMPTY: Body = Body {
        mass: 0.0,
        first_moment: Vector3::new(0.0, 0.0, 0.0),
        inertia_origin: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        has_inertia: false,
    };

    /// Adds a link's inertial, the link frame placed at `at` in this frame.
    fn add(&mut self, inertial: &urdf_rs::Inertial, at: &Rigid) {
        let i = &inertial.inertia;
        let tensor = Matrix3::new(
            i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
        );
        let frame = at.then(&Rigid::from_pose(&inertial.origin));
        let m = inertial.mass.value;
        let c = frame.pos;
        let rotated = frame.rot * tensor * frame.rot.transpose();
        self.mass += m;
        self.first_moment += c * m;
        self.inertia_origin += rotated + parallel_axis(m, &c);
        self.has_inertia |= m != 0.0 || tensor.iter().any(|v| *v != 0.0);
    }

    /// (mass, centre of mass, inertia about it) in this frame.
    fn about_com(&self) -> (f64, Vector3<f64>, Matrix3<f64>) {
        if self.mass > 0.0 {
            let c = self.first_moment / self.mass;
            let ic = self.inertia_origin - parallel_axis(self.mass, &c);
            (self.mass, c, (ic + ic.transpose()) * 0.5)
        } else {
            (0.0, Vector3::zeros(), self.inertia_origin)
        }
    }
}

fn is_movable(t: &urdf_rs::JointType) -> bool {
    matches!(
        t,
        urdf_rs::JointType::Revolute
            | urdf_rs::JointType::Continuous
            | urdf_rs::JointType::Prismatic
    )
}

fn type_name(t: &urdf_rs::JointType) -> &'static str {
    use urdf_rs::JointType::*;
    match t {
        Revolute => "revolute",
        Continuous => "continuous",
        Prismatic => "prismatic",
        Fixed => "fixed",
        Floating => "floating",
        Planar => "planar",
        Spherical => "spherical",
    }
}

/// The URDF as a tree, and the options, while it is reduced.
struct Reducer<'a> {
    robot: &'a urdf_rs::Robot,
    opts: &'a UrdfOptions,
    link_index: HashMap<&'a str, usize>,
    joint_index: HashMap<&'a str, usize>,
    /// Parent joint of each link (None for the root).
    parent: Vec<Option<usize>>,
    /// Child joints of each link.
    children: Vec<Vec<usize>>,
    root: usize,
}

impl<'a> Reducer<'a> {
    fn new(robot: &'a urdf_rs::Robot, opts: &'a UrdfOptions) -> Result<Self, String> {
        if robot.links.is_empty() {
            return Err("the robot has no <link>".into());
        }
        let mut link_index = HashMap::new();
        for (i, l) in robot.links.iter().enumerate() {
            if link_index.insert(l.name.as_str(), i).is_some() {
                return Err(format!("link '{}' is defined twice", l.name));
            }
        }
        let mut joint_names = HashMap::new();
        let mut parent = vec![None; robot.links.len()];
        let mut children = vec![Vec::new(); robot.links.len()];
        for (k, j) in robot.joints.iter().enumerate() {
            if joint_names.insert(j.name.as_str(), k).is_some() {
                return Err(format!("joint '{}' is defined twice", j.name));
            }
            let find = |name: &str, role: &str| {
                link_index.get(name).copied().ok_or_else(|| {
                    format!(
                        "joint '{}': its {role} link '{name}' is not defined",
                        j.name
                    )
                })
            };
            let p = find(&j.parent.link, "parent")?;
            let c = find(&j.child.link, "child")?;
            if let Some(other) = parent[c] {
                let other: &urdf_rs::Joint = &robot.joints[other];
                return Err(format!(
                    "link '{}' is the child of joints '{}' and '{}': a URDF must be a tree",
                    j.child.link, other.name, j.name
                ));
            }
            parent[c] = Some(k);
            children[p].push(k);
        }
        let roots: Vec<usize> = (0..robot.links.len())
            .filter(|&i| parent[i].is_none())
            .collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] => return Err("no root link (the joints form a cycle)".into()),
            many => {
                let names: Vec<&str> = many.iter().map(|&i| robot.links[i].name.as_str()).collect();
                return Err(format!(
                    "several root links ({}): the links must form one tree",
                    names.join(", ")
                ));
            }
        };
        for name in opts.locked.keys() {
            if !joint_names.contains_key(name.as_str()) {
                return Err(format!(
                    "robot.locked names joint '{name}', which this URDF does not have"
                ));
            }
        }
        Ok(Reducer {
            robot,
            opts,
            link_index,
            joint_index: joint_names,
            parent,
            children,
            root,
        })
    }

    fn link_name(&self, i: usize) -> &str {
        &self.robot.links[i].name
    }

    /// The tip link: the one asked for, or the end of the longest chain of
    /// movable joints.
    fn tip(&self) -> Result<usize, String> {
        if let Some(name) = &self.opts.tip {
            return self
                .link_index
                .get(name.as_str())
                .copied()
                .ok_or_else(|| format!("tip link '{name}' is not defined (--tip / robot.tip)"));
        }
        // Movable joints from the root to every link, depth first.
        let mut depth = vec![0usize; self.robot.links.len()];
        let mut stack = vec![self.root];
        let mut best = 0;
        let mut ends: Vec<usize> = Vec::new();
        while let Some(l) = stack.pop() {
            for &k in &self.children[l] {
                let j = &self.robot.joints[k];
                let c = self.link_index[j.child.link.as_str()];
                let movable = is_movable(&j.joint_type);
                depth[c] = depth[l] + usize::from(movable);
                if movable {
                    if depth[c] > best {
                        best = depth[c];
                        ends.clear();
                    }
                    if depth[c] == best {
                        ends.push(c);
                    }
                }
                stack.push(c);
            }
        }
        match ends.as_slice() {
            [] => Err("the robot has no movable joint".into()),
            [one] => Ok(*one),
            many => {
                let mut names: Vec<&str> = many.iter().map(|&i| self.link_name(i)).collect();
                names.sort_unstable();
                Err(format!(
                    "{} chains of {best} movable joints tie, ending at {}: choose one with --tip (robot.tip)",
                    names.len(),
                    names.join(", ")
                ))
            }
        }
    }

    /// The value movable joint `k`, off the chain (`chain`: the chain's
    /// movable joints), is locked at: `robot.locked`'s, else 0; for a mimic
    /// joint, multiplier·q + offset of its master's value (a master off the
    /// chain is locked in turn; one that moves on the chain leaves the
    /// mimic joint without a value unless `robot.locked` gives one, which
    /// must then agree with a locked master's).
    fn locked_value(&self, k: usize, chain: &[usize]) -> Result<f64, String> {
        self.value_of(k, chain, &mut Vec::new())
    }

    /// [`Self::locked_value`], `seen` the mimic joints on the way here.
    fn value_of(&self, k: usize, chain: &[usize], seen: &mut Vec<usize>) -> Result<f64, String> {
        let j = &self.robot.joints[k];
        let given = self.opts.locked.get(&j.name).copied();
        let Some(m) = &j.mimic else {
            return Ok(given.unwrap_or(0.0));
        };
        if seen.contains(&k) {
            let names: Vec<String> = seen
                .iter()
                .map(|&p| format!("'{}'", self.robot.joints[p].name))
                .collect();
            return Err(format!(
                "joints {} mimic each other in a cycle",
                names.join(", ")
            ));
        }
        seen.push(k);
        let Some(&master) = self.joint_index.get(m.joint.as_str()) else {
            return Err(format!(
                "joint '{}' mimics '{}', which this URDF does not have",
                j.name, m.joint
            ));
        };
        let master_joint = &self.robot.joints[master];
        if chain.contains(&master) {
            // The master moves: only a value given by hand holds the mimic.
            return given.ok_or_else(|| {
                format!(
                    "joint '{}' mimics '{}', which moves on the chain: lock '{}' explicitly \
                     (robot.locked) or choose a tip that leaves '{}' off the chain",
                    j.name, master_joint.name, j.name, master_joint.name
                )
            });
        }
        let multiplier = m.multiplier.unwrap_or(1.0);
        let offset = m.offset.unwrap_or(0.0);
        if !(multiplier.is_finite() && offset.is_finite()) {
            return Err(format!(
                "joint '{}': <mimic multiplier offset> must be finite",
                j.name
            ));
        }
        // A fixed master has q = 0.
        let q = if is_movable(&master_joint.joint_type) {
            self.value_of(master, chain, seen)?
        } else {
            0.0
        };
        let implied = multiplier * q + offset;
        match given {
            Some(v) if (v - implied).abs() > 1e-12 * implied.abs().max(1.0) => Err(format!(
                "robot.locked sets joint '{}' to {v}, but it mimics '{}' (at {q}): \
                 {multiplier}·q + {offset} is {implied} (give one of the two, or values that \
                 agree)",
                j.name, master_joint.name
            )),
            Some(v) => Ok(v),
            None => Ok(implied),
        }
    }

    /// The rigid motion of joint `k` locked off the chain (`chain`: the
    /// chain's movable joints).
    fn locked_motion(&self, k: usize, chain: &[usize]) -> Result<Rigid, String> {
        let j = &self.robot.joints[k];
        let origin = Rigid::from_pose(&j.origin);
        match j.joint_type {
            urdf_rs::JointType::Fixed => Ok(origin),
            urdf_rs::JointType::Revolute
            | urdf_rs::JointType::Continuous
            | urdf_rs::JointType::Prismatic => {
                let value = self.locked_value(k, chain)?;
                if value == 0.0 {
                    return Ok(origin);
                }
                let axis = self.axis(k)?;
                let motion = if j.joint_type == urdf_rs::JointType::Prismatic {
                    Rigid {
                        rot: Matrix3::identity(),
                        pos: axis * value,
                    }
                } else {
                    Rigid::rotation(
                        *Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), value)
                            .matrix(),
                    )
                };
                Ok(origin.then(&motion))
            }
            ref other => Err(format!(
                "joint '{}' is {}: only revolute, continuous, prismatic and fixed joints are \
                 supported (a floating base is not; a planar or spherical joint can be written \
                 as revolute/prismatic joints with massless links)",
                j.name,
                type_name(other)
            )),
        }
    }

    /// The unit joint axis.
    fn axis(&self, k: usize) -> Result<Vector3<f64>, String> {
        let j = &self.robot.joints[k];
        let a = Vector3::from(j.axis.xyz.0);
        let norm = a.norm();
        if !(norm.is_finite() && norm > 1e-12) {
            return Err(format!(
                "joint '{}': axis {:?} has no direction",
                j.name, j.axis.xyz.0
            ));
        }
        Ok(a / norm)
    }

    /// Merges into `body` the link `start` (placed at `at` in the body's
    /// frame) and everything rigidly attached to it, stopping at `next`,
    /// the next chain joint. Returns `next`'s origin in the body's frame,
    /// and the tip's pose when it is met.
    fn merge_rigid(
        &self,
        start: usize,
        next: Option<usize>,
        tip: usize,
        chain: &[usize],
        body: &mut Body,
        locked: &mut Vec<(String, f64)>,
    ) -> Result<(Option<Rigid>, Option<Rigid>), String> {
        let mut next_origin = None;
        let mut tip_pose = None;
        let mut stack = vec![(start, Rigid::IDENTITY)];
        while let Some((l, at)) = stack.pop() {
            let link = &self.robot.links[l];
            check_inertial(link)?;
            body.add(&link.inertial, &at);
            if l == tip {
                tip_pose = Some(at);
            }
            for &k in &self.children[l] {
                if Some(k) == next {
                    next_origin = Some(at.then(&Rigid::from_pose(&self.robot.joints[k].origin)));
                    continue;
                }
                let j = &self.robot.joints[k];
                let motion = self.locked_motion(k, chain)?;
                if is_movable(&j.joint_type) {
                    locked.push((j.name.clone(), self.locked_value(k, chain)?));
                }
                stack.push((self.link_index[j.child.link.as_str()], at.then(&motion)));
            }
        }
        Ok((next_origin, tip_pose))
    }

    fn reduce(&self) -> Result<LoadedUrdf, String> {
        let tip = self.tip()?;
        // The path root → tip, as joints.
        let mut path = Vec::new();
        let mut l = tip;
        while let Some(k) = self.parent[l] {
            path.push(k);
            l = self.link_index[self.robot.joints[k].parent.link.as_str()];
        }
        path.reverse();
        let mut movable = Vec::new();
        for &k in &path {
            let j = &self.robot.joints[k];
            if is_movable(&j.joint_type) {
                if let Some(m) = &j.mimic {
                    return Err(format!(
                        "joint '{}' mimics '{}': mimic joints on the chain are not supported \
                         (choose a tip that leaves it off the chain, where it is locked)",
                        j.name, m.joint
                    ));
                }
                if self.opts.locked.contains_key(&j.name) {
                    return Err(format!(
                        "robot.locked names joint '{}', which is on the chain to '{}': only \
                         joints off the chain can be locked",
                        j.name,
                        self.link_name(tip)
                    ));
                }
                movable.push(k);
            } else if j.joint_type != urdf_rs::JointType::Fixed {
                self.locked_motion(k, &[])?;
            }
        }
        if movable.is_empty() {
            return Err(format!(
                "no movable joint between the root '{}' and the tip '{}'",
                self.link_name(self.root),
                self.link_name(tip)
            ));
        }
        if movable.len() > MAX_JOINTS {
            return Err(format!(
                "the chain '{}' → '{}' has {} movable joints; at most {MAX_JOINTS} are supported",
                self.link_name(self.root),
                self.link_name(tip),
                movable.len()
            ));
        }
        let mut locked = Vec::new();
        // The fixed base: only the placement of the first joint matters.
        let mut base = Body::EMPTY;
        let (first, _) = self.merge_rigid(
            self.root,
            Some(movable[0]),
            tip,
            &movable,
            &mut base,
            &mut locked,
        )?;
        let mut placement = first.expect("the first chain joint hangs off the base body");
        let mut prev_align = Matrix3::identity();
        let mut joints = Vec::with_capacity(movable.len());
        let mut tool = None;
        let mut bodies = Vec::with_capacity(movable.len());
        for (b, &k) in movable.iter().enumerate() {
            let j = &self.robot.joints[k];
            let axis = self.axis(k)?;
            let align = align_z(&axis);
            // Joint frame: the joint's origin turned so that z is the axis.
            let frame = Rigid::rotation(prev_align.transpose())
                .then(&placement)
                .then(&Rigid::rotation(align));
            let child = self.link_index[j.child.link.as_str()];
            let mut body = Body::EMPTY;
            let (next, tip_pose) = self.merge_rigid(
                child,
                movable.get(b + 1).copied(),
                tip,
                &movable,
                &mut body,
                &mut locked,
            )?;
            if let Some(t) = tip_pose {
                tool = Some(Rigid::rotation(align.transpose()).then(&t));
            }
            let (mass, com_link, inertia_link) = body.about_com();
            if mass < 0.0 {
                return Err(format!("link '{}' has a negative mass", j.child.link));
            }
            let (kind, limits) = match j.joint_type {
                urdf_rs::JointType::Continuous => {
                    (JointKind::Revolute, [f64::NEG_INFINITY, f64::INFINITY])
                }
                urdf_rs::JointType::Prismatic => (JointKind::Prismatic, limits_of(j)?),
                _ => (JointKind::Revolute, limits_of(j)?),
            };
            let positive_or_inf = |v: f64| {
                if v > 0.0 && v.is_finite() {
                    v
                } else {
                    f64::INFINITY
                }
            };
            let (damping, friction) = j
                .dynamics
                .as_ref()
                .map_or((0.0, 0.0), |d| (d.damping, d.friction));
            if !(damping >= 0.0 && friction >= 0.0) {
                return Err(format!(
                    "joint '{}': <dynamics damping friction> must be >= 0",
                    j.name
                ));
            }
            joints.push(ChainJoint {
                name: j.name.clone(),
                kind,
                rotation: frame.rot,
                translation: frame.pos,
                mass,
                com: align.transpose() * com_link,
                inertia: align.transpose() * inertia_link * align,
                limits,
                effort: positive_or_inf(j.limit.effort),
                velocity: positive_or_inf(j.limit.velocity),
                armature: 0.0,
                viscous: damping,
                coulomb_pos: friction,
                coulomb_neg: -friction,
            });
            bodies.push((j.child.link.clone(), body.has_inertia));
            prev_align = align;
            if let Some(n) = next {
                placement = n;
            }
        }
        // A joint with nothing after it moves nothing: M(q) is singular.
        let moves_nothing = (0..bodies.len()).find(|&b| bodies[b..].iter().all(|(_, has)| !has));
        if let Some(b) = moves_nothing {
            return Err(format!(
                "link '{}' (moved by joint '{}') has no <inertial>, nor does any link after \
                 it: the joint would move nothing",
                bodies[b].0, joints[b].name
            ));
        }
        let chain = KinematicChain {
            name: self.robot.name.clone(),
            joints,
            tool: tool.expect("the tip lies on the last body").matrix(),
            gravity: Vector3::new(0.0, 0.0, -9.81),
            root_link: self.link_name(self.root).to_string(),
            tip_link: self.link_name(tip).to_string(),
        };
        chain.validate().map_err(|e| e.reason)?;
        Ok(LoadedUrdf { chain, locked })
    }
}

fn check_inertial(link: &urdf_rs::Link) -> Result<(), String> {
    let i = &link.inertial;
    let values = [
        i.mass.value,
        i.inertia.ixx,
        i.inertia.ixy,
        i.inertia.ixz,
        i.inertia.iyy,
        i.inertia.iyz,
        i.inertia.izz,
    ];
    if values
        .iter()
        .chain(i.origin.xyz.0.iter())
        .chain(i.origin.rpy.0.iter())
        .any(|v| !v.is_finite())
    {
        return Err(format!(
            "link '{}': its <inertial> has a value that is not finite",
            link.name
        ));
    }
    if i.mass.value < 0.0 {
        return Err(format!(
            "link '{}': negative mass {}",
            link.name, i.mass.value
        ));
    }
    Ok(())
}

fn limits_of(j: &urdf_rs::Joint) -> Result<[f64; 2], String> {
    let (lo, hi) = (j.limit.lower, j.limit.upper);
    if lo.is_nan() || hi.is_nan() || lo > hi {
        return Err(format!(
            "joint '{}': <limit lower=\"{lo}\" upper=\"{hi}\"> is not an interval",
            j.name
        ));
    }
    Ok([lo, hi])
}

/// The chain written as a URDF: a root link, one revolute or prismatic
/// joint per chain joint (origin = its placement, axis z), one link per
/// body (inertial at its centre of mass, tensor in joint-frame axes), and a
/// fixed joint to a `tool` link when the tool frame is not the identity.
/// Reading it back gives the same chain up to the rounding of rpy angles
/// (1e-16). Motor and friction parameters other than `<dynamics>` are not
/// URDF's: they belong in a `[robot]` table.
pub fn chain_to_urdf(chain: &KinematicChain, comment: &str) -> String {
    use std::fmt::Write as _;
    let rpy = |r: &Matrix3<f64>| {
        let roll = r[(2, 1)].atan2(r[(2, 2)]);
        let pitch = (-r[(2, 0)]).atan2((r[(2, 1)].powi(2) + r[(2, 2)].powi(2)).sqrt());
        let yaw = r[(1, 0)].atan2(r[(0, 0)]);
        [roll, pitch, yaw]
    };
    // Shortest round-trip text; exponent form for tiny or huge values, and
    // no negative zero.
    let num = |v: f64| {
        let v = v + 0.0;
        if v != 0.0 && (v.abs() < 1e-4 || v.abs() >= 1e15) {
            format!("{v:e}")
        } else {
            format!("{v}")
        }
    };
    let v3 = |v: [f64; 3]| format!("{} {} {}", num(v[0]), num(v[1]), num(v[2]));
    let limit = |v: f64| if v.is_finite() { v } else { 0.0 };
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\"?>");
    for line in comment.lines() {
        // "--" may not appear inside an XML comment.
        let _ = writeln!(s, "<!-- {} -->", line.replace("--", "- -"));
    }
    let _ = writeln!(s, "<robot name=\"{}\">", chain.name);
    let _ = writeln!(s, "  <link name=\"{}\"/>", chain.root_link);
    let mut parent = chain.root_link.clone();
    for (i, j) in chain.joints.iter().enumerate() {
        let link = format!("link{}", i + 1);
        let t = &j.inertia;
        let _ = writeln!(s, "  <link name=\"{link}\">");
        let _ = writeln!(s, "    <inertial>");
        let _ = writeln!(
            s,
            "      <origin xyz=\"{}\" rpy=\"0 0 0\"/>",
            v3(j.com.into())
        );
        let _ = writeln!(s, "      <mass value=\"{}\"/>", num(j.mass));
        let _ = writeln!(
            s,
            "      <inertia ixx=\"{}\" ixy=\"{}\" ixz=\"{}\" iyy=\"{}\" iyz=\"{}\" izz=\"{}\"/>",
            num(t[(0, 0)]),
            num(t[(0, 1)]),
            num(t[(0, 2)]),
            num(t[(1, 1)]),
            num(t[(1, 2)]),
            num(t[(2, 2)])
        );
        let _ = writeln!(s, "    </inertial>");
        let _ = writeln!(s, "  </link>");
        let (kind, lo, hi) = match j.kind {
            JointKind::Revolute if !j.limits[0].is_finite() && !j.limits[1].is_finite() => {
                ("continuous", 0.0, 0.0)
            }
            JointKind::Revolute => ("revolute", j.limits[0], j.limits[1]),
            JointKind::Prismatic => ("prismatic", j.limits[0], j.limits[1]),
        };
        let _ = writeln!(s, "  <joint name=\"{}\" type=\"{kind}\">", j.name);
        let _ = writeln!(s, "    <parent link=\"{parent}\"/>");
        let _ = writeln!(s, "    <child link=\"{link}\"/>");
        let _ = writeln!(
            s,
            "    <origin xyz=\"{}\" rpy=\"{}\"/>",
            v3(j.translation.into()),
            v3(rpy(&j.rotation))
        );
        let _ = writeln!(s, "    <axis xyz=\"0 0 1\"/>");
        let _ = writeln!(
            s,
            "    <limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"{}\"/>",
            num(lo),
            num(hi),
            num(limit(j.effort)),
            num(limit(j.velocity))
        );
        if j.viscous != 0.0 || j.coulomb_pos != 0.0 {
            let _ = writeln!(
                s,
                "    <dynamics damping=\"{}\" friction=\"{}\"/>",
                num(j.viscous),
                num(j.coulomb_pos)
            );
        }
        let _ = writeln!(s, "  </joint>");
        parent = link;
    }
    if chain.tool != Matrix4::identity() {
        let r: Matrix3<f64> = chain.tool.fixed_view::<3, 3>(0, 0).into();
        let p: Vector3<f64> = chain.tool.fixed_view::<3, 1>(0, 3).into();
        let _ = writeln!(s, "  <link name=\"tool\"/>");
        let _ = writeln!(s, "  <joint name=\"tool_joint\" type=\"fixed\">");
        let _ = writeln!(s, "    <parent link=\"{parent}\"/>");
        let _ = writeln!(s, "    <child link=\"tool\"/>");
        let _ = writeln!(
            s,
            "    <origin xyz=\"{}\" rpy=\"{}\"/>",
            v3(p.into()),
            v3(rpy(&r))
        );
        let _ = writeln!(s, "  </joint>");
    }
    let _ = writeln!(s, "</robot>");
    s
}
