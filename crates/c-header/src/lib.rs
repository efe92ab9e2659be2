//! `include/rlg_client.h` as cbindgen generates it from `crates/rlg-client-c`
//! and its `cbindgen.toml` (tests only: `rlg-client-c`'s `tests/header.rs`
//! compares it with the committed header).
//!
//! A crate of its own so that cbindgen's writer, generic over what it
//! writes to, is compiled here, unoptimised like cbindgen itself (the
//! workspace's `Cargo.toml`), instead of at opt-level 3 inside the test
//! that calls it: that instantiation was 9.6 s of a clean build's CPU.

use std::path::{Path, PathBuf};

/// Why the header could not be generated.
#[derive(Debug, thiserror::Error)]
pub enum HeaderError {
    /// `cbindgen.toml` could not be read or parsed (cbindgen's message).
    #[error("{}: {message}", path.display())]
    Config { path: PathBuf, message: String },
    /// cbindgen could not parse the crate or generate the bindings.
    #[error("cbindgen cannot generate the header")]
    Generate(#[from] cbindgen::Error),
}

/// The header cbindgen generates from the crate whose root is `crate_dir`
/// (its `src/lib.rs`, with its `cbindgen.toml`), as bytes.
#[inline(never)]
pub fn generate(crate_dir: &Path) -> Result<Vec<u8>, HeaderError> {
    let path = crate_dir.join("cbindgen.toml");
    let config = cbindgen::Config::from_file(&path)
        .map_err(|message| HeaderError::Config { path, message })?;
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(crate_dir.join("src/lib.rs"))
        .generate()?;
    let mut header = Vec::new();
    bindings.write(&mut header);
    Ok(header)
}
