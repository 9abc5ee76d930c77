//! `frog-ros latency`: the paper's speed test done properly. A running
//! node (its own process, started here) gets simulated scans through DDS
//! at a fixed rate; a subscriber here times every detection message from
//! the moment its scan was published. Every scan carries its index in its
//! stamp, so each answer is matched to its scan and anything never
//! answered counts as dropped.

use crate::msg::{Header, LaserScan, PersonDetectionList, Time};
use crate::node::percentiles;
use crate::params::{domain_id_from_env, localhost_only_from_env};
use futures::StreamExt;
use ros2_client::{
    qos::{History, WhenFull},
    MessageTypeName, Name, NodeName, NodeOptions, QosProfile,
};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What to measure.
#[derive(Debug, Clone)]
pub struct LatencyRequest {
    pub model: PathBuf,
    /// Scans per second, or `None` for the highest rate without drops.
    pub rate: Option<f64>,
    pub scans: usize,
    /// The `frog-ros` executable that runs the node.
    pub node_exe: PathBuf,
    /// Extra `-p name:=value` for the node.
    pub node_params: Vec<String>,
}

/// One run at one rate.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LatencyRun {
    pub rate_hz: f64,
    pub sent: usize,
    pub received: usize,
    pub dropped: usize,
    pub median_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    /// Publishing rate actually reached.
    pub achieved_hz: f64,
}

impl LatencyRun {
    /// `median 0.71 ms, p99 0.93 ms, max 2.10 ms, 0 dropped of 20000`.
    pub fn summary(&self) -> String {
        format!(
            "median {:.2} ms, p99 {:.2} ms, max {:.2} ms, {} dropped of {}",
            self.median_ms, self.p99_ms, self.max_ms, self.dropped, self.sent
        )
    }

    /// The run's line: `800 Hz: ` and [`Self::summary`], with the rate
    /// reached when the publisher fell short of the one asked for (the
    /// test then measured a lower rate than it says).
    pub fn line(&self) -> String {
        let short = if self.achieved_hz < 0.97 * self.rate_hz {
            format!(" (reached {:.0} Hz)", self.achieved_hz)
        } else {
            String::new()
        };
        format!("{:>7.0} Hz{short}: {}", self.rate_hz, self.summary())
    }
}

/// Everything measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LatencyReport {
    pub model: String,
    pub runs: Vec<LatencyRun>,
    /// Highest rate with no drops (for `--rate max`).
    pub max_rate_hz: Option<f64>,
    /// Node resident memory after warm-up and at the end (KiB).
    pub node_rss_start_kib: Option<u64>,
    pub node_rss_end_kib: Option<u64>,
    pub node_exit_code: Option<i32>,
    /// Stopped by Ctrl-C: the runs so far (the last one as far as it went).
    pub interrupted: bool,
}

/// Why the test could not run.
#[derive(Debug, thiserror::Error)]
pub enum LatencyError {
    #[error("cannot start the node ({exe}): {reason}")]
    Spawn { exe: PathBuf, reason: String },
    #[error("the node exited before answering ({0}); run `frog-ros node` by hand to see why")]
    NodeDied(String),
    #[error(
        "the node exited during the run ({0}): its scans would count as dropped; run `frog-ros node` by hand to see why"
    )]
    NodeDiedDuringRun(String),
    #[error(
        "the node answered none of the {0} scans of a run: it is stopped or hung (or this test's own DDS is)"
    )]
    NodeSilent(usize),
    #[error("no detections came back within {0} s: is DDS blocked (multicast on loopback)?")]
    NoAnswer(u64),
    #[error("DDS: {0}")]
    Dds(String),
    #[error("{0}")]
    Usage(String),
    #[error("interrupted before any run")]
    Interrupted,
}

const PREFIX: &str = "/frog_latency";
const WARMUP_SEC: i32 = 1;
/// Runs stamp their scans `MEASURE_SEC + run`: a late answer from one
/// run is never credited to the next.
const MEASURE_SEC: i32 = 1000;

/// Whether this process's child `pid` has exited (a zombie not yet waited
/// for, or already reaped), asked of the kernel without reaping it
/// (`waitid` with `WNOWAIT`), so the playing loop can stop early while the
/// child's handle stays where it is. A pid that is not a child of this
/// process counts as exited (there is nothing to wait for).
fn child_exited(pid: u32) -> bool {
    // SAFETY: `info` is a plain C struct the call fills; zeroed first, as
    // WNOHANG leaves it untouched when the child is still running.
    let mut info: libc::siginfo_t = unsafe { std::mem::zeroed() };
    let flags = libc::WEXITED | libc::WNOHANG | libc::WNOWAIT;
    let rc = unsafe { libc::waitid(libc::P_PID, pid as libc::id_t, &mut info, flags) };
    if rc != 0 {
        return std::io::Error::last_os_error().raw_os_error() == Some(libc::ECHILD);
    }
    // SAFETY: filled (or left zero) by the successful call above.
    unsafe { info.si_pid() != 0 }
}

/// Why `run` cannot stand as a measurement: the node gone (with its exit
/// status) or silent (it answered none of the run's scans: stopped, hung,
/// its DDS gone), whose scans would otherwise read as drops.
fn run_failure(node: &mut NodeProcess, run: &LatencyRun) -> Option<LatencyError> {
    if let Ok(Some(status)) = node.0.try_wait() {
        return Some(LatencyError::NodeDiedDuringRun(status.to_string()));
    }
    (run.sent > 0 && run.received == 0).then_some(LatencyError::NodeSilent(run.sent))
}

fn rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

struct NodeProcess(Child);

impl Drop for NodeProcess {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

impl NodeProcess {
    /// SIGINT, then the exit code (killed after 10 s).
    fn stop(&mut self) -> Option<i32> {
        unsafe { libc::kill(self.0.id() as i32, libc::SIGINT) };
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.0.try_wait() {
                return status.code();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        tracing::warn!("the node did not stop within 10 s of SIGINT (stopped or hung?): killed");
        let _ = self.0.kill();
        self.0.wait().ok().and_then(|s| s.code())
    }
}

/// Simulated scans of the model's sensor to play.
fn test_scans(geometry: &frog_core::ScanGeometry, count: usize) -> Vec<Vec<f32>> {
    let config = frog_core::sim::SimConfig::new(*geometry);
    let mut scans = Vec::with_capacity(count);
    let mut k = 0;
    while scans.len() < count {
        let scene = frog_core::sim::simulate_scene(&config, 4242, k, 100, false);
        k += 1;
        for ranges in scene.scans.chunks(geometry.num_beams()) {
            if scans.len() < count {
                scans.push(ranges.to_vec());
            }
        }
    }
    scans
}

/// Runs the test. The node it starts gets SIGTERM when the thread that
/// called this ends (PR_SET_PDEATHSIG follows the spawning thread), so
/// call it from a thread that outlives the test (the binary: its main one).
pub fn run_latency(
    request: &LatencyRequest,
    interrupted: Arc<AtomicBool>,
    mut progress: impl FnMut(&str),
) -> Result<LatencyReport, LatencyError> {
    if !(1..=10_000_000).contains(&request.scans) {
        return Err(LatencyError::Usage("--scans must be 1 to 10000000".into()));
    }
    if let Some(r) = request.rate {
        if !(r.is_finite() && (1.0..=100_000.0).contains(&r)) {
            return Err(LatencyError::Usage(format!(
                "--rate {}: expected 1 to 100000 scans per second, or max",
                crate::params::show_number(r)
            )));
        }
    }
    // The test wires the node's input and output itself: moved elsewhere,
    // the run would wait a minute for answers that never come.
    for param in &request.node_params {
        let Some((name, _)) = param.split_once(":=") else {
            return Err(LatencyError::Usage(format!(
                "--node-param {param:?}: expected NAME:=VALUE"
            )));
        };
        let hint = match name.trim() {
            "laser_topic" | "output_topic" => "the test publishes and listens on its own topics",
            "model_file" => "give --model instead",
            _ => continue,
        };
        return Err(LatencyError::Usage(format!(
            "--node-param {param}: the latency test sets {} itself ({hint})",
            name.trim()
        )));
    }
    // The model's sensor, read here so scans fit it without a resample.
    let detector =
        frog_infer::Detector::load(&request.model, &frog_infer::DetectorOptions::default())
            .map_err(|e| LatencyError::Usage(e.to_string()))?;
    let geometry = *detector.geometry();
    drop(detector);
    let scans = test_scans(&geometry, request.scans.min(2000));

    let domain = domain_id_from_env(std::env::var("ROS_DOMAIN_ID").ok().as_deref())
        .map_err(|e| LatencyError::Usage(e.to_string()))?;
    let localhost_only =
        localhost_only_from_env(std::env::var("ROS_LOCALHOST_ONLY").ok().as_deref())
            .map_err(|e| LatencyError::Usage(e.to_string()))?
            || std::env::var_os("ROS_LOCALHOST_ONLY").is_none();
    let mut args: Vec<String> = vec!["node".into(), "--ros-args".into()];
    for p in [
        format!("model_file:={}", request.model.display()),
        format!("laser_topic:={PREFIX}/scan"),
        format!("output_topic:={PREFIX}/people"),
        format!("marker_topic:={PREFIX}/markers"),
        format!("pose_topic:={PREFIX}/poses"),
        "stats_period:=0".into(),
    ]
    .into_iter()
    .chain(request.node_params.iter().cloned())
    {
        args.push("-p".into());
        args.push(p);
    }
    args.extend(["-r".into(), "__node:=frog_latency_node".into()]);
    let mut command = Command::new(&request.node_exe);
    // The node goes when this process goes, however (a second Ctrl-C, a
    // SIGKILL): never an orphan holding its DDS participant.
    // SAFETY: prctl is async-signal-safe; nothing else runs in the child
    // before exec.
    unsafe {
        use std::os::unix::process::CommandExt;
        let parent = libc::getpid();
        command.pre_exec(move || {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            // Gone before the line above: the signal will never come.
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
    let child = command
        .args(&args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_LOCALHOST_ONLY", if localhost_only { "1" } else { "0" })
        .env(
            "RUST_LOG",
            std::env::var("RUST_LOG").unwrap_or_else(|_| "error".into()),
        )
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .map_err(|e| LatencyError::Spawn {
            exe: request.node_exe.clone(),
            reason: e.to_string(),
        })?;
    let mut node_process = NodeProcess(child);
    let node_pid = node_process.0.id();

    let dds = |e: &dyn std::fmt::Debug| LatencyError::Dds(format!("{e:?}"));
    let context = crate::node::dds_context(domain, localhost_only).map_err(LatencyError::Dds)?;
    let mut node = context
        .new_node(
            NodeName::new("/", "frog_latency_probe").map_err(|e| dds(&e))?,
            NodeOptions::new(),
        )
        .map_err(|e| dds(&e))?;
    let qos = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .history(History::KeepLast { depth: 1000 });
    let scan_topic = node
        .create_topic(
            &Name::parse(&format!("{PREFIX}/scan")).map_err(|e| dds(&e))?,
            MessageTypeName::new("sensor_msgs", "LaserScan"),
            &qos,
        )
        .map_err(|e| dds(&e))?;
    let people_topic = node
        .create_topic(
            &Name::parse(&format!("{PREFIX}/people")).map_err(|e| dds(&e))?,
            MessageTypeName::new("upo_laser_people_msgs", "PersonDetectionList"),
            &qos,
        )
        .map_err(|e| dds(&e))?;
    let publisher = node
        .create_publisher::<LaserScan>(&scan_topic, Some(qos.clone()))
        .map_err(|e| dds(&e))?;
    let subscription = node
        .create_subscription::<PersonDetectionList>(&people_topic, Some(qos))
        .map_err(|e| dds(&e))?;

    // Answers: nanoseconds after `epoch` (0: none yet), per scan index.
    let epoch = Instant::now();
    let max_scans = request.scans;
    let answers: Vec<AtomicU64> = (0..max_scans).map(|_| AtomicU64::new(0)).collect();
    let warm_answers = AtomicU64::new(0);
    let current_run = std::sync::atomic::AtomicI32::new(0);
    let done = AtomicBool::new(false);
    let mut runs = Vec::new();
    let mut rss_start = None;
    let executor = smol::Executor::new();
    executor
        .spawn(node.spinner().map_err(|e| dds(&e))?.spin())
        .detach();

    let make_scan = |i: usize, sec: i32| -> LaserScan {
        let ranges = &scans[i % scans.len()];
        LaserScan {
            header: Header {
                // --scans is at most 10^7: the index fits the nanoseconds.
                stamp: Time {
                    sec,
                    nanosec: (i % 1_000_000_000) as u32,
                },
                frame_id: "laser".into(),
            },
            angle_min: geometry.angle_min() as f32,
            angle_max: geometry.beam_angle(geometry.num_beams() - 1) as f32,
            angle_increment: geometry.angle_increment() as f32,
            range_min: geometry.near() as f32,
            range_max: geometry.far() as f32,
            ranges: ranges.clone(),
            ..LaserScan::default()
        }
    };

    let result = std::thread::scope(
        |scope| -> Result<(Option<f64>, Option<i32>), LatencyError> {
            let receiver = scope.spawn(|| {
                let receive = async {
                    let stream = subscription.async_stream();
                    futures::pin_mut!(stream);
                    while let Some(item) = stream.next().await {
                        if let Ok((people, _)) = item {
                            let t = epoch.elapsed().as_nanos() as u64;
                            let stamp = people.header.stamp;
                            if stamp.sec == MEASURE_SEC + current_run.load(Ordering::Relaxed) {
                                let i = stamp.nanosec as usize;
                                if let Some(slot) = answers.get(i) {
                                    slot.store(t.max(1), Ordering::Relaxed);
                                }
                            } else if stamp.sec == WARMUP_SEC {
                                warm_answers.fetch_add(1, Ordering::Relaxed);
                            }
                        }
                    }
                };
                let stop = async {
                    while !done.load(Ordering::Relaxed) {
                        smol::Timer::after(Duration::from_millis(20)).await;
                    }
                };
                smol::block_on(
                    executor.run(futures::future::select(Box::pin(receive), Box::pin(stop))),
                );
            });
            let finish = |code: Result<(Option<f64>, Option<i32>), LatencyError>| {
                done.store(true, Ordering::Relaxed);
                code
            };
            // Warm-up: until the node answers (model loaded, DDS matched).
            progress("starting the node and waiting for its first answers");
            let started = Instant::now();
            let mut i = 0;
            while warm_answers.load(Ordering::Relaxed) < 20 {
                if interrupted.load(Ordering::Relaxed) {
                    return finish(Err(LatencyError::Interrupted));
                }
                if let Ok(Some(status)) = node_process.0.try_wait() {
                    return finish(Err(LatencyError::NodeDied(status.to_string())));
                }
                if started.elapsed() > Duration::from_secs(60) {
                    return finish(Err(LatencyError::NoAnswer(60)));
                }
                let _ = publisher.publish(make_scan(i, WARMUP_SEC));
                i += 1;
                std::thread::sleep(Duration::from_millis(20));
            }
            // Let the node drain the warm-up and settle its allocations.
            for _ in 0..200 {
                let _ = publisher.publish(make_scan(i, WARMUP_SEC));
                i += 1;
                std::thread::sleep(Duration::from_millis(5));
            }
            std::thread::sleep(Duration::from_millis(300));
            if interrupted.load(Ordering::Relaxed) {
                return finish(Err(LatencyError::Interrupted));
            }
            rss_start = rss_kib(node_pid);

            let play = |rate: f64, count: usize| -> LatencyRun {
                let run = current_run.fetch_add(1, Ordering::Relaxed) + 1;
                for a in &answers[..count] {
                    a.store(0, Ordering::Relaxed);
                }
                let period = Duration::from_secs_f64(1.0 / rate);
                let mut sent_at = vec![0u64; count];
                let t0 = Instant::now();
                let mut sent = 0;
                let mut checked = t0;
                for (k, slot) in sent_at.iter_mut().enumerate() {
                    let due = t0 + period * k as u32;
                    let now = Instant::now();
                    if due > now {
                        std::thread::sleep(due - now);
                    }
                    let msg = make_scan(k, MEASURE_SEC + run);
                    *slot = epoch.elapsed().as_nanos() as u64;
                    let _ = publisher.publish(msg);
                    sent = k + 1;
                    if interrupted.load(Ordering::Relaxed) {
                        break;
                    }
                    // Twice a second whatever the rate (a syscall).
                    if checked.elapsed() > Duration::from_millis(500) {
                        checked = Instant::now();
                        if child_exited(node_pid) {
                            // Told apart from drops after the run.
                            break;
                        }
                    }
                }
                // An interrupted run is what was sent, not what was meant.
                let count = sent;
                let send_seconds = t0.elapsed().as_secs_f64();
                // Stragglers: until all answered or a second of silence.
                let mut last_count = 0;
                let mut quiet_since = Instant::now();
                loop {
                    let answered = answers[..count]
                        .iter()
                        .filter(|a| a.load(Ordering::Relaxed) != 0)
                        .count();
                    if answered == count {
                        break;
                    }
                    if answered != last_count {
                        last_count = answered;
                        quiet_since = Instant::now();
                    } else if quiet_since.elapsed() > Duration::from_secs(1) {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
                let mut latencies: Vec<f64> = answers[..count]
                    .iter()
                    .zip(&sent_at)
                    .filter_map(|(a, &s)| {
                        let a = a.load(Ordering::Relaxed);
                        (a != 0 && s != 0).then(|| a.saturating_sub(s) as f64 / 1e6)
                    })
                    .collect();
                let received = latencies.len();
                let (median_ms, p99_ms, max_ms) =
                    percentiles(&mut latencies).unwrap_or((f64::NAN, f64::NAN, f64::NAN));
                LatencyRun {
                    rate_hz: rate,
                    sent: count,
                    received,
                    dropped: count - received,
                    median_ms,
                    p99_ms,
                    max_ms,
                    achieved_hz: count as f64 / send_seconds.max(1e-9),
                }
            };

            let mut max_rate = None;
            match request.rate {
                Some(rate) => {
                    progress(&format!("playing {} scans at {rate} Hz", request.scans));
                    let run = play(rate, request.scans);
                    // Interrupted (Ctrl-C reaches the node too): the runs so
                    // far, not a dead node.
                    let failure = if interrupted.load(Ordering::Relaxed) {
                        None
                    } else {
                        run_failure(&mut node_process, &run)
                    };
                    runs.push(run);
                    if let Some(e) = failure {
                        return finish(Err(e));
                    }
                }
                None => {
                    // Bracket the highest rate without drops (up by half from
                    // 400 Hz while nothing drops, else down by half), then bisect.
                    let trial =
                        |rate: f64| (rate * 10.0).max(500.0).min(request.scans as f64) as usize;
                    let failure = std::cell::RefCell::new(None);
                    let mut try_rate = |rate: f64, runs: &mut Vec<LatencyRun>| -> bool {
                        if failure.borrow().is_some() {
                            return false;
                        }
                        progress(&format!("trying {rate:.0} Hz"));
                        let run = play(rate, trial(rate));
                        if !interrupted.load(Ordering::Relaxed) {
                            if let Some(e) = run_failure(&mut node_process, &run) {
                                *failure.borrow_mut() = Some(e);
                                runs.push(run);
                                return false;
                            }
                        }
                        // A trial cut short by Ctrl-C (which reaches the node
                        // too) says nothing of the rate: reported, not used.
                        let ok = !interrupted.load(Ordering::Relaxed)
                            && run.dropped == 0
                            && run.achieved_hz >= 0.97 * rate;
                        runs.push(run);
                        std::thread::sleep(Duration::from_millis(300));
                        ok
                    };
                    let (mut good, mut bad) = (None::<f64>, None::<f64>);
                    let mut rate = 400.0;
                    while !interrupted.load(Ordering::Relaxed) && failure.borrow().is_none() {
                        if try_rate(rate, &mut runs) {
                            good = Some(rate);
                            if bad.is_some() || rate >= 100_000.0 {
                                break;
                            }
                            rate = (rate * 1.5).round();
                        } else {
                            bad = Some(rate);
                            if good.is_some() || rate <= 5.0 {
                                break;
                            }
                            rate = (rate / 2.0).round();
                        }
                    }
                    if let (Some(mut lo), Some(mut hi)) = (good, bad) {
                        for _ in 0..4 {
                            if interrupted.load(Ordering::Relaxed)
                                || failure.borrow().is_some()
                                || hi - lo <= 0.05 * lo
                            {
                                break;
                            }
                            let mid = ((lo + hi) / 2.0).round();
                            if try_rate(mid, &mut runs) {
                                lo = mid;
                            } else {
                                hi = mid;
                            }
                        }
                        good = Some(lo);
                    }
                    if let Some(e) = failure.take() {
                        return finish(Err(e));
                    }
                    // Interrupted: no rate was shown to be the highest.
                    max_rate = good.filter(|_| !interrupted.load(Ordering::Relaxed));
                }
            }
            let code = finish(Ok((max_rate, None)));
            receiver
                .join()
                .map_err(|_| LatencyError::Dds("the receiving thread panicked".into()))?;
            code
        },
    );
    let (max_rate, _) = result?;
    let rss_end = rss_kib(node_pid);
    let was_interrupted = interrupted.load(Ordering::Relaxed);
    if !was_interrupted {
        // Gone before it was asked to stop: after the last run, but the
        // measurement is not to be trusted.
        if let Ok(Some(status)) = node_process.0.try_wait() {
            return Err(LatencyError::NodeDiedDuringRun(status.to_string()));
        }
    }
    let exit = node_process.stop();
    drop(subscription);
    drop(publisher);
    drop(node);
    drop(executor);
    drop(context);
    Ok(LatencyReport {
        model: request.model.display().to_string(),
        runs,
        max_rate_hz: max_rate,
        node_rss_start_kib: rss_start,
        node_rss_end_kib: rss_end,
        node_exit_code: exit,
        interrupted: was_interrupted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(rate_hz: f64, achieved_hz: f64) -> LatencyRun {
        LatencyRun {
            rate_hz,
            sent: 20000,
            received: 20000,
            dropped: 0,
            median_ms: 0.71,
            p99_ms: 0.93,
            max_ms: 2.1,
            achieved_hz,
        }
    }

    #[test]
    fn node_params_that_rewire_the_test_are_refused_before_it_starts() {
        let request = |param: &str| LatencyRequest {
            model: PathBuf::from("/nonexistent/model.onnx"),
            rate: Some(800.0),
            scans: 100,
            node_exe: PathBuf::from("/nonexistent/frog-ros"),
            node_params: vec!["queue_size:=8".into(), param.into()],
        };
        for (param, says) in [
            ("laser_topic:=/scan", "sets laser_topic itself"),
            ("output_topic:=people", "sets output_topic itself"),
            (" model_file :=m.onnx", "give --model instead"),
            ("queue_size=8", "expected NAME:=VALUE"),
        ] {
            let stop = Arc::new(AtomicBool::new(false));
            match run_latency(&request(param), stop, |_| {}) {
                Err(LatencyError::Usage(m)) => assert!(m.contains(says), "{param}: {m}"),
                other => panic!("{param}: {other:?}"),
            }
        }
        // Anything else reaches the model check (this model does not exist).
        let stop = Arc::new(AtomicBool::new(false));
        match run_latency(&request("pose_topic:="), stop, |_| {}) {
            Err(LatencyError::Usage(m)) => assert!(m.contains("model"), "{m}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_run_line_reads_as_the_issue_asks_and_says_a_missed_rate() {
        assert_eq!(
            run(800.0, 799.0).line(),
            "    800 Hz: median 0.71 ms, p99 0.93 ms, max 2.10 ms, 0 dropped of 20000"
        );
        assert_eq!(
            run(100000.0, 56584.2).line(),
            " 100000 Hz (reached 56584 Hz): median 0.71 ms, p99 0.93 ms, max 2.10 ms, 0 dropped of 20000"
        );
    }

    #[test]
    fn a_child_is_running_until_it_exits_and_is_not_reaped_by_asking() {
        let mut child = std::process::Command::new("sleep")
            .arg("30")
            .spawn()
            .unwrap();
        assert!(!child_exited(child.id()));
        child.kill().unwrap();
        let t = Instant::now();
        while !child_exited(child.id()) && t.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(child_exited(child.id()));
        // Asking did not reap it: its status is still there to wait for.
        assert!(child.try_wait().unwrap().is_some());
        // Reaped, or never a child: nothing to wait for.
        assert!(child_exited(child.id()));
        assert!(child_exited(std::process::id()));
    }
}
