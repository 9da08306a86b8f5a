//! The `[robot]` table made into an [`Arm`]: the built-in PUMA 560, or a
//! URDF loaded, reduced to its chain and given the table's motor and
//! friction parameters. A URDF's bytes are read on every load and its
//! SHA-256 taken (microseconds for an arm's file); what is cached, process
//! wide, is the parsing and reduction, keyed on the file's canonical path,
//! that hash and the table (a `tune` grid builds hundreds of runs from one
//! arm). So a file edited in a running process (a notebook) is loaded anew,
//! a relative path means the file it names in the current directory, and the
//! SHA-256 a run records (`robot.urdf_sha256`) is always the file's own.

use std::path::PathBuf;
use std::sync::Mutex;

use crate::io::sha256_hex;

use super::{invalid, Config, ConfigError, JointValues, RobotConfig};
use crate::robot::{urdf_from_str, Arm, UrdfOptions};

/// A URDF arm as loaded: the arm, the file's SHA-256 and the joints off the
/// chain with the values they are locked at (what `dynamics` and
/// `simulate` print).
#[derive(Clone, Debug)]
pub struct LoadedArm {
    /// The arm.
    pub arm: Arm,
    /// The URDF's SHA-256, lower-case hex (empty for the built-in arm).
    pub sha256: String,
    /// Movable joints off the chain and their values (a mimic joint's from
    /// its master's: multiplier·q + offset).
    pub locked: Vec<(String, f64)>,
}

/// What a loaded arm is cached under: the file (canonical path and
/// contents) and the table that shaped it (without its hash).
#[derive(Clone, Debug, PartialEq)]
struct CacheKey {
    file: PathBuf,
    sha256: String,
    table: RobotConfig,
}

/// Loaded arms: few per process.
static LOADED: Mutex<Vec<(CacheKey, LoadedArm)>> = Mutex::new(Vec::new());
const CACHE_LEN: usize = 16;

/// The arm of a configuration. Errors are one line naming `origin` and the
/// field, or the URDF file and its element.
pub fn robot(c: &Config, origin: &str) -> Result<Arm, ConfigError> {
    load(&c.robot, origin).map(|(r, _)| r)
}

/// The arm and the URDF's SHA-256 (empty for the built-in arm).
pub fn load(rc: &RobotConfig, origin: &str) -> Result<(Arm, String), ConfigError> {
    load_arm(rc, origin).map(|l| (l.arm, l.sha256))
}

/// The arm, the URDF's SHA-256 and its locked joints (none for the built-in
/// arm). The file is read and hashed on every call; its parsing is cached
/// under its canonical path, its hash and the table.
pub fn load_arm(rc: &RobotConfig, origin: &str) -> Result<LoadedArm, ConfigError> {
    let Some(path) = &rc.urdf else {
        let stray = [
            ("robot.tip", rc.tip.is_some()),
            ("robot.locked", !rc.locked.is_empty()),
            ("robot.armature", rc.armature.is_some()),
            ("robot.viscous", rc.viscous.is_some()),
            ("robot.coulomb_pos", rc.coulomb_pos.is_some()),
            ("robot.coulomb_neg", rc.coulomb_neg.is_some()),
            ("robot.urdf_sha256", rc.urdf_sha256.is_some()),
        ];
        if let Some((field, _)) = stray.iter().find(|(_, set)| *set) {
            return Err(invalid(
                origin,
                field,
                "applies to a URDF arm (robot.urdf / --robot FILE.urdf); the built-in PUMA 560 \
                 has its own motor table"
                    .into(),
            ));
        }
        return Ok(LoadedArm {
            arm: Arm::puma560(),
            sha256: String::new(),
            locked: Vec::new(),
        });
    };
    let bytes = std::fs::read(path).map_err(|e| ConfigError::Io {
        file: path.to_string(),
        reason: format!("cannot read the URDF (robot.urdf in {origin}): {e}"),
    })?;
    let hash = sha256_hex(&bytes);
    if let Some(want) = &rc.urdf_sha256 {
        if !want.eq_ignore_ascii_case(&hash) {
            return Err(invalid(
                origin,
                "robot.urdf_sha256",
                format!(
                    "is {want}, but {path} now has {hash}: the URDF changed since this \
                     configuration was written (remove the key to accept the new file)"
                ),
            ));
        }
    }
    let key = CacheKey {
        // The file, wherever the path was given from (a relative path after
        // a change of directory names another file, and has another key).
        file: std::fs::canonicalize(path).unwrap_or_else(|_| PathBuf::from(path)),
        sha256: hash.clone(),
        table: RobotConfig {
            urdf_sha256: None,
            ..rc.clone()
        },
    };
    let cached = LOADED
        .lock()
        .ok()
        .and_then(|l| l.iter().find(|(k, _)| *k == key).map(|(_, a)| a.clone()));
    if let Some(loaded) = cached {
        return Ok(loaded);
    }
    let (arm, locked) = load_file(path, bytes, rc, origin)?;
    let loaded = LoadedArm {
        arm,
        sha256: hash,
        locked,
    };
    if let Ok(mut l) = LOADED.lock() {
        if l.len() >= CACHE_LEN {
            l.remove(0);
        }
        l.push((key, loaded.clone()));
    }
    Ok(loaded)
}

/// An arm and its locked joints.
type Reduced = (Arm, Vec<(String, f64)>);

/// Parses and reduces the URDF `bytes` read from `path`: the arm with the
/// table's motor parameters, and the locked joints.
fn load_file(
    path: &str,
    bytes: Vec<u8>,
    rc: &RobotConfig,
    origin: &str,
) -> Result<Reduced, ConfigError> {
    let text = String::from_utf8(bytes).map_err(|_| ConfigError::Io {
        file: path.to_string(),
        reason: "the URDF is not UTF-8 text".into(),
    })?;
    for (name, v) in &rc.locked {
        if !v.is_finite() {
            return Err(invalid(
                origin,
                &format!("robot.locked.{name}"),
                format!("must be finite, got {v}"),
            ));
        }
    }
    let opts = UrdfOptions {
        tip: rc.tip.clone(),
        locked: rc.locked.clone(),
    };
    let loaded = urdf_from_str(&text, path, &opts).map_err(|e| ConfigError::Io {
        file: e.source,
        reason: e.reason,
    })?;
    let mut chain = loaded.chain;
    let n = chain.dof();
    let values = |field: &str, v: &Option<JointValues>| -> Result<Option<Vec<f64>>, ConfigError> {
        let Some(v) = v else { return Ok(None) };
        let vs = v.for_joints(n).map_err(|got| {
            invalid(
                origin,
                field,
                format!("has {got} values for the {n} joints of {path} (give 1 or {n})"),
            )
        })?;
        if let Some((j, x)) = vs.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(invalid(
                origin,
                &format!("{field}[{}]", j + 1),
                format!("must be finite, got {x}"),
            ));
        }
        Ok(Some(vs))
    };
    let set = |target: &mut dyn FnMut(usize, f64), vs: Option<Vec<f64>>| {
        if let Some(vs) = vs {
            for (j, v) in vs.into_iter().enumerate() {
                target(j, v);
            }
        }
    };
    let joints = &mut chain.joints;
    set(
        &mut |j, v| joints[j].armature = v,
        values("robot.armature", &rc.armature)?,
    );
    set(
        &mut |j, v| joints[j].viscous = v,
        values("robot.viscous", &rc.viscous)?,
    );
    set(
        &mut |j, v| joints[j].coulomb_pos = v,
        values("robot.coulomb_pos", &rc.coulomb_pos)?,
    );
    set(
        &mut |j, v| joints[j].coulomb_neg = v,
        values("robot.coulomb_neg", &rc.coulomb_neg)?,
    );
    chain
        .validate()
        .map_err(|e| invalid(origin, "robot", e.reason))?;
    Ok((Arm::from(chain), loaded.locked))
}

/// The joints locked off the chain as one line, `name = value, …`
/// (`None` when there are none): what `dynamics` and `simulate` print.
pub fn locked_line(locked: &[(String, f64)]) -> Option<String> {
    if locked.is_empty() {
        return None;
    }
    let mut sorted: Vec<&(String, f64)> = locked.iter().collect();
    sorted.sort_by(|a, b| a.0.cmp(&b.0));
    let list: Vec<String> = sorted
        .iter()
        .map(|(name, v)| format!("{} = {v}", crate::io::printable(name)))
        .collect();
    Some(format!("locked off the chain: {}", list.join(", ")))
}

/// Writes the URDF's SHA-256 into the configuration (what a run records).
pub fn record_urdf_hash(c: &mut Config, origin: &str) -> Result<(), ConfigError> {
    if c.robot.urdf.is_some() {
        let (_, hash) = load(&c.robot, origin)?;
        c.robot.urdf_sha256 = Some(hash);
    }
    Ok(())
}
