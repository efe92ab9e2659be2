//! The per-sample path of the stages after start-up: the same calls a worker
//! and fusion make per sample (iceoryx2 publish, notify, receive; the
//! estimator; fusion with a stand-in period and the health bookkeeping), counted by a global
//! allocator over 6000 samples after a warm-up. rlgd's own code allocates
//! nothing; iceoryx2 0.10's `loan_uninit` allocates exactly one small
//! reference-counted chunk state per publish (`ChunkMutSharedState::new`),
//! which its public API does not let a publisher avoid: asserted exactly, so
//! that both a regression of ours and a change of iceoryx2's show.

use gyro_sim::{Scenario, Simulator};
use rlg_estimator::{AxisEstimator, AxisInput, EstimatorConfig, EstimatorSettings};
use rlg_fusion::{Fusion, HealthState};
use rlg_ipc::{
    AxisMsg, Inbox, IpcContext, Outbox, Qos, RawMsg, Service, SourceHealth, StrippedRate,
};

#[global_allocator]
static GLOBAL: rlg_alloc_count::Counting = rlg_alloc_count::Counting;

/// Allocations of this thread while `f` runs.
fn count(f: impl FnOnce()) -> u64 {
    rlg_alloc_count::count(f).1.allocs
}

#[test]
fn worker_and_fusion_sample_path_allocates_nothing_but_iceoryx2_loans() {
    const RAW: Service<RawMsg> = Service::new("alloc/raw", Qos::INTERNAL);
    const AXIS: Service<AxisMsg> = Service::new("alloc/axis", Qos::INTERNAL);
    const RATE: Service<StrippedRate> = Service::new("alloc/rate", Qos::RATE);
    let ctx =
        IpcContext::with_prefix(&format!("rlgdalloc{}_", std::process::id())).expect("prefix");
    let node = ctx.node("alloc-test").expect("node");
    let raw_out = Outbox::open(&node, &RAW).expect("raw out");
    let raw_in = Inbox::open(&node, &RAW, 4096).expect("raw in");
    let axis_out = Outbox::open(&node, &AXIS).expect("axis out");
    let axis_in = Inbox::open(&node, &AXIS, 4096).expect("axis in");
    let rate_out = Outbox::open(&node, &RATE).expect("rate out");
    let mut cfg = Scenario::Static.config(3);
    cfg.duration_s = 6.0;
    let samples: Vec<_> = Simulator::new(&cfg).expect("sim").map(|(s, _)| s).collect();
    let a = &cfg.axes[0];
    let ec = EstimatorConfig::new(EstimatorSettings::with_defaults(
        cfg.rate_hz,
        a.nominal_dither_hz,
        a.rlg_pulse_arcsec,
        a.vf_pulse_arcsec,
    ))
    .expect("config");
    let mut est = AxisEstimator::new(ec.clone());
    let mut fusion = Box::new(Fusion::new(&[ec.clone(), ec.clone(), ec], 4096, None));
    let source = SourceHealth::default();
    let mut health = Box::new(HealthState::new(0));
    // (allocations in publish calls, in everything else, publishes)
    let mut tally = (0u64, 0u64, 0u64);
    let mut step = |k: usize, s: &rlg_types::RawSample, tally: &mut (u64, u64, u64)| {
        let msg = RawMsg::from_sample(s, k as u64);
        tally.0 += count(|| raw_out.publish(msg).expect("publish raw"));
        let mut raw = None;
        tally.1 += count(|| {
            raw_out.notify().expect("notify");
            raw_in.consume_events().expect("raw events");
            raw = raw_in.receive().expect("receive raw");
        });
        let raw = raw.expect("one raw");
        let mut m = AxisMsg::default();
        tally.1 += count(|| {
            let o = est.update(AxisInput::from_sample(&raw.sample(), rlg_types::Axis::X));
            m = rlg_fusion::axis_msg(0, &raw, &o);
        });
        tally.0 += count(|| axis_out.publish(m).expect("publish axis"));
        let mut r = StrippedRate::default();
        tally.1 += count(|| {
            axis_out.notify().expect("notify");
            axis_in.consume_events().expect("axis events");
            let m = axis_in.receive().expect("receive axis").expect("one axis");
            fusion.push_raw(raw, m.t_ns);
            // samples 8000..9000: axis z's worker is dead, fusion stands in
            let dead = (8000..9000).contains(&k);
            for axis in 0..3u8 {
                health.axis(&m);
                if !(dead && axis == 2) {
                    fusion.push(AxisMsg { axis, ..m });
                }
            }
            let now = if dead { m.t_ns + 1_000_000_000 } else { m.t_ns };
            r = fusion.pop(now).expect("aligned");
            assert_eq!(r.rate_flags().contains(rlg_ipc::RateFlags::STAND_IN), dead);
        });
        tally.0 += count(|| rate_out.publish(r).expect("publish rate"));
        tally.1 += count(|| {
            rate_out.notify().expect("notify");
            health.published(&r, r.t_ns);
            if k.is_multiple_of(200) {
                let _ = health.take(r.t_ns, &fusion, &source);
            }
        });
        tally.2 += 3;
    };
    // start-up: warm-up and convergence of the estimator
    let mut warm = (0, 0, 0);
    for (k, s) in samples.iter().enumerate().take(6000) {
        step(k, s, &mut warm);
    }
    for (k, s) in samples.iter().enumerate().skip(6000) {
        step(k, s, &mut tally);
    }
    let (in_publish, elsewhere, publishes) = tally;
    assert_eq!(
        elsewhere, 0,
        "rlgd's own per-sample path allocated {elsewhere} times"
    );
    // iceoryx2 0.10 allocates one reference-counted chunk state per loan
    // (ChunkMutSharedState::new); a change there should be noticed
    assert_eq!(
        in_publish, publishes,
        "iceoryx2 loans: {in_publish} allocations for {publishes} publishes"
    );
    drop(node);
}
