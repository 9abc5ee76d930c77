//! rosbag2 MCAP reading and writing through the library: round trips,
//! and damaged bags (truncated at many points, bits flipped) that must give
//! every message before the damage and then one clean error, never an
//! abort or a panic.

use frog_ros::bag::{BagReader, BagWriter};
use frog_ros::msg::{self, Header, LaserScan, PersonDetectionList, Time};

fn scan(i: usize, beams: usize) -> LaserScan {
    LaserScan {
        header: Header {
            stamp: Time::from_nanos(1_700_000_000_000_000_000 + i as u64 * 66_666_667),
            frame_id: "laser".into(),
        },
        angle_min: -std::f32::consts::FRAC_PI_2,
        angle_max: 1.566333,
        angle_increment: 0.004363323,
        range_min: 0.2,
        range_max: 10.0,
        ranges: (0..beams)
            .map(|b| ((i * 31 + b * 7) % 1000) as f32 / 100.0)
            .collect(),
        ..LaserScan::default()
    }
}

fn write_bag(path: &std::path::Path, n: usize) {
    let mut w = BagWriter::create(path).unwrap();
    for i in 0..n {
        let s = scan(i, 720);
        w.write("/scan", s.header.stamp.to_nanos(), &s).unwrap();
        if i % 3 == 0 {
            w.write(
                "/people",
                s.header.stamp.to_nanos(),
                &PersonDetectionList::default(),
            )
            .unwrap();
        }
    }
    w.finish().unwrap();
}

#[test]
fn bare_and_directory_bags_read_back_in_order() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["b.mcap", "bagdir"] {
        let path = dir.path().join(name);
        write_bag(&path, 300);
        let mut scans = 0;
        for m in BagReader::open(&path).unwrap() {
            let m = m.unwrap();
            if m.topic == "/scan" {
                let s: LaserScan = m.decode().unwrap();
                assert_eq!(s, scan(scans, 720));
                assert_eq!(m.log_time, s.header.stamp.to_nanos());
                scans += 1;
            } else {
                assert_eq!(m.schema, "upo_laser_people_msgs/msg/PersonDetectionList");
                assert!(
                    m.decode::<LaserScan>().is_err(),
                    "wrong type must not decode"
                );
            }
        }
        assert_eq!(scans, 300, "{name}");
    }
    let meta = std::fs::read_to_string(dir.path().join("bagdir/metadata.yaml")).unwrap();
    assert!(meta.contains("storage_identifier: mcap"));
    assert!(meta.contains("- \"bagdir_0.mcap\""), "{meta}");
    assert!(meta.contains("message_count: 400"));
}

/// Messages read before the first error, and whether an error came.
fn read_all(path: &std::path::Path) -> (Vec<Vec<u8>>, Option<String>) {
    let mut ok = Vec::new();
    let reader = match BagReader::open(path) {
        Ok(r) => r,
        Err(e) => return (ok, Some(e.to_string())),
    };
    for m in reader {
        match m {
            Ok(m) => ok.push(m.data),
            Err(e) => return (ok, Some(e.to_string())),
        }
    }
    (ok, None)
}

#[test]
fn truncated_bags_give_every_message_before_the_cut_then_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b.mcap");
    write_bag(&path, 2000);
    let bytes = std::fs::read(&path).unwrap();
    let (all, err) = read_all(&path);
    assert!(err.is_none(), "{err:?}");
    let cut_path = dir.path().join("cut.mcap");
    let mut last = 0;
    for k in 1..40 {
        let cut = bytes.len() * k / 40;
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let (got, err) = read_all(&cut_path);
        let err = err.unwrap_or_else(|| panic!("cut at {cut} of {} read cleanly", bytes.len()));
        assert!(err.contains("cut.mcap"), "{err}");
        assert!(got.len() <= all.len());
        assert_eq!(got[..], all[..got.len()], "a prefix, unchanged");
        assert!(got.len() >= last, "a longer file gives no fewer messages");
        last = got.len();
    }
    assert!(last > 0, "chunks before the cut are read");
}

#[test]
fn bit_flips_never_abort() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b.mcap");
    write_bag(&path, 600);
    let bytes = std::fs::read(&path).unwrap();
    let (all, _) = read_all(&path);
    let flipped = dir.path().join("flipped.mcap");
    let mut state = 0x9e3779b97f4a7c15u64;
    let mut errors = 0;
    for _ in 0..300 {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let at = (state % bytes.len() as u64) as usize;
        let mut b = bytes.clone();
        b[at] ^= 1 << (state >> 61);
        std::fs::write(&flipped, &b).unwrap();
        let (got, err) = read_all(&flipped);
        errors += usize::from(err.is_some());
        // Whatever was read decodes or fails cleanly; nothing aborts.
        for data in &got {
            let _ = msg::decode::<LaserScan>(data);
        }
        // CRCs catch flips inside chunks: what is read is never altered,
        // always a prefix of the messages.
        assert!(got.len() <= all.len());
        assert_eq!(
            got[..],
            all[..got.len()],
            "flip at byte {at} altered a message"
        );
    }
    assert!(
        errors > 150,
        "most flips must be detected ({errors} of 300)"
    );
}

#[test]
fn unfinished_writers_leave_nothing_and_keep_the_old_bag() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b.mcap");
    write_bag(&path, 10);
    let before = std::fs::read(&path).unwrap();
    {
        let mut w = BagWriter::create(&path).unwrap();
        let s = scan(0, 5);
        w.write("/scan", 1, &s).unwrap();
        // Dropped without finish.
    }
    assert_eq!(std::fs::read(&path).unwrap(), before);
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    // A type clash on one topic is an error, not a silent mix.
    let mut w = BagWriter::create(&dir.path().join("c.mcap")).unwrap();
    w.write("/x", 1, &scan(0, 5)).unwrap();
    assert!(w.write("/x", 2, &PersonDetectionList::default()).is_err());
}

/// A stamp whose nanosec is a second or more is no builtin_interfaces/Time:
/// bag2h5 refuses it naming the message, rather than storing a timestamp a
/// second or more late; nothing is written.
#[test]
fn bag2h5_refuses_nanoseconds_beyond_a_second() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("b.mcap");
    let mut w = BagWriter::create(&bag).unwrap();
    for i in 0..3 {
        let mut s = scan(i, 720);
        if i == 2 {
            s.header.stamp.nanosec = 1_000_000_000;
        }
        w.write("/scan", 1_700_000_000_000_000_000 + i as u64, &s)
            .unwrap();
    }
    w.finish().unwrap();
    let out = dir.path().join("d.h5");
    let err = frog_ros::tools::run_bag2h5(&bag, None, &out, |_| {}).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("b.mcap")
            && text.contains("message 2")
            && text.contains("nanosec is 1000000000"),
        "{text}"
    );
    assert!(!out.exists());
    // The largest valid value is accepted.
    let mut w = BagWriter::create(&bag).unwrap();
    let mut s = scan(0, 720);
    s.header.stamp.nanosec = 999_999_999;
    w.write("/scan", 1, &s).unwrap();
    w.finish().unwrap();
    assert_eq!(
        frog_ros::tools::run_bag2h5(&bag, None, &out, |_| {}).unwrap(),
        1
    );
}

/// bag2h5 records a scan's range limits as the node reads them: each bound
/// on its own, an empty interval (`range_max <= range_min`) as none, so
/// that `detect` on the file applies what `replay` applies.
#[test]
fn bag2h5_records_the_limits_the_node_applies() {
    let dir = tempfile::tempdir().unwrap();
    for (min, max, near, far) in [
        (0.2f32, 10.0f32, 0.2f32 as f64, 10.0),
        (0.5, f32::INFINITY, 0.5f32 as f64, 100.0),
        (f32::NAN, 8.0, 0.0, 8.0),
        (-1.0, 8.0, 0.0, 8.0),
        // Empty: the node ignores both bounds (it was near 5, far 100).
        (5.0, 3.0, 0.0, 100.0),
        (f32::NAN, f32::NAN, 0.0, 100.0),
        // Drivers' "no limit" as the largest float: no limit.
        (0.3, f32::MAX, 0.3f32 as f64, 100.0),
    ] {
        let bag = dir.path().join("b.mcap");
        let mut w = BagWriter::create(&bag).unwrap();
        let mut s = scan(0, 720);
        (s.range_min, s.range_max) = (min, max);
        w.write("/scan", 1, &s).unwrap();
        w.finish().unwrap();
        let out = dir.path().join("d.h5");
        assert_eq!(
            frog_ros::tools::run_bag2h5(&bag, None, &out, |_| {}).unwrap(),
            1
        );
        let g = frog_eval::io::dataset::recorded_geometry(&out, 720)
            .unwrap()
            .expect("a geometry");
        assert_eq!((g.near(), g.far()), (near, far), "range {min}-{max}");
    }
    // Limits no dataset can record, and limits that change within the bag
    // (the dataset would read every scan with the first one's): refused,
    // naming the message, and nothing written.
    let bag = dir.path().join("b.mcap");
    let out = dir.path().join("refused.h5");
    let mut w = BagWriter::create(&bag).unwrap();
    let mut s = scan(0, 720);
    (s.range_min, s.range_max) = (150.0, f32::INFINITY);
    w.write("/scan", 1, &s).unwrap();
    w.finish().unwrap();
    let text = frog_ros::tools::run_bag2h5(&bag, None, &out, |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        text.contains("message 0") && text.contains("range_min 150"),
        "{text}"
    );
    let mut w = BagWriter::create(&bag).unwrap();
    for (i, max) in [10.0, 10.0, 8.0].into_iter().enumerate() {
        let mut s = scan(i, 720);
        s.range_max = max;
        w.write("/scan", 1 + i as u64, &s).unwrap();
    }
    w.finish().unwrap();
    let text = frog_ros::tools::run_bag2h5(&bag, None, &out, |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        text.contains("message 2") && text.contains("range_max 8") && text.contains("one pair"),
        "{text}"
    );
    assert!(!out.exists());
    // Limits that read the same (no limit, as inf or as FLT_MAX) do not.
    let mut w = BagWriter::create(&bag).unwrap();
    for (i, max) in [f32::INFINITY, f32::MAX].into_iter().enumerate() {
        let mut s = scan(i, 720);
        s.range_max = max;
        w.write("/scan", 1 + i as u64, &s).unwrap();
    }
    w.finish().unwrap();
    assert_eq!(
        frog_ros::tools::run_bag2h5(&bag, None, &out, |_| {}).unwrap(),
        2
    );
}

/// Files `frog-ros` does not write itself: no chunks (records at the top
/// level), lz4 chunks, a channel without a schema (id 0). Every message
/// reads back with its topic, schema name (empty without one) and bytes.
#[test]
fn unchunked_lz4_and_schemaless_files_read_back() {
    use std::collections::BTreeMap;
    let dir = tempfile::tempdir().unwrap();
    for (name, options) in [
        ("plain.mcap", mcap::WriteOptions::new().use_chunks(false)),
        (
            "lz4.mcap",
            mcap::WriteOptions::new().compression(Some(mcap::Compression::Lz4)),
        ),
    ] {
        let path = dir.path().join(name);
        let mut w = options
            .create(std::io::BufWriter::new(
                std::fs::File::create(&path).unwrap(),
            ))
            .unwrap();
        let schema = w
            .add_schema("sensor_msgs/msg/LaserScan", "ros2msg", b"float32[] ranges")
            .unwrap();
        let typed = w
            .add_channel(schema, "/scan", "cdr", &BTreeMap::new())
            .unwrap();
        let bare = w.add_channel(0, "/raw", "json", &BTreeMap::new()).unwrap();
        for i in 0..6u32 {
            let channel_id = if i % 2 == 0 { typed } else { bare };
            let header = mcap::records::MessageHeader {
                channel_id,
                sequence: i,
                log_time: 1_000 + u64::from(i),
                publish_time: 2_000 + u64::from(i),
            };
            w.write_to_known_channel(&header, &[i as u8; 5]).unwrap();
        }
        w.finish().unwrap();
        drop(w);
        let got: Vec<_> = BagReader::open(&path)
            .unwrap()
            .map(|m| m.unwrap())
            .map(|m| {
                (
                    m.topic,
                    m.schema,
                    m.message_encoding,
                    m.log_time,
                    m.publish_time,
                    m.data,
                )
            })
            .collect();
        assert_eq!(got.len(), 6, "{name}");
        for (i, (topic, schema, encoding, log, publish, data)) in got.into_iter().enumerate() {
            let i = i as u64;
            if i % 2 == 0 {
                assert_eq!(
                    (topic.as_str(), schema.as_str(), encoding.as_str()),
                    ("/scan", "sensor_msgs/msg/LaserScan", "cdr")
                );
            } else {
                assert_eq!(
                    (topic.as_str(), schema.as_str(), encoding.as_str()),
                    ("/raw", "", "json")
                );
            }
            assert_eq!(
                (log, publish, data),
                (1_000 + i, 2_000 + i, vec![i as u8; 5]),
                "{name}"
            );
        }
    }
}

/// An uncompressed chunk whose inner record overruns the chunk's claimed
/// size: mcap 0.26's linear reader subtracts without a check (a panic with
/// overflow checks on, as in tests and fuzzing). One clean error.
#[test]
fn a_chunk_overrun_by_its_record_is_an_error() {
    let mut file = Vec::new();
    file.extend_from_slice(b"\x89MCAP0\r\n");
    let mut body = Vec::new();
    body.extend_from_slice(&0u64.to_le_bytes()); // message start time
    body.extend_from_slice(&0u64.to_le_bytes()); // message end time
    body.extend_from_slice(&9u64.to_le_bytes()); // uncompressed size
    body.extend_from_slice(&0u32.to_le_bytes()); // uncompressed crc: none
    body.extend_from_slice(&0u32.to_le_bytes()); // compression: ""
    body.extend_from_slice(&1u64.to_le_bytes()); // records: 1 byte claimed ...
    body.push(0x05); // ... but a whole record header follows
    body.extend_from_slice(&0u64.to_le_bytes());
    file.push(0x06);
    file.extend_from_slice(&(body.len() as u64).to_le_bytes());
    file.extend_from_slice(&body);
    file.extend_from_slice(b"\x89MCAP0\r\n");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("overrun.mcap");
    std::fs::write(&path, &file).unwrap();
    let items: Vec<_> = BagReader::open(&path).unwrap().collect();
    assert!(items.len() <= 1, "{} items", items.len());
    if let Some(item) = items.first() {
        assert!(item.is_err());
    }
}
