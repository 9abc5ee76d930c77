//! `frog-ros bench`: single-scan latency (one intra-op thread) and batched
//! throughput of a model, each against a baseline measured in the same run:
//! the full detector (normalise -> infer -> decode + NMS or peaks) against
//! inference alone on the same scans (normalise, the ONNX Runtime call and
//! the copy of its output: what decoding adds is the difference), and optionally a second
//! model (say the int8 copy) against the first.

use frog_core::sim::{simulate, SimConfig};
use frog_infer::{DetectError, Detector, DetectorOptions};
use std::path::PathBuf;
use std::time::Instant;

/// Latency percentiles of one measured path (milliseconds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Latency {
    pub median_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl Latency {
    fn of(mut samples: Vec<f64>) -> Self {
        samples.sort_by(f64::total_cmp);
        let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
        Latency {
            median_ms: at(0.5),
            p99_ms: at(0.99),
            max_ms: *samples.last().unwrap_or(&f64::NAN),
        }
    }
}

/// One model's numbers.
#[derive(Debug, Clone)]
pub struct ModelBench {
    pub model: PathBuf,
    pub kind: &'static str,
    /// Bare `Detector::infer` on one scan.
    pub infer: Latency,
    /// `Detector::detect` on one scan: what the node does per message.
    pub detect: Latency,
    /// Batched `detect_batch` throughput (scans/s) at `batch` per call.
    pub batch_scans_per_s: f64,
    pub batch: usize,
}

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchRequest {
    pub model: PathBuf,
    pub compare: Option<PathBuf>,
    pub scans: usize,
    pub batch: usize,
    pub batch_threads: usize,
}

fn measure(path: &PathBuf, request: &BenchRequest) -> Result<ModelBench, DetectError> {
    let mut single = Detector::load(
        path,
        &DetectorOptions {
            intra_threads: 1,
            ..DetectorOptions::default()
        },
    )?;
    let g = *single.geometry();
    let data = simulate(
        &SimConfig {
            scene_length: 20,
            ..SimConfig::new(g)
        },
        request.scans.max(1),
        12345,
    );
    let w = g.num_beams();
    let scans: Vec<&[f32]> = data.scans.chunks(w).collect();
    // Warm up (first runs allocate and plan).
    for s in scans.iter().take(20) {
        single.detect(s)?;
    }
    // Interleaved, so both paths see the same machine state.
    let (mut infer, mut detect) = (
        Vec::with_capacity(scans.len()),
        Vec::with_capacity(scans.len()),
    );
    for s in &scans {
        let t = Instant::now();
        single.infer(s)?;
        infer.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        std::hint::black_box(single.detect(s)?);
        detect.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let mut batched = Detector::load(
        path,
        &DetectorOptions {
            intra_threads: request.batch_threads,
            ..DetectorOptions::default()
        },
    )?;
    let chunk = request.batch.max(1) * w;
    batched.detect_batch(&data.scans[..chunk.min(data.scans.len())])?;
    let t = Instant::now();
    for part in data.scans.chunks(chunk) {
        std::hint::black_box(batched.detect_batch(part)?);
    }
    let batch_scans_per_s = scans.len() as f64 / t.elapsed().as_secs_f64();
    Ok(ModelBench {
        model: path.clone(),
        kind: single.kind().name(),
        infer: Latency::of(infer),
        detect: Latency::of(detect),
        batch_scans_per_s,
        batch: request.batch.max(1),
    })
}

/// Measures the model (and the comparison model, when given).
pub fn run_bench(request: &BenchRequest) -> Result<Vec<ModelBench>, DetectError> {
    let mut out = vec![measure(&request.model, request)?];
    if let Some(other) = &request.compare {
        out.push(measure(other, request)?);
    }
    Ok(out)
}

/// The printed report: one block per model, ratios against the baselines.
pub fn report(results: &[ModelBench]) -> String {
    let mut s = String::new();
    for r in results {
        s += &format!(
            "{} ({})\n  single scan, 1 thread: detect median {:.3} ms, p99 {:.3} ms, max {:.3} ms\n  \
             baseline (normalise + ONNX Runtime + output copy, no decoding): median {:.3} ms, p99 {:.3} ms -> detect/baseline {:.2}x\n  \
             batched ({} per call): {:.0} scans/s\n",
            r.model.display(),
            r.kind,
            r.detect.median_ms,
            r.detect.p99_ms,
            r.detect.max_ms,
            r.infer.median_ms,
            r.infer.p99_ms,
            r.detect.median_ms / r.infer.median_ms,
            r.batch,
            r.batch_scans_per_s
        );
    }
    if let [a, b] = results {
        // File names, or whole paths when the names alone are the same
        // (two releases of lfe-ppn.onnx).
        let name = |p: &std::path::Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
        let (na, nb) = match (name(&a.model), name(&b.model)) {
            (Some(x), Some(y)) if x != y => (x, y),
            _ => (a.model.display().to_string(), b.model.display().to_string()),
        };
        s += &format!(
            "{nb} vs {na} (time per scan and throughput of the first over the second): single-scan median {:.2}x, batched throughput {:.2}x\n",
            b.detect.median_ms / a.detect.median_ms,
            b.batch_scans_per_s / a.batch_scans_per_s
        );
    }
    s
}
