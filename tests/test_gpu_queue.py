"""scripts/gpu/gpu_queue.sh: the GPU queue's groups run in order within one command's budget, a finished group is
skipped, an unfinished one stops the queue (and resumes in the next command), bad items are refused. The
reproduction is a stub here (its own behaviour is tests/test_reproduce.py's); gpu_session.sh is the real one."""

import os
import shutil
import stat
import subprocess
import tarfile

import pytest

from experiments.reproduce import driver

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Stands in for `python3 -X faulthandler -m experiments.reproduce --task T --out runs/NAME ... --time-limit L
# --finish-grace G --methods M`: it logs each call, then finishes the group, or (once, for names in FAKE_CUT)
# stops it unfinished, or (for names in FAKE_FAIL) fails before its last line, as a refused checkpoint does.
STUB = f"""#!/usr/bin/env bash
while [ $# -gt 0 ]; do
  case "$1" in --out) out=$2; shift;; --time-limit) limit=$2; shift;; --methods) methods=$2; shift;;
    --finish-grace) grace=$2; shift;; esac; shift
done
name=$(basename "$out"); mkdir -p "$out"
echo "$name $methods $limit $grace" >> "$FAKE_CALLS"
case " $FAKE_FAIL " in *" $name "*) echo "error: checkpoint of other runs" >&2; exit 2;; esac
case " $FAKE_CUT " in *" $name "*) if [ ! -e "$out/cut" ]; then
  touch "$out/cut"; mkdir -p "$out/hidio/runs/a_s0"; echo '{{"env_steps": 200}}' > "$out/hidio/runs/a_s0/metrics.jsonl"
  for step in 100 200; do mkdir -p "$out/hidio/checkpoints/$step/state" "$out/hidio/checkpoints/$step/replay"
    echo s > "$out/hidio/checkpoints/$step/state/x"
    head -c 100000 /dev/urandom > "$out/hidio/checkpoints/$step/replay/x"
  done
  echo "unfinished (run again to resume): a_s0"; echo "{driver.DONE_LINE}"; exit 0; fi;; esac
echo "{driver.DONE_LINE}"
"""


@pytest.fixture
def queue(tmp_path):
    shutil.copytree(os.path.join(ROOT, "scripts"), tmp_path / "scripts")
    stub = tmp_path / "fakepy"
    stub.write_text(STUB)
    stub.chmod(stub.stat().st_mode | stat.S_IEXEC)
    calls = tmp_path / "calls.txt"

    def run(items, **env):
        out = tmp_path / f"out{len(list(tmp_path.glob('out*')))}"
        out.mkdir()
        full = {**os.environ, "OUT": str(out), "PY": str(stub), "FAKE_CALLS": str(calls), "QUEUE": items,
                "BUDGET_S": "400", "MARGIN_S": "40", "FAKE_CUT": "", "FAKE_FAIL": "", **env}
        p = subprocess.run(["bash", "scripts/gpu/gpu_queue.sh"], cwd=tmp_path, env=full, capture_output=True,
                           text=True, timeout=120)
        made = calls.read_text().split("\n")[:-1] if calls.exists() else []
        calls.unlink(missing_ok=True)
        return p, [line.split() for line in made], out

    return run


def test_groups_run_in_order_and_an_unfinished_one_stops_the_queue_until_the_next_command(queue, tmp_path):
    items = "goal_task:ga:hidio_state_action,hidio_action kick_ball:kb:hidio_action goal_task:gc:sac"
    p, calls, out = queue(items, FAKE_CUT="kb")
    assert p.returncode == 0, p.stderr
    # ga finished; kb was cut by its time limit, so gc, after it, did not start in this command.
    assert [c[:2] for c in calls] == [["ga", "hidio_state_action,hidio_action"], ["kb", "hidio_action"]]
    assert int(calls[1][2]) <= int(calls[0][2])  # the second group had what the first left of the budget
    assert [c[3] for c in calls] == ["10", "10"]  # of the 40 s margin, what the watchdog and checkpoint leave
    assert (tmp_path / "runs/ga/DONE").exists() and not (tmp_path / "runs/kb/DONE").exists()
    assert "kb not finished in this command" in p.stdout
    assert (out / "ga" / "ga.tgz").exists() and (out / "kb" / "reproduce.log").exists()

    p, calls, _ = queue(items)
    assert p.returncode == 0, p.stderr
    assert "ga finished before, skipped" in p.stdout
    assert [c[0] for c in calls] == ["kb", "gc"]  # kb resumed, then gc ran
    assert "every group of the queue is done" in p.stdout

    p, calls, _ = queue(items)
    assert calls == [] and "every group of the queue is done" in p.stdout  # nothing left, nothing run


def test_an_unfinished_group_sends_its_resume_pack_and_goes_on_from_it_on_a_fresh_machine(queue, tmp_path):
    p, calls, out = queue("kick_ball:kb:hidio_action", FAKE_CUT="kb")
    assert [c[0] for c in calls] == ["kb"] and "kb not finished in this command" in p.stdout
    back = sorted(f.name for f in (out / "kb").iterdir())
    # Two files and the pack: the card's load travels in the tarball.
    assert back == ["kb.resume.tgz.part-00", "kb.tgz", "reproduce.log"], back
    with tarfile.open(out / "kb" / "kb.resume.tgz.part-00") as t:
        names = t.getnames()
    # The runs and the latest checkpoint step, without its replay.
    assert "kb/hidio/runs/a_s0/metrics.jsonl" in names and "kb/hidio/checkpoints/200/state/x" in names
    assert not [n for n in names if "/replay" in n or "/100" in n], names
    # The machine is lost: a fresh one has no runs/, and the pack travels in .resume/.
    shutil.rmtree(tmp_path / "runs")
    keep = subprocess.run(["bash", "scripts/gpu/keep_resume.sh", str(out)], cwd=tmp_path, capture_output=True,
                          text=True)
    assert keep.returncode == 0 and "kb's resume pack kept" in keep.stdout, keep.stderr
    p, calls, out = queue("kick_ball:kb:hidio_action")
    assert "kb goes on from its resume pack" in p.stdout and [c[0] for c in calls] == ["kb"]
    assert (tmp_path / "runs/kb/DONE").exists() and "every group of the queue is done" in p.stdout
    assert sorted(f.name for f in (out / "kb").iterdir()) == ["kb.tgz", "reproduce.log"]  # finished: no pack
    subprocess.run(["bash", "scripts/gpu/keep_resume.sh", str(out)], cwd=tmp_path, check=True, capture_output=True)
    assert not list((tmp_path / ".resume").iterdir())  # and the old one is dropped


def test_at_most_two_groups_run_in_one_command_since_the_files_that_come_back_are_eight(queue):
    p, calls, _ = queue("reacher:ra:sac reacher:rb:sac reacher:rc:sac", BUDGET_S="590")
    assert [c[0] for c in calls] == ["ra", "rb"] and "run the queue again for rc" in p.stdout
    p, calls, _ = queue("reacher:ra:sac reacher:rb:sac reacher:rc:sac", BUDGET_S="590")
    assert [c[0] for c in calls] == ["rc"] and "every group of the queue is done" in p.stdout


def test_a_failed_group_stops_the_queue_and_is_not_marked_done(queue, tmp_path):
    p, calls, _ = queue("reacher:ra:sac reacher:rb:sac", FAKE_FAIL="ra")
    assert p.returncode == 0
    assert [c[0] for c in calls] == ["ra"] and not (tmp_path / "runs/ra/DONE").exists()
    assert "ra not finished in this command" in p.stdout


def test_a_new_group_needs_min_start_s_and_a_started_one_less(queue, tmp_path):
    p, calls, _ = queue("reacher:ra:sac", MIN_START_S="500")
    assert calls == [] and "under the 500s that ra needs to start" in p.stdout
    (tmp_path / "runs/ra").mkdir(parents=True)  # a group with checkpoints on this machine resumes with less
    p, calls, _ = queue("reacher:ra:sac", MIN_START_S="500")
    assert [c[0] for c in calls] == ["ra"]
    # So does one whose resume pack travelled to a fresh machine.
    p, calls, out = queue("reacher:rb:sac", FAKE_CUT="rb")
    shutil.rmtree(tmp_path / "runs/rb")
    subprocess.run(["bash", "scripts/gpu/keep_resume.sh", str(out)], cwd=tmp_path, check=True, capture_output=True)
    p, calls, _ = queue("reacher:rb:sac", MIN_START_S="500")
    assert [c[0] for c in calls] == ["rb"] and "rb goes on from its resume pack" in p.stdout


@pytest.mark.parametrize("item", ["goal_task:gt", "goal_task::sac", "a:b:c:d"])
def test_a_bad_queue_item_is_refused_before_anything_runs(queue, item):
    p, calls, _ = queue(f"reacher:ok:sac {item}")
    assert p.returncode == 2 and calls == []
    assert f"bad QUEUE item '{item}'" in p.stderr and "task:name:methods" in p.stderr


def test_the_grace_comes_out_of_the_margin_and_must_leave_it_30_s(queue):
    p, calls, _ = queue("reacher:ra:sac", MARGIN_S="120")
    assert p.returncode == 0 and calls[0][3] == "15"  # at most 15 s by default
    p, calls, _ = queue("reacher:rb:sac", MARGIN_S="45", GRACE_S="20")
    assert calls == [] and "GRACE_S=20 must be >= 0 and leave 30 s of MARGIN_S=45" in p.stderr
