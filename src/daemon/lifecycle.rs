//! The supervisor's rules as a pure state machine: which stage starts when,
//! what an exit means, where a successor resumes, when the pipeline stops.
//!
//! [`Supervisor`] does no I/O and reads no clock: the adapter
//! (`supervisor::run`) spawns, waits for and kills the child processes,
//! reads the services, and passes every time in as an [`Instant`]. The rules:
//!
//! * **Start order**: [`Stage::START_ORDER`], fusion, the three workers, the
//!   driver; the driver only once [`CONSUMERS`] stages subscribe to
//!   `rlg/raw`, or after [`CONSUMER_WAIT`] (see [`Supervisor::driver_gate`]).
//! * **What counts as a crash**: every exit except the driver's exit 0 (its
//!   source ended) and its input-error code (its recording cannot be read
//!   on): a worker or fusion that exits 0 is restarted too.
//! * **Backoff**: a crashed stage restarts after its backoff, which starts at
//!   [`FIRST_BACKOFF`] and doubles per crash up to [`MAX_BACKOFF`]. It is
//!   per stage and never reset within a run (only a new [`Supervisor`]
//!   starts at [`FIRST_BACKOFF`] again).
//! * **Resume points** ([`Resume`]): a restarted fusion resumes after the
//!   last `rlg/rate` sample it published, a restarted driver after the last
//!   `rlg/raw` sample with its clock origin, a worker from scratch.
//! * **Stop**: on SIGINT/SIGTERM at once; after the driver finished, once
//!   fusion has drained (`rlg/rate` quiet for [`DRAIN_QUIET`] and at least
//!   [`DRAIN_MIN`] after the driver's end). Then every stage in
//!   [`Stage::STOP_ORDER`] (driver, workers, fusion), each SIGTERM and
//!   SIGKILL after [`STOP_GRACE`].

use std::process::ExitStatus;
use std::time::{Duration, Instant};

/// Delay before the first restart of a crashed stage: short, because a dead
/// driver's gap is stripped as one long sample and a dead worker is stood in
/// for until its successor runs.
pub const FIRST_BACKOFF: Duration = Duration::from_millis(20);

/// The longest backoff (the doubling stops here).
pub const MAX_BACKOFF: Duration = Duration::from_secs(5);

/// How long a stage has between SIGTERM and SIGKILL at the stop.
pub const STOP_GRACE: Duration = Duration::from_secs(2);

/// Subscribers of `rlg/raw` (fusion and the three workers) the driver waits
/// for: a sample published before a worker listens would be stood in for
/// with nominal parameters.
pub const CONSUMERS: usize = 4;

/// How long the driver waits for the [`CONSUMERS`] before it starts anyway.
pub const CONSUMER_WAIT: Duration = Duration::from_secs(10);

/// After the driver's end: `rlg/rate` quiet this long means fusion drained.
pub const DRAIN_QUIET: Duration = Duration::from_secs(1);

/// After the driver's end: the least time before the stop.
pub const DRAIN_MIN: Duration = Duration::from_millis(200);

/// A gyro axis (a worker's). Local until `rlg-types` has its `Axis`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// x
    X,
    /// y
    Y,
    /// z
    Z,
}

impl Axis {
    /// x, y, z.
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

    /// 0, 1, 2: the index of per-axis arrays and of `AXIS_SERVICES`.
    pub const fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// `x`, `y`, `z`: as `--axis` takes it.
    pub const fn as_str(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
        }
    }
}

/// One stage of the pipeline, a child process of the supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stage {
    /// `rlgd fusion`: the three axes into `rlg/rate`.
    Fusion,
    /// `rlgd estimator --axis <a>`: one axis's dither stripper.
    Worker(Axis),
    /// `rlgd driver`: the source into `rlg/raw`.
    Driver,
}

impl Stage {
    /// Every stage, in start order: the consumers first, the source last.
    /// Also the order of `rlg/stages` (`rlg_ipc::STAGE_NAMES`) and of
    /// [`Stage::index`].
    pub const START_ORDER: [Stage; 5] = [
        Stage::Fusion,
        Stage::Worker(Axis::X),
        Stage::Worker(Axis::Y),
        Stage::Worker(Axis::Z),
        Stage::Driver,
    ];

    /// Every stage, in stop order: the source first, the consumers last.
    pub const STOP_ORDER: [Stage; 5] = [
        Stage::Driver,
        Stage::Worker(Axis::X),
        Stage::Worker(Axis::Y),
        Stage::Worker(Axis::Z),
        Stage::Fusion,
    ];

    /// The stage's place in [`Stage::START_ORDER`] (0..5).
    pub const fn index(self) -> usize {
        match self {
            Stage::Fusion => 0,
            Stage::Worker(a) => 1 + a.index(),
            Stage::Driver => 4,
        }
    }

    /// The name in logs and on `rlg/stages`.
    pub const fn name(self) -> &'static str {
        match self {
            Stage::Fusion => "fusion",
            Stage::Worker(Axis::X) => "estimator-x",
            Stage::Worker(Axis::Y) => "estimator-y",
            Stage::Worker(Axis::Z) => "estimator-z",
            Stage::Driver => "driver",
        }
    }

    /// The `rlgd` subcommand that runs the stage (before the common and
    /// the stage's own arguments).
    pub const fn command(self) -> &'static [&'static str] {
        match self {
            Stage::Fusion => &["fusion"],
            Stage::Worker(Axis::X) => &["estimator", "--axis", "x"],
            Stage::Worker(Axis::Y) => &["estimator", "--axis", "y"],
            Stage::Worker(Axis::Z) => &["estimator", "--axis", "z"],
            Stage::Driver => &["driver"],
        }
    }
}

/// How a stage's process ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// It exited with this code.
    Code(i32),
    /// A signal ended it.
    Signal(i32),
}

impl From<ExitStatus> for Exit {
    fn from(st: ExitStatus) -> Self {
        use std::os::unix::process::ExitStatusExt;
        match st.code() {
            Some(c) => Exit::Code(c),
            // a reaped process has a code or a signal; 0 stands for neither
            None => Exit::Signal(st.signal().unwrap_or(0)),
        }
    }
}

/// The newest `rlg/raw` sample the supervisor saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawAt {
    /// Its sequence number.
    pub seq: u64,
    /// Its time, CLOCK_MONOTONIC ns.
    pub t_ns: u64,
}

/// What the stages published last, as the supervisor saw it (read just
/// before [`Supervisor::on_exit`]: where a successor resumes).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Published {
    /// The last `rlg/rate` sequence number that is not a republished one
    /// (`None`: fusion published nothing yet).
    pub rate_seq: Option<u64>,
    /// The newest `rlg/raw` sample (`None`: none yet).
    pub raw: Option<RawAt>,
}

/// Where a restarted stage resumes (its predecessor's last output).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resume {
    /// Fusion: `--resume-after <seq>`, the last `rlg/rate` sample published.
    AfterSeq(u64),
    /// Driver: `--resume-after <seq> --resume-t0-ns <t0_ns>`, the last
    /// `rlg/raw` sample and the stream's time origin: sample `k` latches at
    /// `t0_ns + (k + 1) * period_ns`, so `t0_ns = t_ns - (seq + 1) *
    /// period_ns` (saturating at 0) with the last sample's `t_ns`.
    AfterSeqAt {
        /// The last sample published.
        seq: u64,
        /// The stream's clock origin, ns.
        t0_ns: u64,
    },
}

impl Resume {
    /// The last sample the predecessor published.
    pub const fn seq(self) -> u64 {
        match self {
            Resume::AfterSeq(seq) | Resume::AfterSeqAt { seq, .. } => seq,
        }
    }

    /// The stage's command-line arguments for it.
    pub fn args(self) -> Vec<String> {
        match self {
            Resume::AfterSeq(seq) => vec!["--resume-after".into(), seq.to_string()],
            Resume::AfterSeqAt { seq, t0_ns } => vec![
                "--resume-after".into(),
                seq.to_string(),
                "--resume-t0-ns".into(),
                t0_ns.to_string(),
            ],
        }
    }
}

/// Why the driver finished (it is not restarted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// It exited 0: the source ended. Drain, then stop.
    SourceEnded,
    /// It exited with the input-error code: its recording cannot be read
    /// on (a restart would replay it and fail the same way). Drain, stop,
    /// then fail the run.
    InputFailed,
}

/// What the adapter does about an exited stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Start it again at `at` (= now + `backoff`; [`Supervisor::due`] says
    /// when), resuming at `resume`.
    Restart {
        /// When.
        at: Instant,
        /// The backoff that `at` is after.
        backoff: Duration,
        /// Where the successor resumes (`None`: from scratch).
        resume: Option<Resume>,
    },
    /// The driver finished: the pipeline stops once fusion drained
    /// ([`Supervisor::should_stop`]).
    Finish(End),
}

/// Whether the driver may start ([`Supervisor::driver_gate`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gate {
    /// Not yet: wait and ask again.
    Wait,
    /// Start it: every consumer subscribed (or a stop was requested; the
    /// driver then starts and is stopped at once, as every stage is).
    Go,
    /// Start it: the consumers did not all subscribe within
    /// [`CONSUMER_WAIT`].
    GoWithoutAll,
}

/// One stage's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Run {
    /// Not started yet.
    Idle,
    /// Its process runs.
    Running,
    /// Crashed: restarts at `at`.
    Backoff { at: Instant, resume: Option<Resume> },
    /// The driver ended; not restarted.
    Finished,
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    run: Run,
    /// The next crash's backoff.
    backoff: Duration,
    restarts: u32,
}

/// The supervisor's state: every stage's run state, backoff and restarts,
/// the driver's end, a requested stop.
#[derive(Debug, Clone)]
pub struct Supervisor {
    slots: [Slot; 5],
    /// The sampling period, ns (for the driver's [`Resume::AfterSeqAt`]).
    period_ns: u64,
    /// The driver's exit code for "the recording cannot be read on".
    input_exit_code: i32,
    /// The driver's end and when it was seen.
    end: Option<(End, Instant)>,
    /// SIGINT/SIGTERM arrived.
    signalled: bool,
}

impl Supervisor {
    /// A supervisor of not yet started stages. `period_ns`: the sampling
    /// period; `input_exit_code`: the driver's exit code for an unreadable
    /// recording (`driver::EXIT_INPUT`).
    pub fn new(period_ns: u64, input_exit_code: i32) -> Self {
        Self {
            slots: [Slot {
                run: Run::Idle,
                backoff: FIRST_BACKOFF,
                restarts: 0,
            }; 5],
            period_ns,
            input_exit_code,
            end: None,
            signalled: false,
        }
    }

    /// Whether the driver may start, `waited` after the wait began, with
    /// `subscribers` on `rlg/raw`.
    pub fn driver_gate(&self, subscribers: usize, waited: Duration) -> Gate {
        if subscribers >= CONSUMERS || self.signalled {
            Gate::Go
        } else if waited > CONSUMER_WAIT {
            Gate::GoWithoutAll
        } else {
            Gate::Wait
        }
    }

    /// The adapter started `stage` (its first start, in
    /// [`Stage::START_ORDER`]).
    pub fn started(&mut self, stage: Stage) {
        self.slots[stage.index()].run = Run::Running;
    }

    /// `stage` exited with `exit` at `now`; `published`: what the stages
    /// published last (where a successor resumes).
    pub fn on_exit(
        &mut self,
        stage: Stage,
        exit: Exit,
        published: &Published,
        now: Instant,
    ) -> Action {
        let end = match (stage, exit) {
            (Stage::Driver, Exit::Code(0)) => Some(End::SourceEnded),
            (Stage::Driver, Exit::Code(c)) if c == self.input_exit_code => Some(End::InputFailed),
            _ => None,
        };
        if let Some(end) = end {
            self.slots[stage.index()].run = Run::Finished;
            self.end.get_or_insert((end, now));
            return Action::Finish(end);
        }
        let resume = self.resume_point(stage, published);
        let slot = &mut self.slots[stage.index()];
        let backoff = slot.backoff;
        let at = now + backoff;
        slot.backoff = (backoff * 2).min(MAX_BACKOFF);
        slot.run = Run::Backoff { at, resume };
        Action::Restart {
            at,
            backoff,
            resume,
        }
    }

    /// Where a successor of `stage` resumes.
    fn resume_point(&self, stage: Stage, published: &Published) -> Option<Resume> {
        match stage {
            Stage::Fusion => published.rate_seq.map(Resume::AfterSeq),
            Stage::Driver => published.raw.map(|r| Resume::AfterSeqAt {
                seq: r.seq,
                t0_ns: r
                    .t_ns
                    .saturating_sub(r.seq.saturating_add(1).saturating_mul(self.period_ns)),
            }),
            Stage::Worker(_) => None,
        }
    }

    /// The next stage whose backoff ended by `now`, in start order, and
    /// where it resumes; counts it as restarted and running (the adapter
    /// starts it). Call until `None`.
    pub fn due(&mut self, now: Instant) -> Option<(Stage, Option<Resume>)> {
        Stage::START_ORDER.into_iter().find_map(|stage| {
            let slot = &mut self.slots[stage.index()];
            match slot.run {
                Run::Backoff { at, resume } if now >= at => {
                    slot.run = Run::Running;
                    slot.restarts += 1;
                    Some((stage, resume))
                }
                _ => None,
            }
        })
    }

    /// SIGINT or SIGTERM arrived: stop now (and let the driver start if it
    /// still waits, see [`Gate::Go`]).
    pub fn on_signal(&mut self) {
        self.signalled = true;
    }

    /// Whether the pipeline stops now: a signal arrived, or the driver
    /// finished at least [`DRAIN_MIN`] ago and the last `rlg/rate` sample
    /// (`last_rate`) is more than [`DRAIN_QUIET`] old.
    pub fn should_stop(&self, now: Instant, last_rate: Instant) -> bool {
        self.signalled
            || self.end.is_some_and(|(_, t)| {
                now.saturating_duration_since(last_rate) > DRAIN_QUIET
                    && now.saturating_duration_since(t) > DRAIN_MIN
            })
    }

    /// The stop: every stage in [`Stage::STOP_ORDER`] with its grace
    /// between SIGTERM and SIGKILL.
    pub fn stop_plan(&self) -> [(Stage, Duration); 5] {
        Stage::STOP_ORDER.map(|s| (s, STOP_GRACE))
    }

    /// How the driver ended (`None`: it did not).
    pub fn end(&self) -> Option<End> {
        self.end.map(|(e, _)| e)
    }

    /// Every stage runs, or finished (systemd's "all stages up").
    pub fn all_up(&self) -> bool {
        self.slots
            .iter()
            .all(|s| matches!(s.run, Run::Running | Run::Finished))
    }

    /// Whether `stage`'s process runs (or should: started, not yet exited).
    pub fn is_running(&self, stage: Stage) -> bool {
        self.slots[stage.index()].run == Run::Running
    }

    /// How often `stage` was restarted.
    pub fn restarts(&self, stage: Stage) -> u32 {
        self.slots[stage.index()].restarts
    }

    /// Restarts of every stage.
    pub fn total_restarts(&self) -> u32 {
        self.slots.iter().map(|s| s.restarts).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD_NS: u64 = 1_000_000; // 1 kHz
    const INPUT: i32 = 3;
    const CRASH: Exit = Exit::Signal(9);

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    /// A supervisor with every stage started at `t0`.
    fn running() -> (Supervisor, Instant) {
        let mut sut = Supervisor::new(PERIOD_NS, INPUT);
        for s in Stage::START_ORDER {
            sut.started(s);
        }
        (sut, Instant::now())
    }

    fn nothing() -> Published {
        Published::default()
    }

    fn backoff_of(a: Action) -> Duration {
        match a {
            Action::Restart { backoff, .. } => backoff,
            other => panic!("not a restart: {other:?}"),
        }
    }

    #[test]
    fn start_order_is_fusion_the_workers_then_the_driver() {
        assert_eq!(
            Stage::START_ORDER.map(Stage::name),
            [
                "fusion",
                "estimator-x",
                "estimator-y",
                "estimator-z",
                "driver"
            ]
        );
    }

    #[test]
    fn stop_order_is_the_driver_the_workers_then_fusion() {
        let (sut, _) = running();
        assert_eq!(
            sut.stop_plan().map(|(s, g)| (s.name(), g)),
            [
                ("driver", STOP_GRACE),
                ("estimator-x", STOP_GRACE),
                ("estimator-y", STOP_GRACE),
                ("estimator-z", STOP_GRACE),
                ("fusion", STOP_GRACE),
            ]
        );
        assert_eq!(STOP_GRACE, Duration::from_secs(2));
    }

    #[test]
    fn stage_index_is_the_order_of_the_stages_service() {
        assert_eq!(Stage::START_ORDER.map(Stage::name), rlg_ipc::STAGE_NAMES);
        for (i, s) in Stage::START_ORDER.into_iter().enumerate() {
            assert_eq!(s.index(), i);
        }
        for a in Axis::ALL {
            assert!(rlg_ipc::AXIS[a.index()].name().ends_with(a.as_str()));
        }
    }

    #[test]
    fn stage_commands_are_the_rlgd_subcommands() {
        assert_eq!(Stage::Fusion.command(), ["fusion"]);
        assert_eq!(
            Stage::Worker(Axis::Y).command(),
            ["estimator", "--axis", "y"]
        );
        assert_eq!(Stage::Driver.command(), ["driver"]);
    }

    #[test]
    fn the_driver_waits_until_all_four_consumers_subscribe() {
        let sut = Supervisor::new(PERIOD_NS, INPUT);
        assert_eq!(sut.driver_gate(3, ms(9_999)), Gate::Wait);
        assert_eq!(sut.driver_gate(4, Duration::ZERO), Gate::Go);
        assert_eq!(sut.driver_gate(5, Duration::ZERO), Gate::Go);
    }

    #[test]
    fn the_driver_starts_anyway_after_10_s_without_all_consumers() {
        let sut = Supervisor::new(PERIOD_NS, INPUT);
        assert_eq!(sut.driver_gate(0, CONSUMER_WAIT), Gate::Wait);
        assert_eq!(
            sut.driver_gate(0, CONSUMER_WAIT + ms(1)),
            Gate::GoWithoutAll
        );
        assert_eq!(CONSUMER_WAIT, Duration::from_secs(10));
    }

    #[test]
    fn a_signal_opens_the_driver_gate() {
        let mut sut = Supervisor::new(PERIOD_NS, INPUT);
        sut.on_signal();
        assert_eq!(sut.driver_gate(0, Duration::ZERO), Gate::Go);
    }

    #[test]
    fn a_crashed_stage_restarts_after_20_ms() {
        let (mut sut, t0) = running();
        let a = sut.on_exit(Stage::Worker(Axis::X), CRASH, &nothing(), t0);
        assert_eq!(
            a,
            Action::Restart {
                at: t0 + ms(20),
                backoff: ms(20),
                resume: None
            }
        );
        assert!(!sut.is_running(Stage::Worker(Axis::X)));
        assert_eq!(sut.due(t0 + ms(19)), None);
        assert_eq!(sut.due(t0 + ms(20)), Some((Stage::Worker(Axis::X), None)));
        assert!(sut.is_running(Stage::Worker(Axis::X)));
        assert_eq!(sut.due(t0 + ms(20)), None, "due once");
        assert_eq!(sut.restarts(Stage::Worker(Axis::X)), 1);
    }

    #[test]
    fn backoff_doubles_per_crash_up_to_5_s() {
        let (mut sut, mut now) = running();
        let mut seen = Vec::new();
        for _ in 0..11 {
            let b = backoff_of(sut.on_exit(Stage::Fusion, CRASH, &nothing(), now));
            seen.push(b.as_millis());
            now += b;
            assert_eq!(sut.due(now).map(|(s, _)| s), Some(Stage::Fusion));
        }
        assert_eq!(
            seen,
            [20, 40, 80, 160, 320, 640, 1280, 2560, 5000, 5000, 5000]
        );
        assert_eq!(sut.restarts(Stage::Fusion), 11);
    }

    #[test]
    fn backoff_is_never_reset_within_a_run() {
        // a restarted stage that then runs for an hour keeps its backoff
        let (mut sut, t0) = running();
        assert_eq!(
            backoff_of(sut.on_exit(Stage::Driver, CRASH, &nothing(), t0)),
            ms(20)
        );
        assert!(sut.due(t0 + ms(20)).is_some());
        let later = t0 + Duration::from_secs(3600);
        assert_eq!(
            backoff_of(sut.on_exit(Stage::Driver, CRASH, &nothing(), later)),
            ms(40)
        );
        // only a new supervisor starts from 20 ms again
        let (mut fresh, _) = running();
        assert_eq!(
            backoff_of(fresh.on_exit(Stage::Driver, CRASH, &nothing(), later)),
            ms(20)
        );
    }

    #[test]
    fn backoff_is_per_stage() {
        let (mut sut, t0) = running();
        sut.on_exit(Stage::Worker(Axis::Z), CRASH, &nothing(), t0);
        let b = backoff_of(sut.on_exit(Stage::Worker(Axis::Y), CRASH, &nothing(), t0));
        assert_eq!(b, ms(20));
    }

    #[test]
    fn due_stages_come_in_start_order() {
        let (mut sut, t0) = running();
        sut.on_exit(Stage::Driver, CRASH, &nothing(), t0);
        sut.on_exit(Stage::Worker(Axis::Z), CRASH, &nothing(), t0);
        sut.on_exit(Stage::Fusion, CRASH, &nothing(), t0);
        let now = t0 + ms(20);
        let order: Vec<Stage> = std::iter::from_fn(|| sut.due(now).map(|(s, _)| s)).collect();
        assert_eq!(
            order,
            [Stage::Fusion, Stage::Worker(Axis::Z), Stage::Driver]
        );
        assert_eq!(sut.total_restarts(), 3);
    }

    #[test]
    fn a_worker_or_fusion_exiting_0_is_a_crash() {
        let (mut sut, t0) = running();
        for s in [Stage::Fusion, Stage::Worker(Axis::X)] {
            assert!(matches!(
                sut.on_exit(s, Exit::Code(0), &nothing(), t0),
                Action::Restart { .. }
            ));
        }
        // the input-error code means nothing from a stage other than the driver
        assert!(matches!(
            sut.on_exit(Stage::Worker(Axis::Y), Exit::Code(INPUT), &nothing(), t0),
            Action::Restart { .. }
        ));
        assert_eq!(sut.end(), None);
    }

    #[test]
    fn a_driver_killed_or_failing_otherwise_is_a_crash() {
        for exit in [
            Exit::Signal(9),
            Exit::Signal(15),
            Exit::Code(1),
            Exit::Code(101),
        ] {
            let (mut sut, t0) = running();
            assert!(
                matches!(
                    sut.on_exit(Stage::Driver, exit, &nothing(), t0),
                    Action::Restart { .. }
                ),
                "{exit:?}"
            );
            assert_eq!(sut.end(), None);
        }
    }

    #[test]
    fn the_driver_exiting_0_ends_the_source_and_is_not_restarted() {
        let (mut sut, t0) = running();
        let a = sut.on_exit(Stage::Driver, Exit::Code(0), &nothing(), t0);
        assert_eq!(a, Action::Finish(End::SourceEnded));
        assert_eq!(sut.end(), Some(End::SourceEnded));
        assert_eq!(sut.due(t0 + Duration::from_secs(60)), None);
        assert_eq!(sut.restarts(Stage::Driver), 0);
        assert!(sut.all_up(), "a finished driver counts as up");
    }

    #[test]
    fn the_driver_input_error_finishes_and_fails_the_run() {
        let (mut sut, t0) = running();
        let a = sut.on_exit(Stage::Driver, Exit::Code(INPUT), &nothing(), t0);
        assert_eq!(a, Action::Finish(End::InputFailed));
        assert_eq!(sut.end(), Some(End::InputFailed));
        assert_eq!(sut.due(t0 + Duration::from_secs(60)), None);
    }

    #[test]
    fn a_restarted_fusion_resumes_after_the_last_rate_sample() {
        let (mut sut, t0) = running();
        let published = Published {
            rate_seq: Some(15_999),
            raw: Some(RawAt {
                seq: 16_050,
                t_ns: 1,
            }),
        };
        let a = sut.on_exit(Stage::Fusion, CRASH, &published, t0);
        assert!(matches!(
            a,
            Action::Restart {
                resume: Some(Resume::AfterSeq(15_999)),
                ..
            }
        ));
        assert_eq!(
            sut.due(t0 + ms(20)),
            Some((Stage::Fusion, Some(Resume::AfterSeq(15_999))))
        );
    }

    #[test]
    fn a_restarted_fusion_that_published_nothing_starts_fresh() {
        let (mut sut, t0) = running();
        let published = Published {
            rate_seq: None,
            raw: Some(RawAt { seq: 7, t_ns: 1 }),
        };
        sut.on_exit(Stage::Fusion, CRASH, &published, t0);
        assert_eq!(sut.due(t0 + ms(20)), Some((Stage::Fusion, None)));
    }

    #[test]
    fn a_restarted_driver_resumes_after_the_last_raw_sample_on_its_clock() {
        // t0 = t_ns - (seq + 1) * period
        let (mut sut, t0) = running();
        let published = Published {
            rate_seq: Some(90),
            raw: Some(RawAt {
                seq: 99,
                t_ns: 5_000_000_000,
            }),
        };
        sut.on_exit(Stage::Driver, CRASH, &published, t0);
        let want = Resume::AfterSeqAt {
            seq: 99,
            t0_ns: 5_000_000_000 - 100 * PERIOD_NS,
        };
        assert_eq!(sut.due(t0 + ms(20)), Some((Stage::Driver, Some(want))));
    }

    #[test]
    fn the_driver_clock_origin_saturates_at_0() {
        let (mut sut, t0) = running();
        for raw in [
            RawAt { seq: 10, t_ns: 5 },
            RawAt {
                seq: u64::MAX,
                t_ns: u64::MAX,
            },
        ] {
            let published = Published {
                rate_seq: None,
                raw: Some(raw),
            };
            let a = sut.on_exit(Stage::Driver, CRASH, &published, t0);
            assert!(matches!(
                a,
                Action::Restart {
                    resume: Some(Resume::AfterSeqAt { t0_ns: 0, .. }),
                    ..
                }
            ));
            sut.due(t0 + MAX_BACKOFF);
        }
    }

    #[test]
    fn a_restarted_driver_that_published_nothing_starts_fresh() {
        let (mut sut, t0) = running();
        let published = Published {
            rate_seq: Some(3),
            raw: None,
        };
        sut.on_exit(Stage::Driver, CRASH, &published, t0);
        assert_eq!(sut.due(t0 + ms(20)), Some((Stage::Driver, None)));
    }

    #[test]
    fn a_restarted_worker_starts_fresh() {
        let (mut sut, t0) = running();
        let published = Published {
            rate_seq: Some(3),
            raw: Some(RawAt { seq: 4, t_ns: 9 }),
        };
        for a in Axis::ALL {
            sut.on_exit(Stage::Worker(a), CRASH, &published, t0);
            assert_eq!(sut.due(t0 + ms(20)), Some((Stage::Worker(a), None)));
        }
    }

    #[test]
    fn resume_arguments_are_the_stages_command_line() {
        assert_eq!(Resume::AfterSeq(42).args(), ["--resume-after", "42"]);
        assert_eq!(
            Resume::AfterSeqAt { seq: 7, t0_ns: 123 }.args(),
            ["--resume-after", "7", "--resume-t0-ns", "123"]
        );
        assert_eq!(Resume::AfterSeqAt { seq: 7, t0_ns: 123 }.seq(), 7);
    }

    #[test]
    fn a_stage_in_backoff_or_not_started_is_down() {
        let mut sut = Supervisor::new(PERIOD_NS, INPUT);
        assert!(!sut.all_up());
        for s in Stage::START_ORDER {
            sut.started(s);
        }
        assert!(sut.all_up());
        let t0 = Instant::now();
        sut.on_exit(Stage::Worker(Axis::X), CRASH, &nothing(), t0);
        assert!(!sut.all_up());
        sut.due(t0 + ms(20));
        assert!(sut.all_up());
    }

    #[test]
    fn without_a_signal_or_the_source_end_the_pipeline_runs_on() {
        let (sut, t0) = running();
        assert!(!sut.should_stop(t0 + Duration::from_secs(3600), t0));
    }

    #[test]
    fn a_signal_stops_at_once() {
        let (mut sut, t0) = running();
        sut.on_signal();
        assert!(sut.should_stop(t0, t0));
    }

    #[test]
    fn after_the_source_end_the_stop_waits_for_fusion_to_drain() {
        // rlg/rate quiet for more than 1 s, and more than 200 ms after the end
        let (mut sut, t0) = running();
        sut.on_exit(Stage::Driver, Exit::Code(0), &nothing(), t0);
        let last_rate = t0 - ms(5_000);
        assert!(!sut.should_stop(t0 + ms(200), last_rate));
        assert!(sut.should_stop(t0 + ms(201), last_rate));
        let last_rate = t0 + ms(100);
        assert!(!sut.should_stop(t0 + ms(1_100), last_rate));
        assert!(sut.should_stop(t0 + ms(1_101), last_rate));
    }

    #[test]
    fn after_an_input_error_the_stop_waits_for_fusion_to_drain_too() {
        let (mut sut, t0) = running();
        sut.on_exit(Stage::Driver, Exit::Code(INPUT), &nothing(), t0);
        assert!(!sut.should_stop(t0 + ms(500), t0));
        assert!(sut.should_stop(t0 + ms(1_001), t0));
    }

    #[test]
    fn a_stage_crashing_while_fusion_drains_is_still_restarted() {
        let (mut sut, t0) = running();
        sut.on_exit(Stage::Driver, Exit::Code(0), &nothing(), t0);
        let published = Published {
            rate_seq: Some(11),
            raw: None,
        };
        let a = sut.on_exit(Stage::Fusion, CRASH, &published, t0 + ms(50));
        assert!(matches!(
            a,
            Action::Restart {
                resume: Some(Resume::AfterSeq(11)),
                ..
            }
        ));
        assert_eq!(sut.due(t0 + ms(70)).map(|(s, _)| s), Some(Stage::Fusion));
        assert_eq!(sut.end(), Some(End::SourceEnded));
    }

    #[test]
    fn an_exit_status_maps_to_its_code_or_signal() {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(Exit::from(ExitStatus::from_raw(3 << 8)), Exit::Code(3));
        assert_eq!(Exit::from(ExitStatus::from_raw(9)), Exit::Signal(9));
    }
}
