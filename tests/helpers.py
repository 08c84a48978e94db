"""Helpers shared by the test modules (imported as ``helpers``; pytest puts tests/ on sys.path)."""

from __future__ import annotations

import csv
import hashlib
import io
import json
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

#: values no input should be given (Hypothesis): none, bools, ints (one past the floats), any float,
#: short text, lists and tables; each property test adds the plausible values of its input
JUNK = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.just(10**400),
                 st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
                 st.lists(st.integers(-3, 3), max_size=3),
                 st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))

def write_validation_folder(folder: Path, plan_csv: Path, cols: dict, summary: dict, keep=None) -> Path:
    """A validation folder as ``walkgen validate`` writes it (``sim.csv`` with ``cols``, rows
    ``keep``; ``validation.json`` with ``summary``), with the hashes that tie it to ``plan_csv``."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(cols)
    rows = np.column_stack(list(cols.values()))
    writer.writerows(rows if keep is None else rows[keep])
    text = buf.getvalue()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sim.csv").write_text(text)
    plan_sha = hashlib.sha256(Path(plan_csv).read_bytes()).hexdigest()
    summary = {**summary, "plan": {"path": str(plan_csv), "sha256": plan_sha},
               "files": {"sim_csv": "sim.csv", "sim_csv_sha256": hashlib.sha256(text.encode()).hexdigest()}}
    (folder / "validation.json").write_text(json.dumps(summary))
    return folder


# ---------------------------------------------------------------------- finite differences
def fd_jacobian(model, f, q: np.ndarray, eps: float = 1e-7) -> np.ndarray:
    """Central differences of ``f(q)`` on the configuration manifold: column i perturbs q by
    ±eps along the i-th tangent direction (``pin.integrate``), as Pinocchio's Jacobians are."""
    import pinocchio as pin

    cols = []
    for i in range(model.nv):
        dq = np.zeros(model.nv)
        dq[i] = eps
        cols.append((f(pin.integrate(model, q, dq)) - f(pin.integrate(model, q, -dq))) / (2 * eps))
    return np.column_stack(cols)


def fd_along_curve(model, f, q: np.ndarray, v: np.ndarray, a: np.ndarray, eps: float = 1e-4):
    """First and second derivatives at s = 0 of ``f(q(s), s)`` along q(s) = q ⊕ (s v + s²/2 a).

    On the manifold this curve has velocity v and acceleration a at s = 0 (for a free-flyer
    too: the exponential's correction, ad_v v, vanishes), so d²f/ds² is J q̈ + J̇ q̇ at (q, v, a).
    """
    import pinocchio as pin

    def at(s):
        return f(pin.integrate(model, q, s * v + 0.5 * s * s * a), s)

    fp, f0, fm = at(eps), at(0.0), at(-eps)
    return (fp - fm) / (2 * eps), (fp - 2 * f0 + fm) / eps**2


def random_state(robot, rng, spread: float = 0.3):
    """A configuration near the robot's standing one (every joint moved up to ``spread`` rad,
    a free-flyer base moved and turned by as much), and random velocity and acceleration."""
    import pinocchio as pin

    model = robot.model
    q = pin.integrate(model, robot.q_neutral, rng.uniform(-spread, spread, model.nv))
    return q, rng.normal(size=model.nv), rng.normal(size=model.nv)


# ---------------------------------------------------------------------- the command line
def run_main(*args):
    """``walkgen ARGS`` through its entry point, ``walkgen.cli.main``, in this process (a process of
    its own re-imports Pinocchio each time): exit code and output, as ``subprocess.run`` gives them."""
    import contextlib
    import subprocess

    from walkgen.cli import main

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main([str(a) for a in args])
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def run_script_main(script: Path, *args):
    """``python SCRIPT ARGS`` through the script's ``main(argv)``, in this process and the current
    directory: exit code and output, as ``subprocess.run`` gives them."""
    import contextlib
    import runpy
    import subprocess

    main = runpy.run_path(str(script), run_name=Path(script).stem)["main"]
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main([str(a) for a in args])
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


#: A Python that runs ``python ARGS`` requests (one JSON line each on its stdin) in forked children.
#: It loads only third-party libraries, so every child still imports walkgen afresh, as a new
#: interpreter would; what it saves is loading numpy, SciPy (the subpackages walkgen imports),
#: Pinocchio, MuJoCo, matplotlib and Rerun (over a second) for each script a test runs.
_PRELOADED = r"""
import json, os, runpy, sys
import numpy, scipy, scipy.sparse, matplotlib, matplotlib.figure, pinocchio, mujoco, rerun, rerun.blueprint
import scipy.integrate, scipy.interpolate, scipy.linalg, scipy.optimize, scipy.sparse.csgraph, scipy.sparse.linalg
import scipy.spatial.transform
assert not [m for m in sys.modules if m.split(".")[0] == "walkgen"]
for line in sys.stdin:
    req = json.loads(line)
    sys.stdout.flush(); sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        for fd, name in ((1, "stdout"), (2, "stderr")):
            os.dup2(os.open(req[name], os.O_WRONLY | os.O_CREAT | os.O_TRUNC), fd)
        os.chdir(req["cwd"])
        os.environ.clear()
        os.environ.update(req["env"])
        args = req["args"]
        code = 0
        try:
            if args[0] == "-c":
                sys.argv, sys.path[0] = ["-c", *args[2:]], ""
                exec(compile(args[1], "<string>", "exec"), {"__name__": "__main__", "__builtins__": __builtins__})
            else:
                sys.argv, sys.path[0] = list(args), os.path.dirname(os.path.abspath(args[0]))
                runpy.run_path(args[0], run_name="__main__")
        except SystemExit as exc:
            code = exc.code
        except BaseException:
            import traceback
            traceback.print_exc()
            code = 1
        raise SystemExit(code)  # as the interpreter exits: atexit handlers run, streams are flushed
    _, status = os.waitpid(pid, 0)
    print(json.dumps(os.waitstatus_to_exitcode(status)), flush=True)
"""


class PreloadedPython:
    """``run(args, cwd, env)``: ``python ARGS`` (a script and its arguments, or ``-c CODE``) in a
    process of its own, as :func:`subprocess.run` with ``capture_output=True, text=True`` gives it,
    forked from one interpreter that has the heavy third-party libraries loaded (``_PRELOADED``)."""

    def __init__(self, folder: Path):
        import os
        import subprocess
        import sys

        self.folder = Path(folder)
        self.count = 0
        self.proc = subprocess.Popen([sys.executable, "-c", _PRELOADED], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, env=dict(os.environ))

    def run(self, args, cwd, env=None):
        import os
        import subprocess

        self.count += 1
        out, err = self.folder / f"{self.count}.out", self.folder / f"{self.count}.err"
        req = {"args": [str(a) for a in args], "cwd": str(cwd), "env": {**os.environ, **(env or {})},
               "stdout": str(out), "stderr": str(err)}
        self.proc.stdin.write(json.dumps(req) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the preloaded Python exited with {self.proc.wait()}")
        return subprocess.CompletedProcess(list(args), json.loads(line), out.read_text(), err.read_text())

    def walkgen(self, *args, cwd):
        """``python -m walkgen.cli ARGS`` (the real command line) in a process of its own."""
        return self.run(["-c", _WALKGEN_CLI, *args], cwd=cwd)

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


#: ``python -m walkgen.cli``, as a ``-c`` program (the module run as __main__, its arguments in sys.argv)
_WALKGEN_CLI = "import runpy; runpy.run_module('walkgen.cli', run_name='__main__', alter_sys=True)"
