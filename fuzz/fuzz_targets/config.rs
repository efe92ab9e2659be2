//! The TOML config loader (ICD §2) on arbitrary text: never panics, and a
//! refusal is one line naming the file, a line of the text and a key.
//! Inputs naming a DBC file are skipped (the loader reads that file).
#![no_main]

use libfuzzer_sys::fuzz_target;
use rlgd::config::Config;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if text.contains("dbc") {
        return;
    }
    match Config::parse(text, "fuzz.toml") {
        Ok(cfg) => {
            assert!(cfg.rate_hz.is_finite());
            let _ = cfg.effective_toml();
            let _ = cfg.max_counts_per_period();
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(!msg.contains('\n'), "one line: {msg:?}");
            assert!(msg.starts_with("fuzz.toml:"), "{msg}");
            assert!(
                e.line <= text.lines().count() + 1,
                "line {} of {}",
                e.line,
                text.lines().count()
            );
            assert!(!e.key.is_empty());
        }
    }
});
