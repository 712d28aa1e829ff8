//! Tests of the simulated Zaber device against the manual's behaviour.

use super::*;
use crate::stage::zaber::codec::{Message, decode_message};

fn ask(d: &mut ZaberDevice, line: &str, now: f64) -> Reply {
    let out = d.handle_line(line, now);
    assert_eq!(out.len(), 1, "{line}: {out:?}");
    match decode_message(&out[0]).expect("valid reply") {
        Message::Reply(r) => r,
        m => panic!("{m:?}"),
    }
}

#[test]
fn starts_without_reference_and_refuses_moves() {
    let mut d = ZaberDevice::new(ZaberSimParams::default());
    let r = ask(&mut d, "/1 1 get pos", 0.0);
    assert_eq!(r.warning, "WR");
    let r = ask(&mut d, "/1 1 05 move abs 100", 0.0);
    assert_eq!(
        (r.flag, r.data.as_str(), r.id),
        (ReplyFlag::Rejected, "BADDATA", Some(5))
    );
}

#[test]
fn homes_then_moves_over_time() {
    let mut d = ZaberDevice::new(ZaberSimParams::default());
    let r = ask(&mut d, "/1 1 home", 0.0);
    assert_eq!((r.flag, r.status), (ReplyFlag::Ok, AxisStatus::Busy));
    let r = ask(&mut d, "/1 1", 100.0);
    assert_eq!((r.status, r.warning.as_str()), (AxisStatus::Idle, "--"));
    assert_eq!(ask(&mut d, "/1 1 get pos", 100.0).data, "0");
    let r = ask(&mut d, "/1 1 move abs 42667", 100.0);
    assert_eq!(r.status, AxisStatus::Busy);
    let mid: i64 = ask(&mut d, "/1 1 get pos", 100.05).data.parse().unwrap();
    assert!(mid > 0 && mid < 42667, "{mid}");
    assert_eq!(ask(&mut d, "/1 1 get pos", 110.0).data, "42667");
    assert!((d.true_deg(1, 110.0) - 42667.0 / d.params().units_per_deg()).abs() < 1e-9);
}

#[test]
fn rejects_as_the_manual_lists() {
    let mut d = ZaberDevice::new(ZaberSimParams::default());
    assert_eq!(ask(&mut d, "/1 1 bogus", 0.0).data, "BADCOMMAND");
    assert_eq!(ask(&mut d, "/1 3 get pos", 0.0).data, "BADAXIS");
    assert_eq!(
        ask(&mut d, "/1 1 get system.serial", 0.0).data,
        "DEVICEONLY"
    );
    assert_eq!(ask(&mut d, "/1 0 get system.serial", 0.0).data, "123456");
    ask(&mut d, "/1 1 home", 0.0);
    assert_eq!(ask(&mut d, "/1 1 move abs x", 50.0).data, "BADDATA");
    assert_eq!(ask(&mut d, "/1 1 move abs 999999999", 50.0).data, "BADDATA");
    // Another device's command and a wrong checksum get no reply.
    assert!(d.handle_line("/2 1 get pos\n", 50.0).is_empty());
    assert!(d.handle_line("/1 1 get pos:00\n", 50.0).is_empty());
}

#[test]
fn stop_decelerates_and_flags_the_interruption() {
    let mut d = ZaberDevice::new(ZaberSimParams::default());
    ask(&mut d, "/1 1 home", 0.0);
    ask(&mut d, "/1 1 move abs 150000", 50.0);
    let r = ask(&mut d, "/1 1 stop", 50.5);
    assert_eq!(r.warning, "NI");
    let r = ask(&mut d, "/1 1", 60.0);
    assert_eq!(r.status, AxisStatus::Idle);
    let p: i64 = ask(&mut d, "/1 1 get pos", 60.0).data.parse().unwrap();
    assert!(p > 0 && p < 150_000, "{p}");
    ask(&mut d, "/1 1 move abs 0", 60.0);
    assert_eq!(ask(&mut d, "/1 1 estop", 60.01).status, AxisStatus::Idle);
}
