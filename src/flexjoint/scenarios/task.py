"""The out-of-the-box task of any arm (docs/controllers.md, 'Out of the box'): a 0.2 rad, 0.5 Hz cosine on every
joint, from rest at a mid-range pose, with the law's design-rule gains.

    q_d,i(t) = mid_i + A cos(omega t),  A = 0.2 rad, omega = pi rad/s;  q(0) = q_d(0), q'(0) = 0, theta at rest

mid_i is the middle of joint i's URDF position range where both limits are finite, else 0 (a continuous joint,
the closed-form two-link arm), so q_d stays within mid_i +- A.  :func:`task_data` is the scenario dict that
`flexjoint simulate --robot`, `flexjoint compare --robots` and the tests run; the bar it must meet
(:data:`RMS_SHARE` of A, inside the URDF's effort limits) is docs/controllers.md's promise.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .schema import ROBOT_NAMES, ScenarioError, build

AMPLITUDE = 0.2          # rad
OMEGA = math.pi          # rad/s: 0.5 Hz
T_TASK = 4.0             # s: two periods
#: the promise: RMS(e) (eq. (71), rms[all]) below this fraction of the amplitude
RMS_SHARE = 0.01


def robot_table(robot) -> object:
    """plant.robot for ``robot``: a packaged name (two-link, three-link, panda, ...), a URDF or MJCF path, or a
    table {urdf = ...} as a scenario writes it."""
    if isinstance(robot, dict):
        return dict(robot)
    text = str(robot)
    if text in ROBOT_NAMES:
        return text
    p = Path(text).expanduser()
    if p.suffix.lower() in (".urdf", ".xml", ".mjcf"):
        key = "urdf" if p.suffix.lower() == ".urdf" else "mjcf"
        return {key: str(p.resolve())}
    raise ScenarioError(f"--robots: {text!r} is neither a packaged robot ({', '.join(ROBOT_NAMES)}) nor a "
                        ".urdf / .xml file")


def mid_range(arm, n: int) -> np.ndarray:
    """The middle of each joint's position range (0 where a limit is infinite, or for an arm without limits)."""
    if arm is None or len(getattr(arm, "lower", ())) != n:
        return np.zeros(n)
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    ok = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    return np.where(ok, 0.5 * (np.where(ok, lo, 0.0) + np.where(ok, hi, 0.0)), 0.0)


def task_data(robot, *, controller: str | None = None, J=None, K=None, T: float = T_TASK, locked=None,
              name: str | None = None) -> dict:
    """The task's scenario dict for ``robot`` (see :func:`robot_table`), the law ``controller`` (default
    RA-OFTC) at its design rule's gains, motor inertias J and stiffnesses K (1 or n entries; default: the
    robot's, or the URDF table's 0.1 kg m^2 and 1e4 Nm/rad)."""
    plant = {"robot": robot_table(robot)}
    if locked:
        if not isinstance(plant["robot"], dict):
            raise ScenarioError("plant.robot.locked: only for a URDF or MJCF file")
        plant["robot"]["locked"] = list(locked)
    if J is not None:
        plant["J"] = J if np.ndim(J) == 0 else list(map(float, J))
    if K is not None:
        plant["stiffness"] = K if np.ndim(K) == 0 else list(map(float, K))
    label = name or (Path(str(robot)).stem if isinstance(robot, str) and robot not in ROBOT_NAMES else str(robot))
    d = {"name": f"task-{label}", "description": f"{label}: 0.2 rad, 0.5 Hz cosine on every joint from rest at "
         "mid-range, design-rule gains", "plant": plant,
         "reference": {"kind": "sines", "amplitude": AMPLITUDE, "omega": OMEGA, "phase": math.pi / 2},
         "controller": {"kind": controller or "ra-oftc"}, "simulation": {"T": float(T)}}
    probe = build({**d, "controller": {"kind": "spong-composite", "gains": {"KP_slow": 1.0, "KD_slow": 1.0,
                                                                          "Kv_fast": 0.0}}})
    n = probe.plant.n
    mid = mid_range(probe.arm, n)
    d["initial"] = {"q": (mid + AMPLITUDE).tolist(), "qdot": 0.0, "theta": "rest", "thetadot": 0.0}
    d["reference"]["offset"] = mid.tolist()
    if n > 4:
        d["simulation"]["record_every"] = 10          # 1 kHz records at dt = 1e-4: small outputs for big arms
    return d
