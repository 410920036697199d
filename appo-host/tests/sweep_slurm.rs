//! `appo sweep submit` against a real Slurm: the one-node cluster of `scripts/slurm-cluster.sh`
//! (which this test runs: it installs Debian's packages if they are missing and starts the daemons
//! if they are not running, so it needs root, as `scripts/test.sh` has). A 4-cell sweep on the
//! analytic bandit goes through a job array, and its merged table must be the one the same plan
//! gives run locally with `--jobs 2`; so must every cell's metrics (but for the timing columns)
//! and policy.

use std::fs;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use appo_host::sweep::plan::Plan;
use appo_host::sweep::status::{self, State};

mod common;
use common::{appo, scratch, text, untimed_rows};

const PLAN: &str = "tasks = [\"bandit\"]\nalgos = [\"appo\", \"pdo\"]\nseeds = [0, 1]\n\
                    steps = 3200\n\n[overrides]\nsteps_per_epoch = 400\neval_episodes = 16\n\
                    [overrides.update]\niterations = 3\n\n\
                    [slurm]\ncpus = 1\ntime = \"00:20:00\"\nmax_parallel = 2\n";

/// Everything the cells' logs and Slurm's own output say, for a failure message.
fn logs(plan: &Plan) -> String {
    let mut all = String::new();
    for cell in &plan.cells {
        let log = plan.dir(cell).join(status::LOG_FILE);
        all += &format!(
            "--- {}\n{}",
            log.display(),
            fs::read_to_string(&log).unwrap_or_default()
        );
    }
    all
}

#[test]
fn slurm_job_array_gives_the_local_table() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/slurm-cluster.sh");
    let up = Command::new("bash").arg(&script).output().unwrap();
    assert!(
        up.status.success(),
        "the test cluster did not start: {}",
        text(&up)
    );

    let local = scratch("local").join("plan.toml");
    fs::write(&local, PLAN).unwrap();
    let out = appo(&["sweep", "run", local.to_str().unwrap(), "--jobs", "2"]);
    assert!(out.status.success(), "{}", text(&out));
    let out = appo(&["sweep", "table", local.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out));

    let cluster = scratch("cluster").join("plan.toml");
    fs::write(&cluster, PLAN).unwrap();
    let c = cluster.to_str().unwrap();
    let out = appo(&["sweep", "submit", c]);
    let said = text(&out);
    assert!(out.status.success(), "{said}");
    let job = said
        .split("submitted job ")
        .nth(1)
        .and_then(|rest| rest.split(':').next())
        .unwrap_or_else(|| panic!("no job id in: {said}"))
        .to_owned();
    let plan = Plan::read(&cluster).unwrap();
    let sbatch = fs::read_to_string(plan.out.join("slurm/1/sweep.sbatch")).unwrap();
    assert!(sbatch.contains("#SBATCH --array=0-3%2\n"), "{sbatch}");
    let list = fs::read_to_string(plan.out.join("slurm/1/cells.txt")).unwrap();
    let ids: Vec<&str> = plan.cells.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(list.lines().collect::<Vec<_>>(), ids);

    // Until Slurm no longer lists the job (bounded, so a stuck cluster fails the test).
    let t0 = Instant::now();
    loop {
        let q = Command::new("squeue")
            .args(["-h", "-j", &job])
            .output()
            .unwrap();
        if q.status.success() && q.stdout.iter().all(u8::is_ascii_whitespace) {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(900),
            "job {job} still queued: {}\n{}",
            String::from_utf8_lossy(&q.stdout),
            logs(&plan)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let states: Vec<State> = status::status(&plan).iter().map(|s| s.state).collect();
    assert_eq!(states, [State::Done; 4], "{}", logs(&plan));
    for cell in &plan.cells {
        let log = fs::read_to_string(plan.dir(cell).join(status::LOG_FILE)).unwrap();
        assert!(log.contains(&format!("== slurm job {job}_")), "{log}");
    }

    let out = appo(&["sweep", "table", c]);
    assert!(out.status.success(), "{}", text(&out));
    let local_plan = Plan::read(&local).unwrap();
    for file in ["table.csv", "table.md"] {
        let a = fs::read_to_string(local_plan.out.join("table").join(file)).unwrap();
        let b = fs::read_to_string(plan.out.join("table").join(file)).unwrap();
        assert_eq!(a, b, "{file}");
    }
    for (a, b) in local_plan.cells.iter().zip(&plan.cells) {
        let (a, b) = (local_plan.dir(a), plan.dir(b));
        assert_eq!(untimed_rows(&a), untimed_rows(&b), "{}", b.display());
        assert_eq!(
            fs::read(a.join("policy.blob")).unwrap(),
            fs::read(b.join("policy.blob")).unwrap()
        );
    }

    // Resubmitting a finished sweep submits nothing.
    let out = appo(&["sweep", "submit", c]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(
        text(&out).contains("nothing to submit: 4 cells: 4 done"),
        "{}",
        text(&out)
    );
    assert!(!plan.out.join("slurm/2").exists());
}
