//! The command line of the contract: `serve`, `run`, `scenes`, `bench`.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Parser, Subcommand};

use crate::driver::{self, Outcome, Start};
use crate::spec::{self, Limits};

#[derive(Debug, Parser)]
#[command(
    name = "spmhd",
    version,
    about = "Smoothed particle (magneto)hydrodynamics, as jobs"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// HTTP API, job store and workers in one process.
    Serve {
        #[arg(long, default_value = "127.0.0.1:8080")]
        addr: std::net::SocketAddr,
        #[arg(long, default_value = "./spmhd-data")]
        data: PathBuf,
        /// Jobs run at once.
        #[arg(long, default_value_t = 1)]
        workers: usize,
        /// Threads of each worker's rayon pool (default: all cores / workers).
        #[arg(long)]
        threads: Option<usize>,
        /// Largest run accepted, in particles.
        #[arg(long, default_value_t = Limits::default().max_particles)]
        max_particles: u64,
    },
    /// Run one specification here, without the server.
    Run {
        /// A specification file (JSON); or use --scene.
        spec: Option<PathBuf>,
        #[arg(long)]
        scene: Option<String>,
        /// Dotted-path overrides, e.g. --set dim=3 --set viscosity.switch=constant.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        threads: Option<usize>,
        /// Replace the outputs of an earlier run in --out.
        #[arg(long)]
        force: bool,
    },
    /// The scene catalogue, as JSON.
    Scenes,
    /// Run time against error: sweeps of resolution, kernel and switches per scene;
    /// writes results.json, results.md and one PNG per scene into --out.
    Bench {
        /// Comma-separated scenes to run (default: all that have a sweep).
        #[arg(long, value_delimiter = ',')]
        scenes: Vec<String>,
        /// The small sweep (under 3 minutes on 2 cores) instead of the full one.
        #[arg(long)]
        quick: bool,
        #[arg(long, default_value = "./spmhd-bench")]
        out: PathBuf,
        /// Threads of the one pool that every run uses (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Keep each run's snapshots and diagnostics under --out/runs.
        #[arg(long)]
        keep: bool,
        /// Replace the results of an earlier sweep in --out.
        #[arg(long)]
        force: bool,
        /// Run nothing: rewrite results.md and the PNGs from --out/results.json.
        #[arg(long)]
        redraw: bool,
        /// The long cases of the stress suite (Kelvin-Helmholtz growth at 128^2 and
        /// 256^2, conductivity on and off) instead of a sweep; writes stress.json and
        /// stress.md. With --quick, 32^2 and 64^2.
        #[arg(long, conflicts_with = "redraw")]
        stress: bool,
    },
}

/// Runs the parsed command line.
pub fn main(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Serve {
            addr,
            data,
            workers,
            threads,
            max_particles,
        } => {
            let workers = workers.max(1);
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            let threads = threads.unwrap_or((cores / workers).max(1));
            crate::serve::serve(crate::serve::ServeOptions {
                addr,
                data,
                workers,
                threads,
                max_particles,
                // Defaults until `serve` has flags for them (issue 31).
                net: Default::default(),
                streams: Default::default(),
                allowed_hosts: Vec::new(),
            })
        }
        Command::Run {
            spec,
            scene,
            set,
            out,
            threads,
            force,
        } => run(spec, scene, set, out, threads, force),
        Command::Bench {
            scenes,
            quick,
            out,
            threads,
            keep,
            force,
            redraw,
            stress,
        } => {
            if redraw {
                let report = crate::bench::redraw(&out)?;
                println!("{} rows redrawn in {}", report.rows.len(), out.display());
                return Ok(());
            }
            // Recorded in results.json and results.md, so the results say how to
            // remake them; the program's own path is replaced by its name.
            let command = std::iter::once("spmhd".to_string())
                .chain(std::env::args().skip(1))
                .collect::<Vec<_>>()
                .join(" ");
            let options = crate::bench::Options {
                scenes,
                quick,
                out,
                threads,
                keep,
                force,
                command,
            };
            if stress {
                let report = crate::bench::run_stress(&options)?;
                print!("{}", report.markdown());
                println!(
                    "stress suite in {:.0} s; results in {}",
                    report.total_wall_s,
                    options.out.display()
                );
                return Ok(());
            }
            let report = crate::bench::run(&options)?;
            let failed = report.rows.iter().filter(|r| r.failed.is_some()).count();
            println!(
                "{} runs ({failed} failed) in {:.0} s; results in {}",
                report.rows.len(),
                report.meta.total_wall_s,
                options.out.display()
            );
            Ok(())
        }
        Command::Scenes => {
            println!(
                "{}",
                serde_json::to_string_pretty(&crate::scenes::catalogue())?
            );
            Ok(())
        }
    }
}

fn run(
    spec_path: Option<PathBuf>,
    scene: Option<String>,
    set: Vec<String>,
    out: PathBuf,
    threads: Option<usize>,
    force: bool,
) -> anyhow::Result<()> {
    let value = match (&spec_path, &scene) {
        (Some(path), None) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            serde_json::from_str(&text)
                .with_context(|| format!("{} is not JSON", path.display()))?
        }
        (None, Some(name)) => serde_json::json!({ "scene": name }),
        _ => bail!("give either a SPEC.json or --scene NAME"),
    };
    let config = spec::resolve_with_sets(value, &set, &Limits::default())?;
    driver::prepare_folder(&out, force)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()?;
    let mut bar = crate::driver::progress::TerminalProgress::new();
    let outcome = pool.install(|| driver::run(&config, &out, Start::Fresh, &mut bar))?;
    bar.finish();
    match outcome {
        Outcome::Finished(summary) => {
            println!("{}", serde_json::to_string_pretty(&summary)?);
            Ok(())
        }
        Outcome::Stopped { step, t } => bail!("stopped at step {step}, t = {t}"),
    }
}
