//! Smoke test of `nerf-cli bench`: the suite format, results.jsonl, the charts and the table.

mod common;

use std::process::Command;

use common::{assert_one_line_error, cli, s};
use nerf_cli::{BenchPoint, eval_times};

#[test]
fn eval_times_are_log_spaced_up_to_the_budget() {
    assert_eq!(eval_times(8.0, 4), vec![1.0, 2.0, 4.0, 8.0]);
    assert_eq!(eval_times(5.0, 1), vec![5.0]);
}

/// Writes `suite` (a format string over `{c}`, the configs folder) to a fresh folder named for
/// `tag`, runs `nerf-cli bench` on it with `env` set, and returns (the folder, its output, the output folder).
fn run_suite(
    tag: &str,
    suite: &str,
    env: &[(&str, std::ffi::OsString)],
) -> (std::path::PathBuf, std::process::Output, std::path::PathBuf) {
    let dir = common::scratch("bench", tag);
    let configs = common::configs();
    let path = dir.join("suite.toml");
    std::fs::write(&path, suite.replace("{c}", &configs.display().to_string())).expect("suite");
    let out = dir.join("out");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_nerf-cli"));
    cmd.args(["bench", "--suite", path.to_str().expect("utf8"), "--out", out.to_str().expect("utf8")]);
    for (k, v) in env {
        cmd.env(k, v);
    }
    (dir, cmd.output().expect("runs"), out)
}

#[test]
fn a_tiny_suite_writes_results_charts_and_table() {
    let (dir, o, out) = run_suite(
        "test",
        "name = \"tiny\"\nbudget_seconds = 1.2\neval_points = 3\n\
         [[runs]]\nlabel = \"naive\"\nconfig = \"{c}/image-naive.toml\"\n\
         set = [\"train.steps=100000\", \"data.image_size=32\"]\n\
         [[runs]]\nlabel = \"PE L=6\"\nconfig = \"{c}/image-pe.toml\"\n\
         set = [\"train.steps=100000\", \"data.image_size=32\", \"model.encoding.num_frequencies=6\"]\n",
        &[],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let points: Vec<BenchPoint> = std::fs::read_to_string(out.join("results.jsonl"))
        .expect("results")
        .lines()
        .map(|l| serde_json::from_str(l).expect("typed line"))
        .collect();
    for label in ["naive", "PE L=6"] {
        let run: Vec<&BenchPoint> = points.iter().filter(|p| p.label == label).collect();
        // Validation at 0.3, 0.6 and 1.2 s of training (the last one at the budget).
        assert!(run.len() >= 3, "{label}: {} points", run.len());
        assert!(run.windows(2).all(|w| w[0].elapsed_s < w[1].elapsed_s && w[0].step < w[1].step));
        assert!(run.last().is_some_and(|p| p.elapsed_s >= 1.2 && p.val_ssim.is_some()));
        // The parameter count is the model's own (image-base.toml: 3 layers of 128): the naive
        // MLP reads (x, y), PE with L = 6 reads them and their 2·2·6 sines and cosines.
        let input = if label == "naive" { 2 } else { 2 + 2 * 2 * 6 };
        let want = (input + 1) * 128 + 2 * (128 + 1) * 128 + (128 + 1) * 3;
        assert!(run.iter().all(|p| p.params == want), "{label}: {} params, not {want}", run[0].params);
    }
    // The charts need DejaVu Sans: `the_bench_draws_its_charts` checks them.
    let table = std::fs::read_to_string(out.join("table.md")).expect("table");
    assert_eq!(table.lines().filter(|l| l.starts_with("| naive") || l.starts_with("| PE L=6")).count(), 2, "{table}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_reference_run_without_torch_is_skipped_loudly() {
    let missing = std::env::temp_dir().join("no-such-python");
    let (dir, o, out) = run_suite(
        "ref",
        "name = \"ref\"\nbudget_seconds = 0.5\neval_points = 1\n\
         [[runs]]\nlabel = \"naive\"\nconfig = \"{c}/image-naive.toml\"\n\
         set = [\"train.steps=100000\", \"data.image_size=16\"]\n\
         [[runs]]\nlabel = \"torch\"\nconfig = \"{c}/lego-cpu.toml\"\n\
         reference = \"{c}/../bench/reference/nerf_reference.py\"\n",
        &[("NERF_PYTHON", missing.into_os_string())],
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("skipping the reference run `torch`") && stderr.contains("no-such-python"), "{stderr}");
    let table = std::fs::read_to_string(out.join("table.md")).expect("table");
    assert!(table.contains("| naive") && !table.contains("| torch"), "{table}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_suites_are_refused_naming_the_file() {
    let dir = std::env::temp_dir().join(format!("nerf-bench-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let cases = [
        ("empty.toml", "name = \"e\"\nbudget_seconds = 1.0\nruns = []\n", "has no [[runs]]"),
        (
            "typo.toml",
            "name = \"t\"\nbudget_secs = 1.0\n[[runs]]\nlabel = \"a\"\nconfig = \"x.toml\"\n",
            "unknown field `budget_secs`",
        ),
        (
            "zero.toml",
            "name = \"z\"\nbudget_seconds = 0.0\n[[runs]]\nlabel = \"a\"\nconfig = \"x.toml\"\n",
            "budget_seconds must be > 0",
        ),
        ("nobudget.toml", "name = \"n\"\n[[runs]]\nlabel = \"a\"\nconfig = \"x.toml\"\n", "budget_seconds must be > 0"),
        // The suite type is the sweep's: its sweep-only keys are refused by name.
        (
            "seeds.toml",
            "name = \"s\"\nbudget_seconds = 1.0\nseeds = 3\n[[runs]]\nlabel = \"a\"\nconfig = \"x.toml\"\n",
            "seeds is a `nerf-cli sweep` key, not read by `nerf-cli bench`",
        ),
        (
            "grid.toml",
            "name = \"g\"\nbudget_seconds = 1.0\n[[runs]]\nlabel = \"a\"\nconfig = \"x.toml\"\n\
             [runs.grid]\n\"train.lr\" = [1]\n",
            "run `a`: grid is a `nerf-cli sweep` key",
        ),
    ];
    for (name, text, needle) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).expect("write");
        let e = nerf_cli::load_suite(&path).expect_err(name).to_string();
        assert!(e.contains(name) && e.contains(needle), "{name}: {e}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
#[cfg_attr(nerf_no_fonts, ignore = "DejaVu Sans is absent: no bench charts (apt-get install fonts-dejavu-core)")]
fn the_bench_draws_its_charts() {
    let (dir, o, out) = run_suite(
        "charts",
        "name = \"charts\"\nbudget_seconds = 0.4\neval_points = 2\n\
         [[runs]]\nlabel = \"naive\"\nconfig = \"{c}/image-naive.toml\"\n\
         set = [\"train.steps=100000\", \"data.image_size=16\"]\n",
        &[],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let svg = std::fs::read_to_string(out.join("psnr_vs_time.svg")).expect("svg");
    assert!(svg.starts_with("<svg") && svg.contains("naive"), "legend in the chart");
    assert!(std::fs::read_to_string(out.join("psnr_vs_params.svg")).expect("svg").contains("<svg"));
    let png = nerf_data::ImageData::load(&out.join("psnr_vs_time.png")).expect("png");
    assert_eq!((png.width, png.height), (900, 560));
    assert!(png.pixels.iter().any(|&v| v < 0.5), "something drawn");
    // --redraw draws the same charts again from results.jsonl alone (the runs are not read).
    let first = std::fs::read_to_string(out.join("psnr_vs_time.svg")).expect("svg");
    std::fs::remove_dir_all(out.join("runs")).expect("runs");
    for chart in ["psnr_vs_time.svg", "psnr_vs_time.png", "psnr_vs_params.svg", "psnr_vs_params.png"] {
        std::fs::remove_file(out.join(chart)).expect(chart);
    }
    let said = String::from_utf8_lossy(&cli(&["bench", "--redraw", s(&out)]).stdout).into_owned();
    assert!(said.contains("1 runs redrawn"), "{said}");
    assert_eq!(std::fs::read_to_string(out.join("psnr_vs_time.svg")).expect("redrawn"), first);
    assert!(out.join("psnr_vs_params.png").is_file());
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).expect("dir");
    std::fs::write(empty.join("results.jsonl"), "").expect("write");
    assert_one_line_error(&cli(&["bench", "--redraw", s(&empty)]), "holds no bench point");
    std::fs::remove_dir_all(&dir).ok();
}
