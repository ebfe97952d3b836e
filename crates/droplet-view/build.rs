//! Rebuilds the crate when the viewer page is built or rebuilt: `src/page.rs` embeds
//! `viewer/dist` (the output of `npm --prefix viewer run build`) into the binary, and
//! a new build of the page must reach it without a `cargo clean`.

use std::path::PathBuf;

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let viewer = manifest.join("../../viewer");
    let dist = viewer.join("dist");
    if dist.is_dir() {
        // Cargo scans a directory for any file newer than the last build.
        println!("cargo:rerun-if-changed={}", dist.display());
    } else if viewer.is_dir() {
        // Not built yet: watching viewer/ sees dist/ appear.
        println!("cargo:rerun-if-changed={}", viewer.display());
    }
    println!("cargo:rerun-if-changed=build.rs");
}
