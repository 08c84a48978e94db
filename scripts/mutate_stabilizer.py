"""Flip the sign of each of the stabilizer's control laws, or drop one of their terms, one at a
time, and see whether the tests notice: a mutation that survives is a law no test checks.

Each mutation is an exact text replacement in ``validate/stabilizer.py`` (it must occur once);
the file is restored after each run, and on any exit. Run from the repository's top folder::

    .venv/bin/python scripts/mutate_stabilizer.py                      # tests/test_stabilizer_laws.py
    .venv/bin/python scripts/mutate_stabilizer.py tests/test_stabilizer.py   # other test files

Prints one line per mutation (killed: the first failing test; or SURVIVED) and exits 1 if any
survived.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TARGET = ROOT / "validate" / "stabilizer.py"

#: (name, original text, mutated text)
MUTATIONS = [
    # DCM error and feedback
    ("dcm error: - rate / omega", "return err + rate / self.omega, rate", "return err - rate / self.omega, rate"),
    ("dcm error: drop the rate", "return err + rate / self.omega, rate", "return err, rate"),
    ("rate filter: sign", "rate = rate + alpha * (err_rate - rate)", "rate = rate - alpha * (err_rate - rate)"),
    ("rate filter: drop the leak", "rate = rate + alpha * (err_rate - rate)", "rate = rate + alpha * err_rate"),
    ("observation: anchor rate sign", "err_rate = (est.com_velocity - a_dot)[:self.dim]",
     "err_rate = (est.com_velocity + a_dot)[:self.dim]"),
    ("observation: drop the plan's rate", ' - plan["r_dot"]', ""),
    ("dcm feedback: sign", "return p_plan + self.gains.dcm * xi_err", "return p_plan - self.gains.dcm * xi_err"),
    ("observation: err sign", 'err = r - plan["r"]', 'err = plan["r"] - r'),
    ("measured zmp: - cop", "return (fz @ (rel + cop)) / fz.sum()", "return (fz @ (rel - cop)) / fz.sum()"),
    ("support: margin sign", "@ (self.half - self.gains.margin)", "@ (self.half + self.gains.margin)"),
    ("support: soles unturned", "= np.abs(self.sole_axes(yaw)) @ (self.half", "= np.eye(self.dim) @ (self.half"),
    # CoM admittance
    ("zmp filter: sign", "filtered = filtered + dt / (self.gains.zmp_filter + dt) * (zmp_err - filtered)",
     "filtered = filtered - dt / (self.gains.zmp_filter + dt) * (zmp_err - filtered)"),
    ("zmp error: sign", "laws.zmp_error_filter(self.zmp_err, p_d - p_meas, dt)",
     "laws.zmp_error_filter(self.zmp_err, p_meas - p_d, dt)"),
    ("dead band: drop", "if not double_support:\n            return zmp_err",
     "if True:\n            return zmp_err"),
    ("dead band: sign", "np.maximum(np.abs(zmp_err) - self.gains.zmp_deadband, 0.0)",
     "np.maximum(np.abs(zmp_err) + self.gains.zmp_deadband, 0.0)"),
    ("com admittance: sign", "dx = dx + dt * (-g.com_admittance * acting - dx / g.com_leak)",
     "dx = dx + dt * (g.com_admittance * acting - dx / g.com_leak)"),
    ("com leak: sign", "dx = dx + dt * (-g.com_admittance * acting - dx / g.com_leak)",
     "dx = dx + dt * (-g.com_admittance * acting + dx / g.com_leak)"),
    ("com leak in the air: sign", "dx = dx - dt * dx / g.com_leak", "dx = dx + dt * dx / g.com_leak"),
    ("com limit: drop", "return np.clip(dx, -g.com_limit, g.com_limit)", "return dx"),
    # foot damping
    ("desired cop: - dp", "return np.clip(cop_plan + shift,", "return np.clip(cop_plan - shift,"),
    ("desired cop: dp in world axes", "shift = self.sole_axes(yaw).T @ dp", "shift = dp"),
    ("desired cop: dp turned the wrong way", "shift = self.sole_axes(yaw).T @ dp", "shift = self.sole_axes(yaw) @ dp"),
    ("measured cop: in world axes", "cop = laws.sole_axes(yaw[j]).T @ o.cop[j]", "cop = o.cop[j]"),
    ("planned cop: turned the wrong way", 'offset = np.einsum("tjab,tja->tjb",', 'offset = np.einsum("tjba,tja->tjb",'),
    ("planned cop: in world axes", 'offset = np.einsum("tjab,tja->tjb", rotation_z(yaw)[..., :2, :2], offset)',
     "offset = offset"),
    ("foot angles: left in sole axes", "turns = np.array([laws.sole_turn(yaw[j], self.theta[j]) for j in range(2)])",
     "turns = self.theta.copy()"),
    ("sole turn: the wrong way", "return self.sole_axes(yaw) @ turn", "return self.sole_axes(yaw).T @ turn"),
    ("foot damping pitch: sign", "theta[1] = theta[1] + dt * (k_f * e[0] - theta[1] / g.foot_leak)",
     "theta[1] = theta[1] + dt * (-k_f * e[0] - theta[1] / g.foot_leak)"),
    ("foot leak pitch: sign", "theta[1] = theta[1] + dt * (k_f * e[0] - theta[1] / g.foot_leak)",
     "theta[1] = theta[1] + dt * (k_f * e[0] + theta[1] / g.foot_leak)"),
    ("foot damping roll: sign", "theta[0] = theta[0] + dt * (-k_f * e[1] - theta[0] / g.foot_leak)",
     "theta[0] = theta[0] + dt * (k_f * e[1] - theta[0] / g.foot_leak)"),
    ("foot leak roll: sign", "theta[0] = theta[0] + dt * (-k_f * e[1] - theta[0] / g.foot_leak)",
     "theta[0] = theta[0] + dt * (-k_f * e[1] + theta[0] / g.foot_leak)"),
    ("foot leak in the air: sign", "theta = theta - dt * theta / g.foot_leak",
     "theta = theta + dt * theta / g.foot_leak"),
    ("foot error: sign", "e = fz * (cop_d - cop)", "e = fz * (cop - cop_d)"),
    ("foot limit: drop", "return np.clip(theta, -g.foot_limit, g.foot_limit)", "return theta"),
    # step adjustment
    ("step adjustment: sign", "step = np.clip(g.step_adjustment * xi_td,",
     "step = np.clip(-g.step_adjustment * xi_td,"),
    ("predicted dcm: - dp inside", "xi_td = axes.T @ ((xi_err - dp) * math.exp",
     "xi_td = axes.T @ ((xi_err + dp) * math.exp"),
    ("step limits: in world axes", "axes = self.sole_axes(yaw)\n        xi_td",
     "axes = np.eye(self.dim)\n        xi_td"),
    ("predicted dcm: drop + dp", "math.exp(self.omega * max(time_left, 0.0)) + dp",
     "math.exp(self.omega * max(time_left, 0.0))"),
    ("predicted dcm: exp(-omega t)", "math.exp(self.omega * max(time_left, 0.0))",
     "math.exp(-self.omega * max(time_left, 0.0))"),
    ("step inward: side", "inward = -1.0 if side == 0 else 1.0", "inward = 1.0 if side == 0 else -1.0"),
    ("step: from the stance foot, sign", "target = self.offset[1 - j] + laws.step_adjustment(",
     "target = self.offset[1 - j] - laws.step_adjustment("),
    ("step: from the swing foot itself", "target = self.offset[1 - j] + laws.step_adjustment(",
     "target = self.offset[j] + laws.step_adjustment("),
    ("swing blend: reversed", "return lift + beta * (target - lift)", "return target + beta * (lift - target)"),
    # swing pose
    ("swing pose: height sign", "k * max(height_plan - height, 0.0)", "k * max(height - height_plan, 0.0)"),
    ("swing pose: push down too", "k * max(height_plan - height, 0.0)", "k * (height_plan - height)"),
    ("swing pose: tilt sign", "k * (np.asarray(tilt_plan) - np.asarray(tilt))",
     "k * (np.asarray(tilt) - np.asarray(tilt_plan))"),
    ("swing pose: tilt not turned to world axes", "turns[j] = turns[j] + laws.sole_turn(yaw[1 - j], tilt)",
     "turns[j] = turns[j] + tilt"),
    ("swing pose: drop the lift", "target[:, 2] = lifts", "target[:, 2] = 0.0"),
    ("swing pose: on the stance foot", "lifts[j], tilt = laws.swing_pose(pose[j, 0], o.sole_pose[j, 0]",
     "lifts[1 - j], tilt = laws.swing_pose(pose[j, 0], o.sole_pose[j, 0]"),
    # to joints
    ("to joints: + dx", "self.joint_offsets(o.q, self.offset - self.dx, turns, lifts)",
     "self.joint_offsets(o.q, self.offset + self.dx, turns, lifts)"),
    ("to joints: - theta", "target[:, 3:5] = turns", "target[:, 3:5] = -turns"),
    ("to joints: - move", "target[:, :dim] = sole_moves", "target[:, :dim] = -sole_moves"),
]


def run_tests(tests: list[str]) -> tuple[bool, str]:
    """(passed, the first failing test's name or '')."""
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-n", "0", "-p", "no:cacheprovider", *tests]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    failed = [line.split(" ")[1] for line in out.stdout.splitlines() if line.startswith("FAILED ")]
    return out.returncode == 0, failed[0] if failed else out.stdout.strip().splitlines()[-1] if out.stdout else ""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tests", nargs="*", default=["tests/test_stabilizer_laws.py"])
    parser.add_argument("-k", dest="only", help="run only the mutations whose name contains this")
    args = parser.parse_args(argv)
    original = TARGET.read_text()
    for name, old, _ in MUTATIONS:
        if original.count(old) != 1:
            print(f"mutation {name!r}: its text occurs {original.count(old)} times in {TARGET.name}; fix the list")
            return 2
    passed, first = run_tests(args.tests)
    if not passed:
        print(f"the tests fail without any mutation ({first}); fix them first")
        return 2
    survived = []
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(3))  # a kill restores the file too (finally below)
    try:
        for name, old, new in MUTATIONS:
            if args.only and args.only not in name:
                continue
            TARGET.write_text(original.replace(old, new))
            passed, first = run_tests(args.tests)
            print(f"{'SURVIVED' if passed else 'killed  '}  {name:40s} {'' if passed else first}", flush=True)
            if passed:
                survived.append(name)
    finally:
        TARGET.write_text(original)
    ran = sum(1 for name, *_ in MUTATIONS if not args.only or args.only in name)
    print(f"{len(survived)} of {ran} mutations survived{': ' + ', '.join(survived) if survived else ''}")
    return 1 if survived else 0


if __name__ == "__main__":
    from walkgen.cli import guarded  # a WalkgenError: its message and exit code, no traceback

    sys.exit(guarded("mutate_stabilizer.py", main))
