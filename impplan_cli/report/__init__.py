"""Results to tables, figures and HTML: the figures of ``errors``, ``identify``, ``plan`` and
``replay``, the self-contained replay report, and strict JSON.

Figures are drawn on :class:`matplotlib.figure.Figure`, never through pyplot (:mod:`.figure`).
The replay's figures are worked out without matplotlib (:mod:`.replay_figure_data`), drawn by
:mod:`.replay_figures`, and for ``replay -o`` by forked processes beside the replay
(:mod:`.figure_worker`).
May import: :mod:`impplan_cli.signals`, :mod:`impplan_cli.logs`, :mod:`impplan_cli.files`,
:mod:`impplan_cli.core` and the shared modules; the commands' result types of
:mod:`impplan_cli.api` in annotations only; nothing of cli.
"""
