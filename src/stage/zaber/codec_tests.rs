//! Unit tests of the Zaber ASCII codec against message shapes from the ASCII Protocol
//! Manual (firmware 6.06 and up; firmware-protocol/vendors/zaber-ascii.md).

use super::*;

fn reply(line: &str) -> Reply {
    match decode_message(line).expect("valid") {
        Message::Reply(r) => r,
        m => panic!("not a reply: {m:?}"),
    }
}

#[test]
fn checksum_makes_the_line_sum_to_zero() {
    // Manual, "Checksumming": body bytes plus the checksum sum to 0 modulo 256.
    for body in ["1 0 get pos", "01 1 OK IDLE -- 0", "1 1 12 move abs 2000"] {
        let c = checksum(body.as_bytes());
        let total = body.bytes().fold(c, |s, b| s.wrapping_add(b));
        assert_eq!(total, 0, "{body}");
    }
    // Worked by hand: "1 0 get pos" sums to 0x353 → 0x53 → checksum 0xAD.
    assert_eq!(checksum(b"1 0 get pos"), 0xAD);
}

#[test]
fn commands_encode_with_id_and_checksum() {
    let r = Request {
        device: 1,
        axis: 1,
        id: Some(7),
        command: "move abs 2000".into(),
    };
    let line = r.encode(true);
    assert!(line.starts_with("/1 1 07 move abs 2000:"), "{line}");
    assert!(line.ends_with('\n'));
    assert_eq!(Request::decode(&line).unwrap(), r);
    let plain = Request {
        id: None,
        command: "get pos".into(),
        ..r.clone()
    };
    assert_eq!(plain.encode(false), "/1 1 get pos\n");
}

#[test]
fn commands_decode_with_optional_fields() {
    // Manual, "Command format": `/`, `/1`, `/1 1` and `/get pos` are all valid.
    let d = Request::decode("/\r\n").unwrap();
    assert_eq!(
        (d.device, d.axis, d.id, d.command.as_str()),
        (0, 0, None, "")
    );
    let d = Request::decode("/get pos\n").unwrap();
    assert_eq!((d.device, d.command.as_str()), (0, "get pos"));
    let d = Request::decode("/2 home").unwrap();
    assert_eq!((d.device, d.axis, d.command.as_str()), (2, 0, "home"));
    assert!(matches!(
        Request::decode("/1 1 get pos:00"),
        Err(ZaberCodecError::Checksum(_))
    ));
    assert!(matches!(
        Request::decode("get pos"),
        Err(ZaberCodecError::Marker(_))
    ));
}

#[test]
fn replies_decode_as_in_the_manual() {
    // Manual, "Reply format": `@01 0 OK IDLE -- 0`.
    let r = reply("@01 0 OK IDLE -- 0\r\n");
    assert_eq!((r.device, r.axis, r.id), (1, 0, None));
    assert_eq!((r.flag, r.status), (ReplyFlag::Ok, AxisStatus::Idle));
    assert_eq!((r.warning.as_str(), r.data.as_str()), ("--", "0"));
    // A rejection: `@01 0 RJ IDLE -- BADCOMMAND`.
    let r = reply("@01 0 RJ IDLE -- BADCOMMAND");
    assert_eq!(
        (r.flag, r.data.as_str()),
        (ReplyFlag::Rejected, "BADCOMMAND")
    );
    // Busy, not homed, with a message id.
    let r = reply("@01 1 42 OK BUSY WR 0");
    assert_eq!(
        (r.id, r.status, r.warning.as_str()),
        (Some(42), AxisStatus::Busy, "WR")
    );
    let f = reply("@01 1 OK IDLE FS 0");
    assert!(f.is_fault());
}

#[test]
fn replies_round_trip_with_checksums() {
    let r = Reply {
        device: 1,
        axis: 1,
        id: Some(3),
        flag: ReplyFlag::Ok,
        status: AxisStatus::Idle,
        warning: "--".into(),
        data: "-1234".into(),
    };
    let line = encode_reply(&r, true);
    assert!(line.starts_with("@01 1 03 OK IDLE -- -1234:") && line.ends_with("\r\n"));
    assert_eq!(reply(&line), r);
    let mut bad = line.clone().into_bytes();
    bad[12] = b'5';
    let bad = String::from_utf8(bad).unwrap();
    assert!(matches!(
        decode_message(&bad),
        Err(ZaberCodecError::Checksum(_))
    ));
}

#[test]
fn info_and_alerts_are_not_replies() {
    assert_eq!(
        decode_message("#01 0 COMMAND USAGE").unwrap(),
        Message::Info("01 0 COMMAND USAGE".into())
    );
    let a = encode_alert(1, 1, AxisStatus::Idle, "--");
    assert_eq!(
        decode_message(&a).unwrap(),
        Message::Alert("01 1 IDLE --".into())
    );
    for bad in [
        "@01 1 OK",
        "@01 1 OK IDLE",
        "@01 1 OK IDLE -- ",
        "@x 1 OK IDLE -- 0",
    ] {
        assert!(decode_message(bad).is_err(), "{bad}");
    }
}
