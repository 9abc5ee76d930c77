//! The scene simulator: deterministic per seed, FROG-format layout, every
//! annotation satisfies its rule, range noise has the configured spread,
//! and any scanner geometry works (FROG, DROW, 360-degree, rotated).

use frog_core::sim::{simulate, SimConfig};
use frog_core::ScanGeometry;
use std::f64::consts::{PI, TAU};

fn geometries() -> Vec<ScanGeometry> {
    vec![
        ScanGeometry::frog(),
        ScanGeometry::drow(),
        ScanGeometry::from_laser_scan(0.0, (TAU / 360.0) as f32, 360, 0.12, 8.0, 0.4).unwrap(),
        ScanGeometry::new(270 * 4, PI / 2.0, 0.25f64.to_radians(), 0.05, 25.0, 0.4).unwrap(),
    ]
}

#[test]
fn same_seed_same_bits_other_seed_other_scans() {
    let config = SimConfig::new(ScanGeometry::frog());
    let a = simulate(&config, 120, 7);
    let b = simulate(&config, 120, 7);
    let bits =
        |d: &frog_core::sim::SimData| d.scans.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(format!("{:?}", a.circles), format!("{:?}", b.circles));
    assert_ne!(bits(&a), bits(&simulate(&config, 120, 8)));
}

#[test]
fn layout_and_annotation_rules_hold_on_every_geometry() {
    // Also with touching legs: the circle still bounds both legs and
    // enough beams still end on them.
    // (Seeds: 100 + k for the plain scenes as before, 200 + k touching.)
    let configs = geometries().into_iter().enumerate().flat_map(|(k, g)| {
        [
            (SimConfig::new(g), 100 + k as u64),
            (
                SimConfig {
                    touching_legs: 0.5,
                    ..SimConfig::new(g)
                },
                200 + k as u64,
            ),
            (
                SimConfig {
                    blob_people: 0.5,
                    touching_legs: 0.3,
                    ..SimConfig::new(g)
                },
                300 + k as u64,
            ),
        ]
    });
    for (config, seed) in configs {
        let g = config.geometry;
        let n = 300;
        let d = simulate(&config, n, seed);
        let w = g.num_beams();
        assert_eq!((d.scans.len(), d.num_beams), (n * w, w));
        assert_eq!(
            (
                d.timestamps.len(),
                d.circle_idx.len(),
                d.circle_num.len(),
                d.split.len()
            ),
            (n, n, n, n)
        );
        assert!(d.timestamps.windows(2).all(|t| t[1] > t[0]));
        assert!(d.split.iter().all(|&s| s <= 1));
        let mut next = 0u32;
        for s in 0..n {
            assert_eq!(d.circle_idx[s], next, "rows in scan order");
            next += d.circle_num[s];
        }
        assert_eq!(next as usize, d.circles.len());
        assert_eq!(d.legs.len(), d.circles.len());
        // Some people are annotated (scenes vary: walls occlude, some are empty).
        assert!(
            d.circles.len() > 10,
            "{g:?}: only {} people annotated",
            d.circles.len()
        );
        for s in 0..n {
            let ranges = &d.scans[s * w..(s + 1) * w];
            let rows =
                &d.circles[d.circle_idx[s] as usize..(d.circle_idx[s] + d.circle_num[s]) as usize];
            for c in rows {
                let [x, y, r, dist, angle, half] = c.map(|v| v as f64);
                assert!((x.hypot(y) - dist).abs() < 1e-4 && (y.atan2(x) - angle).abs() < 1e-5);
                assert!((r.atan2(dist) - half).abs() < 1e-6);
                assert!(
                    dist >= g.near() && dist < g.far() + 1e-4,
                    "centre at {dist} m"
                );
                let rel = (angle - g.angle_min()).rem_euclid(TAU);
                assert!(
                    rel < g.fov() + 1e-6 || g.fov() >= TAU - 1e-6,
                    "outside the field of view"
                );
                assert!((0.05..0.6).contains(&r), "radius {r}");
                // The circle is made from both legs: centred between them,
                // bounding each whole leg.
                let row = (c.as_ptr() as usize - d.circles.as_ptr() as usize)
                    / std::mem::size_of::<[f32; 6]>();
                let [x0, y0, x1, y1, leg_r] = d.legs[row].map(|v| v as f64);
                assert!((x - (x0 + x1) / 2.0).abs() < 1e-5 && (y - (y0 + y1) / 2.0).abs() < 1e-5);
                for (lx, ly) in [(x0, y0), (x1, y1)] {
                    assert!(
                        (lx - x).hypot(ly - y) + leg_r <= r + 1e-5,
                        "a leg sticks out of its circle"
                    );
                }
                assert!(
                    ((x0 - x1).hypot(y0 - y1) / 2.0 + leg_r - r).abs() < 1e-5,
                    "the tightest such circle"
                );
                // Enough beams end on the legs themselves (within the noise).
                let sigma = config.noise_constant.1 + config.noise_proportional.1 * dist;
                let on = ranges
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| v.is_finite())
                    .filter(|&(i, &v)| {
                        let a = g.beam_angle(i);
                        let (px, py) = (v as f64 * a.cos(), v as f64 * a.sin());
                        [(x0, y0), (x1, y1)]
                            .iter()
                            .any(|&(lx, ly)| (px - lx).hypot(py - ly) <= leg_r + 4.0 * sigma + 1e-3)
                    })
                    .count();
                assert!(on >= config.min_beams, "{on} beams on an annotated person");
            }
        }
    }
}

#[test]
fn touching_legs_touch_for_their_share_and_others_keep_a_gap() {
    // Standing people (no swing): the gap between the legs' outlines is
    // the stance less two radii.
    let g = ScanGeometry::frog();
    for share in [0.0, 0.3, 1.0] {
        let config = SimConfig {
            touching_legs: share,
            standing: 1.0,
            ..SimConfig::new(g)
        };
        let d = simulate(&config, 2000, 4242);
        let gaps: Vec<f64> = d
            .legs
            .iter()
            .map(|l| {
                let [x0, y0, x1, y1, r] = l.map(|v| v as f64);
                (x0 - x1).hypot(y0 - y1) - 2.0 * r
            })
            .collect();
        assert!(gaps.len() > 300, "{} people annotated", gaps.len());
        let touching = gaps.iter().filter(|&&gap| gap < 0.02 - 1e-5).count();
        for &gap in &gaps {
            // Touching: 2 cm overlap to 1 cm apart; otherwise at least 2 cm.
            assert!(gap >= -0.02 - 1e-5, "legs overlap by {} m", -gap);
            assert!(gap >= 0.02 - 1e-5 || gap <= 0.01 + 1e-5, "gap {gap}");
        }
        let seen = touching as f64 / gaps.len() as f64;
        // (Touching legs are annotated a little less often: fewer beams
        // end on a narrower pair.)
        assert!(
            (seen - share).abs() < 0.08,
            "share {share}: {seen} of the annotated people touch"
        );
    }
    // (That a share of 0 draws the scenes of earlier releases, nothing
    // extra from the generator, is what the pinned hash below checks.)
}

#[test]
fn blob_people_are_one_circle_for_their_share() {
    // A blob is both "legs" at the centre with a radius from BLOB_RADIUS,
    // annotated at its centre with its own radius; the others keep legs.
    let g = ScanGeometry::frog();
    for share in [0.0, 0.4, 1.0] {
        let config = SimConfig {
            blob_people: share,
            ..SimConfig::new(g)
        };
        let d = simulate(&config, 2000, 4343);
        assert!(d.legs.len() > 300, "{} people annotated", d.legs.len());
        let mut blobs = 0;
        for (legs, circle) in d.legs.iter().zip(&d.circles) {
            let [x0, y0, x1, y1, r] = *legs;
            if x0 == x1 && y0 == y1 {
                blobs += 1;
                let r = r as f64;
                assert!(
                    (frog_core::sim::BLOB_RADIUS.0 - 1e-6..=frog_core::sim::BLOB_RADIUS.1 + 1e-6)
                        .contains(&r),
                    "blob radius {r}"
                );
                assert_eq!((circle[0], circle[1], circle[2]), (x0, y0, legs[4]));
            } else {
                // Legs: apart by at least 2 cm (no touching legs here).
                assert!((x0 - x1).hypot(y0 - y1) - 2.0 * r >= 0.02 - 1e-4);
            }
        }
        let seen = blobs as f64 / d.legs.len() as f64;
        // (Within 0.1: a blob and a pair of legs are not annotated
        // equally often, and the crowds differ from share to share.)
        assert!(
            (seen - share).abs() < 0.1,
            "share {share}: {seen} of the annotated people are blobs"
        );
    }
}

#[test]
fn range_noise_has_the_configured_spread() {
    let quiet = quiet(ScanGeometry::frog());
    let sigma = 0.03;
    let noisy = SimConfig {
        noise_constant: (sigma, sigma),
        ..quiet.clone()
    };
    let (a, b) = (simulate(&quiet, 60, 3), simulate(&noisy, 60, 3));
    // Same draws, only the noise term differs: the residual is the noise.
    let residual: Vec<f64> = a
        .scans
        .iter()
        .zip(&b.scans)
        .filter(|(x, _)| x.is_finite() && **x > 0.5)
        .map(|(x, y)| *y as f64 - *x as f64)
        .collect();
    assert!(residual.len() > 10_000);
    let mean = residual.iter().sum::<f64>() / residual.len() as f64;
    let std =
        (residual.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / residual.len() as f64).sqrt();
    assert!(mean.abs() < 0.002, "mean {mean}");
    assert!(
        (std - sigma).abs() < 0.05 * sigma,
        "std {std} for sigma {sigma}"
    );
    // Without dropouts and NaN beams, no NaN; +inf only where nothing is hit.
    assert!(a.scans.iter().all(|v| !v.is_nan()));
    // Dropouts and NaN beams appear at about their rates.
    let holes = SimConfig {
        dropout: (0.05, 0.05),
        nan_beams: (0.02, 0.02),
        ..quiet
    };
    let h = simulate(&holes, 60, 3);
    let nan = h.scans.iter().filter(|v| v.is_nan()).count() as f64 / h.scans.len() as f64;
    assert!((nan - 0.02).abs() < 0.004, "NaN share {nan}");
    let extra_inf = h
        .scans
        .iter()
        .zip(&a.scans)
        .filter(|(x, y)| x.is_infinite() && y.is_finite())
        .count() as f64
        / a.scans.iter().filter(|v| v.is_finite()).count() as f64;
    assert!(
        (extra_inf - 0.05 * 0.98).abs() < 0.01,
        "dropout share {extra_inf}"
    );
}

#[test]
fn a_standing_sensor_sees_a_still_world_a_driving_one_does_not() {
    let still = SimConfig {
        people: (0, 0),
        noise_constant: (0.0, 0.0),
        noise_proportional: (0.0, 0.0),
        dropout: (0.0, 0.0),
        nan_beams: (0.0, 0.0),
        mixed_pixel: (0.0, 0.0),
        moving_sensor: 0.0,
        scene_length: 10,
        ..SimConfig::new(ScanGeometry::frog())
    };
    let w = 720;
    let d = simulate(&still, 10, 2);
    let bits = |s: usize| {
        d.scans[s * w..(s + 1) * w]
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    };
    assert!(
        (1..10).all(|s| bits(s) == bits(0)),
        "a still world from a standing sensor"
    );
    let driving = SimConfig {
        moving_sensor: 1.0,
        sensor_speed: (1.0, 1.0),
        ..still
    };
    let d = simulate(&driving, 10, 2);
    let first: Vec<f32> = d.scans[..w].to_vec();
    let last: Vec<f32> = d.scans[9 * w..].to_vec();
    let moved = first
        .iter()
        .zip(&last)
        .filter(|(a, b)| a.is_finite() && b.is_finite() && (*a - *b).abs() > 0.05)
        .count();
    assert!(moved > 50, "only {moved} beams changed while driving 0.6 m");
}

/// Two runs with the same seed whose configs differ only in the sensor
/// model draw the same scenes (every draw happens either way), so their
/// difference isolates one effect.
fn quiet(g: ScanGeometry) -> SimConfig {
    SimConfig {
        noise_constant: (0.0, 0.0),
        noise_proportional: (0.0, 0.0),
        dropout: (0.0, 0.0),
        nan_beams: (0.0, 0.0),
        mixed_pixel: (0.0, 0.0),
        ..SimConfig::new(g)
    }
}

#[test]
fn proportional_noise_grows_with_range() {
    let k = 0.02;
    let base = quiet(ScanGeometry::frog());
    let noisy = SimConfig {
        noise_proportional: (k, k),
        ..base.clone()
    };
    let (a, b) = (simulate(&base, 200, 11), simulate(&noisy, 200, 11));
    // Relative residuals (noise / range) have spread k at every range.
    let mut near = Vec::new();
    let mut far = Vec::new();
    for (x, y) in a.scans.iter().zip(&b.scans) {
        if x.is_finite() && *x > 0.5 {
            let rel = (*y as f64 - *x as f64) / *x as f64;
            if *x < 4.0 {
                near.push(rel)
            } else {
                far.push(rel)
            }
        }
    }
    for (name, v) in [("near", &near), ("far", &far)] {
        assert!(v.len() > 3000, "{name}: {} beams", v.len());
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let std = (v.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        assert!(mean.abs() < 0.002, "{name}: mean {mean}");
        assert!(
            (std - k).abs() < 0.06 * k,
            "{name}: relative spread {std}, configured {k}"
        );
    }
}

#[test]
fn mixed_pixels_lie_between_the_two_sides_of_a_depth_edge() {
    let base = quiet(ScanGeometry::frog());
    let mixed = SimConfig {
        mixed_pixel: (1.0, 1.0),
        ..base.clone()
    };
    let (a, b) = (simulate(&base, 60, 5), simulate(&mixed, 60, 5));
    let w = 720;
    let mut changed = 0;
    for s in 0..60 {
        let (ra, rb) = (&a.scans[s * w..(s + 1) * w], &b.scans[s * w..(s + 1) * w]);
        for i in 0..w {
            if ra[i].to_bits() == rb[i].to_bits() {
                continue;
            }
            changed += 1;
            // Only at a depth edge (a finite neighbour more than 0.3 m
            // away), and between this beam's range and that neighbour's.
            let sides: Vec<f32> = [i.wrapping_sub(1), i + 1]
                .into_iter()
                .filter_map(|j| ra.get(j).copied())
                .filter(|n| n.is_finite() && (n - ra[i]).abs() > 0.3)
                .collect();
            assert!(
                !sides.is_empty(),
                "scan {s} beam {i}: changed without a depth edge"
            );
            let n = sides[0];
            let (lo, hi) = (ra[i].min(n), ra[i].max(n));
            assert!(
                rb[i] >= lo - 1e-4 && rb[i] <= hi + 1e-4,
                "scan {s} beam {i}: {} outside [{lo}, {hi}]",
                rb[i]
            );
        }
    }
    assert!(
        changed > 500,
        "mixed pixels appear at depth edges: {changed}"
    );
    // Mixed pixels never count as beams on a person: annotations are
    // unchanged or lose people, never gain them.
    assert!(b.circles.len() <= a.circles.len());
}

#[test]
fn the_validation_share_is_exact_and_scenes_are_cut_in_time() {
    use frog_core::sim::{validation_scenes, SCENE_GAP};
    for (scenes, f) in [(10usize, 0.2f64), (7, 0.5), (1000, 0.2), (3, 1.0), (5, 0.0)] {
        let v = validation_scenes(9, scenes, f);
        assert_eq!(
            v.iter().filter(|&&b| b).count(),
            (f * scenes as f64).round() as usize
        );
    }
    assert_ne!(
        validation_scenes(1, 100, 0.3),
        validation_scenes(2, 100, 0.3),
        "seeded"
    );
    let config = SimConfig {
        scene_length: 10,
        validation_fraction: 0.2,
        ..SimConfig::new(ScanGeometry::frog())
    };
    let d = simulate(&config, 100, 4);
    assert_eq!(
        d.split.iter().filter(|&&s| s == 1).count(),
        20,
        "2 of 10 scenes"
    );
    for (i, t) in d.timestamps.windows(2).enumerate() {
        let step = t[1] - t[0];
        if (i + 1) % 10 == 0 {
            assert!(
                (step - config.scan_period - SCENE_GAP).abs() < 1e-6,
                "a cut between scenes"
            );
            assert_eq!(d.split[i + 1], d.split[i + 1], "one split per scene");
        } else {
            assert!((step - config.scan_period).abs() < 1e-6);
            assert_eq!(d.split[i], d.split[i + 1], "one split per scene");
        }
    }
}

/// The generator's output is pinned: a change to what a seed draws must
/// bump `GENERATOR_REVISION` (recorded in every file's settings) and this
/// hash, so two different generators never write identical-looking records.
#[test]
fn the_generator_revision_pins_its_output() {
    use frog_core::sim::GENERATOR_REVISION;
    let d = simulate(&SimConfig::new(ScanGeometry::frog()), 300, 20261214);
    // FNV-1a over every array's bits.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    };
    for v in &d.scans {
        eat(&v.to_bits().to_le_bytes());
    }
    for c in &d.circles {
        for v in c {
            eat(&v.to_bits().to_le_bytes());
        }
    }
    for t in &d.timestamps {
        eat(&t.to_bits().to_le_bytes());
    }
    eat(&d.split);
    assert_eq!(
        (GENERATOR_REVISION, h),
        (2, PINNED_HASH),
        "the simulator's output changed: bump GENERATOR_REVISION and update PINNED_HASH to {h:#x}"
    );
}

/// (libm `sin`/`atan2` may differ in the last bit on other platforms: there
/// the hash changes while the revision does not.)
const PINNED_HASH: u64 = 0xd73f9e80587c3023;
