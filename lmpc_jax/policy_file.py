"""The exported policy format: JSON (self-describing) plus a .npz of named arrays.

Never pickled. `load_policy` validates everything (format version, robot, shapes, finite
values, controller constants, and the fields that describe the robot: each gait and joint
field, the units and the physical gains must be this lmpc-jax's own, since a file cannot
change them) and raises `PolicyFileError` with one clear line otherwise. numpy only.

The policy, in the orientation stored here (rows: actions, columns: observations):

    a = clip(a0 + scale * (M @ ((s - mean) / std)), low, high)

Format version 2 adds the `controller` section: the robot's controller constants
(`RobotSpec.controller`, name -> number), so that a file fully determines its controller;
`robot_of(pol)` is the robot description with them. Constants the section lacks (e.g. added
to the description after the file was written) take the description's defaults. Version 1
files (no section) still load: their controller is the description's defaults, the values
they were made with.
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import io
import json
import math
import os
import re
from dataclasses import dataclass

import numpy as np

FORMAT = "lmpc-policy"
FORMAT_VERSION = 2
#: the format versions `load_policy` reads
READABLE_VERSIONS = (1, 2)
ORIENTATION = (
    "a = clip(a0 + scale * (M @ ((s - mean) / std)), low, high); M has one row per "
    "action and one column per observation"
)
ARRAYS = ("M", "mu", "sigma", "a0", "scale", "low", "high")


class PolicyFileError(ValueError):
    """A policy file that cannot be used: missing, unreadable, malformed or mismatched."""


@dataclass
class PolicyFile:
    robot: str
    name: str
    params: dict  # numpy arrays: M, mu, sigma, a0, scale, low, high
    meta: dict
    #: the controller constants (an instance of the robot's `RobotSpec.controller` type);
    #: None: the description's defaults
    controller: object = None

    def robot_spec(self):
        """The robot description with this file's controller (`robot_of`)."""
        return robot_of(self)


def robot_of(pol: PolicyFile):
    """The robot description (RobotSpec) of policy file `pol`, with its controller
    constants: the registered description itself when they are its defaults."""
    from lmpc_jax.robots import get_robot

    robot = get_robot(pol.robot)
    if pol.controller is None or pol.controller == robot.controller:
        return robot
    return dataclasses.replace(robot, controller=pol.controller)


def to_document(robot, params, name: str, meta: dict | None = None, model=None) -> dict:
    """The JSON document of a policy (params: numpy or jax arrays)."""
    from lmpc_jax import __version__
    from lmpc_jax.policy import physical_gains

    p = {k: np.asarray(params[k], np.float64) for k in ARRAYS}
    model = robot.load_model() if model is None else model
    kp = float(model.actuator_gainprm[0, 0])
    kd = float(-model.actuator_biasprm[0, 2])
    doc = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "name": name,
        "robot": robot.name,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "lmpc_jax_version": __version__,
        "policy": {
            "orientation": ORIENTATION,
            "M": p["M"].tolist(),
            "physical_gains": physical_gains(p).tolist(),
        },
        "observation": {
            "names": list(robot.obs_names),
            "units": list(robot.obs_units),
            "mean": p["mu"].tolist(),
            "std": p["sigma"].tolist(),
        },
        "action": {
            "names": list(robot.act_names),
            "units": list(robot.act_units),
            "nominal": p["a0"].tolist(),
            "scale": p["scale"].tolist(),
            "low": p["low"].tolist(),
            "high": p["high"].tolist(),
        },
        "gait": {
            "frequency_hz": robot.gait.frequency,
            "hip_height_m": robot.gait.hip_height,
            "swing_height_m": robot.gait.swing_height,
            "physics_dt_s": float(model.opt.timestep),
            "n_substeps": robot.n_substeps,
            "control_dt_s": robot.control_dt(model),
            "legs_phase_offset": 0.5,
        },
        "joints": {
            "names": list(robot.joint_names),
            "kp_nm_per_rad": kp,
            "kd_nms_per_rad": kd,
            "torque_limit_nm": float(model.actuator_forcerange[0, 1]),
        },
        "controller": {k: float(v) for k, v in robot.controller.constants().items()},
        "meta": meta or {},
    }
    return doc


def safe_name(name) -> str:
    """`name` as a file name: no folders, no leading dots (a policy's `name` must never pick
    where a file goes: '../../evil' becomes 'evil', '/etc/x' 'etc_x'); 'policy' if empty."""
    text = str(name or "")
    text = re.sub(r"[^A-Za-z0-9._-]+", "_", text.replace("\\", "/").strip("/"))
    text = re.sub(r"^[._]+", "", text.replace("/", "_"))[:100]
    text = text.rstrip("._")
    return text or "policy"


def save_policy(
    path: str, robot, params, name: str | None = None, meta: dict | None = None, model=None
) -> tuple[str, str]:
    """Write `path` (.json) and its .npz twin atomically: both are written in full to
    temporary files in the same folder first (removed whatever happens), and only then
    renamed over the old pair, so a failed write (a full disk) leaves the old pair as it
    was, never one new file beside one old. Returns both paths."""
    from lmpc_jax.safeio import atomic_write_all

    path = str(path)
    if not path.endswith(".json"):
        path += ".json"
    name = name or os.path.splitext(os.path.basename(path))[0]
    doc = to_document(robot, params, name, meta, model)
    validate_document(doc, source=path)
    if os.path.isdir(path):
        raise IsADirectoryError(f"{path!r} is a folder; give a .json file path")
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    npz = path[:-5] + ".npz"
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(params[k], np.float64) for k in ARRAYS})
    atomic_write_all({npz: buf.getvalue(), path: json.dumps(doc, indent=2) + "\n"})
    return path, npz


def _numbers(x, shape, depth=0):
    """True if `x` is a nested list of real numbers (not bools, not strings) of `shape`."""
    if depth == len(shape):
        return isinstance(x, (int, float)) and not isinstance(x, bool)
    return (
        isinstance(x, list)
        and len(x) == shape[depth]
        and all(_numbers(v, shape, depth + 1) for v in x)
    )


def _shape_of(x, limit=4):
    shape = []
    while isinstance(x, list) and len(shape) < limit:
        shape.append(len(x))
        x = x[0] if x else None
    return tuple(shape)


def _array(doc, where, key, shape, source):
    if not isinstance(where, dict) or key not in where:
        raise PolicyFileError(f"{source}: field {key!r} is missing")
    raw = where[key]
    if not _numbers(raw, shape):
        got = _shape_of(raw)
        if got != shape:
            raise PolicyFileError(
                f"{source}: {key!r} has shape {got}, expected {shape} for "
                f"robot {doc.get('robot')!r}"
            )
        raise PolicyFileError(
            f"{source}: {key!r} must hold numbers only (no strings, booleans or null)"
        )
    a = np.asarray(raw, dtype=np.float64).reshape(shape)
    if not np.all(np.isfinite(a)):
        raise PolicyFileError(f"{source}: {key!r} contains non-finite values")
    with np.errstate(over="ignore", invalid="ignore"):
        single = a.astype(np.float32)
    if not np.all(np.isfinite(single)):
        raise PolicyFileError(
            f"{source}: {key!r} holds values beyond float32's range (|x| > 3.4e38), which "
            "the controller computes in"
        )
    return a


def validate_document(doc, source: str = "policy") -> PolicyFile:
    """Check a policy document; returns the parsed PolicyFile or raises PolicyFileError."""
    from lmpc_jax.robots import ROBOTS, get_robot

    if not isinstance(doc, dict):
        raise PolicyFileError(f"{source}: not a JSON object")
    if doc.get("format") != FORMAT:
        raise PolicyFileError(f"{source}: format {doc.get('format')!r} is not {FORMAT!r}")
    version = doc.get("format_version")
    if isinstance(version, bool) or version not in READABLE_VERSIONS:
        raise PolicyFileError(
            f"{source}: format_version {version!r} is not supported; this lmpc-jax reads "
            f"versions {', '.join(map(str, READABLE_VERSIONS))}"
        )
    robot_name = doc.get("robot")
    if not isinstance(robot_name, str) or robot_name not in ROBOTS:
        raise PolicyFileError(
            f"{source}: robot {robot_name!r} is unknown; known: {', '.join(ROBOTS)}"
        )
    robot = get_robot(robot_name)
    m, n = robot.n_act, robot.n_obs
    for section in ("policy", "observation", "action"):
        if not isinstance(doc.get(section), dict):
            raise PolicyFileError(
                f"{source}: needs 'policy', 'observation' and 'action' objects; "
                f"{section!r} is {type(doc.get(section)).__name__}"
            )
    pol, obs, act = doc["policy"], doc["observation"], doc["action"]
    if obs.get("names") != list(robot.obs_names):
        raise PolicyFileError(
            f"{source}: observation names {obs.get('names')!r} do not match "
            f"robot {robot_name!r}: {list(robot.obs_names)!r}"
        )
    if act.get("names") != list(robot.act_names):
        raise PolicyFileError(
            f"{source}: action names {act.get('names')!r} do not match "
            f"robot {robot_name!r}: {list(robot.act_names)!r}"
        )
    params = {
        "M": _array(doc, pol, "M", (m, n), source),
        "mu": _array(doc, obs, "mean", (n,), source),
        "sigma": _array(doc, obs, "std", (n,), source),
        "a0": _array(doc, act, "nominal", (m,), source),
        "scale": _array(doc, act, "scale", (m,), source),
        "low": _array(doc, act, "low", (m,), source),
        "high": _array(doc, act, "high", (m,), source),
    }
    if np.any(params["sigma"] <= 0):
        raise PolicyFileError(f"{source}: observation std must be > 0, got {params['sigma']}")
    if np.any(params["scale"] <= 0):
        raise PolicyFileError(f"{source}: action scale must be > 0, got {params['scale']}")
    if np.any(params["low"] > params["high"]):
        raise PolicyFileError(f"{source}: action low {params['low']} exceeds high {params['high']}")
    lo, hi = (np.asarray(v, np.float64) for v in (robot.action_low, robot.action_high))
    for i, name in enumerate(robot.act_names):
        a, b, a0 = params["low"][i], params["high"][i], params["a0"][i]
        if a < lo[i] - 1e-6 or b > hi[i] + 1e-6:  # (files store float32)
            raise PolicyFileError(
                f"{source}: action {name!r} bounds [{a:g}, {b:g}] go beyond {robot_name}'s "
                f"action limits [{lo[i]:g}, {hi[i]:g}] ({robot.act_units[i]}; the gait and the "
                "IK are made for them); give bounds within them"
            )
        if not a - 1e-6 <= a0 <= b + 1e-6:
            raise PolicyFileError(
                f"{source}: action {name!r} nominal {a0:g} lies outside its bounds "
                f"[{a:g}, {b:g}]; give a nominal within them"
            )
    _check_descriptive(doc, robot_name, params, source)
    name = doc.get("name", "")
    if not isinstance(name, str):
        raise PolicyFileError(f"{source}: 'name' must be a string, got {name!r:.40}")
    meta = doc.get("meta", {})
    if not isinstance(meta, dict):
        raise PolicyFileError(f"{source}: 'meta' must be an object")
    return PolicyFile(
        robot=robot_name,
        name=name,
        params=params,
        meta=meta,
        controller=_controller(doc, robot, version, source),
    )


#: the gait fields every file carries (checked since format version 1); the other fields of
#: the descriptive sections are checked where a file has them
REQUIRED_GAIT = ("frequency_hz", "hip_height_m", "swing_height_m")


@functools.cache
def _reference(robot_name: str) -> dict:
    """What this lmpc-jax writes about robot `robot_name` (`to_document` of its registered
    description): the sections that describe the robot, not the policy ('gait', 'joints')
    and the units of its observations and actions, as plain JSON values."""
    from lmpc_jax import policy
    from lmpc_jax.robots import get_robot

    robot = get_robot(robot_name)
    doc = to_document(robot, policy.seed_params(robot), "reference")
    ref = {
        "gait": doc["gait"],
        "joints": doc["joints"],
        "observation": {"units": doc["observation"]["units"]},
        "action": {"units": doc["action"]["units"]},
    }
    return json.loads(json.dumps(ref))


def _same(got, want) -> bool:
    """True if the JSON value `got` is `want`: numbers within the tolerance of the gait
    checks (an integer `want`, e.g. n_substeps, exactly), strings, lists and objects
    element by element; never a bool for a number."""
    if want is None or isinstance(want, (bool, str)):
        return type(got) is type(want) and got == want
    if isinstance(want, (int, float)):
        if isinstance(got, bool) or not isinstance(got, (int, float)):
            return False
        if isinstance(want, int):
            return got == want
        try:
            return math.isclose(got, want, rel_tol=1e-9)
        except OverflowError:  # an integer of hundreds of digits
            return False
    if isinstance(want, list):
        return isinstance(got, list) and len(got) == len(want) and all(map(_same, got, want))
    if isinstance(want, dict):
        return (
            isinstance(got, dict)
            and got.keys() == want.keys()
            and all(_same(got[k], want[k]) for k in want)
        )
    return got == want


def _brief(value, limit: int = 80) -> str:
    """repr(value), at most `limit` characters (an error message stays one short line)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _check_descriptive(doc, robot_name, params, source):
    """Every field a document carries about its robot is this lmpc-jax's value for the
    robot (`_reference`), or PolicyFileError naming the field, the file's value and the
    robot's: a file records the constants its policy was made with, it cannot change
    them (the simulation and the generated C use the robot's own). Also: the physical
    gains are those of the file's arrays, and the free-text fields are strings."""
    from lmpc_jax.policy import physical_gains

    ref = _reference(robot_name)
    sections = {"gait": doc.get("gait", {})}
    if "joints" in doc:
        sections["joints"] = doc["joints"]
    for section, fields in sections.items():
        if not isinstance(fields, dict):
            raise PolicyFileError(f"{source}: {section!r} must be an object")
        known = ref[section]
        unknown = sorted(str(k) for k in fields if k not in known)
        if unknown:
            raise PolicyFileError(
                f"{source}: {section} field(s) {_brief(unknown)} are unknown for robot "
                f"{robot_name!r}; known: {', '.join(known)}"
            )
        for key, want in known.items():
            if key not in fields and not (section == "gait" and key in REQUIRED_GAIT):
                continue
            got = fields.get(key)
            if not _same(got, want):
                raise PolicyFileError(
                    f"{source}: {section} {key}={_brief(got)} differs from this lmpc-jax's "
                    f"{robot_name} {section} ({_brief(want)}): a policy file cannot change "
                    "the robot's constants"
                )
    for section in ("observation", "action"):
        want = ref[section]["units"]
        if "units" in doc[section] and not _same(doc[section]["units"], want):
            raise PolicyFileError(
                f"{source}: {section} units {_brief(doc[section]['units'])} do not match "
                f"robot {robot_name!r}: {_brief(want)}"
            )
    pol = doc["policy"]
    if "physical_gains" in pol:
        m, n = params["M"].shape
        got = _array(doc, pol, "physical_gains", (m, n), source)
        with np.errstate(all="ignore"):  # (a tiny std: infinite gains, refused below)
            want = physical_gains(params)
            tol = 1e-9 * np.abs(want) + 1e-12 * (1.0 + float(np.max(np.abs(want))))
            bad = ~(np.abs(got - want) <= tol)
        if np.any(bad):
            i, j = (int(x) for x in np.argwhere(bad)[0])
            raise PolicyFileError(
                f"{source}: policy physical_gains[{i}][{j}]={float(got[i, j])!r} differs "
                f"from scale * M / std of the file's own arrays ({float(want[i, j])!r})"
            )
    for where, key in ((doc, "created"), (doc, "lmpc_jax_version"), (pol, "orientation")):
        if key in where and not isinstance(where[key], str):
            raise PolicyFileError(
                f"{source}: {key!r} must be a string, got {_brief(where[key], 40)}"
            )


def _controller(doc, robot, version, source):
    """The controller constants of a document: its `controller` section over the
    description's defaults (version 1: the defaults)."""
    default = robot.controller
    if version < 2:
        if "controller" in doc:
            raise PolicyFileError(f"{source}: a 'controller' section needs format_version 2")
        return default
    section = doc.get("controller")
    if not isinstance(section, dict):
        raise PolicyFileError(
            f"{source}: 'controller' must be an object of the controller's constants"
        )
    known = default.constants()
    unknown = sorted(k for k in section if k not in known)
    if unknown:
        raise PolicyFileError(
            f"{source}: controller constants {unknown} are unknown for robot {robot.name!r}; "
            f"known: {', '.join(known)}"
        )
    values = {}
    for key, val in section.items():
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
            raise PolicyFileError(
                f"{source}: controller constant {key!r} must be a finite number, got {val!r}"
            )
        values[key] = float(val)
    controller = dataclasses.replace(default, **values)
    try:
        controller.check()
    except ValueError as e:
        raise PolicyFileError(f"{source}: {e}") from None
    return controller


def shipped_policies() -> dict[str, str]:
    """The policies installed with the package (`lmpc_jax.policies`): name -> .json path."""
    from importlib import resources

    try:
        folder = resources.files("lmpc_jax.policies")
    except ModuleNotFoundError:  # pragma: no cover - a broken installation
        return {}
    out = {}
    for entry in folder.iterdir():
        if entry.name.endswith(".json") and entry.is_file():
            out[entry.name[: -len(".json")]] = os.fspath(entry)
    return dict(sorted(out.items()))


def resolve_policy_path(path: str) -> str:
    """`path` if it names a file; otherwise the shipped policy it names, so that a user
    outside the source tree can write `rabbit_slopes`, `rabbit_slopes.json` or
    `policies/rabbit_slopes.json` (the README's spelling). A path that exists always wins;
    a path that names neither is returned unchanged (the loader then says it is missing,
    listing the shipped names)."""
    path = os.fspath(path)
    if os.path.exists(path):
        return path
    head, name = os.path.split(path)
    if head not in ("", "policies"):
        return path
    for suffix in (".json", ".npz"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
    return shipped_policies().get(name, path)


def load_policy(path: str) -> PolicyFile:
    """Load and validate an exported policy (.json; a .npz path loads its .json twin).

    `path` may also name a shipped policy (`rabbit_slopes`, `policies/digit_slopes.json`;
    see `resolve_policy_path`). Reads regular files of at most 16 MB
    (`safeio.MAX_FILE_BYTES`) only: anything else (a device such as /dev/zero, a pipe, a
    huge file) is refused before it is read."""
    from lmpc_jax import safeio

    path = resolve_policy_path(str(path))
    if path.endswith(".npz"):
        path = path[:-4] + ".json"
    if not os.path.lexists(path):
        names = ", ".join(shipped_policies()) or "none installed"
        raise PolicyFileError(
            f"policy file {path!r} does not exist (give a path to a .json policy file, "
            f"or the name of a shipped policy: {names})"
        )
    doc = safeio.read_json(path, "policy file", PolicyFileError)
    return validate_document(doc, source=path)
