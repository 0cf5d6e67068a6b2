"""Learned controllers: the Gymnasium environments (qsmc.envs) and ONNX policies flown as controllers.

Needs the test extra's gymnasium, onnx and onnxruntime (not torch): imported plainly, so that a CI without them
fails here rather than skipping."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import onnx
import pytest
from gymnasium.utils.env_checker import check_env
from onnx import TensorProto, helper

import qsmc.envs  # noqa: F401  (registers qsmc/Hover-v0, qsmc/Track-v0)
from qsmc import cli, scenario, sim
from qsmc.controllers import policy
from qsmc.envs import QuadrotorEnv

ROOT = Path(__file__).resolve().parent.parent
HOVER = ROOT / "scenarios" / "hover_loe.yaml"
SHORT = ["duration=1.0"]  # s: 100 policy steps


# --------------------------------------------------------------------------- a tiny policy, built here
def hover_gains() -> tuple[np.ndarray, np.ndarray]:
    """W (OBS_DIM x 4), b of a linear hover law in the `rates` action: thrust from e_z, e_vz; roll/pitch rates
    towards a tilt that pushes back to the set point (z-up ZYX: +roll accelerates -y, +pitch +x); yaw rate
    from e_yaw. Rates: RATE_MAX a = 4 (tilt_ref - tilt) rad/s."""
    i = {n: k for k, n in enumerate(policy.OBSERVATION)}
    w = np.zeros((policy.OBS_DIM, policy.ACT_DIM), np.float32)
    w[i["e_z"], 0], w[i["e_vz"], 0] = -1.0, -0.6
    w[i["e_y"], 1], w[i["e_vy"], 1], w[i["roll"], 1] = 0.3, 0.4, -1.0
    w[i["e_x"], 2], w[i["e_vx"], 2], w[i["pitch"], 2] = -0.3, -0.4, -1.0
    w[i["e_yaw"], 3] = -0.5
    return w, np.array([0.06, 0.0, 0.0, 0.0], np.float32)  # the thrust bias: the plant is 6.5 % heavier (Table 4)


def linear_policy(path: Path, w: np.ndarray | None = None, b: np.ndarray | None = None, *, action: str = "rates",
                  rate_hz: float | None = 100.0, obs_dim: int = policy.OBS_DIM, act_dim: int = policy.ACT_DIM,
                  metadata: bool = True) -> Path:
    """An ONNX model action = obs @ W + b, through onnx's helper API."""
    if w is None:
        w, b = hover_gains()
    w = np.resize(w, (obs_dim, act_dim)).astype(np.float32)
    b = np.resize(b, (act_dim,)).astype(np.float32)
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["obs", "W"], ["wx"]), helper.make_node("Add", ["wx", "b"], ["action"])],
        "linear_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", obs_dim])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", act_dim])],
        [helper.make_tensor("W", TensorProto.FLOAT, w.shape, w.ravel().tolist()),
         helper.make_tensor("b", TensorProto.FLOAT, b.shape, b.tolist())])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    if metadata:
        policy.write_metadata(model, action, rate_hz)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def run(*args: str, cwd: Path = ROOT) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main(list(args))
    finally:
        os.chdir(here)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(autouse=True)
def _quiet_checker():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is.*infinity")
        yield


# --------------------------------------------------------------------------- the environments
@pytest.mark.parametrize("env_id", ["qsmc/Hover-v0", "qsmc/Track-v0"])
@pytest.mark.parametrize("action", policy.ACTIONS)
def test_check_env_passes(env_id: str, action: str) -> None:
    env = gymnasium.make(env_id, action=action)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs) and obs.shape == (policy.OBS_DIM,)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(reward, float) and not terminated and not truncated
    env.close()


def test_the_module_entry_point_registers_on_the_way() -> None:
    env = gymnasium.make("qsmc.envs:qsmc/Hover-v0")
    assert isinstance(env.unwrapped, QuadrotorEnv)


def rollout(env: QuadrotorEnv, seed: int, n: int = 500) -> tuple[list, list, dict]:
    """The linear hover law with random perturbations, through the drawn fault (onset <= 5 s)."""
    rng = np.random.default_rng(0)
    w, b = hover_gains()
    obs, info = env.reset(seed=seed)
    out, rewards = [obs], []
    for _ in range(n):
        obs, r, term, trunc, _ = env.step(obs @ w + b + rng.uniform(-0.1, 0.1, 4).astype(np.float32))
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return out, rewards, info


def test_the_same_seed_gives_the_same_episode_and_another_seed_another() -> None:
    a, b = QuadrotorEnv(HOVER, draws=qsmc.envs.HOVER_DRAWS), QuadrotorEnv(HOVER, draws=qsmc.envs.HOVER_DRAWS)
    oa, ra, ia = rollout(a, 11)
    ob, rb, ib = rollout(b, 11)
    assert ia["overrides"] == ib["overrides"] and ra == rb
    assert all(np.array_equal(x, y) for x, y in zip(oa, ob)) and len(oa) == len(ob)
    _, rc, ic = rollout(b, 12)
    assert ic["overrides"] != ia["overrides"] and rc != ra


def test_draws_use_the_sweep_syntax_and_stay_in_their_ranges() -> None:
    env = QuadrotorEnv(HOVER, draws={"faults.rotors[0].k": {"uniform": [0.1, 0.2]},
                                     "faults.rotors[0].rotor": {"choice": [2, 3]}})
    seen = set()
    for seed in range(8):
        env.reset(seed=seed)
        f = env.scenario.cfg.faults.rotors[0]
        assert 0.1 <= f.k <= 0.2 and f.rotor in (2, 3)
        seen.add(f.rotor)
    assert seen == {2, 3}
    assert env.scenario.cfg.seed == env.episode_seed  # the flight's noise follows the episode seed


@pytest.mark.parametrize("draws, expect", [
    ({"faults.rotors[0].k": {"uniform": [0.5, 0.1]}}, "<draws>:1:35: draws.'faults.rotors[0].k'.uniform: expected "
                                                      "[low, high] with low < high"),
    ({"faults.rotorz[0].k": {"uniform": [0.0, 0.1]}}, "<draws>:1:1: draws"),
    ({"faults.onset": {"beta": [1, 2]}}, "draws.'faults.onset': unknown value 'beta'"),
    ({"faults.onset": {"normal": {"mean": 1, "std": 1, "mx": 2}}},
     "<draws>:1:50: draws.'faults.onset'.normal.mx: unknown key; did you mean 'max'?"),
    ({"seed": {"uniform": [1, 2]}}, "<draws>:1:1: draws.seed: use the sweep's seeds: for this key"),
])
def test_a_bad_draw_is_one_line_naming_its_key(draws: dict, expect: str) -> None:
    with pytest.raises(scenario.ScenarioError) as e:
        QuadrotorEnv(HOVER, draws=draws)
    assert expect in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_draws_from_a_file_name_its_line(tmp_path: Path) -> None:
    f = tmp_path / "draws.yaml"
    f.write_text("faults.onset: {uniform: [1.0, 2.0]}\nfaults.rotors[0].k: {normal: {mean: 0.2}}\n")
    with pytest.raises(scenario.ScenarioError, match=rf"{f}:2:30: draws.'faults.rotors\[0\].k'.normal.std: required key is missing"):
        QuadrotorEnv(HOVER, draws=str(f))


def test_observations_are_measured_unless_the_true_state_is_asked_for() -> None:
    sensed = ROOT / "scenarios" / "rotor_loss_lag_wind.yaml"  # sensor noise, bias and random walk
    measured, true = (QuadrotorEnv(sensed, overrides=SHORT, observe=o) for o in ("measured", "true"))
    om, _ = measured.reset(seed=1)
    ot, _ = true.reset(seed=1)
    for _ in range(5):
        om = measured.step(np.zeros(4, np.float32))[0]
        ot = true.step(np.zeros(4, np.float32))[0]
    assert not np.array_equal(om, ot)  # the same flight, seen through the sensors or not
    assert np.array_equal(measured.data.qpos, true.data.qpos)
    x, y, z = true.data.qpos[:3]
    ref = true.setup.trajectory(true.data.time)
    assert np.allclose(ot[:3], np.array([x - ref[0], y - ref[1], z - ref[2]], np.float32))
    plain = [QuadrotorEnv(HOVER, overrides=SHORT, observe=o) for o in ("measured", "true")]  # no sensors: the same
    assert np.array_equal(plain[0].reset(seed=2)[0], plain[1].reset(seed=2)[0])
    assert np.array_equal(plain[0].step(np.zeros(4, np.float32))[0], plain[1].step(np.zeros(4, np.float32))[0])


def test_a_crash_terminates_and_the_duration_truncates() -> None:
    env = QuadrotorEnv(HOVER, overrides=SHORT)
    env.reset(seed=0)
    for n in range(1, 101):
        obs, r, term, trunc, info = env.step(np.array([-1.0, 0.0, 0.0, 0.0], np.float32))  # no thrust: falls
        if term or trunc:
            break
    assert term and not trunc and info["crash"] == "hit the floor" and r == -qsmc.envs.REWARD["crash"]
    assert n < env.max_steps
    with pytest.raises(RuntimeError):
        env.step(np.zeros(4, np.float32))
    w, b = hover_gains()
    env.reset(seed=0)
    for n in range(1, 1000):
        obs, r, term, trunc, info = env.step(obs @ w + b)
        if term or trunc:
            break
    assert trunc and not term and n == env.max_steps == 100 and "crash" not in info
    assert info["t"] == pytest.approx(1.0)


def test_loss_of_control_terminates_unless_asked_not_to() -> None:
    climb = np.array([0.5, 0.0, 0.0, 0.0], np.float32)  # 1.5 x hover thrust: up and away
    for terminate_lost in (True, False):
        env = QuadrotorEnv(HOVER, overrides=["duration=3.0"], terminate_lost=terminate_lost)
        env.reset(seed=0)
        for n in range(1, 301):
            obs, r, term, trunc, info = env.step(climb)
            if term or trunc:
                break
        if terminate_lost:  # metrics.lost_band = 1 m: ends in the step that crosses it
            assert term and info.get("lost") and r == -qsmc.envs.REWARD["crash"] and n < 100
            assert env.data.qpos[2] - 1.0 > 1.0 > env.data.qpos[2] - 1.0 - 0.2
        else:
            assert trunc and not term and n == 300 and env.data.qpos[2] > 5.0


def test_the_reward_is_configurable() -> None:
    a, b = QuadrotorEnv(HOVER, overrides=SHORT), QuadrotorEnv(HOVER, overrides=SHORT, reward={"alive": 3.0})
    a.reset(seed=0), b.reset(seed=0)
    ra = a.step(np.zeros(4, np.float32))[1]
    rb = b.step(np.zeros(4, np.float32))[1]
    assert rb - ra == pytest.approx(2.0)
    with pytest.raises(ValueError, match="unknown reward terms"):
        QuadrotorEnv(HOVER, reward={"alvie": 1.0})


@pytest.mark.parametrize("vector", ["sync", "async"])
def test_vector_envs_step_what_single_envs_step(vector: str) -> None:
    fns = [lambda: gymnasium.make("qsmc/Hover-v0", overrides=SHORT) for _ in range(2)]
    cls = gymnasium.vector.SyncVectorEnv if vector == "sync" else gymnasium.vector.AsyncVectorEnv
    envs = cls(fns)
    try:
        obs, infos = envs.reset(seed=[5, 6])
        actions = np.full((2, 4), 0.05, np.float32)
        for _ in range(3):
            obs, rewards, term, trunc, infos = envs.step(actions)
    finally:
        envs.close()
    for i, seed in enumerate((5, 6)):
        single = QuadrotorEnv(HOVER, overrides=SHORT, draws=qsmc.envs.HOVER_DRAWS)
        single.reset(seed=seed)
        for _ in range(3):
            o, r, *_ = single.step(actions[i])
        assert np.array_equal(o, obs[i]) and r == rewards[i]


def _flown(venv, steps: int = 12) -> list:
    """Everything a vector env returns over `steps` random actions from reset(seed=5), infos as text."""
    rng = np.random.default_rng(0)
    try:
        obs, infos = venv.reset(seed=5)
        out = [obs, repr(infos)]
        for _ in range(steps):
            o, r, te, tu, inf = venv.step(rng.uniform(-0.3, 0.3, (venv.num_envs, 4)).astype(np.float32))
            out += [o, r, te, tu, repr(inf)]
    finally:
        venv.close()
    return out


@pytest.mark.parametrize("workers, local", [(0, False), (2, False), (1, True)])
def test_the_qsmc_vector_env_is_a_sync_vector_env_bit_for_bit(workers: int, local: bool) -> None:
    """Issue 25 (round 8): `QuadrotorVectorEnv` (N plants in this process, or split over worker processes, one
    message per worker and step) returns what Gymnasium's SyncVectorEnv of the same envs does, through episodes that
    end (0.05 s: 5 steps) and autoreset on the next step, infos included."""
    short = {"overrides": ["duration=0.05"]}
    sync = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make("qsmc/Hover-v0", **short) for _ in range(3)])
    want = _flown(sync)
    venv = gymnasium.make_vec("qsmc/Hover-v0", 3, workers=workers, local=local, **short)  # the vector_entry_point
    assert isinstance(venv.unwrapped, qsmc.envs.QuadrotorVectorEnv) and venv.metadata["autoreset_mode"].value == \
        "NextStep"
    procs = list(venv.unwrapped._procs)
    assert len(procs) == workers
    got = _flown(venv)
    assert any(x.any() for x in want[5::5]), "no episode was truncated: the autoreset was not exercised"
    assert len(got) == len(want) and all(np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b
                                         for a, b in zip(want, got))
    assert not any(p.is_alive() for p in procs)  # close() ended the workers


def test_the_qsmc_vector_env_refuses_bad_input_in_the_callers_process() -> None:
    with pytest.raises(scenario.ScenarioError, match="no_such_key"):
        qsmc.envs.QuadrotorVectorEnv(2, workers=2, overrides=["no_such_key=1"])
    with pytest.raises(ValueError, match="workers must be"):
        qsmc.envs.QuadrotorVectorEnv(2, workers=3)
    with pytest.raises(ValueError, match="workers must be 0 .in this process. to 1 for 2 envs with local=True"):
        qsmc.envs.QuadrotorVectorEnv(2, workers=2, local=True)
    assert gymnasium.make_vec("qsmc/Hover-v0", 2, vectorization_mode="async").num_envs == 2  # Gymnasium's, still


# --------------------------------------------------------------------------- a policy is a controller
def test_a_tiny_onnx_policy_flies_in_qsmc_run(tmp_path: Path) -> None:
    p = linear_policy(tmp_path / "hover.onnx")
    code, out, err = run("run", str(HOVER), "--no-rrd", "-q", "--set", "controller.kind=policy",
                         "--set", f"controller.path={p}", "--set", "faults.rotors[0].k=0.0")
    assert code == 5, err  # the scenario's assertions are the proposed controller's: none applies
    assert "hover_loe: policy" in out and "crashed              no" in out, out


def test_the_env_and_the_policy_controller_fly_the_same_trajectory(tmp_path: Path) -> None:
    """The same ONNX policy, flown by an agent loop in the environment and as `kind: policy` in sim.simulate:
    the same observations, actions and states, bit for bit, at every policy step (through the LoE fault)."""
    p = linear_policy(tmp_path / "hover.onnx")
    env = QuadrotorEnv(HOVER, overrides=["duration=3.0", "faults.onset=1.0", "faults.rotors[0].k=0.25"])
    sess = policy.session(str(p))
    obs, _ = env.reset(seed=4)
    states, actions = [env.data.qpos.copy()], []
    while True:
        a = sess.run(["action"], {"obs": obs[None, :]})[0][0]
        actions.append(policy.clip_action(a))
        obs, _, term, trunc, _ = env.step(a)
        states.append(env.data.qpos.copy())
        if term or trunc:
            break
    assert trunc and len(actions) == 300
    sc = scenario.with_overrides(env.scenario, ["controller.kind=policy", f"controller.path={p}"])
    log = sim.simulate(sim.setup(sc))
    assert log.loop == "plant" and log.crash_time is None
    every = env.hold  # physics steps per policy step (control at 1 kHz, policy at 100 Hz)
    for n, a in enumerate(actions):
        assert log.telemetry[n * every].tolist() == a, n
        assert log.telemetry[n * every + every - 1].tolist() == a, n  # held for the policy's period
    for n, q in enumerate(states[:-1]):
        assert log.pos[n * every].tolist() == q[:3].tolist() and log.quat[n * every].tolist() == q[3:].tolist(), n


def test_a_policy_flies_in_compare_and_sweep(tmp_path: Path) -> None:
    p = linear_policy(tmp_path / "hover.onnx")
    sweep = tmp_path / "loe.yaml"
    sweep.write_text(f"scenario: {HOVER}\ncontrollers: [policy, proposed]\nset:\n  duration: 2.0\n"
                     f"  compare.gains.policy.path: {p}\ngrid:\n  faults.rotors[0].k: [0.0, 0.2]\n")
    code, out, err = run("sweep", str(sweep), "--out", str(tmp_path / "sw"), "--no-figures", "--jobs", "1")
    assert code == 0, err
    rows = (tmp_path / "sw" / "rows.csv").read_text()
    assert rows.count("policy") >= 2 and rows.count("proposed") >= 2
    code, out, err = run("compare", str(HOVER), "--controllers", "policy,proposed", "--out", str(tmp_path / "cmp"),
                         "--set", "duration=2.0", "--set", f"compare.gains.policy.path={p}", "--no-figures")
    assert code in (0, 1), err
    assert "policy" in (tmp_path / "cmp" / "table.md").read_text()


# --------------------------------------------------------------------------- bad input: one line, exit 2
def _garbage(d: Path) -> Path:
    (d / "p.onnx").write_bytes(b"\x00not an onnx model")
    return d / "p.onnx"


BAD = {
    "missing": (lambda d: d / "nope.onnx", "nope.onnx: no such file"),
    "directory": (lambda d: d, "not a regular file"),
    "malformed": (_garbage, "not a readable ONNX model"),
    "wrong input shape": (lambda d: linear_policy(d / "p.onnx", obs_dim=17),
                          "input 'obs' has shape [batch, 17], expected [batch, 18]"),
    "wrong output shape": (lambda d: linear_policy(d / "p.onnx", act_dim=3),
                           "output 'action' has shape [batch, 3], expected [batch, 4]"),
    "no metadata": (lambda d: linear_policy(d / "p.onnx", metadata=False), "no qsmc.action metadata"),
    "rate": (lambda d: linear_policy(d / "p.onnx", rate_hz=300.0), "the policy acts at 300 Hz, which does not "
             "divide the control rate 1000 Hz"),
}


@pytest.mark.parametrize("case", BAD)
def test_a_bad_policy_is_one_line_and_exit_2(case: str, tmp_path: Path) -> None:
    make, expect = BAD[case]
    p = make(tmp_path)
    code, out, err = run("run", str(HOVER), "--no-rrd", "--set", "controller.kind=policy",
                         "--set", f"controller.path={p}")
    assert (code, out) == (2, "") and err.count("\n") == 1, (code, out, err)
    assert err.startswith("qsmc: --set controller.path=") and expect in err, err


def test_a_policy_without_its_path_names_the_key(tmp_path: Path) -> None:
    code, out, err = run("run", str(HOVER), "--no-rrd", "--set", "controller.kind=policy")
    assert (code, out) == (2, "") and err == ("qsmc: --set controller.kind=policy: controller: controller policy "
                                              "needs path (docs/learning.md)\n"), err
    code, out, err = run("compare", str(HOVER), "--controllers", "proposed,policy", "--out", str(tmp_path / "c"))
    assert (code, out) == (2, "") and err == ("qsmc: --controllers proposed,policy: compare.gains.policy: controller "
                                              "policy needs path (docs/learning.md)\n"), err
    code, out, err = run("run", str(HOVER), "--controller", "policy", "--no-rrd")
    assert code == 2 and err.startswith("qsmc: --controller policy: compare.gains.policy: controller policy needs"), err
    sweep = tmp_path / "sw.yaml"
    sweep.write_text(f"scenario: {HOVER}\ncontrollers: [proposed, policy]\ngrid:\n  faults.rotors[0].k: [0.0]\n")
    code, out, err = run("sweep", str(sweep), "--out", str(tmp_path / "o"))
    assert (code, out) == (2, "") and err == (f"qsmc: {sweep}:2:1: controllers: policy: controller policy needs path "
                                              "(docs/learning.md)\n"), err


def test_a_bad_policy_in_a_real_process_is_one_line_without_traceback(tmp_path: Path) -> None:
    p = linear_policy(tmp_path / "p.onnx", obs_dim=12)
    scn = tmp_path / "s.yaml"
    scn.write_text(HOVER.read_text().replace("assertions:", "controller: {kind: policy, path: p.onnx}\n\nassertions:"))
    proc = subprocess.run([sys.executable, "-m", "qsmc", "run", str(scn), "--no-rrd"], capture_output=True, text=True,
                          timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 2 and proc.stdout == "", proc
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith(f"qsmc: {scn}:") and "controller.path: " in proc.stderr \
        and "expected [batch, 18]" in proc.stderr, proc.stderr  # relative to the scenario file: found, and checked


def test_the_shipped_policy_is_small_and_a_valid_policy() -> None:
    p = ROOT / "policies" / "hover_loe_ppo.onnx"
    assert p.stat().st_size < 1 << 20
    info = policy.check(str(p))
    assert (info.action, info.rate_hz) == ("rates", 100.0)
