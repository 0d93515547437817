"""One library function per command, callable from notebooks and scripts.

Each module wires the readers (:mod:`impplan_cli.signals`, :mod:`impplan_cli.files`) to the math
(:mod:`impplan_cli.core`) and returns a small result object; the command line
only renders it:

=================  ==================================================
command            function
=================  ==================================================
``inspect``        :func:`impplan_cli.api.inspect.inspect_log`
``errors``         :func:`impplan_cli.api.errors.compute_errors`
``identify``       :func:`impplan_cli.api.identify.identify`
``plan``           :func:`impplan_cli.api.plan.plan`
``replay``         :func:`impplan_cli.api.replay.replay_log`
``simulate``       :func:`impplan_cli.api.simulate.simulate`
``check``          :func:`impplan_cli.api.check.check`
=================  ==================================================

Bad input raises a subclass of :class:`impplan_cli.errors.ImpplanError` (``LogError``,
``SignalError``, ``ConfigError``, ``InputError``, ``OutputExistsError``); its ``message`` is
the one line the command line prints.
"""
