//! The replay loop: a recording through the simulated HAL and the real acquisition, each good
//! pair reconstructed, every cycle's outcome counted once.
//!
//! Per cycle `k`: wait for frame `k`'s time in the recording (simulated time, or the host clock
//! with `realtime`), run `BiplaneAcquisition::acquire` on the [`vesselnav_hal_sim::rig`] (replay
//! grabbers behind the seeded fault wrappers), then reconstruct a good pair with the caller's
//! [`Reconstruct`] and write `centerline_NNNN.csv` (`NNNN` = `k`). A fault or a failed
//! reconstruction produces no file and one [`Event`] at its frame. The outcome counts satisfy
//! `ok + dropped + desync + corrupt + late + duplicated + errors == frames`.
//!
//! Latency of a pair is from its trigger until its centerline is ready: on the simulated clock the
//! acquisition's part is simulated (detector readout, polling) and the reconstruction's host time
//! is added to the clock, so that a slow reconstruction also delays the next trigger as it would
//! on the bench. Two frame buffers are allocated once and reused (memory stays flat).
//!
//! The reconstruction sees only the good pairs, in order; its midway equalisation keeps a running
//! target over the sequence, so a pair lost to a fault changes the later centerlines a little. The
//! same recording, faults and seed give the same centerline bytes; `latency_ms` is measured on the
//! host and varies from run to run.

use crate::centerline::{percentile, to_csv, Branch};
use crate::error::{cli_err, CliResult};
use embedded_hal::delay::DelayNs;
use serde::Serialize;
use std::io::IsTerminal as _;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;
use vesselnav_core::clock::Clock;
use vesselnav_core::image::ImageU16;
use vesselnav_drivers::acquisition::AcquireError;
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_hal_sim::clock::{SimClock, WallClock, WallDelay};
use vesselnav_hal_sim::faults::{Fault, FaultRates, FaultSchedule};
use vesselnav_hal_sim::grabber::ReplayDeck;
use vesselnav_hal_sim::recording::Recording;
use vesselnav_hal_sim::rig::{build, RigParams};

/// Turns one good pair into a 3D centerline.
pub trait Reconstruct<const W: usize, const H: usize> {
    /// Reconstructs the centerline of frames `a` and `b`, or says in one line why it cannot.
    fn reconstruct(
        &mut self,
        a: &ImageU16<W, H>,
        b: &ImageU16<W, H>,
    ) -> Result<Vec<Branch>, String>;
}

/// How to replay.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Options {
    /// Pace the triggers by the host clock at the recording's frame times.
    pub realtime: bool,
    /// Probabilities of injected faults per frame.
    pub rates: FaultRates,
    /// Seed of the fault schedule and of the fault wrappers.
    pub seed: u64,
    /// Show a progress line on a terminal.
    pub progress: bool,
}

/// Parses `drop=P,desync=P,corrupt=P,late=P,duplicate=P` (any subset, any order; `dup` for
/// `duplicate`) into rates.
pub fn parse_faults(spec: &str) -> Result<FaultRates, String> {
    let mut r = FaultRates::default();
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (key, value) = item
            .split_once('=')
            .ok_or_else(|| format!("fault `{item}` must be NAME=PROBABILITY"))?;
        let p: f64 = value
            .trim()
            .parse()
            .map_err(|_| format!("fault `{item}`: `{value}` is not a number"))?;
        if !(0.0..=1.0).contains(&p) {
            return Err(format!("fault `{item}`: probability must be in [0, 1]"));
        }
        let slot = match key.trim() {
            "drop" => &mut r.drop,
            "desync" => &mut r.desync,
            "corrupt" => &mut r.corrupt,
            "late" => &mut r.late,
            "dup" | "duplicate" => &mut r.duplicate,
            other => {
                return Err(format!(
                    "unknown fault `{other}` (drop, desync, corrupt, late, duplicate)"
                ))
            }
        };
        *slot = p;
    }
    let sum = r.drop + r.desync + r.corrupt + r.late + r.duplicate;
    if sum > 1.0 {
        return Err(format!("fault probabilities add up to {sum}, more than 1"));
    }
    Ok(r)
}

/// Latency percentiles of the reconstructed pairs, milliseconds (nearest rank).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Latency {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Latency {
    /// Percentiles of `ms` (all zero when empty).
    pub fn of(ms: &[f64]) -> Self {
        let mut v = ms.to_vec();
        v.sort_by(f64::total_cmp);
        let rank = |p: f64| percentile(&v, p).unwrap_or(0.0);
        Self {
            p50: rank(0.5),
            p99: rank(0.99),
            max: rank(1.0),
        }
    }
}

/// One frame that produced no centerline.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Event {
    /// Frame (cycle) index.
    pub frame: u32,
    /// `dropped`, `desync`, `corrupt`, `late`, `duplicated`, `error` (grabber or trigger) or
    /// `recon_error`.
    pub outcome: &'static str,
    /// One line.
    pub message: String,
}

/// A fault the schedule injected.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Injected {
    /// Frame (cycle) index.
    pub frame: u32,
    /// `drop`, `late`, `duplicate`, `corrupt` or `desync`.
    pub fault: &'static str,
    /// `A` or `B`.
    pub plane: String,
}

/// `report.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Report {
    /// Frames (cycles) replayed.
    pub frames: u32,
    /// Pairs reconstructed (one centerline file each).
    pub ok: u32,
    /// Cycles with a dropped frame.
    pub dropped: u32,
    /// Cycles whose planes disagreed (sequence or timestamp).
    pub desync: u32,
    /// Cycles with a corrupt frame.
    pub corrupt: u32,
    /// Cycles whose pair arrived after the late threshold.
    pub late: u32,
    /// Cycles where a detector repeated its previous frame.
    pub duplicated: u32,
    /// Grabber or trigger errors and failed reconstructions.
    pub errors: u32,
    /// Trigger-to-centerline latency of the `ok` pairs.
    pub latency_ms: Latency,
    /// Whether triggers were paced by the host clock.
    pub realtime: bool,
    /// The fault seed.
    pub seed: u64,
    /// Every frame without a centerline, in order.
    pub events: Vec<Event>,
    /// The faults injected, in order.
    pub injected: Vec<Injected>,
}

fn outcome_name(e: &AcquireError) -> &'static str {
    match e {
        AcquireError::Dropped { .. } => "dropped",
        AcquireError::Desynchronised { .. } => "desync",
        AcquireError::Corrupt { .. } => "corrupt",
        AcquireError::Late { .. } => "late",
        AcquireError::Duplicated { .. } => "duplicated",
        _ => "error",
    }
}

fn fault_name(f: Fault) -> &'static str {
    match f {
        Fault::Drop => "drop",
        Fault::Late => "late",
        Fault::Duplicate => "duplicate",
        Fault::Corrupt => "corrupt",
        Fault::Desync => "desync",
    }
}

impl Report {
    fn count(&mut self, outcome: &str) {
        let c = match outcome {
            "dropped" => &mut self.dropped,
            "desync" => &mut self.desync,
            "corrupt" => &mut self.corrupt,
            "late" => &mut self.late,
            "duplicated" => &mut self.duplicated,
            _ => &mut self.errors,
        };
        *c += 1;
    }
}

/// Replays `rec` with `opts`, reconstructing each good pair with `recon` and writing into `out`
/// (created if needed) the centerlines and `report.json`. Frames must be `W × H`.
pub fn replay<R: Reconstruct<W, H>, const W: usize, const H: usize>(
    rec: &Recording,
    out: &Path,
    opts: &Options,
    recon: &mut R,
) -> CliResult<Report> {
    if rec.size() != (W as u32, H as u32) {
        return Err(cli_err(format!(
            "recording frames are {}x{}, this loop takes {W}x{H}",
            rec.size().0,
            rec.size().1
        )));
    }
    std::fs::create_dir_all(out)
        .map_err(|e| cli_err(format!("cannot create {}: {e}", out.display())))?;
    let frames = u32::try_from(rec.len()).map_err(|_| cli_err("recording too long"))?;
    let schedule = FaultSchedule::seeded(&opts.rates, opts.seed, frames).map_err(cli_err)?;
    let mut report = Report {
        frames,
        realtime: opts.realtime,
        seed: opts.seed,
        injected: schedule
            .iter()
            .map(|(frame, f, p)| Injected {
                frame,
                fault: fault_name(f),
                plane: p.to_string(),
            })
            .collect(),
        ..Report::default()
    };
    let deck = ReplayDeck::new(rec.clone());
    let schedule = Arc::new(schedule);
    let latencies = if opts.realtime {
        let clock = WallClock::new();
        let pace = |t: u64| {
            let now = clock.now_us();
            if t > now {
                std::thread::sleep(std::time::Duration::from_micros(t - now));
            }
        };
        run(
            rec,
            deck,
            schedule,
            clock,
            WallDelay,
            pace,
            |_| {},
            out,
            opts,
            recon,
            &mut report,
        )?
    } else {
        let clock = SimClock::new(0);
        let (c1, c2) = (clock.clone(), clock.clone());
        run(
            rec,
            deck,
            schedule,
            clock.clone(),
            clock.delay(),
            move |t| c1.advance_to_us(t),
            move |us| c2.advance_us(us),
            out,
            opts,
            recon,
            &mut report,
        )?
    };
    report.latency_ms = Latency::of(&latencies);
    let path = out.join("report.json");
    let text = serde_json::to_string_pretty(&report).map_err(cli_err)?;
    std::fs::write(&path, text + "\n")
        .map_err(|e| cli_err(format!("cannot write {}: {e}", path.display())))?;
    Ok(report)
}

/// The loop proper, on clock `C`: `pace(t)` waits for recording time `t`, `charge(us)` accounts
/// host processing time on a simulated clock.
#[allow(clippy::too_many_arguments)]
fn run<C, D, R, const W: usize, const H: usize>(
    rec: &Recording,
    deck: Arc<ReplayDeck>,
    schedule: Arc<FaultSchedule>,
    clock: C,
    delay: D,
    mut pace: impl FnMut(u64),
    mut charge: impl FnMut(u64),
    out: &Path,
    opts: &Options,
    recon: &mut R,
    report: &mut Report,
) -> CliResult<Vec<f64>>
where
    C: Clock + Clone,
    D: DelayNs,
    R: Reconstruct<W, H>,
{
    let mut params = RigParams::for_recording(rec);
    params.seed = opts.seed;
    let mut rig = build(deck, schedule, clock.clone(), delay, &params).map_err(cli_err)?;
    let mut fa = boxed_zeroed::<ImageU16<W, H>>();
    let mut fb = boxed_zeroed::<ImageU16<W, H>>();
    let t_first = rec.frame_meta(0).map(|m| m.a.timestamp_us).unwrap_or(0);
    let mut latencies = Vec::with_capacity(rec.len());
    let progress = opts.progress && std::io::stderr().is_terminal() && rec.len() >= 50;
    for k in 0..rec.len() {
        let t = rec.frame_meta(k).map(|m| m.a.timestamp_us).unwrap_or(0) - t_first;
        pace(t);
        let frame = k as u32;
        match rig.acquisition.acquire(&mut fa, &mut fb) {
            Ok(pair) => {
                let started = Instant::now();
                let result = recon.reconstruct(&fa, &fb);
                charge(started.elapsed().as_micros() as u64);
                match result {
                    Ok(branches) => {
                        let path = out.join(format!("centerline_{frame:04}.csv"));
                        std::fs::write(&path, to_csv(&branches)).map_err(|e| {
                            cli_err(format!("cannot write {}: {e}", path.display()))
                        })?;
                        report.ok += 1;
                        let done = clock.now_us().saturating_sub(pair.triggered_at_us);
                        latencies.push(done as f64 / 1000.0);
                    }
                    Err(message) => {
                        report.count("recon_error");
                        report.events.push(Event {
                            frame,
                            outcome: "recon_error",
                            message,
                        });
                    }
                }
            }
            Err(e) => {
                let outcome = outcome_name(&e);
                report.count(outcome);
                report.events.push(Event {
                    frame,
                    outcome,
                    message: e.to_string(),
                });
            }
        }
        if progress && (k + 1) % 10 == 0 {
            eprint!("\rreplay: {}/{} pairs", k + 1, rec.len());
        }
    }
    if progress {
        eprintln!();
    }
    Ok(latencies)
}
