//! Deterministic synthetic FROG-format data: the bundled sample and the
//! benchmark set shaped like the FROG test split (about 2.5 people and 22
//! detections per scan). Not a simulator: ranges are a room outline with leg
//! arcs, good enough to look like a scan and to exercise every code path.

use crate::io::{npz, write_atomically, write_atomically_with};
use frog_core::{Detection, PerScan, Point};
use std::f64::consts::PI;
use std::path::Path;

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthConfig {
    pub scans: usize,
    pub mean_people: f64,
    pub mean_detections: f64,
    pub seed: u64,
    /// Also generate the `(N, 720)` ranges (big; the evaluator never reads them).
    pub with_ranges: bool,
    /// Fraction of scans labelled validation (`split == 1`).
    pub validation_fraction: f64,
}

impl SynthConfig {
    /// The shape of the FROG test split: 50,088 scans.
    pub fn frog_test_split() -> Self {
        Self {
            scans: 50_088,
            mean_people: 2.5,
            mean_detections: 22.0,
            seed: 2024,
            with_ranges: false,
            validation_fraction: 0.0,
        }
    }
}

/// A generated dataset and one model's detections for it.
#[derive(Debug, Clone)]
pub struct SynthSet {
    /// `(M, 6)` rows x, y, radius, distance, angle, half-angle.
    pub circles: Vec<[f32; 6]>,
    pub circle_num: Vec<u32>,
    pub ranges: Option<Vec<f32>>,
    pub timestamps: Vec<f64>,
    pub split: Vec<u8>,
    pub detections: PerScan<Detection>,
}

impl SynthSet {
    /// The people of every scan as ground-truth centres (`circles` columns 0, 1).
    pub fn ground_truth(&self) -> PerScan<Point> {
        let mut gt = PerScan::default();
        let mut next = 0usize;
        for &n in &self.circle_num {
            let rows = &self.circles[next..next + n as usize];
            gt.push_scan(rows.iter().map(|c| Point { x: c[0], y: c[1] }));
            next += n as usize;
        }
        gt
    }
}

/// The simulator's SplitMix64 generator (the same bits as before it moved).
pub use frog_core::sim::SimRng as Rng;

/// Poisson by inversion (small means only).
fn poisson(rng: &mut Rng, mean: f64) -> usize {
    let (mut k, mut p, mut cdf) = (0usize, (-mean).exp(), 0.0);
    let u = rng.uniform();
    loop {
        cdf += p;
        if u <= cdf || k > 1000 {
            return k;
        }
        k += 1;
        p *= mean / k as f64;
    }
}

const BEAMS: usize = 720;
const FOV: f64 = PI;

/// Generates a dataset and detections.
pub fn generate(config: &SynthConfig) -> SynthSet {
    let mut rng = Rng::new(config.seed);
    let n = config.scans;
    let mut circles = Vec::new();
    let mut circle_num = Vec::with_capacity(n);
    let mut detections = PerScan::default();
    let mut ranges = config.with_ranges.then(|| Vec::with_capacity(n * BEAMS));
    let mut split = Vec::with_capacity(n);
    let timestamps: Vec<f64> = (0..n).map(|i| 1_650_000_000.0 + i as f64 / 40.0).collect();
    for _ in 0..n {
        let people = poisson(&mut rng, config.mean_people);
        let first = circles.len();
        for _ in 0..people {
            let distance = rng.range((0.6, 9.5));
            let angle = rng.range((-FOV / 2.0 + 0.05, FOV / 2.0 - 0.05));
            let radius = rng.range((0.2, 0.4));
            circles.push([
                (distance * angle.cos()) as f32,
                (distance * angle.sin()) as f32,
                radius as f32,
                distance as f32,
                angle as f32,
                (radius.atan2(distance)) as f32,
            ]);
        }
        circle_num.push(people as u32);
        let scan_people = &circles[first..];
        let mut scan_dets = Vec::new();
        for c in scan_people {
            // A detector finds most people, near their centre, sometimes twice.
            for _ in 0..[0usize, 1, 1, 1, 1, 1, 2, 2][(rng.next_u64() % 8) as usize] {
                let score = (0.35 + 0.65 * rng.uniform().sqrt()) as f32;
                let noise = 0.06 + 0.01 * c[3] as f64;
                scan_dets.push(Detection {
                    score,
                    x: (c[0] as f64 + noise * rng.normal()) as f32,
                    y: (c[1] as f64 + noise * rng.normal()) as f32,
                });
            }
        }
        let false_alarms = poisson(
            &mut rng,
            (config.mean_detections - 1.4 * config.mean_people).max(0.0),
        );
        for _ in 0..false_alarms {
            let distance = rng.range((0.3, 10.5));
            let angle = rng.range((-FOV / 2.0, FOV / 2.0));
            scan_dets.push(Detection {
                score: (0.01 + 0.85 * rng.uniform().powi(3)) as f32,
                x: (distance * angle.cos()) as f32,
                y: (distance * angle.sin()) as f32,
            });
        }
        // Most detectors emit their rows by descending score; do it here too.
        scan_dets.sort_by(|a, b| b.score.total_cmp(&a.score));
        detections.push_scan(scan_dets);
        if let Some(ranges) = ranges.as_mut() {
            ranges.extend(render_scan(scan_people, &mut rng));
        }
        split.push(u8::from(rng.uniform() < config.validation_fraction));
    }
    SynthSet {
        circles,
        circle_num,
        ranges,
        timestamps,
        split,
        detections,
    }
}

/// Ranges of one scan: a rectangular room, legs as two small circles per person.
fn render_scan(people: &[[f32; 6]], rng: &mut Rng) -> Vec<f32> {
    let inc = FOV / BEAMS as f64;
    (0..BEAMS)
        .map(|i| {
            let a = -FOV / 2.0 + i as f64 * inc;
            let (dx, dy) = (a.cos(), a.sin());
            // Room walls: x = 11, y = +-7.
            let mut r = f64::INFINITY;
            if dx > 1e-9 {
                r = r.min(11.0 / dx);
            }
            if dy.abs() > 1e-9 {
                r = r.min(7.0 / dy.abs());
            }
            for p in people {
                let (px, py) = (p[0] as f64, p[1] as f64);
                let (nx, ny) = (-py.atan2(px).sin(), py.atan2(px).cos());
                for side in [-0.12, 0.12] {
                    let (cx, cy, leg) = (px + side * nx, py + side * ny, 0.07);
                    // Ray-circle intersection.
                    let b = dx * cx + dy * cy;
                    let disc = b * b - (cx * cx + cy * cy - leg * leg);
                    if disc >= 0.0 && b - disc.sqrt() > 0.0 {
                        r = r.min(b - disc.sqrt());
                    }
                }
            }
            if r > 10.0 && rng.uniform() < 0.02 {
                return f32::INFINITY; // no return
            }
            // Centimetre resolution keeps the sample small once compressed.
            ((r + 0.01 * rng.normal()).max(0.05) * 100.0).round() as f32 / 100.0
        })
        .collect()
}

/// Writes the dataset part of `set` as a FROG HDF5 file (gzip-compressed),
/// atomically. Every error names `path` once (HDF5's, the temporary
/// file's and the rename's alike).
pub fn write_dataset(path: &Path, set: &SynthSet) -> std::io::Result<()> {
    let hdf5_error = |e: hdf5::Error| std::io::Error::other(format!("HDF5: {e}"));
    let named = |e: std::io::Error| {
        std::io::Error::new(
            e.kind(),
            format!("{}: cannot write the dataset: {e}", path.display()),
        )
    };
    write_atomically_with(path, |tmp| -> std::io::Result<()> {
        let file = hdf5::File::create(tmp).map_err(hdf5_error)?;
        let write = || -> hdf5::Result<()> {
            let n = set.circle_num.len();
            let mut idx = Vec::with_capacity(n);
            let mut next = 0u32;
            for &num in &set.circle_num {
                idx.push(next);
                next += num;
            }
            let flat: Vec<f32> = set.circles.iter().flatten().copied().collect();
            let circles = ndarray::Array2::from_shape_vec((set.circles.len(), 6), flat)
                .expect("rows have 6 columns");
            file.new_dataset_builder()
                .deflate(4)
                .with_data(&circles)
                .create("circles")?;
            file.new_dataset_builder()
                .with_data(&ndarray::Array1::from(idx))
                .create("circle_idx")?;
            file.new_dataset_builder()
                .with_data(&ndarray::Array1::from(set.circle_num.clone()))
                .create("circle_num")?;
            file.new_dataset_builder()
                .with_data(&ndarray::Array1::from(set.timestamps.clone()))
                .create("timestamps")?;
            file.new_dataset_builder()
                .with_data(&ndarray::Array1::from(set.split.clone()))
                .create("split")?;
            if let Some(ranges) = &set.ranges {
                let scans = ndarray::Array2::from_shape_vec((n, BEAMS), ranges.clone())
                    .expect("rows have 720 beams");
                file.new_dataset_builder()
                    .chunk((n.clamp(1, 64), BEAMS))
                    .shuffle()
                    .deflate(6)
                    .with_data(&scans)
                    .create("scans")?;
            }
            Ok(())
        };
        let written = write();
        // Close even after an error, so the temporary file can be removed.
        let closed = file.close();
        written.and(closed).map_err(hdf5_error)
    })
    .map_err(named)
}

/// Writes detections in the benchmark's `.npz` layout (`people`, `idxs`, `nums`), atomically.
pub fn write_detections_npz(path: &Path, detections: &PerScan<Detection>) -> std::io::Result<()> {
    let mut people = Vec::with_capacity(detections.num_items() * 3);
    let mut idxs = Vec::with_capacity(detections.num_scans());
    let mut nums = Vec::with_capacity(detections.num_scans());
    for scan in detections.iter() {
        idxs.push((people.len() / 3) as u32);
        nums.push(scan.len() as u32);
        people.extend(scan.iter().flat_map(|d| [d.score, d.x, d.y]));
    }
    let m = people.len() / 3;
    let n = [nums.len()];
    let bytes = npz::write(&[
        ("people", npz::NpzMember::F32(&[m, 3], &people)),
        ("idxs", npz::NpzMember::U32(&n, &idxs)),
        ("nums", npz::NpzMember::U32(&n, &nums)),
    ]);
    write_atomically(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dataset_write_errors_name_the_file_once() {
        let tmp = tempfile::tempdir().unwrap();
        let set = generate(&SynthConfig {
            scans: 3,
            ..SynthConfig::frog_test_split()
        });
        // HDF5 failing (its folder missing), then the target a directory.
        let missing = tmp.path().join("missing/d.h5");
        let dir = tmp.path().join("dir.h5");
        std::fs::create_dir(&dir).unwrap();
        for path in [missing, dir] {
            let err = write_dataset(&path, &set).unwrap_err().to_string();
            let shown = path.display().to_string();
            assert_eq!(err.matches(&shown).count(), 1, "{err}");
            assert!(
                err.starts_with(&format!("{shown}: cannot write the dataset: ")),
                "{err}"
            );
        }
        let ok = tmp.path().join("ok.h5");
        write_dataset(&ok, &set).unwrap();
        assert_eq!(crate::io::read_dataset(&ok).unwrap().num_scans(), 3);
    }
}
