"""The names every schedule file uses: formats, series, topics and the format tag.

The layouts themselves are described in :mod:`impplan_cli.files.schedule_write`.
"""

from __future__ import annotations

FORMATS = ("json", "csv", "npz", "mcap")
"""The suffixes :func:`~impplan_cli.files.schedule_write.write_schedule` writes."""

REQUIRED = ("m", "b", "d", "k")
"""The per-axis series every schedule has."""

OPTIONAL = ("d_total", "mdot", "limit", "feasible", "peak")
"""The per-axis series a planned schedule adds (a hand-written one may leave them out)."""

GAINS_TOPIC = "/impedance/gains"
BOUNDS_TOPIC = "/impedance/bounds"
INERTIA_TOPIC = "/impedance/planned_inertia"
STATE_TOPIC = "/impplan/schedule"
MATRIX_GAINS_TOPIC = "/impedance/gains_matrix"
MATRIX_INERTIA_TOPIC = "/impedance/planned_inertia_matrix"
MATRIX_LAYOUT = "K then D, each 6x6 row-major, rows and columns x y z roll pitch yaw"
"""The ``matrix_layout`` metadata of a coupled schedule MCAP (its gains-matrix topic)."""
FORMAT_TAG = "impplan-schedule/1"
