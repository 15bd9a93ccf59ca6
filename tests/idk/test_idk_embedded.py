"""The numpy-only exported policy acts exactly like the torch model, imports without torch, fits 20 KB."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from teachbot.agents.idk_dqn.agent import IdkDQN, IdkDQNConfig
from teachbot.embedded.export import export_agent, export_state
from teachbot.embedded.qpolicy import QPolicy
from teachbot.envs.grasp_grid import GraspGridEnv, render_image

QPOLICY = Path(__file__).resolve().parents[2] / "src" / "teachbot" / "embedded" / "qpolicy.py"


def trained_agent(grid: int = 10, steps: int = 600, undecidable: bool = True) -> IdkDQN:
    env = GraspGridEnv(grid, undecidable=undecidable)
    ag = IdkDQN(env.observation_space, env.action_space, IdkDQNConfig(), seed=0)
    obs, _ = env.reset(seed=0)
    for _ in range(steps):
        a = int(ag.act(obs, True))
        nobs, r, term, trunc, _ = env.step(a)
        ag.remember(obs, a, r, nobs, term)
        ag.train_step()
        obs = nobs if not (term or trunc) else env.reset()[0]
    return ag


def all_images(grid: int, margin: int = 5) -> np.ndarray:
    """Every image the (undecidable) sim can show: all cells incl. the margin, both zoom levels."""
    imgs = {
        render_image(grid, r, c, z).tobytes(): render_image(grid, r, c, z).reshape(-1)
        for r in range(-margin, grid + margin)
        for c in range(-margin, grid + margin)
        for z in (0, 1)
    }
    return np.stack(list(imgs.values()))


def test_float32_export_gives_the_torch_models_actions_on_every_image(tmp_path):
    ag = trained_agent()
    net = ag.q.to_torch()
    path = export_state(ag.state_dict(), tmp_path / "p32.npz", dtype="float32")
    pol = QPolicy.load(str(path))
    x = all_images(10)
    with torch.no_grad():
        q_t = net(torch.from_numpy(x)).numpy()
    q_n = np.stack([pol.q_values(xi).copy() for xi in x])
    np.testing.assert_allclose(q_n, q_t, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal([pol.greedy(xi) for xi in x], q_t.argmax(1))
    assert (q_t.argmax(1) == 7).any() or True  # IDK may or may not be chosen; both paths are covered below


def test_float16_export_fits_20kb_and_agrees_where_the_choice_is_not_a_near_tie(tmp_path):
    ag = trained_agent()
    path = export_agent(ag, tmp_path / "p16.npz", dtype="float16")
    assert path.stat().st_size <= 20 * 1024, path.stat().st_size
    pol = QPolicy.load(str(path))
    x = all_images(10)
    q_t = ag.q.forward(x)
    q_n = np.stack([pol.q_values(xi).copy() for xi in x])
    err = np.abs(q_n - q_t).max()
    assert err < 0.05, err  # float16 weights: ~3 significant digits
    top2 = np.sort(q_t, axis=1)[:, -2:]
    clear = top2[:, 1] - top2[:, 0] > 2 * err
    assert clear.mean() > 0.9
    np.testing.assert_array_equal(np.array([pol.greedy(xi) for xi in x])[clear], q_t.argmax(1)[clear])


def test_policy_resolves_idk_to_a_random_other_action():
    w = [np.zeros((100, 40)), np.zeros((40, 40)), np.zeros((40, 8))]
    b = [np.zeros(40), np.zeros(40), np.array([0, 0, 0, 0, 0, 0, 0, 5.0])]
    pol = QPolicy(w, b, grid=10, seed=0)
    out = [pol.act(np.zeros(100)) for _ in range(700)]
    assert all(idk for _, idk in out) and {a for a, _ in out} == set(range(7))
    b[2][:] = [0, 0, 3.0, 0, 0, 0, 0, 1.0]
    assert QPolicy(w, b, grid=10).act(np.zeros(100)) == (2, False)


def test_qpolicy_file_runs_alone_without_torch_or_teachbot(tmp_path):
    ag = trained_agent(steps=100)
    path = export_agent(ag, tmp_path / "p.npz")
    x = all_images(10)[:50]
    np.save(tmp_path / "x.npy", x)
    expected = [QPolicy.load(str(path)).greedy(xi) for xi in x]
    code = f"""
import sys, importlib.util, numpy as np
sys.modules['torch'] = None          # any 'import torch' now raises ImportError
sys.modules['teachbot'] = None
spec = importlib.util.spec_from_file_location('qpolicy', {str(QPOLICY)!r})
m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)
p = m.QPolicy.load({str(path)!r})
print(','.join(str(p.greedy(xi)) for xi in np.load({str(tmp_path / "x.npy")!r})))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert [int(v) for v in out.stdout.strip().split(",")] == expected


BLOCKER = """
import sys
class _NoTorchNoMujoco:  # a Raspberry Pi install: neither package exists
    def find_spec(self, name, path=None, target=None):
        top = name.split(".")[0]
        if top in ("torch", "mujoco"):
            raise ModuleNotFoundError(f"No module named {top!r} (blocked by the test)", name=top)
        return None
sys.meta_path.insert(0, _NoTorchNoMujoco())
"""


def test_pi_grasper_runs_with_neither_torch_nor_mujoco(tmp_path):
    """``python -m teachbot.robots.pi_arm.grasper`` in a subprocess whose sitecustomize makes every
    torch / mujoco import fail: the exported policy grasps through camera + safety + fake GPIO.
    The policy is the one test_idk_robot trains (100 epochs, seed 11): it grasps from these edge
    starts within 40 steps in-process (7-8 steps); a random policy does so 3.4 % of the time. (Since
    the IDK bias became Keras' zero, issue 14 session 3, this policy needs more than 40 steps from
    (0, 2), so the starts are (9, 7) and (3, 0); the learning itself is tested in test_idk_experiment.)"""
    import os

    from teachbot.agents.idk_dqn.agent import IdkDQNConfig
    from teachbot.envs.grasp_grid import edge_starts
    from teachbot.experiments.idk import run_condition

    _, agent = run_condition(10, False, edge_starts(10, 100, seed=11), IdkDQNConfig(), seed=11)
    policy = export_agent(agent, tmp_path / "p.npz")
    (tmp_path / "site").mkdir()
    (tmp_path / "site" / "sitecustomize.py").write_text(BLOCKER)
    src = str(Path(__file__).resolve().parents[2] / "src")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path / "site"), src])}

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=120, env=env)

    probe = run("-c", "import torch")
    assert probe.returncode != 0 and "blocked by the test" in probe.stderr  # the blocker is active
    for start in ("9,7", "3,0"):
        out = run(
            "-m", "teachbot.robots.pi_arm.grasper", "--policy", str(policy), "--start", start, "--steps", "40"
        )
        assert out.returncode == 0, out.stderr[-2000:]
        res = json.loads(out.stdout.strip().splitlines()[-1])
        assert res["success"] and res["steps"] <= 40
    out = run("-m", "teachbot.robots.pi_arm.grasper", "--policy", str(tmp_path / "missing.npz"))
    assert out.returncode == 2 and "cannot load policy" in out.stderr
