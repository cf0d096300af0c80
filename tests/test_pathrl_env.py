"""Tests of the PathRL environment, curriculum and planner (fast; no training)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from navkit.learned.curriculum import Curriculum, CurriculumTracker, Stage, paper_curriculum
from navkit.learned.pathrl_env import PathRLEnv, PathRLEnvConfig

from navkit.config import ConfigError
from navkit.registry import follower_for
from navkit.scenarios import RobotSpec, Scenario

STRAIGHT = np.zeros(3, np.float32)


def _scene(goal_x: float = 3.0, circles: tuple = ()) -> Scenario:
    return Scenario(robots=(RobotSpec((1.0, 5.0, 0.0), (goal_x, 5.0, 0.0)),), circles=circles)


def test_env_checkers_pass() -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    check_env(PathRLEnv({"families": ["static4"]}), skip_render_check=True)
    sb3_check_env(PathRLEnv({"families": ["static4"]}), warn=True)
    check_env(PathRLEnv({"families": ["agents8"], "frames": "sensor"}), skip_render_check=True)


def test_reset_frames_identical_and_path_frames_shift() -> None:
    env = PathRLEnv()
    o0, _ = env.reset(options={"scenario": _scene(goal_x=8.0)})
    assert np.array_equal(o0["costmap"][0], o0["costmap"][2])
    assert np.allclose(o0["goal"][0:3], o0["goal"][6:9])
    # Goal 7 m ahead along the heading: encoded (x / 5, 0, 0).
    assert o0["goal"][6:9] == pytest.approx([7.0 / 5.0, 0.0, 0.0], abs=1e-6)
    o1, *_ = env.step(STRAIGHT)
    o2, *_ = env.step(STRAIGHT)
    # Path-based frames: the newest frame of o1 becomes the middle frame of o2.
    assert np.array_equal(o1["costmap"][2], o2["costmap"][1])
    assert np.allclose(o1["goal"][6:9], o2["goal"][3:6])
    assert np.allclose(o1["goal"][3:6], o2["goal"][0:3])
    # Driving straight at the goal 0.4 m per option (plus the follower's small overshoot).
    assert o2["goal"][6] * 5.0 == pytest.approx(7.0 - 0.8, abs=0.05)


def test_straight_option_reward_terms() -> None:
    env = PathRLEnv()
    env.reset(options={"scenario": _scene(goal_x=8.0)})
    _, r, term, trunc, info = env.step(STRAIGHT)
    assert not term and not trunc
    assert info["r_curvature"] == 0.0 and info["r_straight"] == pytest.approx(0.0, abs=1e-9)
    assert info["r_goal"] == 0.0 and info["r_safe"] == 0.0 and info["r_progress"] == 0.0
    assert r == pytest.approx(0.0, abs=1e-9)
    # 0.4 m from standstill with 1 m/s^2 up to 0.6 m/s: between 4 and 10 control steps.
    assert 4 <= info["control_steps"] <= 10
    assert not info["interrupted"]


def test_steer_change_penalty_counts_the_applied_steering_variation() -> None:
    env = PathRLEnv({"families": ["empty"], "steer_change_penalty": 10.0})
    env.reset(options={"scenario": _scene(goal_x=8.0)})
    _, _, _, _, info = env.step(STRAIGHT)
    assert info["r_steer_change"] == 0.0  # straight ahead from zero steering
    sim = env.sim
    assert sim is not None
    d0 = sim.robots[0].state.delta
    _, r, _, _, info = env.step(np.array([0.0, 1.0, 1.0], np.float32))
    d1 = sim.robots[0].state.delta
    # Total variation of the steering over the option is at least its net change.
    assert info["r_steer_change"] <= -10.0 * abs(d1 - d0) < 0
    # ...and at most the steering-rate limit (2 rad/s, 0.1 s steps) times the step count.
    assert info["r_steer_change"] >= -10.0 * 0.2 * info["control_steps"] - 1e-9
    terms = ("r_goal", "r_safe", "r_curvature", "r_straight", "r_progress", "r_steer_change")
    assert r == pytest.approx(sum(info[k] for k in terms))
    off = PathRLEnv({"families": ["empty"]})
    off.reset(options={"scenario": _scene(goal_x=8.0)})
    assert off.step(np.array([0.0, 1.0, 1.0], np.float32))[4]["r_steer_change"] == 0.0


def test_curved_action_pays_curvature_and_straightness() -> None:
    env = PathRLEnv({"families": ["empty"]})
    env.reset(options={"scenario": _scene(goal_x=8.0)})
    _, r, _, _, info = env.step(np.array([1.0, 0.0, 0.0], np.float32))
    assert info["r_curvature"] < -10 and info["r_straight"] < 0
    assert r == pytest.approx(info["r_curvature"] + info["r_straight"])
    env2 = PathRLEnv({"use_straight": False})
    env2.reset(options={"scenario": _scene(goal_x=8.0)})
    _, _, _, _, info2 = env2.step(np.array([1.0, 0.0, 0.0], np.float32))
    assert info2["r_straight"] == 0.0 and info2["r_curvature"] == info["r_curvature"]


def test_second_difference_map_turns_the_robot_further() -> None:
    # One option of a sharp left turn of each map in an empty scene: the driven heading change
    # follows the path's end tangent (63 degrees; the box's largest end tangent is 39).
    turns = {}
    for amap, a in (("box", [0.0, -1.0, 1.0]), ("second_difference", [0.0, 1.0, 1.0])):
        env = PathRLEnv({"families": ["empty"], "action_map": amap})
        env.reset(options={"scenario": _scene(goal_x=8.0)})
        th0 = env.sim.robots[0].state.theta
        _, _, term, _, info = env.step(np.array(a, np.float32))
        assert not term and info["control_steps"] > 0
        turns[amap] = env.sim.robots[0].state.theta - th0
        assert env.last_plan is not None
        end = env.last_plan.poses[-1, 2] - th0
        assert abs(turns[amap] - end) < 0.3  # pure pursuit's lag behind the end tangent
    assert turns["second_difference"] > math.radians(55) > math.radians(45) > turns["box"]
    with pytest.raises(ConfigError, match="action_map"):
        PathRLEnv({"action_map": "spline"})


def test_arrival_gives_goal_reward() -> None:
    env = PathRLEnv({"progress_reward": 10.0})
    env.reset(options={"scenario": _scene(goal_x=2.5)})
    total_prog, info = 0.0, {}
    for _ in range(20):
        _, _, term, trunc, info = env.step(STRAIGHT)
        total_prog += info["r_progress"]
        if term or trunc:
            break
    assert term and info["outcome"] == "success" and info["is_success"]
    assert info["r_goal"] == 500.0
    # Progress term: 10 per metre; from 1.5 m to within the 0.2 m tolerance.
    assert 10.0 * 1.25 <= total_prog <= 10.0 * 1.5 + 1e-9


def test_collision_penalty_and_safety_interruption() -> None:
    env = PathRLEnv()
    env.reset(options={"scenario": _scene(goal_x=8.0, circles=((2.5, 5.0, 0.3),))})
    infos = []
    for _ in range(30):
        _, r, term, trunc, info = env.step(STRAIGHT)
        infos.append(info)
        if term or trunc:
            break
    assert term and info["outcome"] == "collision_static" and not info["is_success"]
    assert info["r_safe"] == -700.0 and r == pytest.approx(-700.0)
    # Near the disc, options were cut short by the safety interruption (one control step).
    cut = [i for i in infos[:-1] if i["interrupted"]]
    assert cut and all(i["control_steps"] == 1 for i in cut)


def test_sensor_frames_are_last_control_steps() -> None:
    env = PathRLEnv({"frames": "sensor"})
    env.reset(options={"scenario": _scene(goal_x=8.0)})
    o, *_ = env.step(STRAIGHT)
    g = o["goal"].reshape(3, 3) * 5.0
    # Consecutive control steps at <= 0.6 m/s: at most 0.06 m apart, and in time order.
    d = np.diff(g[:, 0])
    assert (d < 0).all() and (-d <= 0.06 + 1e-6).all()


def test_multi_robot_family_runs() -> None:
    env = PathRLEnv({"families": ["agents8"]})
    env.reset(seed=0)
    for _ in range(5):
        *_, term, trunc, info = env.step(STRAIGHT)
        if term or trunc:
            break
    assert info["family"] == "agents8"


def test_bad_config_and_options() -> None:
    with pytest.raises(ConfigError, match="families"):
        PathRLEnv({"families": ["nope"]})
    with pytest.raises(ConfigError, match="unknown key"):
        PathRLEnv({"speeed": 1.0})
    for key, bad in (
        ("s_max", 0.0),
        ("safety_distance", -0.1),
        ("goal_scale", 0.0),
        ("max_control_steps", 0),
        ("progress_reward", -1.0),
        ("steer_change_penalty", -1.0),
    ):
        with pytest.raises(ConfigError, match=key):
            PathRLEnv({key: bad})
    env = PathRLEnv()
    with pytest.raises(ConfigError, match="reset options"):
        env.reset(options={"famly": "static4"})
    with pytest.raises(ConfigError, match="families"):
        env.set_stage(["static99"])


# -- curriculum ------------------------------------------------------------------------
def test_curriculum_promotes_on_rolling_success() -> None:
    cur = Curriculum(
        (
            Stage("a", ("static4",), promote_success=0.8, window=10, min_episodes=10),
            Stage("b", ("static16",)),
        )
    )
    tr = CurriculumTracker(cur)
    for k in range(9):
        assert not tr.record(True, k)
    assert tr.record(True, 9)  # 10 episodes, 100 % success
    assert tr.stage.name == "b" and tr.history[0]["rule"] == "success"
    assert not any(tr.record(True, 10 + k) for k in range(50))  # last stage never ends


def test_curriculum_window_and_step_rule() -> None:
    cur = Curriculum(
        (
            Stage(
                "a",
                ("static4",),
                promote_success=0.8,
                window=10,
                min_episodes=0,
                max_env_steps=1000,
            ),
            Stage("b", ("static16",)),
        )
    )
    tr = CurriculumTracker(cur)
    for k in range(20):
        tr.record(k % 2 == 0, k)  # 50 %: never by success
    assert tr.stage.name == "a"
    assert tr.maybe_promote(1000) and tr.history[-1]["rule"] == "max_env_steps"
    st = tr.state_dict()
    tr2 = CurriculumTracker(cur)
    tr2.load_state_dict(st)
    assert tr2.stage.name == "b" and tr2.history == tr.history


def test_curriculum_from_yaml_mapping_and_errors() -> None:
    cur = Curriculum.from_mapping(paper_curriculum().to_mapping())
    assert [s.name for s in cur.stages] == ["static4", "static16", "dynamic"]
    with pytest.raises(ConfigError, match="weights"):
        Stage("x", ("static4", "static16"), weights=(1.0,))
    with pytest.raises(ConfigError, match="unknown key"):
        Curriculum.from_mapping({"stages": [{"name": "x", "families": ["static4"], "wnd": 3}]})


# -- planner ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def untrained_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from navkit.learned.networks import policy_kwargs
    from navkit.learned.pathrl_env import PathRLEnvConfig
    from navkit.learned.pathrl_planner import write_metadata
    from navkit.learned.sac import SharedEncoderSAC

    d = tmp_path_factory.mktemp("ckpt")
    model = SharedEncoderSAC(
        "MultiInputPolicy",
        PathRLEnv(),
        buffer_size=10,
        seed=0,
        policy_kwargs=policy_kwargs(share_features_extractor=True, channels=(8, 16, 32)),
        device="cpu",
    )
    p = d / "m.zip"
    model.save(p)
    write_metadata(p, PathRLEnvConfig(speed=0.5))
    return p


def test_planner_runs_deterministically(untrained_checkpoint: Path) -> None:
    from navkit.learned.pathrl_planner import PathRLPlanner

    from navkit.scenarios import make_scenario
    from navkit.sim import run_episode

    sc = make_scenario("static4", 1)
    p = PathRLPlanner(checkpoint=str(untrained_checkpoint))
    assert p.kind == "path" and p.needs_costmap and p.speed == 0.5
    e1 = run_episode(sc, p, follower_for(p), seed=1, max_steps=60)[0]
    paths1 = [q.copy() for _, q in p.planned_paths]
    p2 = PathRLPlanner(checkpoint=str(untrained_checkpoint))
    e2 = run_episode(sc, p2, follower_for(p2), seed=1, max_steps=60)[0]
    assert np.array_equal(e1.states, e2.states)
    assert len(paths1) == len(e1.plans) >= 2
    # Each plan starts at the robot and is a 0.4 m-long Bézier path ahead of it.
    _, poses = e1.plans[0]
    assert np.allclose(poses[0, :2], e1.states[0, :2])
    assert 0.4 <= np.hypot(*np.diff(poses[:, :2], axis=0).T).sum() <= 0.42


def test_planner_copies_do_not_carry_the_replay_buffer(tmp_path: Path) -> None:
    """run_episode deep-copies the planner once per robot; the replay buffer SB3 allocates on
    load must not travel with it (8 copies of a 60k buffer ran the machine out of memory)."""
    import copy
    import tracemalloc

    from navkit.learned.networks import policy_kwargs
    from navkit.learned.pathrl_planner import PathRLPlanner, write_metadata
    from navkit.learned.sac import SharedEncoderSAC

    kw = policy_kwargs(share_features_extractor=True, channels=(8, 16, 32))
    model = SharedEncoderSAC("MultiInputPolicy", PathRLEnv(), buffer_size=2000, policy_kwargs=kw)
    p = tmp_path / "big_buffer.zip"
    model.save(p)
    write_metadata(p, PathRLEnvConfig())
    planner = PathRLPlanner(checkpoint=str(p))
    assert planner.model.replay_buffer is None
    tracemalloc.start()
    copy.deepcopy(planner)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 30e6  # the 2,000-transition buffer alone is 85 MB


def test_planner_safety_replan(untrained_checkpoint: Path) -> None:
    from navkit.learned.pathrl_planner import PathRLPlanner

    from navkit.planning import PlannerContext
    from navkit.sim import Simulation

    near = Scenario(
        robots=(RobotSpec((1.0, 5.0, 0.0), (8.0, 5.0, 0.0)),), circles=((1.35, 5.0, 0.05),)
    )  # footprint front at 1.25 m: 5 cm gap
    far = _scene(goal_x=8.0)
    p = PathRLPlanner(checkpoint=str(untrained_checkpoint))
    for sc, want in ((near, True), (far, False)):
        p.reset(PlannerContext(sc, sc.robot))
        obs = Simulation(sc).observe(0, costmap=True)
        assert p.clearance(obs) == pytest.approx(0.05 if want else 2.25, abs=1e-6) or not want
        assert p.wants_replan(obs) is want
    assert math.isfinite(p.clearance(obs))


REL = {"action_map": "steering_relative", "observe_steering": True, "path_extension": "arc"}


@pytest.mark.parametrize("cfg", [{}, REL], ids=["default", "steering_relative"])
def test_mirror_augmentation_matches_mirrored_scene(cfg: dict) -> None:
    import torch
    from navkit.learned.sac import mirror_batch

    # A scene and its mirror image about the robot's heading line y = 5.
    a = np.array([0.3, -0.5, 0.8], np.float32)
    sc = Scenario(robots=(RobotSpec((1.0, 5.0, 0.0), (6.0, 6.5, 0.4)),), circles=((3.0, 5.6, 0.3),))
    sc_m = Scenario(
        robots=(RobotSpec((1.0, 5.0, 0.0), (6.0, 3.5, -0.4)),), circles=((3.0, 4.4, 0.3),)
    )
    env, env_m = PathRLEnv(cfg), PathRLEnv(cfg)
    gd = env.config.goal_dim
    o0, _ = env.reset(options={"scenario": sc})
    m0, _ = env_m.reset(options={"scenario": sc_m})
    o1, r, *_ = env.step(a)
    m1, r_m, *_ = env_m.step(-a)
    o1, r, *_ = env.step(a)  # a second option: starts from a turned steering
    m1, r_m, *_ = env_m.step(-a)
    assert r == pytest.approx(r_m, abs=1e-6)
    if gd == 4:  # the steering entry is seen and mirrored
        assert abs(o1["goal"][-1]) > 0.05 and o1["goal"][-1] == pytest.approx(
            -m1["goal"][-1], abs=1e-5
        )

    def t(o: dict) -> dict:
        return {k: torch.as_tensor(v[None]).float() for k, v in o.items()}

    f0, f1, fa = mirror_batch(t(o0), t(o1), torch.as_tensor(a[None]), 1, goal_dim=gd)
    assert np.allclose(f0["goal"][0].numpy(), m0["goal"], atol=1e-5)
    assert np.allclose(f1["goal"][0].numpy(), m1["goal"], atol=1e-4)
    assert np.allclose(fa[0].numpy(), -a)
    # Costmaps agree up to the one-cell rasterisation offset of the flip.
    flipped = f0["costmap"][0].numpy() > 0
    mirror = m0["costmap"] > 0
    shifted = np.roll(flipped, -1, axis=-1) | flipped | np.roll(flipped, 1, axis=-1)
    assert (mirror <= shifted).mean() > 0.99 and mirror.sum() > 0
    # Rows past n_mirror are untouched.
    g0, _, ga = mirror_batch(t(o0), t(o1), torch.as_tensor(a[None]), 0, goal_dim=gd)
    assert torch.equal(g0["goal"], t(o0)["goal"]) and np.allclose(ga[0].numpy(), a)
    with pytest.raises(ValueError, match="goal_dim"):
        mirror_batch(t(o0), t(o1), torch.as_tensor(a[None]), 1, goal_dim=5)


def _steering_trace(cfg: dict, actions: list[list[float]]) -> tuple[list[float], list[int]]:
    """Applied front-wheel angle [rad] at every control step of a sequence of options in an
    empty scene, and the indices where a new path began."""
    env = PathRLEnv({"families": ["empty"], **cfg})
    env.reset(options={"scenario": _scene(goal_x=9.5)})
    trace: list[float] = []
    starts: list[int] = []
    for a in actions:
        starts.append(len(trace))
        _, _, term, trunc, info = env.step(np.array(a, np.float32))
        trace.extend(info["steering"])
        assert not (term or trunc)
    return trace, starts


def test_steering_relative_map_hands_over_without_a_steering_jump() -> None:
    """Zero actions after a turn: each new path starts at the robot's curvature and is
    continued along its end curvature, so the steering hardly moves at the hand-overs; the
    second-difference map's straight path (its zero action) steers back at each one."""
    rel, starts = _steering_trace(REL, [[0.0, 0.8, 0.0]] + [[0.0, 0.0, 0.0]] * 3)
    jumps = [abs(rel[k] - rel[k - 1]) for k in starts[2:]]
    assert abs(rel[-1]) > 0.05  # still turning: the zero action keeps the curvature
    assert max(jumps) < 0.02, jumps
    sd, starts = _steering_trace({"action_map": "second_difference"}, [[0.0, 0.2, 0.2]] * 4)
    jumps_sd = [abs(sd[k] - sd[k - 1]) for k in starts[2:]]
    assert min(jumps_sd) > 0.05, jumps_sd
    with pytest.raises(ConfigError, match="observe_steering"):
        PathRLEnv({"action_map": "steering_relative"})
    env = PathRLEnv(REL)
    assert env.observation_space["goal"].shape == (12,)


def test_mirror_on_uint8_costmaps_in_place_equals_mirror_after_float_conversion() -> None:
    """SharedEncoderSAC mirrors the sampled uint8 batch in place, then converts to float."""
    import torch
    from navkit.learned.sac import mirror_batch

    gen = torch.Generator().manual_seed(0)

    def batch() -> dict[str, torch.Tensor]:
        return {
            "costmap": torch.randint(0, 256, (4, 3, 84, 84), dtype=torch.uint8, generator=gen),
            "goal": torch.randn(4, 9, generator=gen),
        }

    o, o2, a = batch(), batch(), torch.randn(4, 3, generator=gen)
    ref = mirror_batch(
        {k: v.float() for k, v in o.items()}, {k: v.float() for k, v in o2.items()}, a, 2
    )
    got = mirror_batch(o, o2, a.clone(), 2, inplace=True)
    for r, g in zip(ref[:2], got[:2], strict=True):
        assert g["costmap"].dtype == torch.uint8
        assert torch.equal(g["costmap"].float(), r["costmap"]) and torch.equal(g["goal"], r["goal"])
    assert torch.equal(got[2], ref[2])
    assert not torch.equal(got[0]["costmap"][:2], got[0]["costmap"][:2].flip(-1))  # not trivial


def test_planner_uses_the_checkpoint_action_map(untrained_checkpoint: Path, tmp_path: Path) -> None:
    import shutil

    from navkit.learned import bezier
    from navkit.learned.pathrl_env import PathRLEnvConfig
    from navkit.learned.pathrl_planner import PathRLPlanner, write_metadata

    from navkit.scenarios import make_scenario
    from navkit.sim import run_episode

    p = tmp_path / "sd.zip"
    shutil.copyfile(untrained_checkpoint, p)
    write_metadata(p, PathRLEnvConfig(action_map="second_difference"))
    planner = PathRLPlanner(checkpoint=str(p))
    assert planner.env_config.action_map == "second_difference"
    ep = run_episode(
        make_scenario("static4", 2), planner, follower_for(planner), seed=2, max_steps=30
    )[0]
    a = planner.actions[0]
    st = ep.states[0]
    ctrl = bezier.control_points(a, action_map="second_difference")
    expect = bezier.world_poses(ctrl, np.array([st[0], st[1], st[2]]))
    assert np.allclose(planner.planned_paths[0][1], expect)
    box = bezier.world_poses(bezier.control_points(a), np.array([st[0], st[1], st[2]]))
    assert not np.allclose(box, expect)
