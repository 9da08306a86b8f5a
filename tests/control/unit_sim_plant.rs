//! The unit tests of `puma_mpc::sim::plant`, moved out of
//! `src/sim/plant.rs` so that `cargo test` compiles the library once.

use puma_mpc::config::DisturbanceConfig;
use puma_mpc::config::DisturbanceKind;
use puma_mpc::config::NoiseConfig;
use puma_mpc::robot::Arm;
use puma_mpc::robot::CoulombModel;
use puma_mpc::robot::Friction;
use puma_mpc::robot::JointVector;
use puma_mpc::robot::QZ;
use puma_mpc::sim::friction::LuGre;
use puma_mpc::sim::friction::PlantFriction;
use puma_mpc::sim::plant::*;

#[test]
fn holding_gravity_keeps_the_arm_still() {
    let arm = puma_mpc::robot::Arm::puma560();
    let q0 = JointVector::from([0.1, 0.5, -0.7, 0.2, 0.3, 0.0]);
    let mut plant = Plant::new(arm.clone(), Friction::Full, CoulombModel::DEFAULT, 1e-3, q0);
    let g = arm.gravity_load(&q0);
    for _ in 0..100 {
        plant.advance(&g, &JointVector::zeros(6), 0.01);
    }
    assert!((plant.state().q - q0).amax() < 1e-12);
    assert!(plant.state().qd.amax() < 1e-12);
}

#[test]
fn a_disturbance_acts_against_the_motors() {
    // τ = g + τ_d: the disturbance cancels the extra torque exactly.
    let arm = puma_mpc::robot::Arm::puma560();
    let q0 = JointVector::from(QZ);
    let td = JointVector::from([5.0, -3.0, 2.0, 0.5, -0.5, 0.2]);
    let mut plant = Plant::new(arm.clone(), Friction::Full, CoulombModel::DEFAULT, 1e-3, q0);
    plant.advance(&(arm.gravity_load(&q0) + td), &td, 0.5);
    assert!((plant.state().q - q0).amax() < 1e-12);
    let d = Disturbance::new(
        &DisturbanceConfig {
            kind: DisturbanceKind::Step,
            torque: td,
            start: 1.0,
        },
        6,
    );
    assert_eq!(d.at(0.99), JointVector::zeros(6));
    assert_eq!(d.at(1.0), td);
}

#[test]
fn the_plant_step_converges_at_fourth_order() {
    // Issue 29: measured, not assumed. A torque-driven motion from rest
    // (0.2 s, smooth: viscous friction only) at steps h and h/2 against
    // h/64: RK4's global error ∝ h⁴, so halving the step divides it by
    // 2⁴ = 16, within 20 % (the h⁵ term and the reference's own error,
    // 64⁴ times smaller, move it by a few %).
    let arm = puma_mpc::robot::Arm::puma560();
    let q0 = JointVector::from(QZ);
    let tau = arm.gravity_load(&q0) + JointVector::from([20.0, 30.0, 10.0, 2.0, 2.0, 1.0]);
    let run = |step: f64| {
        let mut p = Plant::new(
            arm.clone(),
            Friction::Viscous,
            CoulombModel::DEFAULT,
            step,
            q0,
        );
        p.advance(&tau, &JointVector::zeros(6), 0.2);
        p.state().q
    };
    let coarsest = 0.02;
    let reference = run(coarsest / 64.0);
    let error = |h: f64| (run(h) - reference).amax();
    for h in [coarsest, coarsest / 2.0] {
        let (e1, e2) = (error(h), error(h / 2.0));
        let ratio = e1 / e2;
        assert!(
            (ratio - 16.0).abs() <= 0.2 * 16.0,
            "h = {h}: errors {e1:.3e} and {e2:.3e}, ratio {ratio:.2}"
        );
        // Well above rounding, so the ratio is the method's.
        assert!(e2 > 1e-11, "{e2}");
    }
    // The default 1 ms step is then within a microradian over 1 s.
    let mut fine = Plant::new(
        arm.clone(),
        Friction::Viscous,
        CoulombModel::DEFAULT,
        1e-4,
        q0,
    );
    let mut coarse = Plant::new(
        arm.clone(),
        Friction::Viscous,
        CoulombModel::DEFAULT,
        1e-3,
        q0,
    );
    for _ in 0..100 {
        fine.advance(&tau, &JointVector::zeros(6), 0.01);
        coarse.advance(&tau, &JointVector::zeros(6), 0.01);
    }
    let d = (fine.state().q - coarse.state().q).amax();
    assert!(d < 1e-6, "{d}");
    assert!(fine.state().q.amax() > 0.1, "the arm did move");
}

#[test]
fn saturation_clips_and_flags_each_joint() {
    let lim = JointVector::repeat(6, 10.0);
    let (t, m) = saturate(
        &JointVector::from([11.0, -12.0, 3.0, 10.0, -10.0, 0.0]),
        &lim,
    );
    assert_eq!(t, JointVector::from([10.0, -10.0, 3.0, 10.0, -10.0, 0.0]));
    assert_eq!(m, 0b11);
}

#[test]
fn sensors_are_seeded_and_quantised() {
    let c = NoiseConfig {
        seed: 42,
        position_std: JointVector::from([1e-3; 6]),
        encoder_resolution: JointVector::from([1e-4; 6]),
    };
    let q = JointVector::repeat(6, 0.3);
    let mut a = JointSensor::new(&c);
    let mut b = JointSensor::new(&c);
    let ya: Vec<_> = (0..100).map(|_| a.measure(&q)).collect();
    let yb: Vec<_> = (0..100).map(|_| b.measure(&q)).collect();
    assert_eq!(ya, yb, "same seed, same stream");
    for y in &ya {
        for j in 0..6 {
            let counts = y[j] / 1e-4;
            assert!((counts - counts.round()).abs() < 1e-6);
        }
    }
    // The sample standard deviation of 600 draws is within 20 % of σ.
    let n = 600.0;
    let var: f64 = ya
        .iter()
        .flat_map(|y| y.iter().map(|v| (v - 0.3).powi(2)))
        .sum::<f64>()
        / n;
    assert!((var.sqrt() - 1e-3).abs() < 2e-4, "{}", var.sqrt());
    let mut c2 = c.clone();
    c2.seed = 43;
    let mut d = JointSensor::new(&c2);
    assert_ne!(d.measure(&q), ya[0]);
    let mut clean = JointSensor::new(&NoiseConfig::default());
    assert_eq!(clean.measure(&q), q);
}

fn laws() -> Vec<(&'static str, PlantFriction)> {
    laws_for(&puma_mpc::robot::Arm::puma560(), &JointVector::from(QZ))
}

/// Every law, LuGre scaled to `arm` at `q0`.
fn laws_for(arm: &Arm, q0: &JointVector) -> Vec<(&'static str, PlantFriction)> {
    vec![
        ("ramp", CoulombModel::DEFAULT.into()),
        (
            "tanh",
            CoulombModel::Tanh {
                velocity_band: 0.01,
            }
            .into(),
        ),
        (
            "stribeck",
            CoulombModel::Stribeck {
                velocity_band: 0.01,
                stiction_ratio: 1.5,
                stribeck_velocity: 0.01,
            }
            .into(),
        ),
        (
            "stick-slip",
            PlantFriction::StickSlip {
                stiction_ratio: 1.5,
            },
        ),
        (
            "lugre",
            PlantFriction::LuGre(LuGre::scaled(arm, q0, 1e-4, 0.5, 1.5, 0.01)),
        ),
    ]
}

/// A shipped URDF arm with Coulomb (2 N·m), viscous (0.5 N·m·s/rad)
/// friction and armature (0.1 kg·m²) on every joint: the files have
/// little or none, and every law needs a level to act on.
fn urdf_arm(file: &str, tip: Option<&str>) -> Arm {
    let opts = puma_mpc::robot::UrdfOptions {
        tip: tip.map(Into::into),
        ..Default::default()
    };
    let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .join("data/robots")
        .join(file);
    let mut chain = puma_mpc::robot::load_urdf(&path, &opts).unwrap().chain;
    for j in &mut chain.joints {
        (j.coulomb_pos, j.coulomb_neg, j.viscous, j.armature) = (2.0, -2.0, 0.5, 0.1);
    }
    Arm::from(chain)
}

/// ½q̇ᵀM(q)q̇, plus the bristles' ½σ0z² under LuGre (its springs).
fn stored_energy(p: &Plant) -> f64 {
    let qd = p.state().qd;
    let mut e = 0.5 * qd.dot(&(p.arm().inertia(&p.state().q, true) * qd));
    if let Some(PlantFriction::LuGre(l)) = &p.coulomb {
        for j in 0..qd.len() {
            e += 0.5 * l.sigma0[j] * p.bristle()[j].powi(2);
        }
    }
    e
}

#[test]
fn every_law_dissipates_a_moving_arm_under_exact_gravity_compensation() {
    // Issue 29: from a moving start, gravity compensated exactly (the
    // plant's gravity off: τ = g(q(t)) at every instant) and no other
    // torque, the stored energy never rises from one 1 ms sub-step to
    // the next, under each friction law and on three arms: kinetic
    // energy, plus the bristles' under LuGre, whose springs hand back
    // what they stored (the kinetic energy alone then rises, at the
    // presliding oscillation). 1e-9 of the starting energy per step
    // allows RK4's own error on the conservative part (the frictionless
    // arm drifts by less; checked below), far below any friction power.
    let arms = [
        (
            "puma560",
            puma_mpc::robot::Arm::puma560(),
            vec![0.1, 0.5, -0.7, 0.2, 0.3, 0.0],
        ),
        (
            "ur5",
            urdf_arm("ur5.urdf", None),
            vec![0.0, -1.2, 1.5, -1.9, -1.57, 0.0],
        ),
        (
            "panda",
            urdf_arm("panda.urdf", Some("panda_hand")),
            vec![0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
        ),
    ];
    let rates = [1.0, -0.8, 0.6, -1.2, 0.9, -0.7, 0.5];
    for (arm_name, arm, q0) in arms {
        let n = arm.dof();
        let q0 = JointVector::from_slice(&q0);
        let z = JointVector::zeros(n);
        let mut cases: Vec<(String, Friction, PlantFriction)> = laws_for(&arm, &q0)
            .into_iter()
            .map(|(name, law)| (name.to_string(), Friction::Full, law))
            .collect();
        cases.push((
            "viscous".into(),
            Friction::Viscous,
            CoulombModel::DEFAULT.into(),
        ));
        cases.push(("none".into(), Friction::None, CoulombModel::DEFAULT.into()));
        for (name, friction, law) in cases {
            let mut plant = Plant::new(arm.clone(), friction, law, 1e-3, q0);
            plant.smooth.gravity = false;
            plant.state.qd = JointVector::from_slice(&rates[..n]);
            let e0 = stored_energy(&plant);
            let (mut last, mut rise) = (e0, 0.0f64);
            for _ in 0..1500 {
                plant.advance(&z, &z, 1e-3);
                let e = stored_energy(&plant);
                rise = rise.max(e - last);
                last = e;
            }
            let what = format!("{arm_name}, {name}");
            if friction == Friction::None {
                // Conservative: RK4 keeps the energy to 1e-6 over 1.5 s.
                assert!((last - e0).abs() <= 1e-6 * e0, "{what}: {e0} → {last}");
            } else {
                assert!(rise <= 1e-9 * e0, "{what}: rose by {rise:.3e} of {e0:.3e}");
                assert!(last < 0.5 * e0, "{what}: dissipated only to {last} of {e0}");
            }
        }
    }
}

#[test]
fn lugre_splits_at_the_coupled_frequency_and_counts_its_cap() {
    // Issue 29: joint j's bristle spring sees (M⁻¹)_jj with the other
    // joints free, ≥ 1/M_jj; the split used the smaller.
    let arm = puma_mpc::robot::Arm::puma560();
    let q0 = JointVector::from([0.1, 0.5, -0.7, 0.2, 0.3, 0.0]);
    let l = LuGre::scaled(&arm, &q0, 1e-4, 0.5, 1.5, 0.01);
    let plant = Plant::new(
        arm.clone(),
        Friction::Full,
        PlantFriction::LuGre(l),
        1e-3,
        q0,
    );
    let m = arm.inertia(&q0, true);
    let (mut coupled, mut diagonal) = (0.0f64, 0.0f64);
    for j in 0..6 {
        let mut e = JointVector::zeros(6);
        e[j] = 1.0;
        coupled = coupled.max((l.sigma0[j] * m.solve_spd(&e)[j]).sqrt());
        diagonal = diagonal.max((l.sigma0[j] / m[(j, j)]).sqrt());
    }
    assert!((plant.lugre_omega - coupled).abs() <= 1e-12 * coupled);
    assert!(coupled > 1.01 * diagonal, "{coupled} vs {diagonal}");
    assert_eq!(plant.events(), PlantEvents::default());
    // Bristles 10⁸ times stiffer: the split wants ~10⁴ divisions of a
    // 1 ms sub-step, gets 256, and says so, once per sub-step.
    let stiff = LuGre::scaled(&arm, &q0, 1e-12, 0.5, 1.5, 0.01);
    let mut plant = Plant::new(
        arm.clone(),
        Friction::Full,
        PlantFriction::LuGre(stiff),
        1e-3,
        q0,
    );
    plant.advance(&arm.gravity_load(&q0), &JointVector::zeros(6), 1e-3);
    assert_eq!(plant.events().lugre_split_capped, 1);
    assert_eq!(plant.events().stick_slip_fallbacks, 0);
}

#[test]
fn stick_slip_counts_the_sub_steps_it_finishes_with_frozen_friction() {
    // Joint 4 braked to a stop by its friction (one velocity reversal
    // located): within the event bound, nothing counted; with the bound
    // lowered to that one event, the stopping sub-step is counted.
    let arm = puma_mpc::robot::Arm::puma560();
    let q0 = JointVector::from(QZ);
    let law = PlantFriction::StickSlip {
        stiction_ratio: 1.5,
    };
    let g = arm.gravity_load(&q0);
    for (max_events, counted) in [(MAX_EVENTS_PER_SUBSTEP, false), (1, true)] {
        let mut plant = Plant::new(arm.clone(), Friction::Full, law, 1e-3, q0);
        plant.max_events = max_events;
        plant.state.qd[3] = 0.5;
        for _ in 0..200 {
            plant.advance(&g, &JointVector::zeros(6), 0.01);
        }
        assert_eq!(plant.state().qd[3], 0.0, "stopped");
        let n = plant.events().stick_slip_fallbacks;
        assert_eq!(n > 0, counted, "bound {max_events}: {n}");
    }
}

#[test]
fn static_laws_reach_their_levels_and_are_continuous_through_zero() {
    let levels = (2.0, -3.0);
    let laws = [
        CoulombModel::DEFAULT,
        CoulombModel::Tanh {
            velocity_band: 0.01,
        },
        CoulombModel::Stribeck {
            velocity_band: 0.01,
            stiction_ratio: 1.5,
            stribeck_velocity: 0.01,
        },
    ];
    for law in laws {
        // Far from 0: the Coulomb level of each side (tanh(100) = 1 to
        // 1e-15; the Stribeck hump has decayed by e^-10000).
        assert!((law.torque(levels, 1.0) - 2.0).abs() < 1e-12, "{law:?}");
        assert!((law.torque(levels, -1.0) + 3.0).abs() < 1e-12, "{law:?}");
        // Through 0: no jump. |τ(±ε)| ≤ 1.5·level·ε/δ.
        for eps in [1e-9, 1e-12] {
            assert!(law.torque(levels, eps).abs() <= 1.5 * 3.0 * eps / 0.01 + 1e-15);
            assert!(law.torque(levels, -eps).abs() <= 1.5 * 3.0 * eps / 0.01 + 1e-15);
        }
        assert_eq!(law.torque(levels, 0.0), 0.0);
        // Lipschitz: no step between neighbouring rates larger than the
        // steepest slope (1.5·3/δ) allows.
        let mut last = law.torque(levels, -0.05);
        for i in 1..=10_000 {
            let v = -0.05 + i as f64 * 1e-5;
            let t = law.torque(levels, v);
            assert!(
                (t - last).abs() <= 1.5 * 3.0 / 0.01 * 1e-5 * 1.01,
                "{law:?} at {v}"
            );
            last = t;
        }
    }
    // The Stribeck law starts at the static level just outside the ramp.
    let s = CoulombModel::Stribeck {
        velocity_band: 1e-6,
        stiction_ratio: 1.5,
        stribeck_velocity: 0.01,
    };
    assert!((s.torque(levels, 1e-6) - 3.0).abs() < 1e-6);
}

#[test]
fn stick_slip_holds_below_the_static_level_and_breaks_away_above_it() {
    // Gravity held plus 0.9 (then 1.1) of joint 2's static level
    // 1.5·|G|Tc⁺ on joint 2, nothing else: held for 1 s exactly, then
    // released in the direction of the push.
    let arm = puma_mpc::robot::Arm::puma560();
    let q0 = JointVector::from([0.1, 0.5, -0.7, 0.2, 0.3, 0.0]);
    let law = PlantFriction::StickSlip {
        stiction_ratio: 1.5,
    };
    let fs = 1.5 * arm.joint_coulomb(1).0;
    let push = |k: f64| {
        let mut tau = arm.gravity_load(&q0);
        tau[1] += k * fs;
        tau
    };
    let mut held = Plant::new(arm.clone(), Friction::Full, law, 1e-3, q0);
    for _ in 0..100 {
        held.advance(&push(0.9), &JointVector::zeros(6), 0.01);
    }
    assert!((held.state().q - q0).amax() < 1e-12);
    assert_eq!(held.state().qd, JointVector::zeros(6));
    let mut freed = Plant::new(arm.clone(), Friction::Full, law, 1e-3, q0);
    freed.advance(&push(1.1), &JointVector::zeros(6), 0.1);
    assert!(freed.state().q[1] - q0[1] > 1e-5, "joint 2 moved forward");
    assert!(freed.state().qd[1] > 0.0);
}

#[test]
fn stick_slip_stops_a_sliding_joint_exactly_and_keeps_it_stopped() {
    // Joint 4 spun up at 0.5 rad/s with gravity held: kinetic friction
    // brakes it; at the located reversal it sticks (|G|Tc < Fs) and stays
    // stopped, its rate exactly 0, with no chatter afterwards.
    let arm = puma_mpc::robot::Arm::puma560();
    let q0 = JointVector::from(QZ);
    let law = PlantFriction::StickSlip {
        stiction_ratio: 1.5,
    };
    let mut plant = Plant::new(arm.clone(), Friction::Full, law, 1e-3, q0);
    plant.state.qd[3] = 0.5;
    let g = arm.gravity_load(&q0);
    let mut stopped_at = None;
    for k in 0..200 {
        plant.advance(&g, &JointVector::zeros(6), 0.01);
        if stopped_at.is_none() && plant.state().qd.amax() == 0.0 {
            stopped_at = Some((k, plant.state().q));
        }
    }
    let (_, q_stop) = stopped_at.expect("the joint stopped");
    assert_eq!(plant.state().qd, JointVector::zeros(6));
    assert_eq!(plant.state().q, q_stop, "no creep after sticking");
}

#[test]
fn every_law_keeps_a_resting_arm_at_rest_without_gaining_energy() {
    // Gravity held exactly, the arm at rest: kinetic energy must stay at
    // rounding level for 2 s under each law (a law that chatters or
    // creeps at rest would show up here).
    let arm = puma_mpc::robot::Arm::puma560();
    let q0 = JointVector::from([0.1, 0.5, -0.7, 0.2, 0.3, 0.0]);
    for (name, law) in laws() {
        for h in [0.01, 0.001] {
            let law = match law {
                PlantFriction::LuGre(_) => {
                    PlantFriction::LuGre(LuGre::scaled(&arm, &q0, 1e-4, 0.5, 1.5, 0.01))
                }
                other => other,
            };
            let mut plant = Plant::new(arm.clone(), Friction::Full, law, 1e-3, q0);
            let g = arm.gravity_load(&q0);
            for _ in 0..(2.0 / h) as usize {
                plant.advance(&g, &JointVector::zeros(6), h);
            }
            let qd = plant.state().qd;
            let energy = 0.5 * qd.dot(&(arm.inertia(&plant.state().q, true) * qd));
            assert!(energy < 1e-20, "{name} at h = {h}: {energy}");
            assert!((plant.state().q - q0).amax() < 1e-9, "{name}");
        }
    }
}

#[test]
fn lugre_slides_at_the_stribeck_level() {
    // Joint 1 pushed at 3·|G|Tc⁺ beyond gravity for 0.5 s: once it
    // slides the bristles sit at their steady deflection, so the friction
    // is the Stribeck curve at the joint's rate (1 % allows the
    // relaxation still going on as the rate grows).
    let arm = puma_mpc::robot::Arm::puma560();
    let q0 = JointVector::from(QZ);
    let l = LuGre::scaled(&arm, &q0, 1e-4, 0.5, 1.5, 0.01);
    let mut plant = Plant::new(
        arm.clone(),
        Friction::Full,
        PlantFriction::LuGre(l),
        1e-3,
        q0,
    );
    let mut tau = arm.gravity_load(&q0);
    tau[0] += 3.0 * arm.joint_coulomb(0).0;
    for _ in 0..50 {
        plant.advance(&tau, &JointVector::zeros(6), 0.01);
    }
    let v = plant.state().qd[0];
    assert!(v > 0.1, "sliding: {v}");
    let f = l.friction(0, v, plant.bristle()[0]);
    let want = l.steady_friction(0, v);
    assert!((f - want).abs() < 0.01 * want, "{f} vs {want}");
}

#[test]
fn a_delayed_command_acts_from_its_time_on() {
    // With a 3 ms delay at h = 10 ms the plant sees the previous torque
    // for 3 ms, then the new one: the same as an undelayed plant driven
    // by the two torques over 3 ms and 7 ms (rounding: 1e-12 rad).
    let arm = puma_mpc::robot::Arm::puma560();
    let q0 = JointVector::from(QZ);
    let g = arm.gravity_load(&q0);
    let kick = g + JointVector::from([20.0, 0.0, 5.0, 0.0, 0.0, 1.0]);
    let mut delayed = Plant::new(arm.clone(), Friction::Full, CoulombModel::DEFAULT, 1e-3, q0)
        .with_input_delay(0.003, 0.01);
    let mut split = Plant::new(arm.clone(), Friction::Full, CoulombModel::DEFAULT, 1e-3, q0);
    let z = JointVector::zeros(6);
    delayed.advance(&kick, &z, 0.01);
    delayed.advance(&g, &z, 0.01);
    split.advance(&g, &z, 0.003);
    split.advance(&kick, &z, 0.007);
    split.advance(&kick, &z, 0.003);
    split.advance(&g, &z, 0.007);
    assert!((delayed.state().q - split.state().q).amax() < 1e-12);
    assert!(delayed.state().q[0] > q0[0] + 1e-5, "the kick acted");
    // A zero delay is no delay: bit for bit.
    let mut a = Plant::new(arm.clone(), Friction::Full, CoulombModel::DEFAULT, 1e-3, q0)
        .with_input_delay(0.0, 0.01);
    let mut b = Plant::new(arm.clone(), Friction::Full, CoulombModel::DEFAULT, 1e-3, q0);
    a.advance(&kick, &z, 0.01);
    b.advance(&kick, &z, 0.01);
    assert_eq!(a.state(), b.state());
}

#[test]
fn torque_noise_is_seeded_and_of_its_size() {
    let arm = puma_mpc::robot::Arm::puma560();
    let q0 = JointVector::from(QZ);
    let make = |seed| {
        Plant::new(
            arm.clone(),
            Friction::Viscous,
            CoulombModel::DEFAULT,
            1e-3,
            q0,
        )
        .with_torque_noise(&[0.5; 6], seed)
    };
    let g = arm.gravity_load(&q0);
    let (mut a, mut b, mut c) = (make(1), make(1), make(2));
    for _ in 0..10 {
        a.advance(&g, &JointVector::zeros(6), 0.01);
        b.advance(&g, &JointVector::zeros(6), 0.01);
        c.advance(&g, &JointVector::zeros(6), 0.01);
    }
    assert_eq!(a.state(), b.state());
    assert_ne!(a.state(), c.state());
    assert!(a.state().qd.amax() > 0.0, "the noise moved the arm");
    let quiet = Plant::new(
        arm.clone(),
        Friction::Viscous,
        CoulombModel::DEFAULT,
        1e-3,
        q0,
    )
    .with_torque_noise(&[0.0; 6], 1);
    assert!(quiet.torque_noise.is_none());
}
