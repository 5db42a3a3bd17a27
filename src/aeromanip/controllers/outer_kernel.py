"""The outer loop's period as one compiled call (``outer_step`` of ``aeromanip/kernels/outer.c``).

It writes the LMPC's state and its horizon reference (from a scenario's analytic parameters, from the
Taylor expansion of the reference at t, or as the caller computed it), runs the LMPC's ``lmpc_step``
(the QP's numbers, DAQP's solve, the predictions) and, on a solution of the hard QP, its bookkeeping, then
the reaction-force terms of eq. (11) (the model's generated C function, called through its address), the
attitude reference (19)-(21) with the body-rate reference of eq. (2), the backward difference of ω_r and
the thrust clip. :class:`~aeromanip.controllers.outer.OuterLoop` uses it where every piece is compiled and
is the plain :class:`ModelReactionForce`/:class:`AttitudeReference` pair; its Python (with
:class:`~aeromanip.controllers.lmpc.TranslationalLMPC` and
:class:`~aeromanip.controllers.attitude_reference.AttitudeReference`) is the reference
(tests/unit/test_outer_kernel.py).
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from aeromanip.controllers.attitude_reference import AttitudeReferenceResult
from aeromanip.controllers.kernels import bind, library
from aeromanip.controllers.lmpc import LMPCInfo, TranslationalLMPC
from aeromanip.controllers.qp import QPStatus
from aeromanip.scenarios.references import ScenarioReference
from aeromanip.types import Reference, State

__all__ = ["OuterStep", "StepDetails", "attitude_result", "outer_step_supported"]

_P, _I, _D = ctypes.c_void_p, ctypes.c_int, ctypes.c_double

# Where the horizon reference comes from (OUTER_REF_* of outer.c).
_REF_GIVEN, _REF_SCENARIO, _REF_TAYLOR = 0, 1, 2
# Offsets into the step's output (OUT_* of outer.c).
_U, _EULER, _OMEGA, _DOMEGA, _MF, _FBAR, _RATE, _FZ, _QP, _Z, _DU = 0, 3, 6, 9, 12, 15, 18, 21, 22, 24, 39
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


class _Workspace(ctypes.Structure):
    """``outer_ws`` of ``outer.c`` (the field order is the C struct's)."""

    _fields_ = [
        (k, _I) for k in "N n_l horizon incremental use_acc feedforward has_ar has_omega ok failures".split()
    ]
    _fields_ += [(k, _D) for k in "t dt yaw f_min f_max t_ar fz_prev t_omega f_z".split()]
    _fields_ += [
        (k, _P)
        for k in (
            "force_terms fn_in fn_out scen gain sig x ref w_dist u u_prev x_prev plan du eta eta_prev rate "
            "omega_prev out"
        ).split()
    ]
    _fields_ += [("stage_s", _D * 4)]


def outer_step_supported(lmpc: TranslationalLMPC, model: Any) -> bool:
    """Whether the compiled period can be built: the LMPC's step is compiled, the model's
    ``reaction_force_terms`` is compiled C and the controllers' library compiles.

    Parameters
    ----------
    lmpc : TranslationalLMPC
        The loop's LMPC.
    model : UAMModel
        The model the reaction-force terms come from.

    Returns
    -------
    bool
        True where :class:`OuterStep` can be built.
    """
    from aeromanip.modelling.codegen import CompiledFunction

    generated = getattr(model, "generated", None)
    if not lmpc.compiled or generated is None:
        return False
    return isinstance(generated("reaction_force_terms"), CompiledFunction) and library() is not None


def attitude_result(out: np.ndarray, ok: bool) -> AttitudeReferenceResult:
    """The attitude reference's output of a compiled step.

    Parameters
    ----------
    out : numpy.ndarray
        A copy of the step's output (``OUT_*`` of ``outer.c``); the result's arrays are views of it.
    ok : bool
        (19)-(21) had a solution.

    Returns
    -------
    AttitudeReferenceResult
        Thrust (before the clip), attitude, attitude-rate and body-rate references.
    """
    return AttitudeReferenceResult(
        f_z=float(out[_FZ]),
        euler=out[_EULER : _EULER + 3],
        euler_rate=out[_RATE : _RATE + 3],
        omega=out[_OMEGA : _OMEGA + 3],
        ok=ok,
    )


class StepDetails(Mapping):
    """A compiled step's ``LoopInfo.details``: the keys of the Python path's (``"lmpc"``,
    ``"attitude_reference"``, ``"M_f"``, ``"f_bar"``), built from the step's output only when read.

    Parameters
    ----------
    out : numpy.ndarray
        A copy of the step's output (``OUT_*`` of ``outer.c``).
    lmpc : TranslationalLMPC
        The step's LMPC (its predictions are computed from ``out`` when ``"lmpc"`` is read).
    flag : int
        DAQP's exit flag of the hard QP.
    fallback_count : int
        The LMPC's fallbacks so far.
    solve_time_s : float
        Wall time of the step, s.
    ok : bool
        (19)-(21) had a solution.
    """

    __slots__ = ("_out", "_lmpc", "_flag", "_count", "_time", "_ok")
    _KEYS = ("lmpc", "attitude_reference", "M_f", "f_bar")

    def __init__(
        self,
        out: np.ndarray,
        lmpc: TranslationalLMPC,
        flag: int,
        fallback_count: int,
        solve_time_s: float,
        ok: bool,
    ):
        self._out, self._lmpc, self._flag = out, lmpc, flag
        self._count, self._time, self._ok = fallback_count, solve_time_s, ok

    def __getitem__(self, key: str) -> Any:
        o, N = self._out, self._lmpc.N
        if key == "lmpc":
            nf = 3 * N
            pred, inputs = self._lmpc.predictions(o[_Z:_DU], o[_DU : _DU + nf], o[_DU + nf : _DU + nf + 3])
            return LMPCInfo(
                solve_time_s=self._time,
                qp_time_s=float(o[_QP]),
                status=QPStatus.from_exitflag(self._flag),
                fallback=False,
                fallback_kind="none",
                fallback_count=self._count,
                iterations=int(o[_QP + 1]),
                predicted=pred,
                inputs=inputs,
            )
        if key == "attitude_reference":
            return attitude_result(o, self._ok)
        if key == "M_f":
            return o[_MF : _MF + 3]
        if key == "f_bar":
            return o[_FBAR : _FBAR + 3]
        raise KeyError(key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._KEYS)

    def __len__(self) -> int:
        return len(self._KEYS)


class OuterStep:
    """``outer_step`` bound to one outer loop's LMPC, model and attitude-reference settings.

    Parameters
    ----------
    lmpc : TranslationalLMPC
        The loop's LMPC (compiled, :attr:`TranslationalLMPC.compiled`).
    model : UAMModel
        The model whose compiled ``reaction_force_terms`` gives M_f, f̄ of eq. (11).
    use_accelerations : bool
        Evaluate f̄ at the estimated ω̇ and q̈ (else at ω̇ = q̈ = 0).
    gain : numpy.ndarray
        (3,) K_η of the attitude error, 1/s.
    feedforward : bool
        η̇_r enters ω_r.
    f_min : float
        Lower end of the thrust range of the actuator limits, N.
    f_max : float
        Upper end of that range, N.

    Raises
    ------
    ValueError
        Where :func:`outer_step_supported` is False.

    Attributes
    ----------
    out : numpy.ndarray
        The last step's output (``OUT_*`` of ``outer.c``; rewritten by every call).
    """

    def __init__(
        self,
        lmpc: TranslationalLMPC,
        model: Any,
        *,
        use_accelerations: bool,
        gain: np.ndarray,
        feedforward: bool,
        f_min: float,
        f_max: float,
    ):
        if not outer_step_supported(lmpc, model):
            raise ValueError("lmpc, model: the compiled outer step needs a compiled LMPC and model functions")
        fn, lib = model.generated("reaction_force_terms"), library()
        n_in, n_out = fn.sizes
        n, N = (n_in - 6) // 3, lmpc.N
        lb = lmpc.buffers()
        self._fn, self._lmpc, self._n, self.N = fn, lmpc, n, N  # _fn keeps the generated library loaded
        self._sig = np.zeros(12 + 3 * n + 3 + 9)
        self._state_sig = self._sig[: 12 + 2 * n]
        self._acc_sig = self._sig[12 + 2 * n : 12 + 3 * n + 3]
        self._ref_sig = self._sig[12 + 3 * n + 3 :]
        self._ref = lb.ref
        self._buffers = b = {
            "fn_in": np.zeros(n_in),
            "fn_out": np.zeros(n_out),
            "scen": np.zeros((6, 3)),
            "gain": np.ascontiguousarray(np.broadcast_to(gain, (3,)), dtype=float),
            "sig": self._sig,
            "x": lb.x,
            "ref": lb.ref,
            "w_dist": lb.w,
            "u": lb.u,
            "u_prev": lb.u_prev,
            "x_prev": lb.x_prev,
            "plan": lb.plan,
            "du": lb.du,
            "eta": np.zeros(3),
            "eta_prev": np.zeros(3),
            "rate": np.zeros(3),
            "omega_prev": np.zeros(3),
            "out": np.zeros(_DU + 3 * N + 3),
        }
        ws = _Workspace(N=N, n_l=n, use_acc=int(use_accelerations), feedforward=int(feedforward))
        ws.dt, ws.f_min, ws.f_max = float(lmpc.dt), float(f_min), float(f_max)
        ws.force_terms = fn.address
        bind(ws, b)
        self._ws = ws
        self._scen = b["scen"]
        self.out = b["out"]
        self._use_acc = bool(use_accelerations)
        self._offsets = lmpc.dt * np.arange(1, N + 1)
        self._preview: ScenarioReference | None = None
        self._args = (ctypes.addressof(ws), lb.workspace, lb.qp)
        self._step_c, self._finish_c = lib.outer_step, lib.outer_finish
        self._ws_ref = self._args[0]
        self.reset()

    def reset(self) -> None:
        """Forget the previous attitude reference and ω_r (the LMPC resets itself)."""
        ws = self._ws
        ws.has_ar = ws.has_omega = ws.failures = 0
        self._buffers["rate"][:] = 0.0

    @property
    def ok(self) -> bool:
        """Whether (19)-(21) had a solution in the last step."""
        return bool(self._ws.ok)

    @property
    def stage_s(self) -> tuple[float, float, float, float]:
        """Wall time of the last step's stages inside the compiled call, s: the LMPC's numbers (horizon
        reference, QP data, bookkeeping), DAQP's update and solve, the reaction-force terms, the attitude
        reference (with ω_r's difference and the clip). Where the LMPC fell back, the first two are the
        hard QP's only."""
        return tuple(self._ws.stage_s)

    @property
    def f_z(self) -> float:
        """The last step's thrust command, clipped to the thrust range, N."""
        return self._ws.f_z

    def __call__(
        self,
        t: float,
        state: State,
        ref: Reference,
        domega: np.ndarray | None,
        ddq: np.ndarray | None,
        preview: Any,
    ) -> int:
        """One outer period up to the command; what is left is the LMPC's fallbacks (see Returns).

        Parameters
        ----------
        t : float
            Time, s.
        state : State
            The measured state.
        ref : Reference
            The reference at ``t`` (its yaw; its position, velocity and acceleration without a preview).
        domega : numpy.ndarray or None
            (3,) body angular acceleration estimate, rad/s² (read with ``use_accelerations``); None: 0.
        ddq : numpy.ndarray or None
            (n_l,) joint acceleration estimate, rad/s² (likewise); None: 0.
        preview : ReferencePreview or None
            The reference over the horizon: a :class:`ScenarioReference` is evaluated in C from its
            parameters, another preview by its ``translational``; None: the Taylor expansion of ``ref``.

        Returns
        -------
        int
            DAQP's exit flag of the LMPC's hard QP: 1 or 2, the step is complete (:attr:`out`); anything
            else, the LMPC's fallbacks are the caller's (:meth:`TranslationalLMPC.unsolved`), then
            :meth:`finish`.
        """
        ws = self._ws
        s = state
        np.concatenate((s.pos, s.vel, s.euler, s.omega, s.q, s.dq), out=self._state_sig)
        if self._use_acc:
            a = self._acc_sig
            n = self._n
            a[:n] = 0.0 if ddq is None else ddq
            a[n:] = _ZERO3 if domega is None else domega
        if preview is None:
            np.concatenate((ref.pos, ref.vel, ref.acc), out=self._ref_sig)
            ws.horizon = _REF_TAYLOR
        elif type(preview) is ScenarioReference:
            if preview is not self._preview:  # a scenario's parameters, read once per reference object
                p = self._scen
                p[0], p[1], p[2], p[3], p[4], p[5] = (
                    preview.A,
                    preview.w,
                    preview.phi,
                    preview.c,
                    preview.t0,
                    preview.v,
                )
                self._preview = preview
            ws.horizon = _REF_SCENARIO
        else:
            self._ref[:] = preview.translational(t + self._offsets)
            ws.horizon = _REF_GIVEN
        ws.t = t
        ws.yaw = ref.yaw
        ws.incremental = self._lmpc.incremental(t)
        return self._step_c(*self._args)

    def finish(self) -> None:
        """The period after the LMPC's fallbacks wrote its force: reaction terms, attitude reference, ω_r's
        difference, the thrust (into :attr:`out`)."""
        self._finish_c(self._ws_ref)
