"""experiments/task_floors.py scores fixed policies as the evaluation scores a learned one."""

import jax
import pytest

from experiments import task_floors


def test_a_robot_that_stands_still_never_reaches_the_goal():
    # GoalTask places the goal at least 0.5 m from the robot, the success radius: standing still cannot succeed,
    # and with no failure either, every slot's first episode runs to the time limit.
    r = task_floors.score("goal_task", "zero", 4, jax.random.PRNGKey(0))
    assert r["finished"] == 1.0 and r["success_rate"] == 0.0
    assert r["episode_length_mean"] == 100.0 and r["steps_to_success_mean"] is None
    # The task's terms follow those episodes: standing still, the distance to the goal is the same on every step.
    step, last = r["metrics_step_mean"], r["metrics_final_mean"]
    assert step["distance"] >= 0.5 and abs(step["distance"] - last["distance"]) < 1e-4 * step["distance"]
    assert step["nonfinite_physics"] == 0.0 and last["success"] == 0.0


def test_the_terms_stop_at_each_slots_first_episode_end():
    # The scripted controller ends GoalTask episodes early, on the goal (2 of these 8) or on the failure radius, and
    # the slot's next episode starts at once: a term summed past that end would count the next episode's steps. The
    # success term is 1 on the goal step alone, so over the first episodes it sums to the successes and is their
    # rate on the last step.
    r = task_floors.score("goal_task", "scripted", 8, jax.random.PRNGKey(1))
    n = r["success_rate"] * r["episodes"]
    assert n >= 2 and r["episode_length_mean"] < 100.0  # episodes did end early, some on the goal
    assert r["metrics_final_mean"]["success"] == r["success_rate"]
    assert abs(r["metrics_step_mean"]["success"] * r["episode_length_mean"] * r["episodes"] - n) < 1e-3
    # Every policy of a task is a branch of one program: another policy runs the one compiled here.
    back = task_floors.score("goal_task", "reverse", 8, jax.random.PRNGKey(1))
    assert back["episodes"] == 8 and task_floors._program("goal_task", (), 8)._cache_size() == 1


def test_unknown_policy_is_refused():
    valid = r"\['random', 'zero', 'scripted', 'reverse'\]"
    with pytest.raises(ValueError, match=r"unknown policy 'greedy'; valid: " + valid):
        task_floors.score("goal_task", "greedy", 4, jax.random.PRNGKey(0))


def test_bad_env_overrides_and_out_names_are_refused(capsys):
    # Refused while parsing, before anything compiles: the message names the bad value and, for a key, the valid ones.
    kick = ["--tasks", "kick_ball", "--env-set"]
    for argv, says in (([*kick, "wheel_speed=15"], ["'wheel_speed'", "'wheel_speed_limit'"]),
                       ([*kick, "wheel_speed_limit"], ["expects KEY=VALUE"]),
                       (["--out", "../floors.json"], ["'../floors.json'"]),
                       (["--policies", "random,greedy"], ["'greedy'", "'reverse'", "'scripted'"]),
                       (["--out", "floors.txt"], ["'floors.txt'"])):
        with pytest.raises(SystemExit) as e:
            task_floors.main(argv)
        err = capsys.readouterr().err
        assert e.value.code == 2 and all(x in err for x in says), (argv, err)
