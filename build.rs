//! The wheel ships the C library and FMU binary (docs/fmi.md): the core built a second time
//! without the `python` feature, so that it links no libpython and a C host or an FMI
//! importer can load it. Only the wheel's build (feature `python`, release profile) does this;
//! `cargo test`, `cargo bench` and clippy never do. The nested build has its own target
//! directory under OUT_DIR, so it never waits on the outer build's lock, and it is copied to
//! python/suspension/fmi/ where maturin packs it with the Python sources.
//! SUSPENSION_NO_CLIB=1 skips it (the export functions then say the binary is missing).

use std::path::PathBuf;
use std::process::Command;

/// The binary's name in the package (python/suspension/fmi/export.py `BINARY`).
const BINARY: &str = "libsuspension-linux64.bin";

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=SUSPENSION_NO_CLIB");
    let python = std::env::var_os("CARGO_FEATURE_PYTHON").is_some();
    let release = std::env::var("PROFILE").as_deref() == Ok("release");
    if !python || !release || std::env::var_os("SUSPENSION_NO_CLIB").is_some() {
        return;
    }
    for p in ["rust", "Cargo.toml", "Cargo.lock"] {
        println!("cargo:rerun-if-changed={p}");
    }
    let root = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let target = PathBuf::from(std::env::var_os("OUT_DIR").expect("set by cargo")).join("clib");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let status = Command::new(cargo)
        .args(["build", "--release", "--lib", "--locked", "--no-default-features", "--manifest-path"])
        .arg(root.join("Cargo.toml"))
        .arg("--target-dir")
        .arg(&target)
        .env_remove("CARGO_FEATURE_PYTHON")
        .env_remove("CARGO_TARGET_DIR")
        // One codegen unit per crate is the wheel's choice for the lane kernels (Cargo.toml);
        // this library has none, and 16 units build it on every core.
        .env("CARGO_PROFILE_RELEASE_CODEGEN_UNITS", "16")
        .status()
        .expect("run cargo for the C library");
    assert!(status.success(), "the C library's build failed (see above)");
    let lib = target.join("release").join("libsuspension.so");
    // Not `.so`: maturin leaves compiled artifacts in the Python sources out of the wheel.
    let dest = root.join("python").join("suspension").join("fmi").join(BINARY);
    std::fs::create_dir_all(dest.parent().expect("has a parent")).expect("create python/suspension/fmi");
    std::fs::copy(&lib, &dest).unwrap_or_else(|e| panic!("copy {} to {}: {e}", lib.display(), dest.display()));
}
