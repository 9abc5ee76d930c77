//! CDR, the bytes of every message the node receives and every bag record:
//! any scan survives encode -> decode bit for bit (NaN payloads included),
//! and no byte string makes the decoder panic or allocate what its length
//! fields claim rather than what the bytes hold.

use frog_ros::msg::{self, Header, LaserScan, PersonDetection, PersonDetectionList, Point, Time};
use proptest::prelude::*;

fn any_f32_bits() -> impl Strategy<Value = f32> {
    any::<u32>().prop_map(f32::from_bits)
}

fn any_scan() -> impl Strategy<Value = LaserScan> {
    (
        (any::<i32>(), any::<u32>(), "[a-z_/]{0,20}"),
        proptest::collection::vec(any_f32_bits(), 7),
        proptest::collection::vec(any_f32_bits(), 0..800),
        proptest::collection::vec(any_f32_bits(), 0..50),
    )
        .prop_map(
            |((sec, nanosec, frame), f, ranges, intensities)| LaserScan {
                header: Header {
                    stamp: Time { sec, nanosec },
                    frame_id: frame,
                },
                angle_min: f[0],
                angle_max: f[1],
                angle_increment: f[2],
                time_increment: f[3],
                scan_time: f[4],
                range_min: f[5],
                range_max: f[6],
                ranges,
                intensities,
            },
        )
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn laser_scans_round_trip_bit_for_bit(scan in any_scan()) {
        let bytes = msg::encode(&scan);
        let back: LaserScan = msg::decode(&bytes).unwrap();
        prop_assert_eq!(&back.header, &scan.header);
        prop_assert_eq!(bits(&back.ranges), bits(&scan.ranges));
        prop_assert_eq!(bits(&back.intensities), bits(&scan.intensities));
        prop_assert_eq!(back.angle_increment.to_bits(), scan.angle_increment.to_bits());
        prop_assert_eq!(msg::encode(&back), bytes);
    }

    #[test]
    fn every_truncation_of_a_scan_is_an_error(scan in any_scan(), cut in 0.0f64..1.0) {
        let bytes = msg::encode(&scan);
        let at = ((bytes.len() as f64) * cut) as usize;
        // A LaserScan ends with its intensities' length or a float: every
        // cut loses part of a field.
        if at < bytes.len() {
            prop_assert!(msg::decode::<LaserScan>(&bytes[..at]).is_err());
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(big_endian in any::<bool>(), body in proptest::collection::vec(any::<u8>(), 0..600)) {
        // A valid encapsulation header, so the bytes reach the decoder.
        let mut data = vec![0, u8::from(!big_endian), 0, 0];
        data.extend_from_slice(&body);
        let _ = msg::decode::<LaserScan>(&data);
        let _ = msg::decode::<PersonDetectionList>(&data);
        let _ = msg::decode::<msg::MarkerArray>(&data);
        let _ = msg::decode::<msg::PoseArray>(&data);
    }

    #[test]
    fn damaged_scans_decode_or_fail_cleanly(scan in any_scan(), at in any::<usize>(), byte in any::<u8>()) {
        let mut bytes = msg::encode(&scan);
        let at = at % bytes.len();
        bytes[at] = byte;
        if let Ok(back) = msg::decode::<LaserScan>(&bytes) {
            // Whatever decoded is a message our encoder reproduces.
            prop_assert_eq!(msg::decode::<LaserScan>(&msg::encode(&back)).map(|b| msg::encode(&b)).unwrap(), msg::encode(&back));
        }
    }
}

#[test]
fn a_length_claiming_far_more_than_the_bytes_is_refused() {
    // header (stamp 8, empty frame: length 4 + NUL, padded) then seven
    // floats, then the ranges' length: every huge claim must fail on the
    // missing bytes, not on an allocation.
    let scan = LaserScan::default();
    let bytes = msg::encode(&scan);
    let ranges_len_at = bytes.len() - 8; // ranges len, intensities len
    for claim in [1u32 << 20, 1 << 26, 1 << 30, u32::MAX] {
        let mut b = bytes.clone();
        b[ranges_len_at..ranges_len_at + 4].copy_from_slice(&claim.to_le_bytes());
        assert!(msg::decode::<LaserScan>(&b).is_err(), "claim {claim}");
    }
    let list = PersonDetectionList {
        header: Header::default(),
        detections: vec![PersonDetection {
            kind: 0,
            score: 0.5,
            position: Point {
                x: 1.0,
                y: 2.0,
                z: 0.0,
            },
        }],
    };
    let mut b = msg::encode(&list);
    // Encapsulation 4, stamp 8, frame length 4 + NUL padded to 16: the
    // detections' length is at 20.
    let at = 4 + 16;
    assert_eq!(&b[at..at + 4], &1u32.to_le_bytes());
    b[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(msg::decode::<PersonDetectionList>(&b).is_err());
}
