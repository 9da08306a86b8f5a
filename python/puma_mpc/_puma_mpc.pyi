"""Type stubs of the extension module puma_mpc._puma_mpc (python/src/)."""

from __future__ import annotations

import os
from typing import Any, Mapping, Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str

PathLike = Union[str, os.PathLike[str]]
#: A configuration: a TOML file (as ``--config``), a dict of the same
#: schema (src/config/schema.rs; None values take the default), or None for
#: the documented defaults.
ConfigArg = Union[PathLike, Mapping[str, Any], None]
#: A reference: a CSV file (as ``--ref``); a dict of columns keyed by the
#: CSV's column names; an ``(array, names)`` pair (array of shape
#: (rows, len(names))); or a table with ``.columns`` and ``.to_numpy()``.
#: Either form of a reference CSV: setpoints ``t,q1..q6`` or a trajectory
#: ``t,q1..q6,qd1..qd6,qdd1..qdd6``.
RefArg = Union[
    PathLike,
    Mapping[str, ArrayLike],
    Tuple[ArrayLike, Sequence[str]],
    Any,
    None,
]
Flag = Union[bool, str]
Floats = NDArray[np.float64]

def simulate(config: ConfigArg = None, ref: RefArg = None) -> Run:
    """Runs the closed loop as ``puma-mpc simulate --config CONFIG --ref REF``
    does (same configuration resolution, same engine: the same numbers bit
    for bit, wall-clock times aside), keeping the run in memory. Relative
    paths (also the configuration's ``reference.file``, default
    ``data/steps.csv``) are taken from the working directory. Releases the
    GIL while it runs; Ctrl-C stops it with KeyboardInterrupt.

    Raises ValueError with the CLI's one-line message for a bad
    configuration or reference, and for a run whose record would not fit in
    memory (the CLI streams long runs to disk instead)."""

class Run:
    """A finished simulation."""

    @property
    def trajectory(self) -> dict[str, NDArray[Any]]:
        """``trajectory.csv`` as arrays keyed by its column names: ``t``,
        ``qref1..6``, ``q1..6``, ``e1..6``, ``u1..6``, ``tau1..6``, ``qp_us``
        (float64), ``qp_iters``, ``qp_active`` (int64), ``qp_status`` (str).
        The same dict on every access."""
    @property
    def summary(self) -> dict[str, Any]:
        """``summary.json`` as a dict, its ``config`` entry included
        (infinite values are None, as JSON has no infinity)."""
    @property
    def config(self) -> dict[str, Any]:
        """The effective configuration as a dict (``config.toml`` as
        ``tomllib`` reads it); ``simulate(config=run.config)`` runs it
        again."""
    @property
    def reference(self) -> dict[str, Floats]:
        """The reference at each sample, as the controller saw it: ``t``,
        ``q1..6``, ``qd1..6``, ``qdd1..6`` (the columns of a trajectory
        reference; pass it back as ``ref=``, or drive a Controller with
        it)."""
    @property
    def velocities(self) -> dict[str, Floats]:
        """The plant's true joint velocities at each sample, what the
        perfect-state estimator measures: ``t``, ``qd1..n``
        (trajectory.csv has no column for them); pass row k as
        ``Controller.step(..., qd=...)`` to replay a perfect-state run."""
    @property
    def samples(self) -> int:
        """Samples run."""
    @property
    def diverged_at(self) -> float | None:
        """When [s] the run was stopped because the loop lost the arm."""
    @property
    def saturated_samples(self) -> int:
        """Samples on which the saturation clipped a torque."""
    def save(self, dir: PathLike, force: bool = False) -> str:
        """Writes the run directory as ``puma-mpc simulate --out DIR`` does
        (trajectory.csv, summary.json, config.toml, tracking.png,
        tracking.svg, errors.png, effort.png), atomically; an existing
        directory is replaced only with ``force=True`` (else ValueError).
        Returns the directory."""

class Robot:
    """An arm's dynamics and kinematics (SI units, rad, joint-side
    torques). Each method takes arrays of shape (n,) for one state or
    (k, n) for k states (a single row is used for every row of the other
    arguments) and returns one result per row. Batches of 32 rows and more
    release the GIL; from 2048 rows they are spread over the cores."""

    def __init__(self, model: PathLike | None = "puma560", tip: str | None = None) -> None:
        """``model``: ``"puma560"`` (built in) or a URDF file; ``tip``: with
        a URDF, the link that ends the chain. As the CLI's ``--robot`` and
        ``--tip``."""
    @property
    def n(self) -> int:
        """Joints."""
    @property
    def name(self) -> str:
        """``puma560`` or the URDF's robot name."""
    @property
    def limits(self) -> Floats:
        """Joint position limits, shape (n, 2)."""
    def rne(
        self,
        q: ArrayLike,
        qd: ArrayLike,
        qdd: ArrayLike,
        *,
        friction: str | None = "full",
        armature: Flag | None = True,
        gravity: Flag | None = True,
    ) -> Floats:
        """Inverse dynamics τ(q, q̇, q̈) [N·m], shape (n,) or (k, n).
        ``friction``: ``"full"``, ``"viscous"`` or ``"none"``;
        ``armature``/``gravity``: True/False or ``"on"``/``"off"`` (the
        ``dynamics`` subcommand's flags)."""
    def inertia(self, q: ArrayLike, *, armature: Flag | None = True) -> Floats:
        """M(q), shape (n, n) or (k, n, n)."""
    def gravity(self, q: ArrayLike) -> Floats:
        """g(q) [N·m], shape (n,) or (k, n)."""
    def forward_dynamics(
        self,
        q: ArrayLike,
        qd: ArrayLike,
        tau: ArrayLike,
        *,
        friction: str | None = "full",
        armature: Flag | None = True,
        gravity: Flag | None = True,
    ) -> Floats:
        """q̈(q, q̇, τ) [rad/s²], shape (n,) or (k, n)."""
    def fkine(self, q: ArrayLike) -> Floats:
        """The tip's homogeneous pose, shape (4, 4) or (k, 4, 4)."""

class Controller:
    """The controller of a configuration (estimator, outer loop, computed
    torque), one sample at a time: the ControlLoop that simulate drives."""

    def __init__(self, config: ConfigArg = None) -> None: ...
    def step(
        self,
        q: ArrayLike,
        qref: ArrayLike,
        qdref: ArrayLike,
        qddref: ArrayLike,
        qd: ArrayLike | None = None,
        *,
        preview: ArrayLike | None = None,
    ) -> Floats:
        """One sample from the measured angles ``q``, the reference at this
        sample and (perfect-state estimator only) the measured velocities
        ``qd``, each of shape (n,); returns τ [N·m] (before the plant's
        saturation). ``preview``, shape (k, 3n), is the reference after this
        sample (row i at sample k+1+i; columns q1..qn, qd1..qdn,
        qdd1..qddn), which an MPC with torque limits bounds its torque
        along: give it the next ``lookahead`` rows, as simulate does, to
        reproduce a torque-aware run (fewer rows hold the last; none holds
        this sample's reference). Keeps the GIL (a step takes microseconds,
        about what releasing it would cost)."""
    @property
    def record(self) -> dict[str, Any] | None:
        """The last sample: ``u``, ``tau``, ``qp_status`` (None without a
        QP), ``qp_iters``, ``qp_active``, ``qp_active_rows``,
        ``qp_multipliers``, ``qp_us``, ``step_us``, ``fallback``, ``slack``,
        ``torque_active``; None before the first step."""
    def reset(self) -> None:
        """Back to the state after construction."""
    @property
    def lookahead(self) -> int:
        """Rows of ``step``'s ``preview`` this controller reads: m − 1 + d
        for an MPC with torque limits and an input delay of d samples
        (``controller.input_delay``, 0 by default), d for an MPC without
        torque limits, 0 otherwise."""
    @property
    def h(self) -> float:
        """The sample period [s]."""
    @property
    def n(self) -> int:
        """Joints."""
    @property
    def config(self) -> dict[str, Any]:
        """The effective configuration."""

class QpInfo:
    """What one solve reported; also readable as ``info["status"]``."""

    @property
    def status(self) -> str:
        """``optimal``, ``infeasible``, ``iteration_limit`` or ``numerical``."""
    @property
    def iterations(self) -> int: ...
    @property
    def active(self) -> NDArray[np.int64]:
        """The active rows of A, ascending."""
    @property
    def multipliers(self) -> Floats:
        """λ ≥ 0 of the active rows: ``Px + q + Σ λ_r A_rᵀ = 0``."""
    @property
    def solve_time(self) -> float:
        """The solve's wall time [s]."""
    def __getitem__(self, key: str) -> Any: ...
    def keys(self) -> list[str]: ...
    def as_dict(self) -> dict[str, Any]: ...

class QpSolver:
    """The dense dual active-set solver (Goldfarb–Idnani family) on
    ``min ½xᵀPx + qᵀx s.t. Ax ≤ b``, P symmetric positive definite, set up
    once for P and A."""

    def __init__(
        self,
        P: ArrayLike,
        A: ArrayLike,
        groups: Sequence[Sequence[int]] | None = None,
        *,
        max_iterations: int | None = None,
        primal_tol: float = 1e-9,
        dependency_tol: float = 1e-10,
        split: bool = True,
        refresh_interval: int = 100_000,
    ) -> None:
        """``groups``: a partition of A's rows (the Rust API's row groups;
        rows of one group stay in one independent part); default one group
        of all rows. ``max_iterations``: None sizes it from the problem,
        max(1000, 2·(rows + n)); a solve that reaches it has status
        ``iteration_limit``. P must be symmetric positive definite: a
        singular positive semidefinite P is refused (ValueError)."""
    def solve(self, q: ArrayLike, b: ArrayLike, *, warm_start: bool = True) -> Tuple[Floats, QpInfo]:
        """Solves for ``q`` (n,) and ``b`` (rows,; +inf for no bound),
        starting from the last optimal solve's active set. Releases the GIL
        for problems of n·(n + rows) ≥ 2**20 entries (smaller ones solve in
        microseconds, about what releasing it costs). One QpSolver is not
        shared between threads: a call while another thread's solve runs
        raises RuntimeError; use one QpSolver per thread."""
    def reset(self) -> None:
        """The next solve starts cold."""
    @property
    def n_var(self) -> int: ...
    @property
    def n_rows(self) -> int: ...
    @property
    def n_parts(self) -> int: ...

def solve_qp(
    P: ArrayLike,
    q: ArrayLike,
    G: ArrayLike | None = None,
    h: ArrayLike | None = None,
    A: ArrayLike | None = None,
    b: ArrayLike | None = None,
    lb: ArrayLike | None = None,
    ub: ArrayLike | None = None,
    *,
    max_iterations: int | None = None,
) -> Floats | None:
    """``min ½xᵀPx + qᵀx s.t. Gx ≤ h, Ax = b, lb ≤ x ≤ ub`` in the argument
    convention of ``qpsolvers.solve_qp`` (matrices dense or with
    ``toarray()``); x, or None when the problem is infeasible. +inf in h or
    ub and −inf in lb bind nothing; −inf in h or ub and +inf in lb are
    bounds no point meets, so None. ``max_iterations``: None sizes it from
    the problem, max(1000, 2·(rows + n)); reaching it raises RuntimeError
    (it is not infeasibility), as does a numerical failure. P must be
    symmetric positive definite: a singular positive semidefinite P, which
    some qpsolvers back ends accept, raises ValueError."""

def _rust_controller_loop(
    config: ConfigArg, q: ArrayLike, qref: ArrayLike, qdref: ArrayLike, qddref: ArrayLike, repeats: int
) -> list[float]: ...
def _rust_qp_replay(
    P: ArrayLike, A: ArrayLike, groups: Sequence[Sequence[int]] | None, q: ArrayLike, b: ArrayLike, passes: int
) -> Tuple[list[float], list[str]]: ...
