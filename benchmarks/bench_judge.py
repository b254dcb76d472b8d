"""`spaceval judge` on a recording of the planar mission's underwater run (41 s, pose 100 Hz, odometry 50 Hz,
commands 20 Hz): reading the bag (mcap, sqlite3) and the CSV, the offline verdict (conditioning + dual-EKF replay +
metrics), medians and the speed as a multiple of the recorded time."""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_time, report  # noqa: E402
from spaceval.recordings.bag import BagTopics, read_bag, write_bag  # noqa: E402
from spaceval.recordings.csvlog import read_csv, write_csv  # noqa: E402
from spaceval.recordings.series import ConditionOptions  # noqa: E402
from spaceval.recordings.simulated import recording_from_runlog  # noqa: E402
from spaceval.report.log_io import read_npz  # noqa: E402
from spaceval.report.recorded import judge_to_dir  # noqa: E402
from spaceval.report.writer import validate  # noqa: E402
from spaceval.validation.pipeline import ValidateOptions  # noqa: E402
from spaceval.validation.recorded import JudgeOptions, judge_recording, load_plan_dir  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TOPICS = BagTopics(measurement="/odom", space_wrench="/cmd/wrench_space")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        opts = ValidateOptions(figures=False, space_run=False, preroll_s=0.0, nonlinear_certificate=False)
        validate(ROOT / "missions" / "planar.yaml", d / "run", opts)
        rec = recording_from_runlog(read_npz(d / "run" / "underwater.npz"))
        pd = load_plan_dir(d / "run")
        dur = (rec["pose"].t_ns[-1] - rec["pose"].t_ns[0]) / 1e9
        n = {r: len(s) for r, s in rec.series.items()}
        for st in ("mcap", "sqlite3"):
            write_bag(rec, d / st, st, TOPICS)
        write_csv(rec, d / "run.csv")
        jo = JudgeOptions(figures=False, condition=ConditionOptions(start_s=0.0))
        t_mcap = median_time(lambda: read_bag(d / "mcap", TOPICS), args.repeat)
        t_sql = median_time(lambda: read_bag(d / "sqlite3", TOPICS), args.repeat)
        t_csv = median_time(lambda: read_csv(d / "run.csv"), args.repeat)
        t_judge = median_time(lambda: judge_recording(rec, pd, jo), args.repeat)
        k = [0]

        def with_report() -> None:
            k[0] += 1
            judge_to_dir(rec, pd, d / f"out{k[0]}", JudgeOptions(condition=ConditionOptions(start_s=0.0)))

        t_fig = median_time(with_report, args.repeat)
    report("spaceval judge (planar underwater run)", [
        ("recording", f"{dur:.1f} s: " + ", ".join(f"{r} {c}" for r, c in n.items()) + " samples"),
        ("read bag (mcap)", f"{t_mcap * 1e3:.0f} ms"),
        ("read bag (sqlite3)", f"{t_sql * 1e3:.0f} ms  ({t_sql / t_mcap:.2f}x mcap)"),
        ("read CSV", f"{t_csv * 1e3:.0f} ms  ({t_csv / t_mcap:.2f}x mcap)"),
        ("judge (no figures)", f"{t_judge:.2f} s  ({dur / t_judge:.0f}x the recorded time)"),
        ("judge + figure + html", f"{t_fig:.2f} s  ({t_fig / t_judge:.2f}x without)"),
    ])


if __name__ == "__main__":
    main()
