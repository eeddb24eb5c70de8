//! `spmhd bench`: run time against error. Runs each scene's sweep of resolutions and
//! configurations ([`sweeps`]) one after another on one rayon pool, then writes
//! `results.json`, `results.md` and one `<scene>.png` per scene into `--out`.
//!
//! # Brief overview
//! - [`sweeps`]: what runs (full and `--quick`), and each scene's primary error.
//! - [`report`]: the rows, convergence orders, speeds and the markdown.
//! - [`plot`]: the PNGs.
//! - [`stress`]: `--stress`, the long cases of the stability suite (Kelvin-Helmholtz).
//!
//! Depends on `driver` (each run is an ordinary `driver::run` into `--out/runs/<name>`,
//! removed afterwards unless `--keep`), `spec` and `scenes`; never touches the engine's
//! internals, so it measures exactly what `spmhd run` would.

pub mod long_runs;
pub mod plot;
pub mod report;
pub mod stress;
pub mod sweeps;

use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

use crate::driver::{self, Event, Flow, Observer, Outcome, Start};
use crate::spec::{Limits, RunConfig, RunSpec, SpecError};
pub use report::{Meta, Report, Row};
pub use sweeps::{Config, Sweep};

/// What the command line asks for.
#[derive(Debug, Clone)]
pub struct Options {
    /// Scenes to keep (all when empty).
    pub scenes: Vec<String>,
    pub quick: bool,
    pub out: PathBuf,
    /// Threads of the one pool every run uses (`None`: all cores).
    pub threads: Option<usize>,
    /// Keep each run's folder (snapshots, diagnostics) under `--out/runs`.
    pub keep: bool,
    /// Replace the results of an earlier sweep in `--out`.
    pub force: bool,
    /// The command as typed, recorded in the results so they say how to remake them.
    pub command: String,
}

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// Occurs when `--scenes` names a scene that has no sweep.
    #[error("{0}")]
    UnknownScene(String),
    /// Occurs when `--out` already holds results and `--force` was not given.
    #[error("{0} already holds bench results; use --force to replace them")]
    Occupied(String),
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{0}")]
    Plot(String),
    /// Occurs when a stress case's run fails or cannot be measured.
    #[error("stress case {0}")]
    Stress(String),
    #[error("building the thread pool: {0}")]
    Pool(#[from] rayon::ThreadPoolBuildError),
    #[error("reading or writing results: {0}")]
    Json(#[from] serde_json::Error),
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> BenchError + '_ {
    move |source| BenchError::Io {
        path: path.display().to_string(),
        source,
    }
}

pub const RESULTS_JSON: &str = "results.json";
pub const RESULTS_MD: &str = "results.md";

/// Runs the sweep that `options` select and writes its outputs.
pub fn run(options: &Options) -> Result<Report, BenchError> {
    let all = if options.quick {
        sweeps::quick()
    } else {
        sweeps::full()
    };
    let selected = sweeps::filter(all, &options.scenes).map_err(BenchError::UnknownScene)?;
    run_sweeps(&selected, options)
}

/// Runs `sweeps` (in order) and writes `results.json`, `results.md` and the PNGs.
pub fn run_sweeps(sweeps: &[Sweep], options: &Options) -> Result<Report, BenchError> {
    let out = &options.out;
    let pool = prepare(options, RESULTS_JSON)?;
    let threads = pool.current_num_threads();

    let plan = plan(sweeps);
    let total_weight: u64 = plan.iter().map(|p| p.weight).sum();
    let bar = progress_bar(total_weight);
    let load_before = load_average();
    let started = Instant::now();
    let mut rows = Vec::with_capacity(plan.len());
    let mut done_weight = 0;
    for (i, item) in plan.iter().enumerate() {
        let name = item.folder_name();
        bar.set_message(format!("{}/{} {name}", i + 1, plan.len()));
        let dir = out.join("runs").join(&name);
        let mut observer = RunProgress {
            bar: &bar,
            base: done_weight,
            weight: item.weight,
        };
        let row = pool.install(|| run_one(item, &dir, &mut observer));
        if !options.keep {
            // A folder left behind only costs disk space; the row is what matters.
            let _ = std::fs::remove_dir_all(&dir);
        }
        done_weight += item.weight;
        bar.set_position(done_weight);
        let line = format!("[{}/{}] {}", i + 1, plan.len(), describe(&row));
        log(&bar, line);
        rows.push(row);
    }
    finish(bar, options);

    let meta = Meta {
        command: options.command.clone(),
        git_revision: crate::git_revision().to_string(),
        profile: build_profile(),
        threads,
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        quick: options.quick,
        total_wall_s: started.elapsed().as_secs_f64(),
        load_before,
        load_after: load_average(),
    };
    let report = Report::new(meta, rows);
    write_outputs(out, &report)?;
    Ok(report)
}

/// A line above the bar, or on stderr when there is no bar to print it (no terminal).
fn log(bar: &ProgressBar, line: String) {
    if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}

/// The bar of a sweep or stress suite, `total` units long.
fn progress_bar(total: u64) -> ProgressBar {
    let bar = ProgressBar::new(total.max(1));
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {percent:>3}% [{elapsed_precise} eta {eta}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// The stress suite's outputs in `--out`.
pub const STRESS_JSON: &str = "stress.json";
pub const STRESS_MD: &str = "stress.md";

/// What `spmhd bench --stress` writes to `stress.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct StressReport {
    pub command: String,
    pub git_revision: String,
    pub profile: String,
    pub threads: usize,
    pub total_wall_s: f64,
    /// The grid solution the Kelvin-Helmholtz runs are measured against.
    /// Absent from files written before ad45ca8.
    #[serde(default)]
    pub kelvin_helmholtz_reference: stress::KhReference,
    pub kelvin_helmholtz: Vec<stress::KhResult>,
    /// Absent from files written before the long runs joined the suite.
    #[serde(default)]
    pub long_runs: Vec<long_runs::LongResult>,
}

impl StressReport {
    /// What `stress.md` holds.
    pub fn markdown(&self) -> String {
        let kh = stress::kh_markdown(&self.kelvin_helmholtz_reference, &self.kelvin_helmholtz);
        format!("{kh}\n{}", long_runs::long_markdown(&self.long_runs))
    }
}

/// `spmhd bench --stress`: the Kelvin-Helmholtz growth cases against a grid reference
/// computed once ([`stress::KhReference`], [`stress::kh_grid_cells`] a side), then the
/// long runs of every scene ([`long_runs`]), one after another on one pool with a
/// progress bar, and writes `stress.json` and `stress.md` into `--out`. A case that
/// fails ends the suite with its error; a long run past its energy bound is reported
/// in the table.
pub fn run_stress(options: &Options) -> Result<StressReport, BenchError> {
    let out = &options.out;
    let pool = prepare(options, STRESS_JSON)?;
    let started = Instant::now();
    let (reference, kelvin_helmholtz) = stress_kelvin_helmholtz(options, &pool)?;
    let long_runs = stress_long_runs(options, &pool)?;
    let report = StressReport {
        command: options.command.clone(),
        git_revision: crate::git_revision().to_string(),
        profile: build_profile(),
        threads: pool.current_num_threads(),
        total_wall_s: started.elapsed().as_secs_f64(),
        kelvin_helmholtz_reference: reference,
        kelvin_helmholtz,
        long_runs,
    };
    let json_path = out.join(STRESS_JSON);
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::write(&json_path, json + "\n").map_err(io_error(&json_path))?;
    let md_path = out.join(STRESS_MD);
    std::fs::write(&md_path, report.markdown()).map_err(io_error(&md_path))?;
    Ok(report)
}

/// The Kelvin-Helmholtz part of the stress suite: the grid reference and the cases.
fn stress_kelvin_helmholtz(
    options: &Options,
    pool: &rayon::ThreadPool,
) -> Result<(stress::KhReference, Vec<stress::KhResult>), BenchError> {
    let cases = stress::kh_cases(options.quick);
    // Particles x resolution, as for a sweep: the steps grow with resolution.
    let weight = |c: &stress::KhCase| u64::from(c.resolution).pow(3);
    let bar = progress_bar(cases.iter().map(weight).sum());
    let cells = stress::kh_grid_cells(options.quick);
    let t_end = cases.iter().map(|c| c.t_end).fold(0.0, f64::max);
    bar.set_message(format!("grid reference {cells}^2"));
    let reference = pool.install(|| stress::KhReference::compute(cells, t_end));
    let line = format!(
        "grid reference {cells}^2 to t = {t_end}: {:.1} s, growth rate {:.3} over {:?}, \
         {:.3} over {:?}",
        reference.wall_s,
        reference.rate(stress::KH_WINDOW),
        stress::KH_WINDOW,
        reference.rate(stress::KH_WIDE_WINDOW),
        stress::KH_WIDE_WINDOW
    );
    log(&bar, line);
    let mut results = Vec::new();
    let mut done = 0;
    for case in &cases {
        let name = format!(
            "kelvin_helmholtz_{}_{}",
            case.resolution,
            if case.conductivity { "cond" } else { "nocond" }
        );
        bar.set_message(name.clone());
        let dir = options.out.join("runs").join(&name);
        let mut observer = RunProgress {
            bar: &bar,
            base: done,
            weight: weight(case),
        };
        let result = pool.install(|| stress::run_kh(*case, &dir, &reference, &mut observer));
        if !options.keep {
            let _ = std::fs::remove_dir_all(&dir);
        }
        let result = result.map_err(|e| BenchError::Stress(format!("{name}: {e}")))?;
        done += weight(case);
        let line = format!(
            "{name}: {} particles, {} steps, {:.1} s, growth rate {:.3} over {:?} (grid \
             {:.3}, {:+.1}%), {:.3} over {:?} (grid {:.3}, {:+.1}%)",
            result.particles,
            result.steps,
            result.wall_s,
            result.growth_rate,
            result.window,
            result.reference_rate,
            100.0 * result.rate_error(),
            result.wide_rate,
            result.wide_window,
            result.wide_reference_rate,
            100.0 * result.wide_rate_error()
        );
        log(&bar, line);
        results.push(result);
    }
    finish(bar, options);
    Ok((reference, results))
}

/// The long runs of the stress suite, their full versions (short ones with `--quick`).
fn stress_long_runs(
    options: &Options,
    pool: &rayon::ThreadPool,
) -> Result<Vec<long_runs::LongResult>, BenchError> {
    let cases = long_runs::LONG_RUNS;
    let bar = progress_bar(cases.len() as u64);
    let mut results = Vec::new();
    for (done, case) in cases.iter().enumerate() {
        bar.set_message(case.name);
        let dir = options.out.join("runs").join(case.name);
        let mut observer = RunProgress {
            bar: &bar,
            base: done as u64,
            weight: 1,
        };
        let result = pool.install(|| long_runs::run_long(case, options.quick, &dir, &mut observer));
        if !options.keep {
            let _ = std::fs::remove_dir_all(&dir);
        }
        let result = result.map_err(|e| BenchError::Stress(format!("{}: {e}", case.name)))?;
        let line = format!(
            "{}: {} particles, {} steps, {:.1} s, energy drift {:.2e} (bound {:.0e})",
            case.name,
            result.particles,
            result.steps,
            result.wall_s,
            result.energy_drift,
            result.energy_bound
        );
        log(&bar, line);
        results.push(result);
    }
    finish(bar, options);
    Ok(results)
}

/// The cargo profile this binary was built in, from the folder cargo put it in
/// (`target/debug` for dev, `target/<name>` otherwise): `cfg!(debug_assertions)`
/// cannot tell, as the project's dev profile turns debug assertions off for spmhd.
fn build_profile() -> String {
    // From the build script: where the binary was built, not where it was copied to.
    match env!("SPMHD_PROFILE") {
        "debug" => "dev".to_string(),
        other => other.to_string(),
    }
}

/// Rewrites `results.md` and the PNGs from the `results.json` in `out`, without
/// running anything: for a change of tables or plots after a long sweep.
/// Checks that `out` holds no earlier `results` file (unless `--force`), creates it, and
/// builds the one thread pool every run of the benchmark uses.
fn prepare(options: &Options, results: &str) -> Result<rayon::ThreadPool, BenchError> {
    let out = &options.out;
    if out.join(results).exists() && !options.force {
        return Err(BenchError::Occupied(out.display().to_string()));
    }
    std::fs::create_dir_all(out).map_err(io_error(out))?;
    Ok(rayon::ThreadPoolBuilder::new()
        .num_threads(options.threads.unwrap_or(0))
        .build()?)
}

/// Clears the progress bar and, without `--keep`, the `runs` folder, which each run has
/// emptied of its own folder: only removed if empty, so a --keep run's folders from
/// before survive.
fn finish(bar: ProgressBar, options: &Options) {
    bar.finish_and_clear();
    if !options.keep {
        let _ = std::fs::remove_dir(options.out.join("runs"));
    }
}

pub fn redraw(out: &Path) -> Result<Report, BenchError> {
    let path = out.join(RESULTS_JSON);
    let text = std::fs::read_to_string(&path).map_err(io_error(&path))?;
    let report: Report = serde_json::from_str(&text)?;
    // Orders and speeds are recomputed, so a redraw also picks up their fixes.
    let report = Report::new(report.meta, report.rows);
    write_outputs(out, &report)?;
    Ok(report)
}

/// The 1-minute load average from `/proc/loadavg`; `None` where there is none.
fn load_average() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

/// Writes `results.json`, `results.md` and one PNG per scene.
pub fn write_outputs(out: &Path, report: &Report) -> Result<(), BenchError> {
    let json_path = out.join(RESULTS_JSON);
    let json = serde_json::to_string_pretty(report)?;
    std::fs::write(&json_path, json + "\n").map_err(io_error(&json_path))?;
    let md_path = out.join(RESULTS_MD);
    std::fs::write(&md_path, report.markdown()).map_err(io_error(&md_path))?;
    let mut scenes: Vec<&str> = report.rows.iter().map(|r| r.scene.as_str()).collect();
    scenes.dedup();
    for scene in scenes {
        let rows: Vec<&Row> = report.rows.iter().filter(|r| r.scene == scene).collect();
        plot::plot_scene(&out.join(format!("{scene}.png")), scene, &rows)
            .map_err(BenchError::Plot)?;
    }
    Ok(())
}

/// One run of the plan.
struct Item<'a> {
    sweep: &'a Sweep,
    config: Config,
    resolution: u32,
    /// Relative cost for the progress bar: particles x resolution, as the number of
    /// steps grows with resolution (the Courant condition).
    weight: u64,
}

impl Item<'_> {
    fn folder_name(&self) -> String {
        format!(
            "{}_{}d_{}_{}",
            self.sweep.scene,
            self.sweep.dim,
            self.config.label(),
            self.resolution
        )
    }
}

fn plan(sweeps: &[Sweep]) -> Vec<Item<'_>> {
    let mut items = Vec::new();
    for sweep in sweeps {
        for &config in &sweep.configs {
            for &resolution in &sweep.resolutions {
                let particles = run_config(sweep, config, resolution)
                    .ok()
                    .and_then(|c| Some(crate::scenes::find(&c.scene)?.particle_count(&c)))
                    .unwrap_or(1);
                items.push(Item {
                    sweep,
                    config,
                    resolution,
                    weight: (particles * u64::from(resolution)).max(1),
                });
            }
        }
    }
    items
}

/// The resolved configuration of one run: the scene's defaults with the sweep's
/// choices, and snapshots only at the start and the end, so that wall time is
/// stepping rather than writing HDF5.
pub fn run_config(sweep: &Sweep, config: Config, resolution: u32) -> Result<RunConfig, SpecError> {
    let mut value = serde_json::json!({
        "scene": sweep.scene,
        "dim": sweep.dim,
        "resolution": resolution,
        "kernel": config.kernel,
        "viscosity": { "switch": config.viscosity },
        "conductivity": { "alpha_u": if config.conductivity { 1.0 } else { 0.0 } },
    });
    if let Some(t_end) = sweep.t_end {
        value["t_end"] = serde_json::json!(t_end);
    }
    let mut resolved = RunSpec::from_value(value)?.resolve(&Limits::default())?;
    resolved.snapshot_interval = resolved.t_end;
    Ok(resolved)
}

/// Runs one item; any failure becomes a failed row rather than ending the sweep.
fn run_one(item: &Item<'_>, dir: &Path, observer: &mut dyn Observer) -> Row {
    let mut row = Row {
        scene: item.sweep.scene.to_string(),
        dim: item.sweep.dim,
        config: item.config.label(),
        kernel: item.config.kernel,
        viscosity: item.config.viscosity,
        conductivity: item.config.conductivity,
        resolution: item.resolution,
        t_end: item.sweep.t_end.unwrap_or(0.0),
        n_particles: 0,
        steps: 0,
        wall_s: 0.0,
        particle_steps_per_s: 0.0,
        errors: Default::default(),
        order: None,
        failed: None,
        repeats: 1,
    };
    let config = match run_config(item.sweep, item.config, item.resolution) {
        Ok(c) => c,
        Err(e) => {
            row.failed = Some(format!("specification: {e}"));
            return row;
        }
    };
    row.t_end = config.t_end;
    let once = |observer: &mut dyn Observer| {
        driver::prepare_folder(dir, true)
            .and_then(|()| driver::run(&config, dir, Start::Fresh, observer))
    };
    match once(observer) {
        Ok(Outcome::Finished(summary)) => {
            row.n_particles = summary.n_particles;
            row.steps = summary.steps;
            row.wall_s = summary.wall_s;
            row.errors = summary.errors;
            // Short runs are timed again and the fastest kept: on a shared machine a
            // tenth of a second is mostly scheduling noise, and the results are
            // bitwise the same each time, so only the timing can differ.
            let mut spent = summary.wall_s;
            while spent < REPEAT_BELOW_S && row.repeats < MAX_REPEATS {
                let Ok(Outcome::Finished(again)) = once(&mut ()) else {
                    break;
                };
                spent += again.wall_s;
                row.repeats += 1;
                row.wall_s = row.wall_s.min(again.wall_s);
            }
            row.particle_steps_per_s = if row.wall_s > 0.0 {
                summary.particle_steps as f64 / row.wall_s
            } else {
                0.0
            };
        }
        Ok(Outcome::Stopped { step, t }) => {
            row.failed = Some(format!("stopped at step {step}, t = {t}"));
        }
        Err(e) => row.failed = Some(e.to_string()),
    }
    row
}

/// Runs shorter than this in total are repeated (up to [`MAX_REPEATS`] times).
const REPEAT_BELOW_S: f64 = 1.0;
const MAX_REPEATS: u32 = 5;

/// One line per finished run, for the log above the bar.
fn describe(row: &Row) -> String {
    let head = format!(
        "{} {}D {} res {}",
        row.scene, row.dim, row.config, row.resolution
    );
    if let Some(why) = &row.failed {
        return format!("{head}: FAILED: {why}");
    }
    let quantity = sweeps::primary_error(&row.scene).unwrap_or("error");
    let value = row
        .errors
        .get(quantity)
        .map_or_else(|| "-".to_string(), |v| report::sci(*v));
    format!(
        "{head}: {} particles, {} steps, {:.2} s, {} particle-steps/s, {quantity} {value}",
        row.n_particles,
        row.steps,
        row.wall_s,
        report::sci(row.particle_steps_per_s)
    )
}

/// Moves the bar through one run's share of the sweep as the run reports progress.
struct RunProgress<'a> {
    bar: &'a ProgressBar,
    base: u64,
    weight: u64,
}

impl Observer for RunProgress<'_> {
    fn event(&mut self, event: Event) -> Flow {
        if let Event::Progress(p) = event {
            let within = (p.fraction.clamp(0.0, 1.0) * self.weight as f64) as u64;
            self.bar.set_position(self.base + within);
        }
        Flow::Continue
    }
}
