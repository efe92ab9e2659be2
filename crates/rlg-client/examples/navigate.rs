//! An example navigation process: subscribes to rlgd's stripped rates and
//! integrates the case attitude (relative to the attitude at start: no earth
//! rate, no levelling; this shows how to consume the increments, it is not
//! an INS) with a two-sample coning correction:
//!
//! ```text
//! phi_k = dtheta_k + (1/12) dtheta_{k-1} x dtheta_k,   q_k = q_{k-1} * exp(phi_k)
//! ```
//!
//! Once per second it prints roll, pitch and yaw in degrees, the message
//! count, gaps (messages this process lost: it read too slowly) and the
//! valid mask. Exits after `--seconds N`, or on Ctrl-C / SIGTERM.
//!
//! ```text
//! cargo run -p rlg-client --example navigate -- --seconds 10
//! ```

use std::process::ExitCode;
use std::time::{Duration, Instant};

use nalgebra::{UnitQuaternion, Vector3};
use rlg_client::{
    ClientError, RateClient, RateFlags, SeqEvent, SeqTracker, DEFAULT_BUFFER, VALID_ALL,
};

const USAGE: &str = "usage: navigate [--seconds N] [--buffer SAMPLES] [--name NODE_NAME]";

/// How often Ctrl-C is looked for while messages keep arriving.
const SIGNAL_CHECK: Duration = Duration::from_millis(50);

struct Args {
    seconds: Option<f64>,
    buffer: usize,
    name: String,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        seconds: None,
        buffer: DEFAULT_BUFFER,
        name: "rlg-navigate".to_string(),
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = |what: &str| it.next().ok_or_else(|| format!("{a} needs {what}"));
        match a.as_str() {
            "--seconds" => {
                let v = value("a number of seconds")?;
                let s: f64 = v
                    .parse()
                    .map_err(|_| format!("--seconds: `{v}` is not a number"))?;
                if !(s.is_finite() && s > 0.0) {
                    return Err(format!("--seconds: `{v}` must be > 0"));
                }
                args.seconds = Some(s);
            }
            "--buffer" => {
                let v = value("a sample count")?;
                args.buffer = v
                    .parse()
                    .map_err(|_| format!("--buffer: `{v}` is not a count"))?;
            }
            "--name" => args.name = value("a node name")?,
            "-h" | "--help" => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    Ok(args)
}

/// "xyz" with '-' for each axis that is not valid.
fn mask(valid: u16) -> String {
    ['x', 'y', 'z']
        .iter()
        .enumerate()
        .map(|(i, &c)| if valid & (1 << i) != 0 { c } else { '-' })
        .collect()
}

fn flag_names(flags: RateFlags) -> String {
    let v: Vec<&str> = flags.iter_names().map(|(n, _)| n).collect();
    if v.is_empty() {
        "-".into()
    } else {
        v.join(",")
    }
}

/// The strapdown attitude update with two-sample coning correction.
struct Attitude {
    q: UnitQuaternion<f64>,
    prev: Option<Vector3<f64>>,
}

impl Attitude {
    fn new() -> Self {
        Self {
            q: UnitQuaternion::identity(),
            prev: None,
        }
    }

    /// `adjacent`: the previous increment is the interval just before this
    /// one (false after a gap or a reset: no coning term across it).
    fn update(&mut self, dtheta: [f64; 3], adjacent: bool) {
        let d = Vector3::from(dtheta);
        let phi = match self.prev {
            Some(p) if adjacent => d + p.cross(&d) / 12.0,
            _ => d,
        };
        self.q *= UnitQuaternion::from_scaled_axis(phi);
        self.q.renormalize_fast();
        self.prev = Some(d);
    }

    /// Roll, pitch, yaw in degrees.
    fn rpy_deg(&self) -> [f64; 3] {
        let (r, p, y) = self.q.euler_angles();
        [r.to_degrees(), p.to_degrees(), y.to_degrees()]
    }
}

/// Per-second summary.
struct Window {
    messages: u64,
    valid_and: u16,
    flags_or: RateFlags,
}

impl Window {
    fn new() -> Self {
        Self {
            messages: 0,
            valid_and: VALID_ALL,
            flags_or: RateFlags::empty(),
        }
    }
}

fn print_line(
    t: f64,
    att: &Attitude,
    seq: &SeqTracker,
    win: &Window,
    last_valid: Option<u16>,
    client: &RateClient,
) {
    let [r, p, y] = att.rpy_deg();
    let valid = match (win.messages, last_valid) {
        (0, _) | (_, None) => "none".to_string(),
        (_, Some(last)) => format!("{} (whole second {})", mask(last), mask(win.valid_and)),
    };
    let daemon = if client.publisher_count() == 0 {
        "  [no publisher: daemon gone?]"
    } else {
        ""
    };
    println!(
        "t={t:7.1}s roll={r:9.4} pitch={p:9.4} yaw={y:9.4} deg  msgs={} (+{}) gaps={} lost={} resets={} \
         valid={valid} flags={}{daemon}",
        seq.messages(),
        win.messages,
        seq.gaps(),
        seq.missing_periods(),
        seq.resets(),
        flag_names(win.flags_or),
    );
}

fn run(args: Args) -> Result<(), ClientError> {
    let mut client = RateClient::builder(&args.name)
        .buffer(args.buffer)
        .handle_signals(true)
        .open()?;
    eprintln!(
        "navigate: subscribed to {} (buffer {})",
        rlg_client::RATE_SERVICE,
        client.buffer_size()
    );

    let start = Instant::now();
    let end = args.seconds.map(|s| start + Duration::from_secs_f64(s));
    let mut next_print = start + Duration::from_secs(1);
    let mut next_signal_check = start + SIGNAL_CHECK;
    let mut att = Attitude::new();
    let mut seq = SeqTracker::new();
    let mut win = Window::new();
    let mut last_valid = None;

    loop {
        let now = Instant::now();
        if end.is_some_and(|e| now >= e) {
            break;
        }
        if now >= next_signal_check {
            if client.termination_requested() {
                eprintln!("navigate: termination requested");
                break;
            }
            next_signal_check = now + SIGNAL_CHECK;
        }
        if now >= next_print {
            print_line(
                (now - start).as_secs_f64(),
                &att,
                &seq,
                &win,
                last_valid,
                &client,
            );
            win = Window::new();
            while next_print <= now {
                next_print += Duration::from_secs(1);
            }
        }
        let mut until = next_print.min(next_signal_check);
        if let Some(e) = end {
            until = until.min(e);
        }
        match client.recv_timeout(until.saturating_duration_since(now))? {
            Some(msg) => {
                let adjacent = seq.observe(&msg) == SeqEvent::InOrder;
                att.update(msg.dtheta_rad, adjacent);
                win.messages += 1;
                win.valid_and &= msg.valid;
                win.flags_or |= msg.rate_flags();
                last_valid = Some(msg.valid);
            }
            // Timed out or a signal cut the wait short: look for Ctrl-C now.
            None => next_signal_check = Instant::now(),
        }
    }
    print_line(
        start.elapsed().as_secs_f64(),
        &att,
        &seq,
        &win,
        last_valid,
        &client,
    );
    let a = seq.angle_rad();
    println!(
        "integrated angle x={:.6} y={:.6} z={:.6} rad over {} messages, {} gaps ({} sample periods lost)",
        a[0],
        a[1],
        a[2],
        seq.messages(),
        seq.gaps(),
        seq.missing_periods()
    );
    Ok(())
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("navigate: {e}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e @ ClientError::NoDaemon { .. }) => {
            eprintln!("navigate: {e}");
            ExitCode::from(3)
        }
        Err(e) => {
            eprintln!("navigate: {e}");
            ExitCode::FAILURE
        }
    }
}
