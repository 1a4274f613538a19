"""C99 code generation of the whole controller for a robot's computer (no heap, only libm).

`generate(robot, params)` writes the control step of `lmpc_jax.control.control_step` as
one header and one source file: the policy matrix and observation normalisation, the
semi-elliptical foot trajectory, the pitch rotation and closed-form 2R inverse kinematics,
the support-plane estimate from foot contacts, the phase clock, and the joint PD law. Every
number is taken from the robot's description (`lmpc_jax.robots.*`), its MuJoCo model
(control period, PD gains, torque limits) and the policy's parameters, never copied by
hand, so a regenerated file always matches the numpy runtime.

Robots plug in through their description: `RobotSpec.c_generator` names a function
(robot, model) -> `RobotParts`, the robot-specific C (sensor layout, state, observation,
support update, joint targets) with its constants, read from the description and its
controller (so a swept controller exports as it runs; e.g. `robots/rabbit_c.py`); the
shared pieces (policy, phase clock, PD law; `codegen_c_templates`) are generated here for
every robot.

`CController` loads a compiled library through ctypes and offers it with the signature of
`control.control_step`, so `deploy.Runner.run(..., controller=CController(...))` runs a
MuJoCo episode on the generated C.
"""

from __future__ import annotations

import ctypes
import math
import os
import re
import shutil
import subprocess
from dataclasses import dataclass

import numpy as np

from lmpc_jax.codegen_c_templates import HEADER, SOURCE_HEAD, SOURCE_TAIL

HEADER_NAME = "lmpc_controller.h"
SOURCE_NAME = "lmpc_controller.c"
#: C99, warnings as errors: the generated file must be clean under a strict compiler.
#: No -ffast-math, no fused multiply-adds: the arithmetic mirrors numpy's operation by
#: operation (clang contracts a * b + c into an FMA by default where the CPU has one).
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-pedantic", "-Werror")


@dataclass(frozen=True)
class CSource:
    """The generated files: header and source text."""

    header: str
    source: str


@dataclass(frozen=True)
class RobotParts:
    """What a robot contributes to the generated C.

    sensors: the flat sensor vector's layout, (key of robot.sensors(...), size, unit, doc)
    per block, in order; state_fields: C declarations added to `lmpc_state`; defines:
    extra #define lines (name, value, comment); code: C functions `lmpc_init`,
    `lmpc_joint_targets`, the static `robot_support_update` and `robot_observe`.
    """

    sensors: tuple[tuple[str, int, str, str], ...]
    state_fields: tuple[str, ...]
    defines: tuple[tuple[str, str, str], ...]
    code: str
    doc: str  #: robot-specific paragraph of the header's comment


def lit(x: float) -> str:
    """A C literal that parses to exactly the double `x` (Python's repr round-trips)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"cannot generate C for the non-finite constant {x!r}")
    s = repr(x)
    if "e" not in s and "." not in s:
        s += ".0"
    return f"LMPC_R({s})"


def vec(values) -> str:
    return "{" + ", ".join(lit(v) for v in np.asarray(values, np.float64).ravel()) + "}"


def mat(values) -> str:
    a = np.asarray(values, np.float64)
    return "{\n" + ",\n".join("    " + vec(row) for row in a) + "\n}"


def fill(template: str, **values) -> str:
    """Replace @KEY@ placeholders; every placeholder must be given."""
    out = template
    for key, val in values.items():
        out = out.replace(f"@{key}@", str(val))
    left = re.findall(r"@[A-Z0-9_]+@", out)
    if left:
        raise KeyError(f"unfilled placeholders in C template: {sorted(set(left))}")
    return out


# ---------------------------------------------------------------------------------------
# Shared pieces
# ---------------------------------------------------------------------------------------


def _c_string(s: str) -> str:
    """`s` safe inside a C string literal and a C comment."""
    return re.sub(r"[^A-Za-z0-9 _.,:+=-]", "_", s)


def pd_constants(model) -> dict[str, np.ndarray]:
    """Per-actuator PD gains and torque limits of a MuJoCo model's general actuators.

    MuJoCo's affine actuator: tau = gain * ctrl + b0 + b1 q + b2 qdot with gain = kp,
    b1 = -kp, b2 = -kd, clamped to forcerange, i.e. kp (q* - q) - kd qdot.
    """
    kp = np.asarray(model.actuator_gainprm[:, 0], np.float64)
    if not np.allclose(-model.actuator_biasprm[:, 1], kp) or np.any(model.actuator_biasprm[:, 0]):
        raise ValueError("the model's actuators are not the PD law kp (q* - q) - kd qdot")
    return {
        "kp": kp,
        "kd": np.asarray(-model.actuator_biasprm[:, 2], np.float64),
        "tau_low": np.asarray(model.actuator_forcerange[:, 0], np.float64),
        "tau_high": np.asarray(model.actuator_forcerange[:, 1], np.float64),
    }


def sensor_layout(robot) -> tuple[tuple[str, int, str, str], ...]:
    """The flat sensor vector's blocks (key, size, unit, doc) for `robot`."""
    return robot_parts(robot, None).sensors


def robot_parts(robot, model) -> RobotParts:
    """The robot's part of the C (`RobotSpec.c_generator`); ValueError (one line) for a
    robot without one."""
    if not robot.c_generator:
        raise ValueError(f"no C code generator for robot {robot.name!r}")
    from lmpc_jax.robots.base import load_attr

    return load_attr(robot.c_generator)(robot, model)


def _with_generator() -> list[str]:
    """The registered robots that have a C code generator."""
    from lmpc_jax.robots import ROBOTS, get_robot

    return [r for r in ROBOTS if get_robot(r).c_generator]


def generate(robot, params, name: str = "policy", model=None) -> CSource:
    """Header and source of the controller for `robot` with policy `params` (numpy arrays:
    M, mu, sigma, a0, scale, low, high), constants from the robot's MuJoCo `model`."""
    from lmpc_jax import __version__

    if not robot.c_generator:
        raise ValueError(
            f"no C code generator for robot {robot.name!r}; have: {', '.join(_with_generator())}"
        )
    model = robot.load_model() if model is None else model
    parts = robot_parts(robot, model)
    p = {k: np.asarray(params[k], np.float64) for k in ("M", "mu", "sigma", "a0", "scale")}
    p["low"] = np.asarray(params["low"], np.float64)
    p["high"] = np.asarray(params["high"], np.float64)
    if p["M"].shape != (robot.n_act, robot.n_obs):
        raise ValueError(
            f"policy M has shape {p['M'].shape}, expected {(robot.n_act, robot.n_obs)}"
        )
    pd = pd_constants(model)
    if pd["kp"].shape[0] != len(robot.joint_names):
        raise ValueError("the model's actuators do not match the robot's joints")
    dt = robot.control_dt(model)
    n_sensors = sum(size for _, size, _, _ in parts.sensors)

    sensor_defines, sensor_doc, offset = [], [], 0
    for key, size, unit, doc in parts.sensors:
        sensor_defines.append(f"#define LMPC_S_{key.upper()} {offset} /* {unit}: {doc} */")
        last = f"..{offset + size - 1}" if size > 1 else ""
        sensor_doc.append(f" *   [{offset}{last}] {key} ({unit}): {doc}")
        offset += size

    def uniform(values) -> str:
        v = np.unique(values)
        return f"{v[0]:g}" if v.size == 1 else ", ".join(f"{x:g}" for x in values)

    common = {
        "HEADER_NAME": HEADER_NAME,
        "SOURCE_NAME": SOURCE_NAME,
        "VERSION": __version__,
        "POLICY_NAME": _c_string(name),
        "ROBOT": robot.name,
    }
    header = fill(
        HEADER,
        **common,
        POLICY_NAME_C=_c_string(name),
        ROBOT_DOC=parts.doc,
        SENSOR_DOC="\n".join(sensor_doc),
        N_OBS=robot.n_obs,
        N_ACT=robot.n_act,
        N_JOINTS=len(robot.joint_names),
        N_LEGS=robot.n_legs,
        N_SENSORS=n_sensors,
        CONTROL_DT=repr(dt),
        CONTROL_HZ=f"{1.0 / dt:g}",
        PD_HZ=f"{1.0 / float(model.opt.timestep):g}",
        GAIT_HZ=repr(float(robot.gait.frequency)),
        SENSOR_DEFINES="\n".join(sensor_defines),
        ROBOT_DEFINES="\n".join(f"#define {k} {v} /* {c} */" for k, v, c in parts.defines),
        STATE_FIELDS="".join(f"    {f}\n" for f in parts.state_fields),
        KP_DOC=uniform(pd["kp"]),
        KD_DOC=uniform(pd["kd"]),
        TAU_DOC=uniform(pd["tau_high"]),
    )
    source = (
        fill(
            SOURCE_HEAD,
            **common,
            TWO_PI=lit(2.0 * math.pi),
            ACT_NAMES=", ".join(robot.act_names),
            OBS_NAMES=", ".join(robot.obs_names),
            M=mat(p["M"]),
            MU=vec(p["mu"]),
            SIGMA=vec(p["sigma"]),
            A0=vec(p["a0"]),
            SCALE=vec(p["scale"]),
            LOW=vec(p["low"]),
            HIGH=vec(p["high"]),
            KP=vec(pd["kp"]),
            KD=vec(pd["kd"]),
            TAU_LOW=vec(pd["tau_low"]),
            TAU_HIGH=vec(pd["tau_high"]),
            # the same product gait.advance evaluates: frequency * dt in doubles
            PHASE_STEP=lit(robot.gait.frequency * dt),
        )
        + parts.code
        + SOURCE_TAIL
    )
    return CSource(header=header, source=source)


def write(out_dir: str, robot, params, name: str = "policy", model=None) -> tuple[str, str]:
    """Generate and write DIR/lmpc_controller.h and DIR/lmpc_controller.c; returns the paths."""
    src = generate(robot, params, name=name, model=model)
    from lmpc_jax.safeio import atomic_write

    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise FileExistsError(f"--out {out_dir!r} exists and is not a folder")
    os.makedirs(out_dir, exist_ok=True)
    # fixed file names inside out_dir: the policy's name is only text inside the C files
    paths = os.path.join(out_dir, HEADER_NAME), os.path.join(out_dir, SOURCE_NAME)
    for path, text in zip(paths, (src.header, src.source), strict=True):
        atomic_write(path, text, fsync=False)
    return paths


def find_compiler() -> str | None:
    """The system C compiler ($CC, cc, gcc or clang), or None."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def compile_shared(src_dir: str, out_path: str, real: str = "double", extra=()) -> str:
    """Compile DIR/lmpc_controller.c into a shared library (for ctypes); returns its path.

    real: "double" or "float", the lmpc_real type.
    """
    cc = find_compiler()
    if cc is None:
        raise RuntimeError("no C compiler found: install one (Debian: apt-get install gcc)")
    if real not in ("double", "float"):
        raise ValueError(f"real must be 'double' or 'float', got {real!r}")
    cmd = [
        cc,
        *CFLAGS,
        f"-DLMPC_REAL={real}",
        "-fPIC",
        "-shared",
        "-o",
        out_path,
        os.path.join(src_dir, SOURCE_NAME),
        *extra,
        "-lm",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"compiling the generated C failed: {' '.join(cmd)}\n{r.stderr}")
    return out_path


def _state_type(n_legs: int, real):
    """The ctypes twin of `lmpc_state` (robots with extra state fields need their own)."""
    return type(
        "lmpc_state",
        (ctypes.Structure,),
        {
            "_fields_": [
                ("phase", real),
                ("support_pitch", real),
                ("contact", ctypes.c_int * n_legs),
            ]
        },
    )


class CController:
    """A compiled controller library, callable like `control.control_step`.

    `ctrl(robot, params, ctrl_state, s, dt) -> (q_target, ctrl_state, obs, action)`: the
    C state is loaded from and written back to the `ctrl_state` dict at every call, so the
    call is a pure function of its arguments, like the numpy one. `params` is ignored: the
    policy is compiled in.
    """

    def __init__(self, lib_path: str, robot, dt: float, real: str = "double"):
        self.robot = robot
        self.dt = float(dt)
        self.lib = ctypes.CDLL(os.path.abspath(lib_path))
        self._real = ctypes.c_double if real == "double" else ctypes.c_float
        self._np_real = np.float64 if real == "double" else np.float32
        self.layout = sensor_layout(robot)
        self.n_sensors = sum(size for _, size, _, _ in self.layout)
        nj, nl = len(robot.joint_names), robot.n_legs
        R = self._real
        self._State = _state_type(nl, R)
        self._st = self._State()
        self._sensors = (R * self.n_sensors)()
        self._contact = (ctypes.c_int * nl)()
        self._q = (R * nj)()
        self._obs = (R * robot.n_obs)()
        self._act = (R * robot.n_act)()
        ptr = ctypes.POINTER
        L = self.lib
        L.lmpc_control_ex.argtypes = [
            ptr(self._State),
            ptr(R),
            ptr(ctypes.c_int),
            ptr(R),
            ptr(R),
            ptr(R),
        ]
        L.lmpc_control_ex.restype = None
        L.lmpc_init.argtypes = [ptr(self._State)]
        L.lmpc_policy.argtypes = [ptr(R), ptr(R)]
        L.lmpc_joint_targets.argtypes = [ptr(R), R, R, R, ptr(R)]
        L.lmpc_pd_torque.argtypes = [ptr(R), ptr(R), ptr(R), ptr(R)]

    def _arr(self, values, n):
        a = (self._real * n)()
        a[:] = [float(v) for v in np.asarray(values, np.float64).ravel()]
        return a

    def flatten_sensors(self, s) -> np.ndarray:
        """robot.sensors(...) dict -> the flat sensor vector of the generated header."""
        return np.concatenate(
            [np.asarray(s[key], np.float64).reshape(size) for key, size, _, _ in self.layout]
        )

    def __call__(self, robot, params, ctrl_state, s, dt):
        if abs(float(dt) - self.dt) > 1e-12:
            raise ValueError(f"the C controller was generated for dt={self.dt} s, got {dt}")
        st = self._st
        st.phase = float(ctrl_state["phase"])
        st.support_pitch = float(ctrl_state["support_pitch"])
        st.contact[:] = [int(bool(c)) for c in np.asarray(ctrl_state["contact"])]
        self._sensors[:] = self.flatten_sensors(s).tolist()
        self._contact[:] = [int(bool(c)) for c in np.asarray(s["contact"])]
        self.lib.lmpc_control_ex(
            ctypes.byref(st), self._sensors, self._contact, self._q, self._obs, self._act
        )
        new_state = {
            **ctrl_state,
            "phase": np.asarray(st.phase, np.float64),
            "support_pitch": np.asarray(st.support_pitch, np.float64),
            "contact": np.asarray(list(st.contact), bool),
        }
        return (
            np.asarray(self._q[:], np.float64),
            new_state,
            np.asarray(self._obs[:], np.float64),
            np.asarray(self._act[:], np.float64),
        )

    def policy(self, obs) -> np.ndarray:
        """a = lmpc_policy(obs), (m,)."""
        out = (self._real * self.robot.n_act)()
        self.lib.lmpc_policy(self._arr(obs, self.robot.n_obs), out)
        return np.asarray(out[:], np.float64)

    def joint_targets(
        self, action, phase: float, pitch: float, support_pitch: float = 0.0
    ) -> np.ndarray:
        """q* = lmpc_joint_targets(action, phase, pitch, support_pitch), (nu,)."""
        nj = len(self.robot.joint_names)
        out = (self._real * nj)()
        self.lib.lmpc_joint_targets(
            self._arr(action, self.robot.n_act),
            float(phase),
            float(pitch),
            float(support_pitch),
            out,
        )
        return np.asarray(out[:], np.float64)

    def pd_torque(self, q_target, q, qdot) -> np.ndarray:
        """tau = lmpc_pd_torque(q*, q, qdot) (N m), (nu,)."""
        nj = len(self.robot.joint_names)
        out = (self._real * nj)()
        self.lib.lmpc_pd_torque(self._arr(q_target, nj), self._arr(q, nj), self._arr(qdot, nj), out)
        return np.asarray(out[:], np.float64)


def build(out_dir: str, robot, params, name: str = "policy", real: str = "double", model=None):
    """Generate, compile and load: a `CController` for `robot` with `params`."""
    model = robot.load_model() if model is None else model
    write(out_dir, robot, params, name=name, model=model)
    lib = compile_shared(out_dir, os.path.join(out_dir, f"liblmpc_controller_{real}.so"), real)
    return CController(lib, robot, robot.control_dt(model), real=real)
