//! The Python that the cross-checks with other codes' readers run (`$SPMHD_PYTHON`, else
//! `python3`), and whether it has the modules a check needs: where it does not, the
//! check is skipped with a note, except under `CI`, which must have them (`.ci/run`
//! installs them).

use std::process::Command;

pub fn python() -> String {
    std::env::var("SPMHD_PYTHON").unwrap_or_else(|_| "python3".to_string())
}

/// Whether `python` imports every one of `modules` (comma-separated, as `import` takes
/// them); panics under CI when it does not, and otherwise notes that `check` is skipped.
pub fn can_import(python: &str, modules: &str, check: &str) -> bool {
    let probe = Command::new(python)
        .args(["-c", &format!("import {modules}")])
        .output();
    let ok = matches!(&probe, Ok(out) if out.status.success());
    if !ok {
        let why = match probe {
            // The last line of a traceback says what is missing.
            Ok(out) => String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
                .to_string(),
            Err(err) => err.to_string(),
        };
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have {modules} for {python}: {why}"
        );
        eprintln!("note: skipping {check}, {python} cannot import {modules}: {why}");
    }
    ok
}
