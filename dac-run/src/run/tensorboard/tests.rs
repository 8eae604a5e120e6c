//! The writer's unit tests: checksums, framing, the events' bytes, the tags.

use super::*;

#[test]
fn crc32c_has_its_check_value() {
    // The CRC-32C catalogue's check value, and RFC 3720's 32 zero bytes.
    assert_eq!(crc32c(b"123456789"), 0xE306_9283);
    assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
}

#[test]
fn the_mask_is_tensorflows() {
    // The tensorboard package's `masked_crc32c(b"123456789")`
    // (tensorboard.compat.tensorflow_stub.pywrap_tensorflow).
    assert_eq!(masked_crc32c(b"123456789"), 0xC78A_B0E5);
    assert_eq!(masked_crc32c(b""), 0xA282_EAD8, "CRC-32C of nothing is 0");
}

#[test]
fn a_record_is_length_crc_data_crc() {
    let mut out = Vec::new();
    frame(b"hello", &mut out);
    assert_eq!(out.len(), 8 + 4 + 5 + 4);
    assert_eq!(&out[..8], &5u64.to_le_bytes());
    assert_eq!(
        &out[8..12],
        &masked_crc32c(&5u64.to_le_bytes()).to_le_bytes()
    );
    assert_eq!(&out[12..17], b"hello");
    assert_eq!(&out[17..], &masked_crc32c(b"hello").to_le_bytes());
    frame(b"", &mut out);
    assert_eq!(records(&out).unwrap(), vec![&b"hello"[..], &b""[..]]);
    // A flipped byte anywhere is a checksum error.
    for i in 0..out.len() {
        let mut bad = out.clone();
        bad[i] ^= 1;
        assert!(records(&bad).is_err(), "byte {i}");
    }
    assert!(records(&out[..out.len() - 1]).is_err());
}

#[test]
fn events_have_tensorflows_wire_format() {
    // Hand-encoded per event.proto: wall_time (1, fixed64), step (2,
    // varint), file_version (3, length-delimited).
    let e = Event {
        wall_time: 1.5,
        step: 7,
        what: Some(event::What::FileVersion(FILE_VERSION.into())),
    };
    let mut want = vec![0x09];
    want.extend_from_slice(&1.5f64.to_le_bytes());
    want.extend_from_slice(&[0x10, 7, 0x1a, 13]);
    want.extend_from_slice(FILE_VERSION.as_bytes());
    assert_eq!(e.encode_to_vec(), want);
    // summary (5) { value (1) { tag (1), simple_value (2, fixed32) } }.
    let s = Event {
        wall_time: 0.0,
        step: 3,
        what: Some(event::What::Summary(Summary {
            value: vec![summary::Value {
                tag: "a/b".into(),
                value: Some(summary::value::Value::SimpleValue(0.25)),
            }],
        })),
    };
    let mut v = vec![0x0a, 3, b'a', b'/', b'b', 0x15];
    v.extend_from_slice(&0.25f32.to_le_bytes());
    let mut want = vec![0x10, 3, 0x2a, v.len() as u8 + 2, 0x0a, v.len() as u8];
    want.extend_from_slice(&v);
    assert_eq!(s.encode_to_vec(), want);
    // session_log (7) { status (1) = START }.
    let l = Event {
        wall_time: 0.0,
        step: 0,
        what: Some(event::What::SessionLog(SessionLog {
            status: SessionStatus::Start as i32,
            ..SessionLog::default()
        })),
    };
    assert_eq!(l.encode_to_vec(), vec![0x3a, 2, 0x08, 1]);
    for e in [e, s, l] {
        assert_eq!(Event::decode(&e.encode_to_vec()[..]).unwrap(), e);
    }
}

#[test]
fn a_writer_names_its_file_after_the_earlier_ones_and_reads_back() {
    let dir = std::env::temp_dir().join(format!("dac-tb-unit-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    let mut a = EventWriter::create(&dir).unwrap();
    a.scalars(5, &[("x", 1.0), ("y", -2.5)]).unwrap();
    a.scalars(6, &[]).unwrap();
    let mut b = EventWriter::create(&dir).unwrap();
    b.session_start(4).unwrap();
    assert_eq!(
        event_files(&dir).unwrap(),
        vec![a.path().to_path_buf(), b.path().to_path_buf()]
    );
    assert!(seconds_of(b.path()).unwrap() > seconds_of(a.path()).unwrap());
    let events = read_events(a.path()).unwrap();
    assert_eq!(events.len(), 2);
    assert_eq!(
        events[0].what,
        Some(event::What::FileVersion(FILE_VERSION.into()))
    );
    let Some(event::What::Summary(s)) = &events[1].what else {
        panic!("{:?}", events[1]);
    };
    assert_eq!(events[1].step, 5);
    let tags: Vec<(&str, Option<summary::value::Value>)> = s
        .value
        .iter()
        .map(|v| (v.tag.as_str(), v.value.clone()))
        .collect();
    use summary::value::Value::SimpleValue;
    assert_eq!(
        tags,
        vec![
            ("x", Some(SimpleValue(1.0))),
            ("y", Some(SimpleValue(-2.5)))
        ]
    );
    let events = read_events(b.path()).unwrap();
    assert_eq!(events[1].step, 4);
    assert!(matches!(
        &events[1].what,
        Some(event::What::SessionLog(l)) if l.status == SessionStatus::Start as i32
    ));
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_algorithms_metrics_map_to_their_tags() {
    use dac_core::{BroMetrics, DacMetrics, OptimisticStep, Temperature};
    let t = Temperature {
        entropy: -1.0,
        alpha: 0.2,
    };
    let step = OptimisticStep {
        loss: 5.0,
        tau: 6.0,
        kl: 7.0,
        kl_per_dim: vec![7.0],
    };
    let base = UpdateMetrics {
        critic_loss: 4.0,
        actor_loss: 2.0,
        q_mean: 3.0,
        q_spread: 0.5,
        own: AlgoMetrics::Deterministic,
    };
    let common = [
        ("losses/qf1_values", 3.0),
        ("losses/q_spread", 0.5),
        ("losses/actor_loss", 2.0),
    ];
    let soft = [("losses/alpha", 0.2), ("losses/entropy", -1.0)];
    let cases: Vec<(AlgoMetrics, Vec<(&str, f64)>)> = vec![
        (AlgoMetrics::Deterministic, vec![("losses/qf_loss", 2.0)]),
        (
            AlgoMetrics::Soft(t),
            [&[("losses/qf_loss", 2.0)][..], &soft].concat(),
        ),
        (
            AlgoMetrics::Dac(DacMetrics {
                temperature: t,
                beta_ub: 0.7,
                optimistic: Some(step.clone()),
            }),
            [
                &[("losses/qf_loss", 2.0)][..],
                &soft,
                &[
                    ("optimism/beta_ub", 0.7),
                    ("optimism/actor_loss", 5.0),
                    ("optimism/tau", 6.0),
                    ("optimism/kl", 7.0),
                ],
            ]
            .concat(),
        ),
        (
            AlgoMetrics::Dac(DacMetrics {
                temperature: t,
                beta_ub: 0.7,
                optimistic: None,
            }),
            [
                &[("losses/qf_loss", 2.0)][..],
                &soft,
                &[("optimism/beta_ub", 0.7)],
            ]
            .concat(),
        ),
        (
            AlgoMetrics::Bro(BroMetrics {
                temperature: t,
                beta_o: 0.9,
                optimistic: step,
            }),
            [
                &[("losses/quantile_loss", 4.0)][..],
                &soft,
                &[
                    ("optimism/beta_o", 0.9),
                    ("optimism/actor_loss", 5.0),
                    ("optimism/tau_kl", 6.0),
                    ("optimism/kl", 7.0),
                ],
            ]
            .concat(),
        ),
    ];
    let mut out = vec![("stale", 0.0)];
    for (own, want) in cases {
        let m = UpdateMetrics {
            own,
            ..base.clone()
        };
        update_scalars(&m, 2, &mut out);
        let mut got = out.clone();
        // The common ones follow the critic loss.
        let tail = got.split_off(1);
        let (c, rest) = tail.split_at(3);
        assert_eq!(c, common, "{:?}", m.own);
        got.extend_from_slice(rest);
        assert_eq!(got, want, "{:?}", m.own);
    }
}

#[test]
fn the_last_episode_end_is_the_last_rows_step() {
    let dir = std::env::temp_dir().join(format!("dac-tb-episodes-{}", std::process::id()));
    fs::create_dir_all(&dir).unwrap();
    let p = dir.join("episodes.csv");
    assert_eq!(last_episode_end(&p), 0, "no file");
    fs::write(&p, "step,return\n").unwrap();
    assert_eq!(last_episode_end(&p), 0, "no row");
    fs::write(&p, "step,return\n200,-1.5\n400,-2\n").unwrap();
    assert_eq!(last_episode_end(&p), 400);
    fs::remove_dir_all(&dir).unwrap();
}
