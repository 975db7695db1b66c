//! The simulated board: fixed-point I/O, the embedded-hal PWM adapter, and the loop.

use embedded_hal::pwm::SetDutyCycle;
use nalgebra::{Vector2, Vector3};
use ptvc_core::frame::NaturalFrame;
use ptvc_core::limits::TorqueLimits;
use ptvc_core::robot::{Planar2, Robot};
use ptvc_core::table::{table_bytes, write_table, Row, Table};
use ptvc_core::tracker::{Mode, Status, Tracker, TrackerConfig};
use ptvc_sim_target::io::{Encoders, IdealTorque, JointActuators, JointSensors, PwmTorque, SimDelay, SimPwm};
use ptvc_sim_target::{Board, Plant};
use std::cell::RefCell;
use std::rc::Rc;

type Shared = Rc<RefCell<Plant<Planar2<f64>, 2>>>;

fn plant() -> Shared {
    Rc::new(RefCell::new(Plant::new(
        Planar2::paper(),
        TorqueLimits::symmetric(40.0),
        Vector2::new(0.3, 1.2),
        10,
    )))
}

#[test]
fn pwm_maps_torque_to_duty_and_back() {
    let p = plant();
    let mut act =
        PwmTorque::new([SimPwm::new(p.clone(), 0, 40.0), SimPwm::new(p.clone(), 1, 40.0)], [40.0; 2]);
    JointActuators::<f32, 2>::apply(&mut act, &Vector2::new(0.0, 40.0));
    assert_eq!(act.channels()[1].duty(), u16::MAX);
    assert!((i32::from(act.channels()[0].duty()) - 32768).abs() <= 1);
    JointActuators::<f32, 2>::apply(&mut act, &Vector2::new(-12.345, 1e9));
    let cmd = p.borrow().command;
    assert!((cmd[0] + 12.345).abs() < 80.0 / 65535.0, "16-bit duty resolution: {}", cmd[0]);
    assert_eq!(cmd[1], 40.0, "saturates at full duty");
    assert_eq!(act.channels()[0].max_duty_cycle(), u16::MAX);
}

#[test]
fn encoders_quantise_to_16_16_fixed_point() {
    let p = plant();
    p.borrow_mut().q = Vector2::new(0.123456789, -2.0);
    let ideal = JointSensors::<f64, 2>::read(&mut Encoders::new(p.clone(), false));
    let fixed = JointSensors::<f64, 2>::read(&mut Encoders::new(p.clone(), true));
    assert_eq!(ideal.q[0], 0.123456789);
    assert!((fixed.q[0] - 0.123456789).abs() <= 1.0 / 65536.0 && fixed.q[0] != ideal.q[0]);
    assert_eq!(fixed.q[1], -2.0);
}

#[test]
fn the_plant_obeys_its_dynamics_and_limits() {
    let p = plant();
    // Torque = gravity holds the arm still.
    let g = p.borrow().robot.gravity(&p.borrow().q);
    p.borrow_mut().command = g;
    p.borrow_mut().advance(0.5);
    assert!(p.borrow().qd.amax() < 1e-9 && (p.borrow().q - Vector2::new(0.3, 1.2)).amax() < 1e-9);
    // A command beyond the limit is saturated.
    p.borrow_mut().command = Vector2::new(400.0, -400.0);
    assert_eq!(p.borrow().applied(&Vector2::zeros()), Vector2::new(40.0, -40.0));
    // Without torque, energy is conserved (kinetic + potential) to RK4 accuracy.
    let energy = |pl: &Plant<Planar2<f64>, 2>| {
        let r = &pl.robot;
        let (q1, q12) = (pl.q[0], pl.q[0] + pl.q[1]);
        let potential = r.g * (r.m1 * r.c1 * q1.sin() + r.m2 * (r.l1 * q1.sin() + r.c2 * q12.sin()));
        0.5 * pl.qd.dot(&(r.mass_matrix(&pl.q) * pl.qd)) + potential
    };
    let free = plant();
    free.borrow_mut().command = Vector2::zeros();
    let e0 = energy(&free.borrow());
    for _ in 0..1000 {
        free.borrow_mut().advance(1e-3);
    }
    assert!((energy(&free.borrow()) - e0).abs() < 1e-6 * (1.0 + e0.abs()), "energy drift");
}

fn straight_table(robot: &Planar2<f32>) -> Vec<u8> {
    let row = |s: f32, b: f32, a: f32| Row {
        s,
        b,
        a,
        f: Vector2::new(0.3 + s, 1.2),
        df: Vector2::new(1.0, 0.0),
        ddf: Vector2::zeros(),
        p: robot.tool_position(&Vector2::new(0.3 + s, 1.2)),
        frame: NaturalFrame {
            tangent: Vector3::x(),
            normal: Vector3::y(),
            binormal: Vector3::z(),
            curvature: 0.0,
        },
    };
    let rows = [row(0.0, 0.0, 0.5), row(0.2, 0.2, -0.5), row(0.4, 0.0, 0.0)];
    let mut bytes = vec![0u8; table_bytes(3, 2, 4)];
    write_table(&mut bytes, robot.fingerprint(), &rows).unwrap();
    bytes
}

fn fly(quantised: bool) -> (u64, f64) {
    let robot = Planar2::<f32>::paper();
    let bytes = straight_table(&robot);
    let table = Table::<f32, 2>::from_bytes(&bytes).unwrap();
    let mut tracker =
        Tracker::new(robot, table, TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0)))
            .unwrap();
    let p = plant();
    let sensors = Encoders::new(p.clone(), quantised);
    let actuators: Box<dyn JointActuators<f32, 2>> = if quantised {
        Box::new(PwmTorque::new(
            [SimPwm::new(p.clone(), 0, 40.0), SimPwm::new(p.clone(), 1, 40.0)],
            [40.0; 2],
        ))
    } else {
        Box::new(IdealTorque::new(p.clone()))
    };
    struct Dyn(Box<dyn JointActuators<f32, 2>>);
    impl JointActuators<f32, 2> for Dyn {
        fn apply(&mut self, t: &Vector2<f32>) {
            self.0.apply(t)
        }
    }
    let mut board =
        Board { sensors, actuators: Dyn(actuators), delay: SimDelay::new(p.clone()), period_ns: 1_000_000 };
    let mut worst = 0.0f64;
    let ticks = board.run(&mut tracker, 10_000, |rec| {
        let q = p.borrow().q;
        worst = worst.max((q[1] - 1.2).abs());
        rec.command.status != Status::Holding
    });
    (ticks, worst)
}

#[test]
fn the_firmware_loop_tracks_with_ideal_and_fixed_point_io() {
    let (ticks_ideal, dev_ideal) = fly(false);
    let (ticks_fixed, dev_fixed) = fly(true);
    assert!(ticks_ideal < 10_000 && ticks_fixed < 10_000, "both reach the end");
    assert!(dev_ideal < 1e-3 && dev_fixed < 1e-3, "joint 2 stays put: {dev_ideal} {dev_fixed}");
    assert!((ticks_ideal as i64 - ticks_fixed as i64).abs() < 20);
}

#[test]
fn a_board_without_its_firmware_is_a_clear_error_not_a_hang() {
    use ptvc_sim_target::qemu::{QemuError, QemuOptions, Remote};
    let robot = Planar2::<f32>::paper();
    let bytes = straight_table(&robot);
    let table = Table::<f32, 2>::from_bytes(&bytes).unwrap();
    let options = QemuOptions {
        firmware: std::path::PathBuf::from("/nonexistent/ptvc-firmware.elf"),
        defmt_log: None,
        corrupt_every: None,
        model_image: None,
    };
    let cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0));
    match Remote::launch(&options, &bytes, table, cfg) {
        Err(QemuError::Launch(why)) => assert!(why.contains("scripts/firmware build"), "{why}"),
        Err(other) => panic!("wrong error: {other}"),
        Ok(_) => panic!("launched without firmware"),
    };
}

/// A chain board reads its model from its model sector: without the image it says so (the
/// hello's fingerprint 0) and the host names the cause; with a damaged image too; with the
/// image it is configured. Needs QEMU and the chain6 firmware, so it runs from
/// `scripts/firmware wire` (`--ignored`), not in the plain test run.
#[test]
#[ignore = "needs qemu-system-arm and `scripts/firmware build`; run by `scripts/firmware wire`"]
fn a_chain_board_without_its_model_names_the_cause() {
    use nalgebra::{Matrix3, SVector};
    use ptvc_core::robot::{ChainJoint, SerialChain};
    use ptvc_sim_target::qemu::{default_firmware, QemuError, QemuOptions, Remote};
    let link = |x: f32| ChainJoint {
        rotation: Matrix3::identity(),
        translation: Vector3::new(x, 0.0, 0.0),
        axis: Vector3::z(),
        mass: 1.0,
        com: Vector3::new(0.1, 0.0, 0.0),
        inertia: Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.01)),
    };
    let chain = SerialChain::new(
        [link(0.0), link(0.2), link(0.2), link(0.2), link(0.2), link(0.2)],
        Matrix3::identity(),
        Vector3::new(0.1, 0.0, 0.0),
        Vector3::new(0.0, -9.81, 0.0),
    )
    .unwrap();
    let q = |s: f32| SVector::<f32, 6>::from_fn(|i, _| 0.1 * i as f32 + if i == 0 { s } else { 0.0 });
    let row = |s: f32, b: f32, a: f32| Row {
        s,
        b,
        a,
        f: q(s),
        df: SVector::<f32, 6>::from_fn(|i, _| if i == 0 { 1.0 } else { 0.0 }),
        ddf: SVector::zeros(),
        p: chain.tool_position(&q(s)),
        frame: NaturalFrame {
            tangent: Vector3::x(),
            normal: Vector3::y(),
            binormal: Vector3::z(),
            curvature: 0.0,
        },
    };
    let rows = [row(0.0, 0.0, 0.5), row(0.2, 0.2, -0.5), row(0.4, 0.0, 0.0)];
    let mut bytes = vec![0u8; table_bytes(3, 6, 4)];
    write_table(&mut bytes, chain.fingerprint(), &rows).unwrap();
    let table = Table::<f32, 6>::from_bytes(&bytes).unwrap();
    let cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0));
    let mut image = vec![0u8; SerialChain::<f32, 6>::IMAGE_BYTES];
    chain.write_image(&mut image).unwrap();
    let mut damaged = image.clone();
    damaged[40] ^= 1;
    let options = |model_image| QemuOptions {
        firmware: default_firmware("chain6", "f32"),
        defmt_log: None,
        corrupt_every: None,
        model_image,
    };
    for missing in [None, Some(damaged)] {
        match Remote::launch(&options(missing), &bytes, table, cfg) {
            Err(QemuError::Mismatch(why)) => assert!(why.contains("robot model"), "{why}"),
            Err(other) => panic!("wrong error: {other}"),
            Ok(_) => panic!("configured without a readable model"),
        }
    }
    let remote = Remote::launch(&options(Some(image)), &bytes, table, cfg);
    assert!(remote.is_ok(), "{:?}", remote.err().map(|e| e.to_string()));
}
