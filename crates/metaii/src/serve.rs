//! `metaii serve`: flags to [`metaii_serve::Options`]; the server runs until the process is stopped.

use anyhow::Result;
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `metaii serve`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// System file (TOML), or a built-in name: paper-real (default), paper-ar.
    #[arg(long)]
    pub system: Option<String>,
    /// The scene folder the page may load scenes from (or a scene file: its folder, with it as the default
    /// scene). Without it only the built-in scenes are served.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Address to bind; loopback by default (the API has no authentication).
    #[arg(long, default_value = "127.0.0.1")]
    pub host: std::net::IpAddr,
    /// Port; 0 picks a free one (the address is printed on stdout).
    #[arg(long, default_value_t = 8000)]
    pub port: u16,
    /// The cache of prepared eyes, tables, kernels and images, e.g. `1GiB`.
    #[arg(long, default_value = "1GiB")]
    pub cache: String,
    /// The longest one request may take, e.g. `60s`.
    #[arg(long, default_value = "60s")]
    pub timeout: String,
    /// The largest request body, e.g. `64KiB`.
    #[arg(long, default_value = "64KiB")]
    pub body_limit: String,
    /// Computations at once (each uses every core).
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
}

pub fn run(a: Args) -> Result<()> {
    let cache_bytes = metaii_api::memory::parse_bytes("--cache", &a.cache)?;
    let timeout = metaii_api::work::parse_limit("--timeout", &a.timeout)?;
    if !timeout.is_finite() || timeout <= 0.0 {
        return Err(crate::bad_input("--timeout: expected a positive duration such as `60s`"));
    }
    let body_limit = metaii_api::memory::parse_bytes("--body-limit", &a.body_limit)?;
    if a.workers == 0 {
        return Err(crate::bad_input("--workers: expected at least 1"));
    }
    let ctx = crate::context(&metaii_api::Silent);
    let opts = metaii_serve::Options {
        system: a.system,
        scenes: a.scene,
        host: a.host,
        port: a.port,
        cache_bytes,
        timeout: std::time::Duration::from_secs_f64(timeout),
        body_limit: usize::try_from(body_limit).unwrap_or(usize::MAX),
        workers: a.workers,
        max_time: ctx.max_time,
        max_memory: Some(ctx.max_memory),
    };
    if !opts.host.is_loopback() {
        eprintln!("metaii: warning: --host {} is not loopback: anyone who can reach it can use the server", opts.host);
    }
    metaii_serve::run(&opts, |addr| {
        println!("metaii serve: listening on http://{addr}/");
        let _ = std::io::stdout().flush();
    })
    .map_err(|e| if e.is_input() { crate::bad_input(e) } else { anyhow::Error::new(e) })
}
