"""Compiled substep loop of the impedance controller, and which path runs.

`ImpedanceController.substeps(n)` (sim_envs/robot.py) runs n physics steps, each
mj_step1 -> impedance torque from the live kinematics -> data.ctrl -> mj_step2. It has two paths that compute
the same law (ImpedanceController.compute(), the reference):

- native: the whole loop in C (`sim_envs/_impedance.c`, the exported function `s2s_substeps`), entered once
  per control step through ctypes: the law costs ~0.3 us per physics step (a raw mj_step ~5.4 us here).
- python: a Python loop over compute(), ~25 numpy/mujoco calls, ~19 us per physics step. The door env steps
  ~3x slower than with the native loop (docs/benchmarks.md).

Which path (resolved per controller, when it is made or `select_path` is called):

1. `SEQ2SEQ_NATIVE_CONTROLLER=0` in the environment, or `native=False`: python, silently.
2. Otherwise native if it can be used: the extension `sim_envs._impedance` is built and importable, its
   context layout matches `ImpedanceCtx` below (a stale build from an older source is refused), libmujoco's
   shared library is found next to the bindings and is the instance they use; in a checkout, the build's
   recorded hash of `_impedance.c` must match the file (an edited source needs `pip install -e .` again).
3. Otherwise python, with one `NativeControllerWarning` per process naming the reason and how to build the
   extension (`pip install -e .` with a C compiler); `native=True` raises instead.

The C code includes no MuJoCo header and reads no mjModel/mjData field, so no struct layout of a MuJoCo
version is compiled in: it receives the model and data as opaque addresses (`MjModel._address`,
`MjData._address`), the MuJoCo functions as addresses resolved here with ctypes in the bindings' own
libmujoco, and raw pointers into the live numpy views of MjData and into the controller's buffers (one
`ImpedanceCtx` per controller, `NativeLoop`). The two paths agree to rounding, not bit for bit (the C sums
run left to right where numpy's matmul may use BLAS); tests/envs/test_native_controller.py checks one step
to 1e-12 and whole expert episodes with contact to 1e-8.

A context holds raw addresses: it is never pickled (the controller rebuilds it lazily after unpickling) and
is rebuilt when the controller's model/data, a buffer it points at or a copied gain changes
(`NativeLoop.signature`).

`SEQ2SEQ_REQUIRE_NATIVE=1` (set by .ci/run) makes tests/envs/test_native_controller.py assert that the
extension is usable instead of skipping its native tests.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import importlib
import os
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import mujoco
import numpy as np

if TYPE_CHECKING:
    from sim_envs.robot import ImpedanceController

ENV_NATIVE: Final = "SEQ2SEQ_NATIVE_CONTROLLER"  # "0" forces the Python path
ENV_REQUIRE: Final = "SEQ2SEQ_REQUIRE_NATIVE"  # "1": the tests require the compiled path (CI)
EXTENSION: Final = "sim_envs._impedance"
ABI_VERSION: Final = 1  # S2S_ABI_VERSION in _impedance.c
N_ARM: Final = 7

# return codes of s2s_substeps (_impedance.c)
S2S_OK: Final = 0
S2S_NONFINITE: Final = 1
S2S_ERR_MUJOCO: Final = -1
S2S_ERR_ARGS: Final = -2
S2S_ERR_REENTRANT: Final = -3

BUILD_HINT: Final = (
    "build it with `pip install -e .` from the repository root with a C compiler installed (e.g. gcc)"
)

_P = ctypes.c_void_p  # a function or data pointer
_D = ctypes.c_double
_I = ctypes.c_int


class ImpedanceCtx(ctypes.Structure):
    """ctypes mirror of `s2s_ctx` in sim_envs/_impedance.c (same fields, same order; checked at load
    against the build's `layout()`). Shapes are numbers of float64; "data." fields point into live MjData
    views, "ctl." fields into buffers owned by the ImpedanceController."""

    _fields_ = (
        # MuJoCo functions: addresses in the bindings' libmujoco (signatures as in mujoco.h, mjtNum = double)
        ("mj_step1", _P),  # void mj_step1(const mjModel*, mjData*)
        ("mj_step2", _P),  # void mj_step2(const mjModel*, mjData*)
        ("mj_jacSite", _P),  # void mj_jacSite(m, d, mjtNum* jacp, mjtNum* jacr, int site)
        ("mj_solveM", _P),  # void mj_solveM(m, d, mjtNum* x, const mjtNum* y, int n)
        ("mju_mat2Quat", _P),  # void mju_mat2Quat(mjtNum quat[4], const mjtNum mat[9])
        ("mju_negQuat", _P),  # void mju_negQuat(mjtNum res[4], const mjtNum quat[4])
        ("mju_mulQuat", _P),  # void mju_mulQuat(mjtNum res[4], const mjtNum q1[4], const mjtNum q2[4])
        ("mju_quat2Vel", _P),  # void mju_quat2Vel(mjtNum res[3], const mjtNum quat[4], mjtNum dt)
        ("mju_norm3", _P),  # mjtNum mju_norm3(const mjtNum vec[3])
        ("mju_cholFactor", _P),  # int mju_cholFactor(mjtNum* mat, int n, mjtNum mindiag)
        ("mju_cholSolve", _P),  # void mju_cholSolve(mjtNum* res, const mjtNum* mat, const mjtNum* vec, int n)
        ("mju_user_error", _P),  # address of the global hook `void (*mju_user_error)(const char*)`
        # model and data, opaque
        ("m", _P),  # MjModel._address
        ("d", _P),  # MjData._address
        ("q", _P),  # (7) data.qpos of the arm joints
        ("qd", _P),  # (7) data.qvel of the arm dofs
        ("bias", _P),  # (7) data.qfrc_bias of the arm dofs (gravity + Coriolis)
        ("site_pos", _P),  # (3) data.site_xpos[tcp]
        ("site_mat", _P),  # (9) data.site_xmat[tcp]
        ("ctrl", _P),  # (7) data.ctrl (nu == 7, the arm's torque motors)
        # controller buffers
        ("jac", _P),  # (6, nv) ctl.jac = [jacp; jacr], scratch
        ("jminv", _P),  # (6, nv) ctl.jminv = J M^-1, scratch
        ("target_pos", _P),  # (3) ctl.target_pos, written in place by set_target
        ("target_quat", _P),  # (4) ctl.quat_t, written in place by set_target
        ("q_home", _P),  # (7) ctl.q_home, nullspace posture
        ("kp", _P),  # (6) ctl.kp, Cartesian stiffness (3 position, 3 rotation)
        ("kd", _P),  # (6) ctl.kd, Cartesian damping
        ("tau_lo", _P),  # (7) ctl.lo, lower torque limits
        ("tau_hi", _P),  # (7) ctl.hi, upper torque limits
        ("tau", _P),  # (7) ctl.tau, out: torque of the last step
        ("wrench", _P),  # (6) ctl.wrench, out: commanded wrench of the last step
        ("emax_pos", _D),  # ctl.emax_pos, m, per-axis position error saturation (copied)
        ("emax_rot", _D),  # ctl.emax_rot, rad, rotation error norm saturation (copied)
        ("kn", _D),  # ctl.kn, nullspace stiffness (copied)
        ("dn", _D),  # ctl.dn, nullspace damping (copied)
        ("mindiag", _D),  # mju_cholFactor's mindiag, 1e-10 as in compute()
        ("nv", _I),  # model.nv
        ("site", _I),  # tcp site id
        ("dof0", _I),  # first of the 7 contiguous arm dofs
        ("stop_on_nonfinite", _I),  # in: stop after the first step whose torque is not finite
        ("steps_done", _I),  # out: physics steps completed by the last call
        ("nonfinite_step", _I),  # out: first step of the last call with a non-finite torque, or -1
    )


class NativeControllerWarning(RuntimeWarning):
    """The compiled controller is not used although it was not switched off."""


@dataclass(frozen=True)
class NativeLib:
    """The loaded extension and the MuJoCo addresses a context needs."""

    substeps: Any  # ctypes function s2s_substeps(ImpedanceCtx*, int) -> int
    last_error: Any  # ctypes function s2s_last_error() -> char*
    functions: dict[str, int]  # ImpedanceCtx function field -> address in libmujoco
    user_error_hook: int  # address of libmujoco's `mju_user_error`
    path: str  # the extension's file


@dataclass(frozen=True)
class NativeStatus:
    """Whether the compiled loop can be used in this process; `reason` says why not."""

    available: bool
    reason: str
    lib: NativeLib | None = None


_MJ_FUNCTIONS: Final = (
    "mj_step1",
    "mj_step2",
    "mj_jacSite",
    "mj_solveM",
    "mju_mat2Quat",
    "mju_negQuat",
    "mju_mulQuat",
    "mju_quat2Vel",
    "mju_norm3",
    "mju_cholFactor",
    "mju_cholSolve",
)


def libmujoco_path() -> Path:
    """The MuJoCo shared library shipped in the mujoco wheel, next to the bindings that link it."""
    root = Path(mujoco.__file__).parent
    pattern = {"win32": "mujoco*.dll", "darwin": "libmujoco*.dylib"}.get(sys.platform, "libmujoco.so*")
    found = sorted(root.glob(pattern))
    if len(found) != 1:
        raise FileNotFoundError(f"expected one {pattern} in {root}, found {[p.name for p in found]}")
    return found[0]


def _same_instance(lib: ctypes.CDLL) -> bool:
    """True if `lib` is the libmujoco the bindings use: mujoco.set_mju_user_warning must show in its hook."""
    hook = ctypes.c_void_p.in_dll(lib, "mju_user_warning")
    previous = mujoco.get_mju_user_warning()
    try:
        mujoco.set_mju_user_warning(None)
        unset = hook.value
        mujoco.set_mju_user_warning(lambda msg: None)
        isset = hook.value
    finally:
        mujoco.set_mju_user_warning(previous)
    return unset is None and isset is not None


@functools.cache
def native_status() -> NativeStatus:
    """Load the extension and resolve the MuJoCo functions, once per process (never raises)."""
    try:
        ext = importlib.import_module(EXTENSION)
    except ImportError as exc:
        return NativeStatus(False, f"{EXTENSION} is not built ({exc})")
    try:
        abi, size, fields = ext.layout()
        ours = tuple((name, getattr(ImpedanceCtx, name).offset) for name, _ in ImpedanceCtx._fields_)
        if abi != ABI_VERSION or size != ctypes.sizeof(ImpedanceCtx) or tuple(fields) != ours:
            return NativeStatus(
                False,
                f"{ext.__file__} is a stale build (context layout v{abi}, {size} bytes; "
                f"expected v{ABI_VERSION}, {ctypes.sizeof(ImpedanceCtx)} bytes)",
            )
        source = Path(__file__).with_name("_impedance.c")  # present in a checkout / editable install
        built = getattr(ext, "source_sha256", "")
        if built and source.is_file() and hashlib.sha256(source.read_bytes()).hexdigest() != built:
            return NativeStatus(
                False, f"{ext.__file__} is a stale build: {source} changed since it was compiled"
            )
        so = ctypes.PyDLL(ext.__file__)  # PyDLL: the loop runs with the GIL held (see _impedance.c)
        substeps = so.s2s_substeps
        substeps.argtypes = (ctypes.POINTER(ImpedanceCtx), ctypes.c_int)
        substeps.restype = ctypes.c_int
        last_error = so.s2s_last_error
        last_error.argtypes = ()
        last_error.restype = ctypes.c_char_p
        mj = ctypes.CDLL(str(libmujoco_path()))
        if not _same_instance(mj):
            return NativeStatus(False, f"{libmujoco_path()} is not the MuJoCo library the bindings use")
        functions = {
            name: ctypes.cast(getattr(mj, name), ctypes.c_void_p).value or 0 for name in _MJ_FUNCTIONS
        }
        hook = ctypes.addressof(ctypes.c_void_p.in_dll(mj, "mju_user_error"))
    except (OSError, AttributeError, FileNotFoundError, ValueError, TypeError) as exc:
        return NativeStatus(False, f"{EXTENSION} could not be set up: {type(exc).__name__}: {exc}")
    if not all(functions.values()):
        return NativeStatus(False, "libmujoco lacks one of " + ", ".join(_MJ_FUNCTIONS))
    return NativeStatus(True, "", NativeLib(substeps, last_error, functions, hook, str(ext.__file__)))


_warned = False


def use_native(native: bool | None) -> bool:
    """Resolve the path for a controller (see the module docstring): True for the compiled loop."""
    global _warned
    if native is False:
        return False
    if native is None and os.environ.get(ENV_NATIVE, "1").strip().lower() in ("0", "false", "no", "off"):
        return False
    status = native_status()
    if status.available:
        return True
    if native:
        raise RuntimeError(
            f"the compiled impedance controller was requested but {status.reason}; {BUILD_HINT}"
        )
    if not _warned:
        _warned = True
        warnings.warn(
            f"sim_envs: the compiled impedance controller is not used: {status.reason}. Falling back to the "
            f"pure-Python controller (same law, ~3x slower env steps); {BUILD_HINT}, or set {ENV_NATIVE}=0 "
            "to choose the Python controller and silence this warning.",
            NativeControllerWarning,
            stacklevel=3,
        )
    return False


def _address(a: np.ndarray, size: int, writeable: bool = False) -> int:
    """Data address of a float64 C-contiguous array of `size` numbers (checked: C reads it raw)."""
    if (
        a.dtype != np.float64
        or not a.flags.c_contiguous
        or a.size != size
        or (writeable and not a.flags.writeable)
    ):
        raise ValueError(
            f"native controller: expected a {'writeable ' if writeable else ''}C-contiguous float64 array of "
            f"{size} numbers, got dtype {a.dtype}, shape {a.shape}, strides {a.strides}"
        )
    return int(a.ctypes.data)


class NativeLoop:
    """One `ImpedanceCtx` bound to a controller's model, data and buffers; `run(n)` = s2s_substeps."""

    def __init__(self, ctl: ImpedanceController, lib: NativeLib) -> None:
        m, d = ctl.model, ctl.data
        if m.nu != N_ARM:
            raise ValueError(
                f"native controller: expected model.nu == {N_ARM} (the arm's motors), got {m.nu}"
            )
        nv = int(m.nv)
        self.lib = lib
        self.signature = self.signature_of(ctl)
        # Keep every array the context points at alive as long as the context.
        self._keep: tuple[Any, ...] = (ctl.q, ctl.qd, ctl.bias, ctl.site_pos, ctl.site_mat, d.ctrl, ctl.jac)
        self._keep += (
            ctl.jminv,
            ctl.target_pos,
            ctl.quat_t,
            ctl.q_home,
            ctl.kp,
            ctl.kd,
            ctl.lo,
            ctl.hi,
            ctl.tau,
            ctl.wrench,
        )
        self._data = (m, d)
        self.ctx = ImpedanceCtx(
            **{name: addr for name, addr in lib.functions.items()},
            mju_user_error=lib.user_error_hook,
            m=int(m._address),
            d=int(d._address),
            q=_address(ctl.q, N_ARM),
            qd=_address(ctl.qd, N_ARM),
            bias=_address(ctl.bias, N_ARM),
            site_pos=_address(ctl.site_pos, 3),
            site_mat=_address(ctl.site_mat, 9),
            ctrl=_address(d.ctrl, N_ARM, writeable=True),
            jac=_address(ctl.jac, 6 * nv, writeable=True),
            jminv=_address(ctl.jminv, 6 * nv, writeable=True),
            target_pos=_address(ctl.target_pos, 3),
            target_quat=_address(ctl.quat_t, 4),
            q_home=_address(ctl.q_home, N_ARM),
            kp=_address(ctl.kp, 6),
            kd=_address(ctl.kd, 6),
            tau_lo=_address(ctl.lo, N_ARM),
            tau_hi=_address(ctl.hi, N_ARM),
            tau=_address(ctl.tau, N_ARM, writeable=True),
            wrench=_address(ctl.wrench, 6, writeable=True),
            emax_pos=float(ctl.emax_pos),
            emax_rot=float(ctl.emax_rot),
            kn=float(ctl.kn),
            dn=float(ctl.dn),
            mindiag=1e-10,
            nv=nv,
            site=int(ctl.site_id),
            dof0=int(ctl.dsl.start),
            stop_on_nonfinite=0,
            steps_done=0,
            nonfinite_step=-1,
        )
        self._ref = ctypes.byref(self.ctx)

    @staticmethod
    def signature_of(ctl: ImpedanceController) -> tuple[Any, ...]:
        """What the context was built from: the model/data addresses, the buffers (by identity) and the
        copied scalars. A context whose signature differs from the controller's is stale."""
        return (
            ctl.model._address,
            ctl.data._address,
            id(ctl.q),
            id(ctl.qd),
            id(ctl.bias),
            id(ctl.site_pos),
            id(ctl.site_mat),
            id(ctl.jac),
            id(ctl.jminv),
            id(ctl.target_pos),
            id(ctl.quat_t),
            id(ctl.q_home),
            id(ctl.kp),
            id(ctl.kd),
            id(ctl.lo),
            id(ctl.hi),
            id(ctl.tau),
            id(ctl.wrench),
            ctl.emax_pos,
            ctl.emax_rot,
            ctl.kn,
            ctl.dn,
        )

    def run(self, n: int, stop_on_nonfinite: bool = False) -> int:
        """n physics steps in C; returns the number done (< n only if stopped on a non-finite torque).
        Raises mujoco.FatalError for an mju_error inside MuJoCo, as the Python loop would."""
        self.ctx.stop_on_nonfinite = int(stop_on_nonfinite)
        rc = self.lib.substeps(self._ref, int(n))
        if rc < 0:
            if rc == S2S_ERR_MUJOCO:
                raise mujoco.FatalError(self.lib.last_error().decode(errors="replace"))
            raise RuntimeError(f"s2s_substeps returned {rc} (bad context or re-entrant call)")
        return int(self.ctx.steps_done)

    @property
    def nonfinite_step(self) -> int:
        """Index of the first step of the last run whose torque was not finite, or -1."""
        return int(self.ctx.nonfinite_step)


__all__ = [
    "ENV_NATIVE",
    "ENV_REQUIRE",
    "ImpedanceCtx",
    "NativeControllerWarning",
    "NativeLoop",
    "NativeStatus",
    "native_status",
    "use_native",
]
