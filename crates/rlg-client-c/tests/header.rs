//! `include/rlg_client.h` is what cbindgen makes of `src/lib.rs` with
//! `cbindgen.toml`: regenerated here and compared byte for byte, so a change
//! to the ABI that is not in the committed header fails CI.
//! `RLG_BLESS=1 cargo test --release -p rlg-client-c --test header` writes
//! the header instead.

use std::path::Path;

#[test]
fn committed_header_is_what_cbindgen_generates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let generated = rlg_c_header::generate(dir).unwrap_or_else(|e| {
        let cause = std::error::Error::source(&e).map(|s| format!(": {s}"));
        panic!("{e}{}", cause.unwrap_or_default())
    });
    let header = dir.join("../../include/rlg_client.h");
    if std::env::var_os("RLG_BLESS").is_some() {
        std::fs::write(&header, &generated).expect("write include/rlg_client.h");
        eprintln!("wrote {}", header.display());
        return;
    }
    let committed = std::fs::read(&header).unwrap_or_default();
    if committed != generated {
        let (c, g) = (
            String::from_utf8_lossy(&committed),
            String::from_utf8_lossy(&generated),
        );
        let first = c
            .lines()
            .zip(g.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(c.lines().count().min(g.lines().count()));
        panic!(
            "include/rlg_client.h differs from what cbindgen generates from crates/rlg-client-c \
             (first at line {}: committed {:?}, generated {:?}); regenerate it with \
             RLG_BLESS=1 cargo test --release -p rlg-client-c --test header",
            first + 1,
            c.lines().nth(first),
            g.lines().nth(first)
        );
    }
}
