//! The replay loop: a recording through the simulated HAL and the real acquisition, each good
//! pair reconstructed, every cycle's outcome counted once.
//!
//! Per cycle `k`: wait for frame `k`'s time in the recording (simulated time, or the host clock
//! with `realtime`), run `BiplaneAcquisition::acquire` on the [`vesselnav_hal_sim::rig`] (replay
//! grabbers behind the seeded fault wrappers), then reconstruct a good pair with the caller's
//! [`Reconstruct`] and write `centerline_NNNN.csv` (`NNNN` = `k`). A fault or a failed
//! reconstruction produces no file and one [`Event`] at its frame (a line of `events.csv`). The outcome counts satisfy
//! `ok + dropped + desync + corrupt + late + duplicated + errors == frames`.
//!
//! The loop runs in three stages joined by bounded queues (see [`QUEUE_DEPTH`]): acquisition on
//! its own thread, reconstruction on the caller's (whose reconstructor runs the two views on two
//! pinned threads), output on a third. Latency of a pair is from its trigger until its centerline
//! is ready: on the simulated clock the acquisition's part is simulated (detector readout,
//! polling) and the reconstruction's host time is added; with `realtime` it is the host clock's,
//! queueing included. [`FRAME_BUFFERS`] frame-buffer pairs are allocated once and reused (memory
//! stays flat).
//!
//! The reconstruction sees only the good pairs, in order; its midway equalisation keeps a running
//! target over the sequence, so a pair lost to a fault changes the later centerlines a little. The
//! same recording, faults and seed give the same centerline bytes; `latency_ms` is measured on the
//! host and varies from run to run.

use crate::centerline::{percentile, to_csv, Branch};
use crate::error::{cli_err, CliResult};
use embedded_hal::delay::DelayNs;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;
use std::io::IsTerminal as _;
use std::path::Path;
use std::sync::mpsc::sync_channel;
use std::sync::Arc;
use std::time::Instant;
use vesselnav_core::clock::Clock;
use vesselnav_core::image::ImageU16;
use vesselnav_core::pipeline::StageTimings;
use vesselnav_drivers::acquisition::AcquireError;
use vesselnav_drivers::heap::boxed_zeroed_resident;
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

    /// Per-stage times of the last successful [`Self::reconstruct`], where the reconstructor
    /// measures them (`pair_latency.csv` then lists them); `None` by default.
    fn last_stages(&self) -> Option<StageTimings> {
        None
    }
}

/// `pair_latency.csv`'s header: the frame, its trigger-to-centerline latency, the host time of
/// the reconstruction, then (where the reconstructor measures them, empty otherwise) its stages:
/// equalisation, each view's chain (on its own thread), matching, triangulation.
pub const PAIR_LATENCY_HEADER: &str =
    "frame,latency_ms,host_ms,equalize_ms,view_a_ms,view_b_ms,matching_ms,triangulate_ms";

fn pair_latency_line(
    frame: u32,
    latency_ms: f64,
    host_ms: f64,
    s: Option<&StageTimings>,
) -> String {
    let ms = |us: u64| us as f64 / 1000.0;
    match s {
        Some(s) => format!(
            "{frame},{latency_ms:.3},{host_ms:.3},{:.3},{:.3},{:.3},{:.3},{:.3}",
            ms(s.equalize_us),
            ms(s.views[0].total_us()),
            ms(s.views[1].total_us()),
            ms(s.matching_us),
            ms(s.reconstruct_us)
        ),
        None => format!("{frame},{latency_ms:.3},{host_ms:.3},,,,,"),
    }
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
    /// Show a progress bar on long replays (drawn only when stderr is a terminal).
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

/// Smallest latency a [`LatencyHistogram`] tells apart, ms (1 µs).
const HIST_MIN_MS: f64 = 1e-3;
/// Relative width of a [`LatencyHistogram`] bin: 0.1 %.
const HIST_REL: f64 = 1e-3;
/// Bins of a [`LatencyHistogram`]: 1 µs to beyond 1000 s.
const HIST_BINS: usize = 20_800;

/// Latency percentiles in constant memory, for replays of any length: counts in log-spaced
/// bins 0.1 % wide (about 83 KB), the largest value exact. A percentile is the upper edge of the
/// bin that holds its nearest rank (never above the largest value), so it is at most 0.1 % above
/// [`Latency::of`] of the same values.
pub struct LatencyHistogram {
    counts: Vec<u32>,
    n: u64,
    max: f64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    /// An empty histogram.
    pub fn new() -> Self {
        Self {
            counts: vec![0; HIST_BINS],
            n: 0,
            max: 0.0,
        }
    }

    fn bin(ms: f64) -> usize {
        // NaN and values at or below the smallest bin go to bin 0.
        if ms.is_nan() || ms <= HIST_MIN_MS {
            return 0;
        }
        let i = ((ms / HIST_MIN_MS).ln() / HIST_REL.ln_1p()).floor();
        (i as usize).min(HIST_BINS - 1)
    }

    /// Counts one latency, ms.
    pub fn add(&mut self, ms: f64) {
        let b = Self::bin(ms);
        self.counts[b] = self.counts[b].saturating_add(1);
        self.n += 1;
        if ms > self.max {
            self.max = ms;
        }
    }

    /// The percentiles (all zero when empty).
    pub fn latency(&self) -> Latency {
        if self.n == 0 {
            return Latency::default();
        }
        let rank = |q: f64| -> f64 {
            let r = ((q * self.n as f64).ceil() as u64).clamp(1, self.n);
            let mut seen = 0u64;
            for (i, &c) in self.counts.iter().enumerate() {
                seen += u64::from(c);
                if seen >= r {
                    let hi = HIST_MIN_MS * (HIST_REL.ln_1p() * (i + 1) as f64).exp();
                    return hi.min(self.max);
                }
            }
            self.max
        };
        Latency {
            p50: rank(0.5),
            p99: rank(0.99),
            max: self.max,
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
    /// Host time of the reconstruction alone (no simulated acquisition, no queueing) of the
    /// `ok` pairs, ms.
    pub reconstruct_ms: Latency,
    /// Whether triggers were paced by the host clock.
    pub realtime: bool,
    /// The fault seed.
    pub seed: u64,
    /// Frames without a centerline, each listed in `events.csv` (see [`read_events`]).
    pub events: u32,
    /// The faults injected, in order (the schedule, fixed before the first frame).
    pub injected: Vec<Injected>,
}

/// Every outcome an [`Event`] can have.
pub const EVENT_OUTCOMES: [&str; 7] = [
    "dropped",
    "desync",
    "corrupt",
    "late",
    "duplicated",
    "error",
    "recon_error",
];

/// `events.csv`'s header.
pub const EVENTS_HEADER: &str = "frame,outcome,message";

/// One line of `events.csv`: the message quoted as CSV quotes (`"` doubled), on one line.
fn event_line(e: &Event) -> String {
    let message = e.message.replace(['\n', '\r'], " ").replace('"', "\"\"");
    format!("{},{},\"{message}\"", e.frame, e.outcome)
}

/// Reads the `events.csv` a replay wrote: every frame without a centerline, in order.
pub fn read_events(path: &Path) -> CliResult<Vec<Event>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", path.display())))?;
    let mut lines = text.lines();
    if lines.next() != Some(EVENTS_HEADER) {
        return Err(cli_err(format!(
            "{}: the first line is not `{EVENTS_HEADER}`",
            path.display()
        )));
    }
    lines
        .enumerate()
        .map(|(i, line)| {
            let bad = || cli_err(format!("{} line {}: not an event", path.display(), i + 2));
            let (frame, rest) = line.split_once(',').ok_or_else(bad)?;
            let (outcome, message) = rest.split_once(',').ok_or_else(bad)?;
            let outcome = EVENT_OUTCOMES
                .into_iter()
                .find(|o| *o == outcome)
                .ok_or_else(bad)?;
            let message = message
                .strip_prefix('"')
                .and_then(|m| m.strip_suffix('"'))
                .ok_or_else(bad)?
                .replace("\"\"", "\"");
            Ok(Event {
                frame: frame.parse().map_err(|_| bad())?,
                outcome,
                message,
            })
        })
        .collect()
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
/// (created if needed) the centerlines, `report.json`, `pair_latency.csv` (each reconstructed
/// pair's latency and stage times, [`PAIR_LATENCY_HEADER`]) and `events.csv` (`frame,outcome,message` of each frame without a
/// centerline, [`read_events`]); both are streamed as they come, so that memory stays constant
/// whatever the length and the faults. Frames must be `W × H`.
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
    let frames_deck = Arc::clone(&deck);
    let schedule = Arc::new(schedule);
    let latencies = if opts.realtime {
        let clock = WallClock::new();
        let pace = move |t: u64| {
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
            out,
            opts,
            recon,
            &mut report,
        )?
    } else {
        let clock = SimClock::new(0);
        let c = clock.clone();
        let pace = move |t| c.advance_to_us(t);
        run(
            rec,
            deck,
            schedule,
            clock.clone(),
            clock.delay(),
            pace,
            out,
            opts,
            recon,
            &mut report,
        )?
    };
    report.latency_ms = latencies;
    let path = out.join("report.json");
    let text = serde_json::to_string_pretty(&report).map_err(cli_err)?;
    std::fs::write(&path, text + "\n")
        .map_err(|e| cli_err(format!("cannot write {}: {e}", path.display())))?;
    // A frame file that does not decode is a broken recording, not a fault of the rig: the
    // report counts it among the errors, and the replay fails.
    if let (n @ 1.., Some(first)) = frames_deck.decode_failures() {
        return Err(cli_err(format!(
            "{n} recording frame(s) could not be decoded, first {first} (report: {})",
            path.display()
        )));
    }
    Ok(report)
}

/// Pairs in flight between two stages: the depth of each queue.
pub const QUEUE_DEPTH: usize = 2;
/// Frame-buffer pairs of the loop: one per queue slot, one being filled, one being processed.
pub const FRAME_BUFFERS: usize = QUEUE_DEPTH + 2;

type Buffers<const W: usize, const H: usize> = (Box<ImageU16<W, H>>, Box<ImageU16<W, H>>);

/// What the acquisition stage hands to processing.
enum Acquired<const W: usize, const H: usize> {
    Pair {
        frame: u32,
        frames: Buffers<W, H>,
        triggered_at_us: u64,
        acquire_us: u32,
    },
    Fault(Event),
}

/// What processing hands to the output stage.
enum Output {
    Centerline {
        frame: u32,
        branches: Vec<Branch>,
        latency_ms: f64,
        host_ms: f64,
        stages: Option<StageTimings>,
    },
    Event(Event),
}

/// The loop proper, on clock `C`, in three stages joined by bounded queues ([`QUEUE_DEPTH`]):
/// - **acquisition** (a thread): `pace(t)` waits for recording time `t`, then one
///   `BiplaneAcquisition::acquire` into a free buffer pair of the [`FRAME_BUFFERS`] allocated
///   here; it blocks while every buffer is in flight;
/// - **processing** (the caller's thread, whose reconstructor runs the two views on its pinned
///   pool): reconstructs each good pair in order and hands the buffers back;
/// - **output** (a thread): writes the centerline files, counts the outcomes and draws progress.
///
/// A pair's latency runs from its trigger to its centerline: on the host clock (`realtime`) as
/// measured, queueing included; on the simulated clock, the simulated acquisition time plus the
/// host time of the reconstruction (the simulated acquisition never waits for the host, so its
/// outcomes depend only on the recording, the faults and the seed).
#[allow(clippy::too_many_arguments)]
fn run<C, D, R, const W: usize, const H: usize>(
    rec: &Recording,
    deck: Arc<ReplayDeck>,
    schedule: Arc<FaultSchedule>,
    clock: C,
    delay: D,
    mut pace: impl FnMut(u64) + Send,
    out: &Path,
    opts: &Options,
    recon: &mut R,
    report: &mut Report,
) -> CliResult<Latency>
where
    C: Clock + Clone + Send,
    D: DelayNs + Send,
    R: Reconstruct<W, H>,
{
    let mut params = RigParams::for_recording(rec);
    params.seed = opts.seed;
    let mut rig = build(deck, schedule, clock.clone(), delay, &params).map_err(cli_err)?;
    let t_first = rec.frame_meta(0).map(|m| m.a.timestamp_us).unwrap_or(0);
    let times: Vec<u64> = (0..rec.len())
        .map(|k| rec.frame_meta(k).map(|m| m.a.timestamp_us).unwrap_or(0) - t_first)
        .collect();
    let (free_tx, free_rx) = sync_channel::<Buffers<W, H>>(FRAME_BUFFERS);
    for _ in 0..FRAME_BUFFERS {
        // The channel holds FRAME_BUFFERS, so this never blocks.
        let _ = free_tx.send((boxed_zeroed_resident(), boxed_zeroed_resident()));
    }
    let (acq_tx, acq_rx) = sync_channel::<Acquired<W, H>>(QUEUE_DEPTH);
    let (out_tx, out_rx) = sync_channel::<Output>(QUEUE_DEPTH);
    let bar = progress_bar(opts.progress, rec.len());
    // Constant memory whatever the length: percentiles from histograms, each pair's latency
    // streamed to `pair_latency.csv`.
    let mut latencies = LatencyHistogram::new();
    let mut host = LatencyHistogram::new();
    let pairs_path = out.join("pair_latency.csv");
    let pairs_file = std::fs::File::create(&pairs_path)
        .map_err(|e| cli_err(format!("cannot write {}: {e}", pairs_path.display())))?;
    let mut pairs = std::io::BufWriter::new(pairs_file);
    let events_path = out.join("events.csv");
    let events_file = std::fs::File::create(&events_path)
        .map_err(|e| cli_err(format!("cannot write {}: {e}", events_path.display())))?;
    let mut events = std::io::BufWriter::new(events_file);
    // On the simulated clock the helper stages run in the background: a frame grabber writes
    // its frames by DMA, taking no time from the cores, where the replay's decodes the
    // recording's files (about 1 ms a frame), and the reconstruction's view threads are pinned,
    // so a decode on a view's core would delay that view by as much. On the host clock
    // (`realtime`) they keep the caller's priority: the triggers keep the recording's times.
    let background = !opts.realtime;
    std::thread::scope(|s| {
        s.spawn(move || {
            if background {
                run_in_background();
            }
            let mut spare: Option<Buffers<W, H>> = None;
            for (k, &t) in times.iter().enumerate() {
                let Some((mut fa, mut fb)) = spare.take().or_else(|| free_rx.recv().ok()) else {
                    return;
                };
                pace(t);
                let frame = k as u32;
                let msg = match rig.acquisition.acquire(&mut fa, &mut fb) {
                    Ok(pair) => Acquired::Pair {
                        frame,
                        frames: (fa, fb),
                        triggered_at_us: pair.triggered_at_us,
                        acquire_us: pair.latency_us,
                    },
                    Err(e) => {
                        spare = Some((fa, fb));
                        Acquired::Fault(Event {
                            frame,
                            outcome: outcome_name(&e),
                            message: e.to_string(),
                        })
                    }
                };
                if acq_tx.send(msg).is_err() {
                    return;
                }
            }
        });
        let report = &mut *report;
        let latencies = &mut latencies;
        let host = &mut host;
        let writer = s.spawn(move || -> CliResult {
            use std::io::Write as _;
            if background {
                run_in_background();
            }
            let pairs_err =
                |e: std::io::Error| cli_err(format!("cannot write {}: {e}", pairs_path.display()));
            let events_err =
                |e: std::io::Error| cli_err(format!("cannot write {}: {e}", events_path.display()));
            writeln!(pairs, "{PAIR_LATENCY_HEADER}").map_err(pairs_err)?;
            writeln!(events, "{EVENTS_HEADER}").map_err(events_err)?;
            for o in out_rx {
                match o {
                    Output::Centerline {
                        frame,
                        branches,
                        latency_ms,
                        host_ms,
                        stages,
                    } => {
                        let path = out.join(format!("centerline_{frame:04}.csv"));
                        std::fs::write(&path, to_csv(&branches)).map_err(|e| {
                            cli_err(format!("cannot write {}: {e}", path.display()))
                        })?;
                        report.ok += 1;
                        latencies.add(latency_ms);
                        let line = pair_latency_line(frame, latency_ms, host_ms, stages.as_ref());
                        writeln!(pairs, "{line}").map_err(pairs_err)?;
                        host.add(host_ms);
                    }
                    Output::Event(e) => {
                        report.count(e.outcome);
                        report.events += 1;
                        writeln!(events, "{}", event_line(&e)).map_err(events_err)?;
                    }
                }
                bar.inc(1);
            }
            bar.finish_and_clear();
            pairs.flush().map_err(pairs_err)?;
            events.flush().map_err(events_err)?;
            Ok(())
        });
        for msg in acq_rx {
            let o = match msg {
                Acquired::Pair {
                    frame,
                    frames,
                    triggered_at_us,
                    acquire_us,
                } => {
                    let started = Instant::now();
                    let result = recon.reconstruct(&frames.0, &frames.1);
                    let host_us = started.elapsed().as_micros() as u64;
                    let done_us = if opts.realtime {
                        clock.now_us().saturating_sub(triggered_at_us)
                    } else {
                        u64::from(acquire_us) + host_us
                    };
                    // The acquisition may have stopped; the buffers are then simply dropped.
                    let _ = free_tx.send(frames);
                    match result {
                        Ok(branches) => Output::Centerline {
                            frame,
                            branches,
                            latency_ms: done_us as f64 / 1000.0,
                            host_ms: host_us as f64 / 1000.0,
                            stages: recon.last_stages(),
                        },
                        Err(message) => Output::Event(Event {
                            frame,
                            outcome: "recon_error",
                            message,
                        }),
                    }
                }
                Acquired::Fault(e) => Output::Event(e),
            };
            if out_tx.send(o).is_err() {
                break;
            }
        }
        drop(out_tx);
        writer
            .join()
            .unwrap_or_else(|p| std::panic::resume_unwind(p))
    })?;
    report.reconstruct_ms = host.latency();
    Ok(latencies.latency())
}

/// Moves the calling thread to the background: Linux's `SCHED_IDLE`, under which it runs only
/// on a core that no other thread wants (the reconstruction's threads, also under `chrt -f`,
/// preempt it at once). Elsewhere, or where the system refuses, the thread keeps its priority
/// (the outputs are the same; only the latencies may show the helper stages' work).
fn run_in_background() {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: a system call on the calling thread (pid 0) with a valid parameter; lowering
        // a thread's own policy needs no privilege and changes nothing but its scheduling.
        let _ = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
    }
}

/// A progress bar for replays of at least [`PROGRESS_MIN_PAIRS`] pairs when `show` and stderr is
/// a terminal; hidden otherwise.
fn progress_bar(show: bool, pairs: usize) -> ProgressBar {
    if !show || pairs < PROGRESS_MIN_PAIRS || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(pairs as u64), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("replay {bar:40} {pos}/{len} pairs, {per_sec}, eta {eta}")
    {
        bar.set_style(style);
    }
    bar
}

/// Replays shorter than this draw no progress bar.
pub const PROGRESS_MIN_PAIRS: usize = 50;
