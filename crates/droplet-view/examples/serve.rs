//! Runs the viewer server: `cargo run --release -p droplet-view --example serve -- \
//! [SCENE] [--port N] [--threads N] [--assets DIR] [--speed X]` (what `droplet view`
//! does; unpaced unless `--speed` is given, so tests run as fast as the machine allows).

use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let mut opts = droplet_view::ViewOptions::default();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = |name: &str| {
            args.next()
                .ok_or_else(|| anyhow::anyhow!("{name} needs a value"))
        };
        match arg.as_str() {
            "--port" => opts.port = value("--port")?.parse()?,
            "--threads" => opts.threads = value("--threads")?.parse()?,
            "--assets" => opts.assets = Some(PathBuf::from(value("--assets")?)),
            "--speed" => opts.speed = Some(value("--speed")?.parse()?),
            "-h" | "--help" => {
                println!(
                    "usage: serve [SCENE] [--port N] [--threads N] [--assets DIR] [--speed X]"
                );
                return Ok(());
            }
            s if s.starts_with('-') => anyhow::bail!("unknown option {s}"),
            s => opts.scene = Some(PathBuf::from(s)),
        }
    }
    droplet_view::serve(opts)
}
