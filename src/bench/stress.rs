//! `spmhd bench --stress`: the long cases of issue 4's stability suite, which take too
//! long for `cargo test` (the quick ones live in `tests/stress.rs`, through the same
//! functions). Writes `stress.json` and `stress.md` into `--out`.
//!
//! Kelvin-Helmholtz (McNally, Lyra & Passy 2012): the scene at resolutions 128 and 256
//! (the 128^2 and 256^2 equivalents: 128 or 256 particles a row), conductivity on and
//! off, with Wendland C4 ([`KH_KERNEL`]), to t = 1.5 with snapshots every [`KH_EVERY`];
//! the seeded mode's amplitude M(t) per snapshot and its growth rate.
//!
//! The reference ([`KhReference`]) is the nonlinear solution of the same set-up on a
//! grid (`kelvin_helmholtz::grid_history`), computed once per suite at
//! [`KH_GRID_CELLS`]^2 (converged: 256^2, 512^2 and 1024^2 agree to 0.1% in the rate
//! over 0.5-1, 3.013; 2.663 over 0.5-1.5); `--quick` and `tests/stress.rs` use
//! [`KH_QUICK_GRID_CELLS`]^2, whose rate over 0.5-1 (2.980) is 1.1% below the converged
//! one (2.4% below the linear solution's), over 0.5-1.5 (2.631) 1.2% below.
//! The rate is judged over the linear phase [`KH_WINDOW`], where the grid solution
//! follows the linear one (`kelvin_helmholtz::linear_amplitude`) to 2.5% in M, and
//! also reported, unjudged, over [`KH_WIDE_WINDOW`], into the early nonlinear phase,
//! where the linear solution overstates M (1.35 x at t = 1.5) and only the grid is a
//! reference. The linear solution's rate over the judged window (3.055, 1.4% above
//! the grid's) is kept alongside.
//!
//! Depends on `driver` (ordinary runs), `io::snapshot` (reading them back) and the
//! scene's measures and grid reference; never touches the engine.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::driver::{self, Observer, Outcome, RunError, Start};
use crate::engine::state::ParticleState;
use crate::io::{folder, jsonl, snapshot};
use crate::scenes::kelvin_helmholtz::{
    grid_history, growth_rate, linear_growth_rate, mode_amplitude, LINEAR_PHASE_END,
};
use crate::spec::{resolve_with_sets, Limits, RunConfig};

/// The judged window, the linear phase: after the seed's transient (the mode dips to
/// 0.82 A by t = 0.3 and is back at A by t = 0.5) up to the end of the linear phase
/// (`kelvin_helmholtz::LINEAR_PHASE_END`), after which the converged nonlinear solution
/// departs from the linear one by more than 2.5% in M (M = 4.8 A at t = 1). A run that
/// ends sooner fits from the start of the window to its end.
pub const KH_WINDOW: (f64, f64) = (0.5, LINEAR_PHASE_END);
/// Also reported, not judged: through the early nonlinear phase, to M = 15 A at t = 1.5
/// on the grid, where the rate falls (2.29 over 1-1.5 on the grid, against the linear
/// 2.83).
pub const KH_WIDE_WINDOW: (f64, f64) = (0.5, 1.5);
/// Snapshot spacing of the stress runs and of the grid reference's samples: 6 samples
/// in the judged window, 11 in the wide one.
pub const KH_EVERY: f64 = 0.1;
/// Issue 4's criterion: the growth rate at the finest resolution, conductivity on, over
/// [`KH_WINDOW`], within 15% of the reference's.
pub const KH_RATE_TOLERANCE: f64 = 0.15;
/// Times at which the amplitude itself is compared with the reference.
pub const KH_CHECK_TIMES: [f64; 3] = [0.5, 1.0, 1.5];
/// The seed v_y = A sin 4 pi x of the runs and of the reference (the scene's default).
pub const KH_AMPLITUDE: f64 = 0.01;
/// The kernel of the stress runs, at its default hfact (1.3): a single run at 256^2
/// (conductivity on, A = 0.01) grew at 3.031 over 0.5-1 with Wendland C4 (3.024 in the
/// suite at ad45ca8) and at 2.570 with M4 (-14.7% against the grid's 3.013, at the edge
/// of the criterion); and unlike
/// M4, Wendland C4 does not pair at the higher neighbour numbers that resolving the
/// layer calls for (`tests/stress.rs`, section 2).
pub const KH_KERNEL: &str = "wendland_c4";
/// Cells a side of the grid reference of the full suite: converged (256^2 and 1024^2
/// agree with it to 0.1% in the rate over 0.5-1).
pub const KH_GRID_CELLS: usize = 512;
/// Cells a side of the grid reference of `--quick` and `tests/stress.rs`: a few seconds
/// in the dev profile, its rate over 0.5-1 (2.980) 1.1% below the converged one (3.013;
/// 2.4% below the linear solution's 3.055), over 0.5-1.5 (2.631) 1.2% below (2.663).
pub const KH_QUICK_GRID_CELLS: usize = 128;

/// One Kelvin-Helmholtz stress run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KhCase {
    /// Particles a row of the lattice (the scene's `resolution`).
    pub resolution: u32,
    pub conductivity: bool,
    /// The end of the run and of the fitted windows, at most `KH_WIDE_WINDOW.1`.
    pub t_end: f64,
}

impl KhCase {
    /// A case of the stress suite, to the end of the wide window.
    pub fn new(resolution: u32, conductivity: bool) -> Self {
        KhCase {
            resolution,
            conductivity,
            t_end: KH_WIDE_WINDOW.1,
        }
    }

    /// The judged window, cut at the run's end.
    pub fn window(&self) -> (f64, f64) {
        (KH_WINDOW.0, self.t_end.min(KH_WINDOW.1))
    }

    /// The wide window, cut at the run's end.
    pub fn wide_window(&self) -> (f64, f64) {
        (KH_WIDE_WINDOW.0, self.t_end.min(KH_WIDE_WINDOW.1))
    }
}

/// The reference of a stress suite: M(t) of the set-up evolved by the nonlinear Euler
/// equations on a `cells`^2 grid (`kelvin_helmholtz::grid_history`), sampled every
/// [`KH_EVERY`]. Kept in `stress.json` beside the runs' M(t), so that both are on record.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct KhReference {
    pub cells: usize,
    pub amplitude: f64,
    /// The time it took to compute.
    pub wall_s: f64,
    /// (t, M) from t = 0, every [`KH_EVERY`].
    pub amplitudes: Vec<(f64, f64)>,
}

impl KhReference {
    /// The grid solution on `cells`^2 cells to `t_end` (on the caller's rayon pool).
    pub fn compute(cells: usize, t_end: f64) -> Self {
        let started = Instant::now();
        let amplitudes = grid_history(cells, KH_AMPLITUDE, t_end, KH_EVERY);
        KhReference {
            cells,
            amplitude: KH_AMPLITUDE,
            wall_s: started.elapsed().as_secs_f64(),
            amplitudes,
        }
    }

    /// Its growth rate over `window` (NaN if it has fewer than two samples there).
    pub fn rate(&self, window: (f64, f64)) -> f64 {
        growth_rate(&self.amplitudes, window).unwrap_or(f64::NAN)
    }

    /// The time of its last sample.
    pub fn t_end(&self) -> f64 {
        self.amplitudes.last().map_or(0.0, |s| s.0)
    }

    /// M at a sample time `t`.
    fn at(&self, t: f64) -> Option<f64> {
        sample_at(&self.amplitudes, t)
    }
}

/// Cells a side of the grid reference of a full (`false`) or quick suite.
pub fn kh_grid_cells(quick: bool) -> usize {
    if quick {
        KH_QUICK_GRID_CELLS
    } else {
        KH_GRID_CELLS
    }
}

/// The value of a (t, M) history at the sample time `t`.
pub fn sample_at(samples: &[(f64, f64)], t: f64) -> Option<f64> {
    samples.iter().find(|s| (s.0 - t).abs() < 1e-9).map(|s| s.1)
}

/// The linear solution's growth rate over `window`, sampled as the runs are (NaN when
/// the window holds fewer than two samples).
fn linear_rate(window: (f64, f64)) -> f64 {
    linear_growth_rate(window, KH_EVERY).unwrap_or(f64::NAN)
}

/// What a Kelvin-Helmholtz stress run measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KhResult {
    pub resolution: u32,
    pub conductivity: bool,
    pub particles: u64,
    pub steps: u64,
    pub wall_s: f64,
    /// (t, M) at every snapshot.
    pub amplitudes: Vec<(f64, f64)>,
    /// The judged window ([`KH_WINDOW`] cut at the run's end): d ln M / dt fitted over
    /// it, the grid reference's and the linear solution's over the same times.
    pub window: (f64, f64),
    pub growth_rate: f64,
    pub reference_rate: f64,
    pub linear_rate: f64,
    /// The same over [`KH_WIDE_WINDOW`] (cut at the run's end), not judged.
    pub wide_window: (f64, f64),
    pub wide_rate: f64,
    pub wide_reference_rate: f64,
    pub wide_linear_rate: f64,
    /// (t, M / M_grid) at [`KH_CHECK_TIMES`], each M relative to its own M(0).
    pub amplitude_ratios: Vec<(f64, f64)>,
}

impl KhResult {
    /// growth_rate / reference_rate - 1: the judged error, against the grid.
    pub fn rate_error(&self) -> f64 {
        self.growth_rate / self.reference_rate - 1.0
    }

    /// growth_rate / linear_rate - 1.
    pub fn linear_rate_error(&self) -> f64 {
        self.growth_rate / self.linear_rate - 1.0
    }

    /// wide_rate / wide_reference_rate - 1.
    pub fn wide_rate_error(&self) -> f64 {
        self.wide_rate / self.wide_reference_rate - 1.0
    }

    /// Whether the rate over the judged window is within [`KH_RATE_TOLERANCE`] of the
    /// reference's.
    pub fn meets_tolerance(&self) -> bool {
        self.rate_error().abs() <= KH_RATE_TOLERANCE
    }
}

/// The run configuration of a case: the scene's defaults (Cullen-Dehnen, alpha_u 1) with
/// [`KH_KERNEL`] at its default hfact and the seed [`KH_AMPLITUDE`], to the case's
/// t_end, with `alpha_u` = 0 for conductivity off.
pub fn kh_config(case: KhCase) -> RunConfig {
    let sets = [
        format!("kernel={KH_KERNEL}"),
        format!("params.amplitude={KH_AMPLITUDE}"),
        format!("resolution={}", case.resolution),
        format!("t_end={}", case.t_end),
        format!("snapshot_interval={KH_EVERY}"),
        format!(
            "conductivity.alpha_u={}",
            if case.conductivity { 1 } else { 0 }
        ),
    ];
    let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
    resolve_with_sets(
        serde_json::json!({ "scene": "kelvin_helmholtz" }),
        &sets,
        &Limits::default(),
    )
    .expect("the Kelvin-Helmholtz stress configuration is valid")
}

/// (t, M) of every complete snapshot in `dir`, in order.
pub fn kh_history(dir: &Path) -> Result<Vec<(f64, f64)>, RunError> {
    let mut out = Vec::new();
    for (_, path) in folder::list_complete_snapshots(dir)? {
        let snap = snapshot::read_snapshot(&path)?;
        let column = |name: &str| {
            snap.columns
                .iter()
                .find(|c| c.name == name)
                .and_then(|c| match &c.data {
                    snapshot::ColumnData::F64 { values, .. } => Some(values.as_slice()),
                    _ => None,
                })
                .ok_or_else(|| RunError::Setup(format!("{}: no column {name}", path.display())))
        };
        let triples = |v: &[f64]| v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let state = ParticleState {
            x: triples(column("Coordinates")?),
            v: triples(column("Velocities")?),
            m: column("Masses")?.to_vec(),
            h: column("SmoothingLengths")?.to_vec(),
            rho: column("Densities")?.to_vec(),
            ..Default::default()
        };
        if let Some(m) = mode_amplitude(&state) {
            out.push((snap.header.time, m));
        }
    }
    Ok(out)
}

/// Runs one case in `dir` (on the caller's rayon pool) and measures it against
/// `reference`.
pub fn run_kh(
    case: KhCase,
    dir: &Path,
    reference: &KhReference,
    observer: &mut dyn Observer,
) -> Result<KhResult, RunError> {
    run_fresh(&kh_config(case), dir, observer)?;
    measure_kh(case, dir, reference)
}

/// Runs `config` fresh in `dir` (emptied first) to its end, on the caller's rayon pool:
/// the stress suite's cases have no observer that stops them, so a stop is an error.
pub fn run_fresh(
    config: &RunConfig,
    dir: &Path,
    observer: &mut dyn Observer,
) -> Result<driver::Summary, RunError> {
    driver::prepare_folder(dir, true)?;
    match driver::run(config, dir, Start::Fresh, observer)? {
        Outcome::Finished(summary) => Ok(summary),
        Outcome::Stopped { step, t } => {
            Err(RunError::Setup(format!("stopped at step {step}, t = {t}")))
        }
    }
}

/// Measures the run of `case` in `dir` up to `case.t_end` against `reference`, which
/// must reach as far: its snapshots' M(t), its rates and theirs, and the step count and
/// wall time of the diagnostics row at `t_end`. A run of the same configuration that
/// went on past `t_end` has the same history up to it (the snapshot times, and so the
/// steps, do not depend on `t_end` before it).
pub fn measure_kh(case: KhCase, dir: &Path, reference: &KhReference) -> Result<KhResult, RunError> {
    let eps = 1e-9;
    if reference.t_end() < case.t_end - eps {
        return Err(RunError::Setup(format!(
            "the grid reference ends at t = {}, before the case's t_end {}",
            reference.t_end(),
            case.t_end
        )));
    }
    let mut amplitudes = kh_history(dir)?;
    amplitudes.retain(|s| s.0 <= case.t_end + eps);
    let rows = jsonl::read_rows(&dir.join(driver::DIAGNOSTICS_FILE))?;
    let at_end = rows
        .iter()
        .find(|r| r["t"].as_f64().is_some_and(|t| t >= case.t_end - eps))
        .ok_or_else(|| {
            RunError::Setup(format!("{}: the run did not reach t_end", dir.display()))
        })?;
    let nan = f64::NAN;
    let seed = sample_at(&amplitudes, 0.0).unwrap_or(nan);
    let reference_seed = reference.at(0.0).unwrap_or(nan);
    let amplitude_ratios = KH_CHECK_TIMES
        .iter()
        .filter(|&&t| t <= case.t_end + eps)
        .filter_map(|&t| {
            let m = sample_at(&amplitudes, t)?;
            Some((t, (m / seed) / (reference.at(t)? / reference_seed)))
        })
        .collect();
    let (window, wide_window) = (case.window(), case.wide_window());
    let rate = |window| growth_rate(&amplitudes, window).unwrap_or(nan);
    Ok(KhResult {
        resolution: case.resolution,
        conductivity: case.conductivity,
        particles: at_end["n_active"].as_u64().unwrap_or(0),
        steps: at_end["step"].as_u64().unwrap_or(0),
        wall_s: at_end["wall_s"].as_f64().unwrap_or(nan),
        window,
        growth_rate: rate(window),
        reference_rate: reference.rate(window),
        linear_rate: linear_rate(window),
        wide_window,
        wide_rate: rate(wide_window),
        wide_reference_rate: reference.rate(wide_window),
        wide_linear_rate: linear_rate(wide_window),
        amplitude_ratios,
        amplitudes,
    })
}

/// The cases of `spmhd bench --stress`: 128^2 and 256^2, conductivity on and off (and
/// with `quick`, 32^2 and 64^2, a smoke test of the machinery).
pub fn kh_cases(quick: bool) -> Vec<KhCase> {
    let sizes: &[u32] = if quick { &[32, 64] } else { &[128, 256] };
    [true, false]
        .iter()
        .flat_map(|&conductivity| {
            sizes
                .iter()
                .map(move |&resolution| KhCase::new(resolution, conductivity))
        })
        .collect()
}

/// The markdown of Kelvin-Helmholtz results against `reference`: the reference's
/// rates and the linear solution's, the table, whether the criterion is met, and the
/// trend of the rate's error with resolution per conductivity setting.
pub fn kh_markdown(reference: &KhReference, results: &[KhResult]) -> String {
    let mut md = String::new();
    let label = |w: (f64, f64)| format!("{}-{}", w.0, w.1);
    let (judged, wide) = (label(KH_WINDOW), label(KH_WIDE_WINDOW));
    let _ = writeln!(
        md,
        "### Kelvin-Helmholtz (McNally et al. 2012), {KH_KERNEL}: growth rate over {judged} \
         (the linear phase, judged) and {wide} (unjudged)\n"
    );
    let _ = writeln!(
        md,
        "Reference: the set-up on a {n}^2 grid (`kelvin_helmholtz::grid_history`, {:.1} s), \
         rate {:.3} over {judged}, {:.3} over {wide}; the linear solution: {:.3} and {:.3}.\n",
        reference.wall_s,
        reference.rate(KH_WINDOW),
        reference.rate(KH_WIDE_WINDOW),
        linear_rate(KH_WINDOW),
        linear_rate(KH_WIDE_WINDOW),
        n = reference.cells,
    );
    let checks: Vec<String> = KH_CHECK_TIMES
        .iter()
        .map(|t| format!("M/M_grid t={t}"))
        .collect();
    let _ = writeln!(
        md,
        "| conductivity | res | particles | steps | wall s | rate {judged} | grid | error | \
         vs linear | rate {wide} | grid | error | {} |",
        checks.join(" | ")
    );
    let _ = writeln!(md, "|{}", " --- |".repeat(12 + checks.len()));
    for r in results {
        let ratios: Vec<String> = KH_CHECK_TIMES
            .iter()
            .map(|&t| {
                sample_at(&r.amplitude_ratios, t).map_or("-".to_string(), |q| format!("{q:.3}"))
            })
            .collect();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.1} | {:.3} | {:.3} | {:+.1}% | {:+.1}% | {:.3} | {:.3} | \
             {:+.1}% | {} |",
            if r.conductivity { "on" } else { "off" },
            r.resolution,
            r.particles,
            r.steps,
            r.wall_s,
            r.growth_rate,
            r.reference_rate,
            100.0 * r.rate_error(),
            100.0 * r.linear_rate_error(),
            r.wide_rate,
            r.wide_reference_rate,
            100.0 * r.wide_rate_error(),
            ratios.join(" | ")
        );
    }
    md.push('\n');
    let tolerance = 100.0 * KH_RATE_TOLERANCE;
    for conductivity in [true, false] {
        let mut series: Vec<&KhResult> = results
            .iter()
            .filter(|r| r.conductivity == conductivity)
            .collect();
        series.sort_by_key(|r| r.resolution);
        let Some(finest) = series.last() else {
            continue;
        };
        let trend: Vec<String> = series
            .iter()
            .map(|r| format!("{} {:+.1}%", r.resolution, 100.0 * r.rate_error()))
            .collect();
        let wide_trend: Vec<String> = series
            .iter()
            .map(|r| format!("{} {:+.1}%", r.resolution, 100.0 * r.wide_rate_error()))
            .collect();
        let verdict = if finest.meets_tolerance() {
            "within"
        } else {
            "outside"
        };
        let _ = writeln!(
            md,
            "- conductivity {}: rate error against the grid over {judged}, by resolution: {} \
             (over {wide}: {}); at {} {verdict} {tolerance:.0}%.",
            if conductivity { "on" } else { "off" },
            trend.join(", "),
            wide_trend.join(", "),
            finest.resolution,
        );
    }
    let judged_run = results
        .iter()
        .filter(|r| r.conductivity)
        .max_by_key(|r| r.resolution);
    if let Some(r) = judged_run {
        let _ = writeln!(
            md,
            "\n**Criterion** (issue 4: the rate over {judged} at the finest resolution with \
             conductivity on within {tolerance:.0}% of the reference's): **{}** at {}, \
             {:+.1}% against the {}^2 grid.",
            if r.meets_tolerance() { "met" } else { "missed" },
            r.resolution,
            100.0 * r.rate_error(),
            reference.cells
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{default_hfact, KernelKind};

    #[test]
    fn the_configuration_is_wendland_c4_at_its_default_hfact() {
        for conductivity in [true, false] {
            let c = kh_config(KhCase::new(64, conductivity));
            assert_eq!(c.kernel, KernelKind::WendlandC4);
            assert_eq!(c.hfact, default_hfact(KernelKind::WendlandC4));
            assert_eq!(c.param("amplitude"), KH_AMPLITUDE);
            assert_eq!(c.t_end, KH_WIDE_WINDOW.1);
            assert_eq!(c.conductivity.is_some(), conductivity);
        }
        // The judged window is the linear phase, cut at a run's end.
        let short = KhCase {
            t_end: 0.8,
            ..KhCase::new(64, true)
        };
        assert_eq!(KhCase::new(64, true).window(), (0.5, LINEAR_PHASE_END));
        assert_eq!(short.window(), (0.5, 0.8));
        assert_eq!(short.wide_window(), (0.5, 0.8));
    }

    #[test]
    fn the_reference_samples_the_grid_solution_from_the_seed() {
        let r = KhReference::compute(16, 0.3);
        let times: Vec<f64> = r.amplitudes.iter().map(|s| s.0).collect();
        assert_eq!(times.len(), 4, "{times:?}");
        assert!((r.at(0.0).unwrap() - KH_AMPLITUDE).abs() < 1e-12, "{r:?}");
        assert_eq!(r.t_end(), times[3]);
        assert!((r.t_end() - 0.3).abs() < 1e-12);
        assert!(r.rate((0.0, 0.3)).is_finite() && r.rate((0.5, 1.0)).is_nan());
    }

    fn result(resolution: u32, conductivity: bool, growth_rate: f64) -> KhResult {
        KhResult {
            resolution,
            conductivity,
            particles: 0,
            steps: 0,
            wall_s: 0.0,
            amplitudes: vec![],
            window: KH_WINDOW,
            growth_rate,
            reference_rate: 3.0,
            linear_rate: 3.1,
            wide_window: KH_WIDE_WINDOW,
            wide_rate: 2.0,
            wide_reference_rate: 2.5,
            wide_linear_rate: 2.9,
            amplitude_ratios: vec![(0.5, 0.9), (1.0, 0.8)],
        }
    }

    #[test]
    fn the_markdown_judges_the_finest_run_with_conductivity_on() {
        let reference = KhReference {
            cells: 8,
            amplitude: KH_AMPLITUDE,
            wall_s: 0.0,
            amplitudes: vec![],
        };
        // On: 2.4 then 2.7 (-10%): met; off at 256 -20%, which does not decide it.
        let results = [
            result(128, true, 2.4),
            result(256, true, 2.7),
            result(128, false, 2.1),
            result(256, false, 2.4),
        ];
        let md = kh_markdown(&reference, &results);
        assert!(md.contains("**met** at 256, -10.0%"), "{md}");
        assert!(
            md.contains("128 -20.0%, 256 -10.0% (over 0.5-1.5: 128 -20.0%, 256 -20.0%)"),
            "{md}"
        );
        assert!(md.contains("conductivity off") && md.contains("at 256 outside 15%"));
        // The table: a row per run, the missing check time as "-".
        assert_eq!(md.matches("| on | ").count(), 2, "{md}");
        assert!(md.contains("| 0.900 | 0.800 | - |"), "{md}");
        let mut worse = results;
        worse[1].growth_rate = 2.5;
        assert!(kh_markdown(&reference, &worse).contains("**missed** at 256, -16.7%"));
    }
}
