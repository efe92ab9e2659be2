//! rlg-ipc's tests, through its public API. They live here rather than as
//! unit tests so that `cargo test` does not compile the crate a second time
//! (with `cfg(test)`): the crate holds every iceoryx2 port instantiation of
//! the workspace, and its unit-test build cost ~15 s of CPU.
#![allow(unsafe_code)] // ZeroCopySend::type_name, in `msg`

mod access {
    use rlg_ipc::*;

    #[test]
    fn user_names_come_from_the_user_database() {
        assert_eq!(user_name(0), "root");
        assert_eq!(user_name(4_000_000_000), "4000000000", "unknown: the uid");
    }
}

mod clock {
    use rlg_ipc::*;

    #[test]
    fn monotonic_ns_advances_with_the_std_clock() {
        let (t0, i0) = (monotonic_ns(), std::time::Instant::now());
        std::thread::sleep(std::time::Duration::from_millis(2));
        let dt_ns = monotonic_ns() - t0;
        assert!(dt_ns >= 2_000_000 && u128::from(dt_ns) <= i0.elapsed().as_nanos() + 1_000_000);
    }
}

mod context {
    use rlg_ipc::*;
    use std::path::PathBuf;

    #[test]
    fn discovery_takes_each_variable_and_drops_a_non_utf8_prefix() {
        use std::ffi::OsString;
        use std::os::unix::ffi::OsStringExt;
        let d = Discovery::from_vars(|k| match k {
            CONFIG_ENV => Some("/etc/x.toml".into()),
            PREFIX_ENV => Some("rlgt_".into()),
            "HOME" => Some("/home/u".into()),
            _ => None,
        });
        assert_eq!(d.config_file, Some(PathBuf::from("/etc/x.toml")));
        assert_eq!(d.prefix.as_deref(), Some("rlgt_"));
        assert_eq!(d.home, Some(PathBuf::from("/home/u")));
        let bad =
            Discovery::from_vars(|k| (k == PREFIX_ENV).then(|| OsString::from_vec(vec![0xff])));
        assert_eq!(bad, Discovery::default());
    }

    #[test]
    fn a_prefix_is_applied_and_checked() {
        let ctx = IpcContext::with_prefix("rlgctx_").expect("valid prefix");
        assert_eq!(ctx.prefix(), "rlgctx_");
        match IpcContext::with_prefix("a/b") {
            Err(e @ ContextError::Prefix { .. }) => {
                assert_eq!(
                    e.to_string(),
                    "`a/b` is not a valid iceoryx2 prefix (a file name)"
                );
                assert!(
                    std::error::Error::source(&e).is_some(),
                    "iceoryx2's error kept"
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_missing_config_file_is_named_once() {
        let d = Discovery {
            config_file: Some("/nonexistent/rlgd-iox2.toml".into()),
            ..Discovery::default()
        };
        match IpcContext::discover(&d) {
            Err(e @ ContextError::ConfigFile { .. }) => {
                let text = e.to_string();
                assert_eq!(text, "iceoryx2 config /nonexistent/rlgd-iox2.toml");
                let source = std::error::Error::source(&e).map(|s| s.to_string());
                assert!(source.is_some_and(|s| !s.contains("/nonexistent")));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_bad_node_name_is_refused() {
        let ctx = IpcContext::with_prefix("rlgctx_").expect("valid prefix");
        assert!(matches!(
            ctx.node(&"n".repeat(300)),
            Err(NodeError::Name { .. })
        ));
    }
}

mod msg {
    use iceoryx2::prelude::ZeroCopySend;
    use rlg_ipc::*;
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    fn stripped_rate_layout_is_the_icd_one() {
        assert_eq!(size_of::<StrippedRate>(), 72);
        assert_eq!(align_of::<StrippedRate>(), 8);
        assert_eq!(offset_of!(StrippedRate, seq), 0);
        assert_eq!(offset_of!(StrippedRate, t_ns), 8);
        assert_eq!(offset_of!(StrippedRate, dtheta_rad), 16);
        assert_eq!(offset_of!(StrippedRate, rate_rad_s), 40);
        assert_eq!(offset_of!(StrippedRate, span), 64);
        assert_eq!(offset_of!(StrippedRate, valid), 68);
        assert_eq!(offset_of!(StrippedRate, flags), 70);
    }

    #[test]
    fn internal_layouts_are_unchanged() {
        assert_eq!(size_of::<RawMsg>(), 64);
        assert_eq!(size_of::<AxisMsg>(), 96);
        assert_eq!(offset_of!(AxisMsg, dtheta_counts), 16);
    }

    #[test]
    fn stripped_rate_type_name_is_explicit() {
        // SAFETY: type_name only reads the derive's constant.
        assert_eq!(
            unsafe { <StrippedRate as ZeroCopySend>::type_name() },
            STRIPPED_RATE_TYPE_NAME
        );
    }
}

mod service {
    use rlg_ipc::*;

    #[test]
    fn names_are_the_published_ones() {
        assert_eq!(RATE.name(), "rlg/rate");
        assert_eq!(RAW.name(), "rlg/raw");
        assert_eq!(
            AXIS.map(|s| s.name()),
            ["rlg/axis/x", "rlg/axis/y", "rlg/axis/z"]
        );
        assert_eq!(HEALTH.name(), "rlg/health");
        assert_eq!(SOURCE.name(), "rlg/source");
        assert_eq!(STAGES.name(), "rlg/stages");
        assert_eq!(RATE.qos(), Qos::RATE);
    }
}

mod port {
    use iceoryx2::prelude::{ipc, Node};
    use rlg_ipc::*;
    use std::error::Error as _;
    use std::time::Duration;

    fn node(tag: &str) -> Node<ipc::Service> {
        let prefix = format!("rlgipcport{tag}{}_", std::process::id());
        let ctx = IpcContext::with_prefix(&prefix).expect("prefix");
        ctx.node(&format!("port-test-{tag}")).expect("node")
    }

    #[test]
    fn open_existing_never_creates_and_says_what_it_found() {
        let node = node("absent");
        match Subscription::open_existing(&node, &RATE, 16) {
            Err(OpenError::Absent { service, detail }) => {
                assert_eq!((service, detail), ("rlg/rate", "service does not exist"))
            }
            other => panic!("{:?}", other.err()),
        }
        // a service with a subscriber but no publisher is no daemon either
        let _sub = Subscription::open(&node, &RATE, 16).expect("create");
        match Inbox::open_existing(&node, &RATE, 16) {
            Err(OpenError::Absent { detail, .. }) => assert_eq!(detail, "service has no publisher"),
            other => panic!("{:?}", other.err()),
        }
    }

    #[test]
    fn other_settings_are_incompatible_and_each_fact_is_said_once() {
        let node = node("qos");
        let _out = Outbox::open(&node, &RATE).expect("create rlg/rate");
        // the same name with the health settings (history 4 > rate's 0)
        let other: Service<StrippedRate> = Service::new(RATE.name(), Qos::HEALTH);
        let e = Subscription::open_existing(&node, &other, 16)
            .err()
            .expect("incompatible");
        assert!(e.is_incompatible(), "{e:?}");
        assert_eq!(e.to_string(), "opening service `rlg/rate`");
        let source = e.source().map(|s| s.to_string()).unwrap_or_default();
        assert!(
            source.starts_with("PublishSubscribeOpenError::") && !source.contains("rlg/rate"),
            "{source}"
        );
    }

    #[test]
    fn a_message_goes_through_and_a_wait_times_out() {
        let node = node("rt");
        let out = Outbox::open(&node, &RATE).expect("create rlg/rate");
        let inbox = Inbox::open_existing(&node, &RATE, 16).expect("open");
        assert_eq!(inbox.subscription().buffer_size(), 16);
        assert_eq!(
            inbox.wait(Duration::from_millis(1)).expect("wait"),
            Wake::TimedOut
        );
        out.send(StrippedRate {
            seq: 7,
            ..StrippedRate::default()
        })
        .expect("send");
        assert_eq!(
            inbox.wait(Duration::from_secs(5)).expect("wait"),
            Wake::Notified
        );
        assert_eq!(inbox.receive().expect("receive").map(|m| m.seq), Some(7));
        assert_eq!(inbox.consume_events().expect("drain"), Wake::TimedOut);
    }
}
