"""The generated C in Python: compile it with the system compiler, load it with ctypes,
and call it with the signature of `control.control_step`, batched (`CController`).

The structs cross as numpy structured arrays whose layout is checked against the
library's own `sizeof`s. `CController` is what `Episodes.run(..., controller=...)`,
`lmpc evaluate --controller c` and the tests put in the loop; `CEpisode` is its step loop
over a batch of episodes (Episodes.run), the state kept in the library's struct.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import shutil
import subprocess
import tempfile

import numpy as np

from lmpc_jax.codegen import emit_c
from lmpc_jax.safeio import EnvironmentUnavailableError

#: C99, warnings as errors: the generated file must be clean under a strict compiler.
#: No -ffast-math (isfinite and NaN tests must work), no fused multiply-adds: the
#: arithmetic mirrors numpy's operation by operation.
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-pedantic", "-Werror")


#: the longest a compilation may take (s)
COMPILE_TIMEOUT_S = 600.0


class NoCompilerError(EnvironmentUnavailableError):
    """No working C compiler on this machine: the environment lacks something (exit 3
    under `safeio.exit_code`), not a bug and not bad input."""


class CompileError(NoCompilerError):
    """The C compiler failed on the generated source (or could not be run): str() is one
    line with the compiler's first error line; `command` and `output` keep the rest."""

    def __init__(self, msg: str, command=(), output: str = ""):
        super().__init__(msg)
        self.command = tuple(command)
        self.output = output


def find_compiler() -> str | None:
    """The system C compiler, or None: $CC when it is set (and then only $CC, as make
    does: a $CC that is not found is no compiler), else cc, gcc or clang."""
    given = os.environ.get("CC", "").strip()
    if given:
        return shutil.which(given)
    for cand in ("cc", "gcc", "clang"):
        if shutil.which(cand):
            return shutil.which(cand)
    return None


def _no_compiler_message() -> str:
    given = os.environ.get("CC", "").strip()
    if given:
        return (
            f"no C compiler found: $CC={given!r} is not an executable program; set $CC to "
            "a C99 compiler (or unset it to use cc, gcc or clang) or use --controller numpy"
        )
    return (
        "no C compiler found (tried $CC, cc, gcc, clang): install one (Debian: "
        "apt-get install gcc) or use --controller numpy"
    )


def first_error_line(output: str, limit: int = 200) -> str:
    """The line of a compiler's output that says what went wrong: the first that
    mentions an error, else the first non-empty one ('' if none), at most `limit` chars."""
    lines = [ln.strip() for ln in output.splitlines() if ln.strip()]
    errors = [ln for ln in lines if "error" in ln.lower()]
    line = (errors or lines or [""])[0]
    return line if len(line) <= limit else line[: limit - 3] + "..."


def compile_shared(src_dir: str, out_path: str, extra=()) -> str:
    """Compile DIR/lmpc_controller.c into a shared library (for ctypes); returns its path.

    NoCompilerError if there is no compiler; CompileError (a NoCompilerError) if it
    cannot be run, fails or takes longer than COMPILE_TIMEOUT_S: one line naming the
    compiler, with its first error line."""
    cc = find_compiler()
    if cc is None:
        raise NoCompilerError(_no_compiler_message())
    cmd = [cc, *CFLAGS, "-fPIC", "-shared", "-o", out_path]
    cmd += [os.path.join(src_dir, emit_c.SOURCE_NAME), *extra, "-lm"]
    fix = "set $CC to a working C99 compiler or use --controller numpy"
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise CompileError(
            f"the C compiler {cc} did not finish within {COMPILE_TIMEOUT_S:g} s; {fix}", cmd
        ) from None
    except OSError as e:
        raise CompileError(
            f"the C compiler {cc} cannot be run ({e.strerror or type(e).__name__}); {fix}", cmd
        ) from None
    if r.returncode != 0:
        output = (r.stderr or "") + (r.stdout or "")
        why = first_error_line(output) or f"exit status {r.returncode}, no message"
        raise CompileError(
            f"the C compiler {cc} failed on the generated controller: {why}; {fix}", cmd, output
        )
    return out_path


def _cache_dir() -> str:
    base = os.environ.get("LMPC_C_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "lmpc_jax",
        "c",
    )
    try:
        os.makedirs(base, exist_ok=True)
        return base
    except OSError:
        return tempfile.mkdtemp(prefix="lmpc_c_")


def build(out_dir: str | None, robot, params, name: str = "policy", model=None):
    """Generate, compile and load: a `CController` for `robot` with `params`.

    out_dir None: a cache folder keyed by the generated source (compiled once)."""
    model = robot.load_model() if model is None else model
    src = emit_c.generate(robot, params, name=name, model=model)
    if out_dir is None:
        key = hashlib.sha256((src.header + src.source).encode()).hexdigest()[:20]
        out_dir = os.path.join(_cache_dir(), f"{robot.name}_{key}")
    lib = os.path.join(out_dir, "liblmpc_controller.so")
    if not os.path.exists(lib) or _stale(out_dir, src):
        emit_c.write(out_dir, robot, params, name=name, model=model)
        tmp = f"{lib}.{os.getpid()}.tmp"
        compile_shared(out_dir, tmp)
        os.replace(tmp, lib)
    return CController(lib, robot, robot.control_dt(model), emit_c.layout(robot, params, model))


def _stale(out_dir: str, src) -> bool:
    try:
        with open(os.path.join(out_dir, emit_c.SOURCE_NAME)) as f:
            return f.read() != src.source
    except OSError:
        return True


def _dtype(fields) -> np.dtype:
    return np.dtype([f.numpy() for f in fields], align=True)


class CController:
    """A compiled controller library, callable like `control.control_step` on a batch.

    `ctrl(robot, params, ctrl_state, s, dt) -> (q_target, ctrl_state, obs, action)` for
    arrays of any batch shape (that of ctrl_state["phase"]); `params` are the policy's
    arrays, shared ((m, n) M) or one policy per simulation ((R, m, n) M): the policy is
    an input of the generated step, so one library serves every policy of the robot. The
    state goes in and out of the dicts at every call (a pure function, like numpy's).
    `step_with_gains` also returns the actuator gain scale of the step (control.gain_scale).
    """

    batched = True

    def __init__(self, lib_path: str, robot, dt: float, layout: emit_c.Layout):
        self.robot = robot
        self.dt = float(dt)
        self.layout = layout
        self.lib = ctypes.CDLL(os.path.abspath(lib_path))
        self.dtypes = {
            "inputs": _dtype(layout.inputs),
            "state": _dtype(layout.state),
            "policy": _dtype(layout.policy),
            "outputs": _dtype(layout.outputs),
        }
        L = self.lib
        L.lmpc_struct_size.argtypes = [ctypes.c_int]
        L.lmpc_struct_size.restype = ctypes.c_size_t
        for i, (what, dt_) in enumerate(self.dtypes.items()):
            size = L.lmpc_struct_size(i)
            if size != dt_.itemsize:
                raise RuntimeError(
                    f"struct lmpc_{what}: {size} bytes in C, {dt_.itemsize} in numpy"
                )
        vp = ctypes.c_void_p
        L.lmpc_step_batch.argtypes = [ctypes.c_int, vp, ctypes.c_int, vp, vp, vp]
        L.lmpc_step_batch.restype = None
        L.lmpc_init.argtypes = [vp]
        L.lmpc_pd_torque.argtypes = [vp, vp, vp, vp]

    # -- packing -------------------------------------------------------------------------
    @staticmethod
    def _pack(dtype, fields, values: dict, batch: tuple) -> np.ndarray:
        """The dict's arrays (batch + field shape, or broadcastable) as a struct array."""
        n = math.prod(batch)
        a = np.empty(n, dtype)
        for f in fields:
            v = np.asarray(values[f.key])
            if v.shape != batch + f.shape:  # (broadcast_to is slow: only where needed)
                v = np.broadcast_to(v, batch + f.shape)
            a[f.name] = v.reshape((n,) + f.shape)
        return a

    def _policy(self, params, n: int):
        """(struct array, stride): one shared policy or one per simulation."""
        m = np.asarray(params["M"])
        per_sim = m.ndim == 3
        k = int(np.prod(m.shape[:-2])) if per_sim else 1
        if per_sim and k != n:
            raise ValueError(f"{k} policies for {n} simulations")
        # packed at every call (a few small copies): params may change in place between calls
        arr = np.empty(k, self.dtypes["policy"])
        for f in self.layout.policy:
            arr[f.name] = np.asarray(params[f.key], np.float64).reshape((k,) + f.shape)
        return arr, 1 if per_sim else 0

    def step_with_gains(self, robot, params, ctrl_state, s, dt):
        """(q_target, new ctrl_state, obs, action, gain_scale), batch-shaped."""
        if abs(float(dt) - self.dt) > 1e-12:
            raise ValueError(f"the C controller was generated for dt={self.dt} s, got {dt}")
        batch = np.shape(ctrl_state["phase"])
        out, st = self.step_outputs(params, ctrl_state, s)
        new = dict(ctrl_state)
        for f in self.layout.state:
            v = st[f.name].reshape(batch + f.shape)
            new[f.key] = v.astype(bool) if f.dtype == "b" else v
        o = {f.key: out[f.name].reshape(batch + f.shape) for f in self.layout.outputs}
        return o["q_target"], new, o["obs"], o["action"], o["gain_scale"]

    def __call__(self, robot, params, ctrl_state, s, dt):
        return self.step_with_gains(robot, params, ctrl_state, s, dt)[:4]

    def episode_stepper(self, params, ctrl_state, dt) -> CEpisode:
        """The controller of a batch of episodes (`CEpisode`): step_with_gains, step after
        step, with the policy packed once and the state kept in the library's struct."""
        if abs(float(dt) - self.dt) > 1e-12:
            raise ValueError(f"the C controller was generated for dt={self.dt} s, got {dt}")
        return CEpisode(self, params, ctrl_state)

    def step_outputs(self, params, ctrl_state, s):
        """The raw lmpc_outputs struct array (inputs_ok included) of one step, and the
        new state struct array (batch flattened)."""
        batch = np.shape(ctrl_state["phase"])
        n = math.prod(batch)
        pol, stride = self._policy(params, n)
        ins = self._pack(self.dtypes["inputs"], self.layout.inputs, s, batch)
        st = self._pack(self.dtypes["state"], self.layout.state, ctrl_state, batch)
        out = np.empty(n, self.dtypes["outputs"])
        self.lib.lmpc_step_batch(
            n, pol.ctypes.data, stride, ins.ctypes.data, st.ctypes.data, out.ctypes.data
        )
        return out, st

    def initial_state(self) -> dict:
        """lmpc_init's state as a dict (numpy)."""
        st = np.zeros(1, self.dtypes["state"])
        self.lib.lmpc_init(st.ctypes.data)
        return {
            f.key: (st[f.name][0].astype(bool) if f.dtype == "b" else st[f.name][0].copy())
            for f in self.layout.state
        }

    def pd_torque(self, q_target, q, qdot, gain_scale=None) -> np.ndarray:
        """tau = lmpc_pd_torque (N m), (nu,)."""
        nu = len(self.robot.joint_names)
        out = np.zeros(1, self.dtypes["outputs"])
        out["q_target"][0] = np.asarray(q_target, np.float64)
        out["gain_scale"][0] = 1.0 if gain_scale is None else np.asarray(gain_scale, np.float64)
        qa = np.ascontiguousarray(q, np.float64).reshape(nu)
        qd = np.ascontiguousarray(qdot, np.float64).reshape(nu)
        tau = np.zeros(nu)
        self.lib.lmpc_pd_torque(out.ctypes.data, qa.ctypes.data, qd.ctypes.data, tau.ctypes.data)
        return tau


class CEpisode:
    """`CController.step_with_gains` over the steps of a batch of episodes, bit for bit,
    without the dicts: the policy (fixed for the episodes) is packed once and the state
    stays a struct array from step to step, stepped in place; a simulation that is not
    alive keeps its state, as Episodes.run does with the dicts. The sensors go into one
    struct array and the outputs come out of another, both made once (the library reads
    and writes them during the call only): a step with every simulation alive copies
    and allocates nothing."""

    def __init__(self, c: CController, params, ctrl_state):
        self.c = c
        self.batch = np.shape(ctrl_state["phase"])
        self.n = math.prod(self.batch)
        self.policy, self.stride = c._policy(params, self.n)
        self.template = dict(ctrl_state)  # the keys (and any the library does not hold)
        self.state = c._pack(c.dtypes["state"], c.layout.state, ctrl_state, self.batch)
        #: (rows, their state) of the simulations the last step must leave as they were
        self._kept = None
        self.inputs = np.zeros(self.n, c.dtypes["inputs"])
        #: (field of self.inputs (n, *shape), sensor key, batch + shape) per input
        self._fill = [(self.inputs[f.name], f.key, self.batch + f.shape) for f in c.layout.inputs]
        self.outputs = np.zeros(self.n, c.dtypes["outputs"])
        o = {f.key: self.outputs[f.name].reshape(self.batch + f.shape) for f in c.layout.outputs}
        #: what `step` returns: views of self.outputs, batch-shaped
        self._returned = (o["q_target"], o["obs"], o["action"], o["gain_scale"])
        self._call = (
            self.n,
            self.policy.ctypes.data,
            self.stride,
            self.inputs.ctypes.data,
            self.state.ctypes.data,
            self.outputs.ctypes.data,
        )

    def step(self, s, alive=None):
        """(q_target, obs, action, gain_scale), batch-shaped, of one step on the sensors s
        from the current state: views of the outputs, which the next step overwrites. The
        new state is held until `advance`, which gives back the old state of the
        simulations where `alive` (bool, batch; None: all) is False."""
        for field, key, shape in self._fill:  # CController._pack, into the kept array
            v = np.asarray(s[key])
            if v.shape != shape:  # (broadcast_to is slow: only where needed)
                v = np.broadcast_to(v, shape)
            field[...] = v.reshape(field.shape)
        self._kept = None
        if alive is not None and not alive.all():
            keep = np.flatnonzero(~alive.reshape(-1))
            self._kept = (keep, _rows(self.state)[keep])  # (a copy: fancy indexing)
        self.c.lib.lmpc_step_batch(*self._call)  # the new state over the old
        return self._returned

    def ctrl_state(self) -> dict:
        """The new state of the last step as step_with_gains' dict (arrays of their own)."""
        new = dict(self.template)
        for f in self.c.layout.state:
            v = self.state[f.name].reshape(self.batch + f.shape)
            new[f.key] = v.astype(bool) if f.dtype == "b" else v.copy()
        return new

    def advance(self):
        """Take the last step's state, except for the simulations it was told to keep."""
        if self._kept is not None:
            keep, old = self._kept
            _rows(self.state)[keep] = old
            self._kept = None


def _rows(a: np.ndarray) -> np.ndarray:
    """The bytes of a contiguous 1-D struct array, one row per element: (n, itemsize) uint8."""
    return a.view(np.uint8).reshape(a.shape[0], a.dtype.itemsize)


def build_for_robot(robot, model=None):
    """The compiled controller of `robot` for any of its policies (the policy is an input
    of `lmpc_step_policy`; the library's own LMPC_POLICY is the seed), cached by source."""
    from lmpc_jax import policy

    return build(None, robot, policy.seed_params(robot), name="seed", model=model)
