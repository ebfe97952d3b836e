//! What the end-to-end tests of the `droplet` binary share.
#![allow(dead_code)] // each test file uses its own part

use std::path::{Path, PathBuf};
use std::process::Command;

/// The binary under test.
pub fn droplet() -> Command {
    Command::new(env!("CARGO_BIN_EXE_droplet"))
}

/// A small scene: a 10 x 10 x 10 block at 0.05 m in the default box.
pub const SMALL: &str = "version = 1\nname = \"small\"\n[simulation]\nparticle_spacing = 0.05\ntime_step = 5e-4\n\
[[fluid]]\nshape = \"box\"\nmin = [-0.5, -0.5, -0.5]\nmax = [0.0, 0.0, 0.0]\n";

/// Writes `text` to `dir/name` and returns the path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}
