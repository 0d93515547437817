"""Signals from logs: profiles that map signals to topics (:mod:`.profile`), extraction into
arrays (:mod:`.extract`, with the fast path :mod:`.fastpath`), tf chains (:mod:`.tf_chain`),
value checks (:mod:`.screen`), clocks (:mod:`.clock`), alignment on one time base
(:mod:`.align`), loading a log's tracking errors for the commands (:mod:`.load`), and errors that
tell which logs read were not whole (:mod:`.not_whole`).

May import: :mod:`impplan_cli.logs`, :mod:`impplan_cli.files`, :mod:`impplan_cli.core`,
:mod:`impplan_cli.naming`, :mod:`impplan_cli.errors`; nothing of report, api, cli.
"""
