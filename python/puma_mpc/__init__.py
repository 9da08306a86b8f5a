"""puma_mpc: predictive computed-torque control of a PUMA 560 from Python.

The simulator, the controller, the dynamics and the QP solver of the Rust
crate `puma-mpc`, on NumPy arrays:

- :func:`simulate` runs the closed loop as ``puma-mpc simulate`` does and
  returns a :class:`Run` (``trajectory``, ``summary``, ``config``,
  ``save(dir)``).
- :class:`Controller` is one sample of the controller (``step``).
- :class:`Robot` holds the arm's dynamics and kinematics (``rne``,
  ``inertia``, ``gravity``, ``forward_dynamics``, ``fkine``), row by row.
- :class:`QpSolver` is the dense dual active-set QP solver, warm-started
  call to call; :func:`solve_qp` solves one QP in the argument convention
  of the ``qpsolvers`` package.

Bad input raises :class:`ValueError` with the CLI's one-line message.
Long calls release the GIL.
"""

from ._puma_mpc import (
    Controller,
    QpInfo,
    QpSolver,
    Robot,
    Run,
    __version__,
    simulate,
    solve_qp,
)

__all__ = [
    "Controller",
    "QpInfo",
    "QpSolver",
    "Robot",
    "Run",
    "__version__",
    "simulate",
    "solve_qp",
]
