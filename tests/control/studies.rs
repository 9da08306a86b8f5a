//! The `offset-free` study at the library level, against the closed-form
//! steady state of the PD loop: under a constant disturbance torque τ_d
//! (M q̈ + N + τ_d = τ), computed torque with a matched model and q̈_d = 0
//! leaves −M(q) u = τ_d at rest, so a PD outer loop settles at
//! e = ±Kp⁻¹ M(q)⁻¹ τ_d, while the MPC's incremental model drives e to 0.

use std::path::Path;

use nalgebra::Vector6;
use puma_mpc::assembly::Assembly;
use puma_mpc::config::{self, OuterKind};
use puma_mpc::experiments::study::offset_free::{steady_state_error, study};

#[test]
fn the_mpc_removes_a_constant_disturbance_and_pd_keeps_its_closed_form_offset() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let mut base = config::load(&Path::new(root).join("experiments/offset_free.toml")).unwrap();
    base.reference.file = format!("{root}/{}", base.reference.file);
    let result = study(&base).unwrap();
    let run = |outer: OuterKind| {
        result
            .runs
            .iter()
            .find(|r| r.label == outer.to_string())
            .unwrap()
    };

    // PD: at the end (9.5 s after the step, its poles at −10 rad/s) the
    // error is the closed-form offset at the final angles, to 1e-9 relative
    // (the dynamics' tolerance: what is left of the transient, e^(−95), and
    // of the Coulomb ramp at q̇ ≈ 0 is far below it; observed 2.5e-11).
    let pd = run(OuterKind::Pd);
    let last = pd.record.samples.last().unwrap();
    let m = Assembly::of_validated(&base)
        .plant_arm()
        .inertia(&last.q, true)
        .to_matrix6();
    let tau_d: Vector6<f64> = base.disturbance.torque.to_vector6();
    let kp = base.pd.kp.to_vector6();
    let offset = (m.try_inverse().unwrap() * tau_d).component_div(&kp);
    let e = last.e.to_vector6();
    let off_by = (e - offset).amax().min((e + offset).amax());
    assert!(
        off_by <= 1e-9 * offset.amax(),
        "PD offset {e:?} vs {offset:?}"
    );
    assert!(
        offset.amin() > 0.02,
        "every joint keeps an offset: {offset:?}"
    );

    // The MPC: the steady-state error is below 0.1 mrad on every joint,
    // under 1/100 of PD's smallest offset (0.03 rad).
    let sse = steady_state_error(run(OuterKind::Mpc));
    assert!(sse.iter().all(|&v| v < 1e-4), "MPC steady state {sse:?}");
    // And it was pushed off first: the disturbance acted (> 20 mrad peak).
    let peak = run(OuterKind::Mpc)
        .summary
        .max_abs_error
        .iter()
        .copied()
        .fold(0.0, f64::max);
    assert!(peak > 0.02, "{peak}");
}
