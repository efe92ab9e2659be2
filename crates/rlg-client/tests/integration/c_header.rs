//! `include/rlg_rate.h` against `rlg_ipc::StrippedRate`: a tiny C (and C++)
//! program prints the layout the compiler gives the header's struct, its
//! macros and flag values; each must equal the Rust side. No compiler found
//! is a failure, not a skip.

use std::collections::BTreeMap;
use std::mem::{align_of, offset_of, size_of, size_of_val};
use std::path::{Path, PathBuf};
use std::process::Command;

use iceoryx2::prelude::ZeroCopySend;
use rlg_client::{RateFlags, StrippedRate, MAX_BUFFER, RATE_SERVICE, TYPE_NAME, VALID_ALL};

const PROGRAM: &str = r#"
#include <stdio.h>
#include <stddef.h>
#include "rlg_rate.h"

#define FIELD(f) printf("field %s %zu %zu\n", #f, offsetof(StrippedRate, f), sizeof(((StrippedRate *)0)->f))

int main(void) {
    printf("sizeof %zu\n", sizeof(StrippedRate));
    printf("alignof %zu\n", (size_t)_Alignof(StrippedRate));
    FIELD(seq);
    FIELD(t_ns);
    FIELD(dtheta_rad);
    FIELD(rate_rad_s);
    FIELD(span);
    FIELD(valid);
    FIELD(flags);
    printf("service %s\n", RLG_RATE_SERVICE);
    printf("type %s\n", RLG_RATE_TYPE_NAME);
    printf("max_buffer %d\n", RLG_RATE_MAX_BUFFER);
    printf("valid_all %u\n", (unsigned)RLG_RATE_VALID_ALL);
    printf("flag RESTARTED %u\n", (unsigned)RLG_RATE_FLAG_RESTARTED);
    printf("flag STAND_IN %u\n", (unsigned)RLG_RATE_FLAG_STAND_IN);
    printf("flag GAP %u\n", (unsigned)RLG_RATE_FLAG_GAP);
    printf("flag AMBIGUOUS %u\n", (unsigned)RLG_RATE_FLAG_AMBIGUOUS);
    printf("flag REPEAT %u\n", (unsigned)RLG_RATE_FLAG_REPEAT);
    return 0;
}
"#;

fn include_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../include")
}

/// Compiles `source` with `compiler` and runs it; panics with a clear
/// message when the compiler is missing or rejects the header.
fn compile_and_run(compiler: &str, ext: &str, std_flag: &str, source: &str) -> String {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("rlg_rate_h_{}_{ext}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join(format!("layout.{ext}"));
    let exe = dir.join("layout");
    std::fs::write(&src, source).unwrap();
    let out = Command::new(compiler)
        .arg(std_flag)
        .args(["-Wall", "-Wextra", "-pedantic", "-Werror", "-I"])
        .arg(include_dir())
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "no C/C++ compiler: could not run `{compiler}` ({e}). This test checks include/rlg_rate.h \
                 against the Rust layout and needs `{compiler}` on PATH (Debian: apt-get install gcc g++)."
            )
        });
    assert!(
        out.status.success(),
        "`{compiler}` rejected include/rlg_rate.h:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let run = Command::new(&exe)
        .output()
        .expect("run the compiled layout program");
    assert!(run.status.success(), "layout program failed: {run:?}");
    let _ = std::fs::remove_dir_all(&dir);
    String::from_utf8(run.stdout).unwrap()
}

/// key -> value lines of the program's output: "field seq 0 8" -> ("field seq", "0 8").
fn parse(out: &str) -> BTreeMap<String, String> {
    out.lines()
        .map(|l| {
            let words = if l.starts_with("field ") || l.starts_with("flag ") {
                2
            } else {
                1
            };
            let cut = l
                .match_indices(' ')
                .nth(words - 1)
                .map_or(l.len(), |(i, _)| i);
            (l[..cut].to_string(), l[cut..].trim().to_string())
        })
        .collect()
}

fn rust_side() -> BTreeMap<String, String> {
    let r = StrippedRate::default();
    let mut m = BTreeMap::new();
    let mut field = |name: &str, off: usize, size: usize| {
        m.insert(format!("field {name}"), format!("{off} {size}"));
    };
    field("seq", offset_of!(StrippedRate, seq), size_of_val(&r.seq));
    field("t_ns", offset_of!(StrippedRate, t_ns), size_of_val(&r.t_ns));
    field(
        "dtheta_rad",
        offset_of!(StrippedRate, dtheta_rad),
        size_of_val(&r.dtheta_rad),
    );
    field(
        "rate_rad_s",
        offset_of!(StrippedRate, rate_rad_s),
        size_of_val(&r.rate_rad_s),
    );
    field("span", offset_of!(StrippedRate, span), size_of_val(&r.span));
    field(
        "valid",
        offset_of!(StrippedRate, valid),
        size_of_val(&r.valid),
    );
    field(
        "flags",
        offset_of!(StrippedRate, flags),
        size_of_val(&r.flags),
    );
    m.insert("sizeof".into(), size_of::<StrippedRate>().to_string());
    m.insert("alignof".into(), align_of::<StrippedRate>().to_string());
    m.insert("service".into(), RATE_SERVICE.into());
    // The name iceoryx2 registers for the Rust type, not just our constant.
    let registered = unsafe { <StrippedRate as ZeroCopySend>::type_name() };
    assert_eq!(registered, TYPE_NAME);
    m.insert("type".into(), registered.into());
    m.insert("max_buffer".into(), MAX_BUFFER.to_string());
    m.insert("valid_all".into(), VALID_ALL.to_string());
    for (name, bit) in RateFlags::all().iter_names() {
        m.insert(format!("flag {name}"), bit.bits().to_string());
    }
    m
}

fn assert_same(lang: &str, c: &BTreeMap<String, String>) {
    let rust = rust_side();
    for (k, v) in &rust {
        assert_eq!(
            c.get(k),
            Some(v),
            "{lang} `{k}` differs from Rust (C: {:?}, Rust: {v:?})",
            c.get(k)
        );
    }
    assert_eq!(c.len(), rust.len(), "{lang} printed extra keys: {c:?}");
}

#[test]
fn c_header_matches_rust_layout() {
    let out = compile_and_run("cc", "c", "-std=c11", PROGRAM);
    let c = parse(&out);
    // The ICD §7 figures themselves, not only C == Rust.
    assert_eq!(c["sizeof"], "72");
    assert_eq!(c["alignof"], "8");
    assert_same("C", &c);
}

#[test]
fn cpp_header_matches_rust_layout() {
    // Same program as C++ (alignof instead of _Alignof), plus the static
    // member the iceoryx2 C++ API reads the type name from.
    let src = PROGRAM.replace("_Alignof", "alignof").replace(
        "    return 0;",
        "    printf(\"iox2_type %s\\n\", StrippedRate::IOX2_TYPE_NAME);\n    return 0;",
    );
    let out = compile_and_run("c++", "cpp", "-std=c++17", &src);
    let mut c = parse(&out);
    assert_eq!(c.remove("iox2_type").as_deref(), Some(TYPE_NAME));
    assert_same("C++", &c);
}
