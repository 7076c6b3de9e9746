//! The serve loop: VesselNav as the X-ray controller sees it, over a serial link
//! (`docs/protocol.md`). The controller drives; frames come from a recording replayed through the
//! simulated HAL (replay grabbers behind seeded fault wrappers, the real `BiplaneAcquisition`).
//!
//! Commands, answered in order:
//! - `Configure`: checked (period, pulse and timeout non-zero, pulse shorter than the period) and
//!   answered by an idle `Status`, or by `Error` 2 and a `Status` when refused;
//! - `Arm { frames }`: answered by a running `Status`; then `frames` cycles (0 or more than the
//!   recording holds: every frame of the recording), each a trigger at `k · frame_period_us`, one
//!   `FrameDone`, and then the centerline's `Result` chunks, `Error` 5 (reconstruction failed) or
//!   `Error` 4 (acquisition fault); then an idle `Status` with the run's counts. Between cycles the
//!   link is polled: `Disarm` ends the run after the current cycle, `GetStatus` is answered at once,
//!   any other command is refused with `Error` 2;
//! - `Disarm` and `GetStatus` when idle: a `Status`;
//! - a damaged frame: `Error` 1, and the link goes on.
//!
//! Each `Arm` replays the recording from its first frame with a fresh rig, so the same seed gives
//! the same faults at the same cycles in every run. The loop ends when the link closes.

use crate::centerline::{to_csv, Branch};
use crate::error::{cli_err, CliResult};
use crate::replay::Reconstruct;
use embedded_hal::delay::DelayNs;
use embedded_io::{ErrorKind, Read, ReadReady, Write};
use std::path::PathBuf;
use std::sync::Arc;
use vesselnav_core::clock::Clock;
use vesselnav_drivers::acquisition::{AcquireError, AcquisitionParams};
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_drivers::link::{Link, LinkError};
use vesselnav_drivers::protocol::{
    CenterlinePoint, Configure, ErrorReport, FrameDone, Message, Status,
};
use vesselnav_hal_sim::clock::{SimClock, WallClock, WallDelay};
use vesselnav_hal_sim::faults::{FaultRates, FaultSchedule};
use vesselnav_hal_sim::grabber::ReplayDeck;
use vesselnav_hal_sim::recording::Recording;
use vesselnav_hal_sim::rig::{build, RigParams};

/// `Status.state` values.
pub mod state {
    /// Idle.
    pub const IDLE: u8 = 0;
    /// Armed, before the first cycle.
    pub const ARMED: u8 = 1;
    /// Running cycles.
    pub const RUNNING: u8 = 2;
}

/// `Error.code` values.
pub mod code {
    /// A bad packet was received.
    pub const BAD_PACKET: u8 = 1;
    /// The configuration was refused.
    pub const BAD_CONFIG: u8 = 2;
    /// A command that needs an armed run came while idle.
    pub const NOT_ARMED: u8 = 3;
    /// The cycle's acquisition failed.
    pub const ACQUISITION: u8 = 4;
    /// The cycle's reconstruction failed.
    pub const RECONSTRUCTION: u8 = 5;
}

/// How to serve.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ServeOptions {
    /// Fire the triggers on the host clock at the configured period (default: simulated time).
    pub realtime: bool,
    /// Probabilities of injected faults per cycle.
    pub rates: FaultRates,
    /// Seed of the fault schedule and the fault wrappers.
    pub seed: u64,
    /// Also write each centerline as `centerline_NNNN.csv` (`NNNN` = cycle) into this folder.
    pub out: Option<PathBuf>,
}

/// What a serve session did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServeSummary {
    /// Armed runs.
    pub runs: u32,
    /// Cycles over all runs.
    pub cycles: u32,
    /// Cycles whose centerline was sent.
    pub ok: u32,
    /// Damaged frames received.
    pub bad_packets: u32,
}

/// The `FrameDone` outcome of an acquisition error (see `docs/protocol.md`).
pub fn outcome_code(e: &AcquireError) -> u8 {
    match e {
        AcquireError::Dropped { .. } => 1,
        AcquireError::Corrupt { .. } => 2,
        AcquireError::Duplicated { .. } => 3,
        AcquireError::Desynchronised { .. } => 4,
        AcquireError::Late { .. } => 5,
        _ => 6,
    }
}

/// A centerline as protocol points (branch and index as in the CSV contract, f32 millimetres);
/// `None` when a branch id or an index does not fit 16 bits.
pub fn to_points(branches: &[Branch]) -> Option<Vec<CenterlinePoint>> {
    let mut out = Vec::new();
    for (b, br) in branches.iter().enumerate() {
        for (i, p) in br.points.iter().enumerate() {
            out.push(CenterlinePoint {
                branch: u16::try_from(b).ok()?,
                index: u16::try_from(i).ok()?,
                xyz_mm: p.map(|c| c as f32),
            });
        }
    }
    Some(out)
}

/// Checks a `Configure` and turns it into acquisition parameters (the late threshold at half the
/// timeout, the other timings at their defaults).
pub fn acquisition_params(c: &Configure) -> Result<AcquisitionParams, &'static str> {
    if c.frame_period_us == 0 || c.pulse_width_us == 0 || c.timeout_us == 0 {
        return Err("period, pulse width and timeout must be non-zero");
    }
    if c.pulse_width_us >= c.frame_period_us {
        return Err("the pulse must be shorter than the frame period");
    }
    let mut p = AcquisitionParams::DEFAULT;
    p.pulse_width_us = c.pulse_width_us;
    p.timeout_us = c.timeout_us;
    p.late_after_us = c.timeout_us / 2;
    p.max_skew_us = c.max_skew_us;
    p.poll_interval_us = p.poll_interval_us.min(c.timeout_us);
    Ok(p)
}

fn link_err<E: core::fmt::Debug>(e: LinkError<E>) -> crate::error::CliError {
    cli_err(e)
}

/// Serves the controller on `link` until it closes, replaying `rec` through the simulated HAL
/// and reconstructing each good pair with `recon`. Frames must be `W × H`.
pub fn serve<IO, R, const W: usize, const H: usize>(
    link: &mut Link<IO>,
    rec: &Recording,
    opts: &ServeOptions,
    recon: &mut R,
) -> CliResult<ServeSummary>
where
    IO: Read + ReadReady + Write,
    R: Reconstruct<W, H>,
{
    if rec.size() != (W as u32, H as u32) || rec.is_empty() {
        return Err(cli_err(format!(
            "recording frames are {}x{} ({} frames), this loop takes {W}x{H}",
            rec.size().0,
            rec.size().1,
            rec.len()
        )));
    }
    if let Some(dir) = &opts.out {
        std::fs::create_dir_all(dir)
            .map_err(|e| cli_err(format!("cannot create {}: {e}", dir.display())))?;
    }
    let mut summary = ServeSummary::default();
    match session(link, rec, opts, recon, &mut summary) {
        Ok(()) | Err(Stop::Hangup) => Ok(summary),
        Err(Stop::Fail(e)) => Err(e),
    }
}

/// The command loop; returns when the controller hangs up.
fn session<IO, R, const W: usize, const H: usize>(
    link: &mut Link<IO>,
    rec: &Recording,
    opts: &ServeOptions,
    recon: &mut R,
    summary: &mut ServeSummary,
) -> Result<(), Stop>
where
    IO: Read + ReadReady + Write,
    R: Reconstruct<W, H>,
{
    let mut config = Configure {
        frame_period_us: 66_667,
        pulse_width_us: AcquisitionParams::DEFAULT.pulse_width_us,
        timeout_us: AcquisitionParams::DEFAULT.timeout_us,
        max_skew_us: AcquisitionParams::DEFAULT.max_skew_us,
    };
    let mut last = Status {
        state: state::IDLE,
        cycles: 0,
        ok: 0,
        faults: 0,
    };
    loop {
        let packet = match link.recv() {
            Ok(p) => p,
            Err(LinkError::Protocol(_)) => {
                summary.bad_packets += 1;
                send_error(link, code::BAD_PACKET, u32::MAX)?;
                continue;
            }
            Err(LinkError::Io(e)) if embedded_io::Error::kind(&e) == ErrorKind::TimedOut => {
                continue
            }
            Err(e) => return Err(stop(e)),
        };
        match packet.message {
            Message::Configure(c) => {
                if acquisition_params(&c).is_ok() {
                    config = c;
                } else {
                    send_error(link, code::BAD_CONFIG, u32::MAX)?;
                }
                send(
                    link,
                    &Message::Status(Status {
                        state: state::IDLE,
                        ..last
                    }),
                )?;
            }
            Message::Arm { frames } => {
                let n = match frames {
                    0 => rec.len(),
                    f => (f as usize).min(rec.len()),
                } as u32;
                send(
                    link,
                    &Message::Status(Status {
                        state: state::RUNNING,
                        cycles: 0,
                        ok: 0,
                        faults: 0,
                    }),
                )?;
                let run = if opts.realtime {
                    let clock = WallClock::new();
                    let pace = move |t: u64| {
                        let now = clock.now_us();
                        if t > now {
                            std::thread::sleep(std::time::Duration::from_micros(t - now));
                        }
                    };
                    run_armed(
                        link, rec, opts, &config, n, clock, WallDelay, pace, recon, summary,
                    )?
                } else {
                    let clock = SimClock::new(0);
                    let c = clock.clone();
                    let pace = move |t| c.advance_to_us(t);
                    run_armed(
                        link,
                        rec,
                        opts,
                        &config,
                        n,
                        clock.clone(),
                        clock.delay(),
                        pace,
                        recon,
                        summary,
                    )?
                };
                last = run;
                send(link, &Message::Status(last))?;
            }
            Message::Disarm | Message::GetStatus => {
                send(
                    link,
                    &Message::Status(Status {
                        state: state::IDLE,
                        ..last
                    }),
                )?;
            }
            // A VesselNav → controller message sent to VesselNav.
            _ => {
                summary.bad_packets += 1;
                send_error(link, code::BAD_PACKET, u32::MAX)?;
            }
        }
    }
}

/// Why a session stops.
enum Stop {
    /// The controller hung up: the port failed or closed (a pty's tcdrain also fails once the
    /// other side has read the last bytes and closed).
    Hangup,
    /// Anything else.
    Fail(crate::error::CliError),
}

impl From<crate::error::CliError> for Stop {
    fn from(e: crate::error::CliError) -> Self {
        Self::Fail(e)
    }
}

fn stop<E: core::fmt::Debug>(e: LinkError<E>) -> Stop {
    match e {
        LinkError::Io(_) | LinkError::Closed => Stop::Hangup,
        e => Stop::Fail(link_err(e)),
    }
}

fn send<IO: Read + Write>(link: &mut Link<IO>, m: &Message) -> Result<(), Stop> {
    link.send(m).map(|_| ()).map_err(stop)
}

fn send_error<IO: Read + Write>(link: &mut Link<IO>, code: u8, cycle: u32) -> Result<(), Stop> {
    send(link, &Message::Error(ErrorReport { code, cycle }))
}

/// One armed run of `n` cycles on clock `C`; `pace(t)` waits for time `t` since the run began.
#[allow(clippy::too_many_arguments)]
fn run_armed<IO, R, C, D, const W: usize, const H: usize>(
    link: &mut Link<IO>,
    rec: &Recording,
    opts: &ServeOptions,
    config: &Configure,
    n: u32,
    clock: C,
    delay: D,
    mut pace: impl FnMut(u64),
    recon: &mut R,
    summary: &mut ServeSummary,
) -> Result<Status, Stop>
where
    IO: Read + ReadReady + Write,
    R: Reconstruct<W, H>,
    C: Clock + Clone,
    D: DelayNs,
{
    let schedule = FaultSchedule::seeded(&opts.rates, opts.seed, n).map_err(cli_err)?;
    let mut params = RigParams::for_recording(rec);
    params.seed = opts.seed;
    let expected_skew = params.acquisition.expected_skew_us;
    params.acquisition = acquisition_params(config).map_err(cli_err)?;
    params.acquisition.expected_skew_us = expected_skew;
    let deck = ReplayDeck::new(rec.clone());
    let mut rig =
        build(deck, Arc::new(schedule), clock.clone(), delay, &params).map_err(cli_err)?;
    let mut fa = boxed_zeroed::<vesselnav_core::image::ImageU16<W, H>>();
    let mut fb = boxed_zeroed::<vesselnav_core::image::ImageU16<W, H>>();
    summary.runs += 1;
    let mut run = Status {
        state: state::RUNNING,
        cycles: 0,
        ok: 0,
        faults: 0,
    };
    let start = clock.now_us();
    let mut disarmed = false;
    for k in 0..n {
        pace(start + u64::from(k) * u64::from(config.frame_period_us));
        let outcome = rig.acquisition.acquire(&mut fa, &mut fb);
        let (code, latency_us) = match &outcome {
            Ok(pair) => (0, pair.latency_us),
            Err(e) => (outcome_code(e), 0),
        };
        send(
            link,
            &Message::FrameDone(FrameDone {
                cycle: k,
                outcome: code,
                latency_us,
            }),
        )?;
        run.cycles += 1;
        summary.cycles += 1;
        match outcome {
            Ok(_) => {
                let result = recon.reconstruct(&fa, &fb);
                match result.ok().and_then(|b| to_points(&b).map(|p| (b, p))) {
                    Some((branches, points)) if !points.is_empty() => {
                        link.send_centerline(k, &points).map_err(stop)?;
                        run.ok += 1;
                        summary.ok += 1;
                        if let Some(dir) = &opts.out {
                            let path = dir.join(format!("centerline_{k:04}.csv"));
                            std::fs::write(&path, to_csv(&branches)).map_err(|e| {
                                cli_err(format!("cannot write {}: {e}", path.display()))
                            })?;
                        }
                    }
                    _ => send_error(link, code::RECONSTRUCTION, k)?,
                }
            }
            Err(_) => send_error(link, code::ACQUISITION, k)?,
        }
        run.faults = run.cycles - run.ok;
        // Commands that came during the cycle.
        loop {
            match link.try_recv() {
                Ok(None) => break,
                Ok(Some(p)) => match p.message {
                    Message::Disarm => disarmed = true,
                    Message::GetStatus => send(link, &Message::Status(run))?,
                    _ => send_error(link, code::BAD_CONFIG, k)?,
                },
                Err(LinkError::Protocol(_)) => {
                    summary.bad_packets += 1;
                    send_error(link, code::BAD_PACKET, u32::MAX)?;
                }
                Err(e) => return Err(stop(e)),
            }
        }
        if disarmed {
            break;
        }
    }
    run.state = state::IDLE;
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: Configure = Configure {
        frame_period_us: 66_667,
        pulse_width_us: 100,
        timeout_us: 50_000,
        max_skew_us: 700,
    };

    #[test]
    fn a_configuration_maps_onto_the_acquisition_or_is_refused() {
        let p = acquisition_params(&GOOD).unwrap();
        assert_eq!(
            (
                p.pulse_width_us,
                p.timeout_us,
                p.late_after_us,
                p.max_skew_us
            ),
            (100, 50_000, 25_000, 700)
        );
        for bad in [
            Configure {
                frame_period_us: 0,
                ..GOOD
            },
            Configure {
                pulse_width_us: 0,
                ..GOOD
            },
            Configure {
                timeout_us: 0,
                ..GOOD
            },
            Configure {
                pulse_width_us: 66_667,
                ..GOOD
            },
        ] {
            assert!(acquisition_params(&bad).is_err(), "{bad:?} accepted");
        }
        // A timeout shorter than the default poll interval still polls at least once.
        let short = acquisition_params(&Configure {
            timeout_us: 40,
            ..GOOD
        })
        .unwrap();
        assert!(short.poll_interval_us <= short.timeout_us && short.poll_interval_us >= 1);
    }

    #[test]
    fn centerlines_become_protocol_points_or_none_when_too_long() {
        let b = |n: usize| Branch {
            points: (0..n).map(|i| [i as f64, 0.5, -1.0]).collect(),
            radii: vec![],
        };
        let p = to_points(&[b(2), b(3)]).unwrap();
        assert_eq!(p.len(), 5);
        assert_eq!(
            (p[4].branch, p[4].index, p[4].xyz_mm),
            (1, 2, [2.0, 0.5, -1.0])
        );
        assert!(to_points(&[b(usize::from(u16::MAX) + 2)]).is_none());
    }
}
