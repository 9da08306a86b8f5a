//! Writes `data/robots/puma560.urdf` and `experiments/puma560-urdf.toml`
//! from the built-in PUMA 560 (the DH table and the Corke &
//! Armstrong-Hélouvry 1994 inertias of `robot::arm`): the URDF carries the
//! geometry, inertias, joint limits and peak torques; the `[robot]` table
//! carries what URDF cannot (armature G²Jm, viscous G²B and the asymmetric
//! Coulomb levels |G|Tc±, joint side).
//!
//! ```sh
//! cargo run --release --example write_puma560_urdf
//! ```

use std::fmt::Write as _;

use puma_mpc::config::PUMA560_PEAK_TORQUE;
use puma_mpc::robot::puma560;
use puma_mpc::robot::urdf::chain_to_urdf;

/// run-hw's default velocity limit for the PUMA 560 (`[safety]
/// velocity_limit`); the parameter set has none, URDF requires one.
const VELOCITY_LIMIT: f64 = 3.0;

fn main() -> std::io::Result<()> {
    // The built-in arm is the chain of the DH table.
    let mut chain = puma560().chain().clone();
    chain.root_link = "base_link".into();
    chain.tip_link = "link6".into();
    let motors = chain.clone();
    for (j, joint) in chain.joints.iter_mut().enumerate() {
        joint.effort = PUMA560_PEAK_TORQUE[j];
        joint.velocity = VELOCITY_LIMIT;
        // Friction and armature go to the [robot] table (URDF has neither
        // asymmetric Coulomb nor armature).
        joint.viscous = 0.0;
        joint.coulomb_pos = 0.0;
        joint.coulomb_neg = 0.0;
        joint.armature = 0.0;
    }
    let urdf = chain_to_urdf(
        &chain,
        "The PUMA 560 of Corke & Armstrong-Helouvry (1994), as the built-in DH table of\n\
         puma-mpc holds it (src/robot/arm.rs). Written by the example\n\
         examples/write_puma560_urdf.rs; do not edit by hand.\n\
         Joint frames: the origin on the joint axis, z along it (DH frame i-1 of\n\
         the standard convention). Motor armature and friction: experiments/puma560-urdf.toml.",
    );
    std::fs::write("data/robots/puma560.urdf", urdf)?;
    let list = |f: &dyn Fn(&puma_mpc::robot::ChainJoint) -> f64| {
        let v: Vec<String> = motors.joints.iter().map(|j| format!("{}", f(j))).collect();
        format!("[{}]", v.join(", "))
    };
    let mut toml = String::new();
    let _ = writeln!(
        toml,
        "# The PUMA 560 through its URDF (data/robots/puma560.urdf), with the motor\n\
         # parameters URDF cannot hold, joint side: armature G²Jm, viscous G²B and\n\
         # the Coulomb levels |G|Tc± of the built-in table. It reproduces the\n\
         # built-in arm's dynamics (tests/robot/urdf/puma560.rs).\n\
         # Written by `cargo run --release --example write_puma560_urdf`.\n\
         #\n\
         #   puma-mpc simulate --config experiments/puma560-urdf.toml --ref data/steps.csv\n\
         \n\
         [robot]\n\
         urdf = \"data/robots/puma560.urdf\""
    );
    let _ = writeln!(toml, "armature = {}", list(&|j| j.armature));
    let _ = writeln!(toml, "viscous = {}", list(&|j| j.viscous));
    let _ = writeln!(toml, "coulomb_pos = {}", list(&|j| j.coulomb_pos));
    let _ = writeln!(toml, "coulomb_neg = {}", list(&|j| j.coulomb_neg));
    std::fs::write("experiments/puma560-urdf.toml", toml)?;
    println!("wrote data/robots/puma560.urdf and experiments/puma560-urdf.toml");
    Ok(())
}
