"""The exported C loop behind the step API of :class:`ftavc.runtime.FaultTolerantRuntime`.

``CRuntime(DIR)`` loads ``DIR/libftavc_loop.so`` (compiling the sources of ``DIR`` into
a private temporary directory when there is none) through :mod:`ctypes`, holds one
``ftavc_state`` and offers ``step(y, d=None) -> u``, ``reset()``, ``mode``,
``n_switches``, ``k``, ``residual`` and the guard counters of the Python runtime.
"""

from __future__ import annotations

import ctypes
import json
import tempfile
from pathlib import Path

import numpy as np

from ..exceptions import ModelError
from ..modes import FaultMode, mode_from_code
from ..runtime import RuntimeStatus

__all__ = ["CRuntime"]

_I64 = ctypes.c_int64
_P = ctypes.c_void_p


def _bind(lib) -> None:
    st = [_P]
    sti = [_P, ctypes.c_int]
    sig = {"ftavc_init": (None, st), "ftavc_reset": (None, st),
           "ftavc_step": (ctypes.c_int, [_P, _P, _P, _P]),
           "ftavc_mode_code": (ctypes.c_int, st), "ftavc_mode_index": (ctypes.c_int, st),
           "ftavc_k": (_I64, st), "ftavc_n_switches": (_I64, st),
           "ftavc_replaced_total": (_I64, st), "ftavc_replaced": (_I64, sti),
           "ftavc_disturbance_replaced": (_I64, sti),
           "ftavc_state_resets": (_I64, st), "ftavc_clip_count": (_I64, st),
           "ftavc_sensor_fault": (ctypes.c_int, sti), "ftavc_last_guarded": (ctypes.c_int, sti),
           "ftavc_residual": (ctypes.c_double, sti), "ftavc_residual_raw": (ctypes.c_double, sti),
           "ftavc_discrete": (ctypes.c_int, sti), "ftavc_state_size": (ctypes.c_size_t, []),
           "ftavc_const_size": (ctypes.c_size_t, []), "ftavc_dt": (ctypes.c_double, []),
           "ftavc_dims": (None, [_P, _P, _P, _P]), "ftavc_name": (ctypes.c_char_p, [])}
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype = res
        f.argtypes = args


class CRuntime:
    """Exported C loop with the step API of :class:`~ftavc.runtime.FaultTolerantRuntime`.

    Parameters
    ----------
    dir_or_library : str or Path
        An export directory (``ftavc export``) or a shared object built from one.
    cc : str
        C compiler used when the directory holds no ``libftavc_loop.so``.
    """

    def __init__(self, dir_or_library: str | Path, *, cc: str = "gcc") -> None:
        from .codegen import compile_shared

        p = Path(dir_or_library)
        if not p.exists():
            raise ModelError(f"{p}: no such export directory or library")
        meta = p / "ftavc_export.json" if p.is_dir() else p.parent / "ftavc_export.json"
        self.meta = json.loads(meta.read_text(encoding="utf-8")) if meta.exists() else {}
        if p.is_dir():
            lib = p / "libftavc_loop.so"
            if not lib.exists():
                if not (p / "ftavc_loop.c").exists():
                    raise ModelError(f"{p}: not an ftavc export directory (no ftavc_loop.c)")
                self._tmp = tempfile.TemporaryDirectory(prefix="ftavc-c-")
                lib = compile_shared(p, Path(self._tmp.name) / "libftavc_loop.so", cc=cc)
            p = lib
        self.library_path = p
        try:
            self._lib = ctypes.CDLL(str(p))
            _bind(self._lib)
        except (OSError, AttributeError) as exc:
            raise ModelError(f"{p}: not a loadable ftavc loop library ({exc})") from None
        dims = [ctypes.c_int() for _ in range(4)]
        self._lib.ftavc_dims(*(ctypes.byref(a) for a in dims))
        self.my, self.nd, self.mu, self.kz = (int(a.value) for a in dims)
        self.dt = float(self._lib.ftavc_dt())
        self.name = self._lib.ftavc_name().decode()
        self.state_bytes = int(self._lib.ftavc_state_size())
        self.const_bytes = int(self._lib.ftavc_const_size())
        self._buf = (ctypes.c_double * (-(-self.state_bytes // 8)))()
        self._s = ctypes.addressof(self._buf)
        self._u = np.zeros(self.mu)
        self._dzero = np.zeros(max(self.nd, 1))
        self._pu = self._u.ctypes.data
        self._step = self._lib.ftavc_step
        self.y_labels = self.meta.get("y_labels", [f"y{i + 1}" for i in range(self.my)])
        self.u_labels = self.meta.get("u_labels", [f"u{i + 1}" for i in range(self.mu)])
        self.d_labels = self.meta.get("d_labels", [f"d{i + 1}" for i in range(self.nd)])
        self.fault_names = self.meta.get("fault_names", [f"r{i + 1}" for i in range(self.kz)])
        self.precision = self.meta.get("precision", "double")
        self._lib.ftavc_init(self._s)

    def reset(self, mode: FaultMode | None = None) -> None:
        """Zero states and counters, supervisor to its initial mode (the export's)."""
        if mode is not None and mode != FaultMode():
            raise ModelError("the exported loop resets to the no-fault mode only, got "
                             f"{mode.name!r}")
        self._lib.ftavc_reset(self._s)

    @staticmethod
    def _vector(value, n: int, name: str) -> np.ndarray:
        if isinstance(value, np.ndarray) and value.dtype == np.float64 and value.shape == (n,) \
                and value.flags.c_contiguous:
            return value
        try:
            arr = np.ascontiguousarray(np.asarray(value, dtype=float).ravel())
        except (TypeError, ValueError):
            raise ModelError(f"{name} must be {n} real numbers, got {value!r:.80}") from None
        if arr.size != n:
            raise ModelError(f"{name} must have {n} entries, got {arr.size}")
        return arr

    def step(self, y, d=None) -> np.ndarray:
        """One control sample: sensors ``y`` (and known disturbance ``d``) -> commands."""
        yv = self._vector(y, self.my, "y")
        dp = None
        if d is not None and self.nd:
            dv = self._vector(d, self.nd, "d")
            dp = dv.ctypes.data
        self._step(self._s, yv.ctypes.data, dp, self._pu)
        return self._u.copy()

    # ------------------------------------------------------------------ state
    @property
    def mode(self) -> FaultMode:
        """Fault mode in force for the next step."""
        return mode_from_code(int(self._lib.ftavc_mode_code(self._s)))

    @property
    def n_switches(self) -> int:
        return int(self._lib.ftavc_n_switches(self._s))

    @property
    def k(self) -> int:
        return int(self._lib.ftavc_k(self._s))

    @property
    def residual(self) -> np.ndarray:
        """Continuous residual of the last step."""
        return np.array([self._lib.ftavc_residual(self._s, i) for i in range(self.kz)])

    @property
    def residual_raw(self) -> np.ndarray:
        return np.array([self._lib.ftavc_residual_raw(self._s, i) for i in range(self.kz)])

    @property
    def discrete(self) -> np.ndarray:
        return np.array([self._lib.ftavc_discrete(self._s, i) for i in range(self.kz)])

    @property
    def nonfinite_count(self) -> int:
        return int(self._lib.ftavc_replaced_total(self._s))

    @property
    def replaced_count(self) -> np.ndarray:
        return np.array([self._lib.ftavc_replaced(self._s, i) for i in range(self.my)])

    @property
    def sensor_fault(self) -> np.ndarray:
        return np.array([self._lib.ftavc_sensor_fault(self._s, i) for i in range(self.my)],
                        bool)

    @property
    def last_guarded(self) -> np.ndarray:
        return np.array([self._lib.ftavc_last_guarded(self._s, i) for i in range(self.my)],
                        bool)

    @property
    def output_guard_count(self) -> int:
        return int(self._lib.ftavc_state_resets(self._s))

    @property
    def clip_count(self) -> int:
        return int(self._lib.ftavc_clip_count(self._s))

    def status(self) -> RuntimeStatus:
        """Health snapshot (as :meth:`FaultTolerantRuntime.status`)."""
        dist = np.array([self._lib.ftavc_disturbance_replaced(self._s, i)
                         for i in range(self.nd)])
        return RuntimeStatus(k=self.k, mode=self.mode, n_switches=self.n_switches,
                             replaced=self.replaced_count, disturbance_replaced=dist,
                             sensor_fault=self.sensor_fault,
                             state_resets=self.output_guard_count, clipped=self.clip_count)
