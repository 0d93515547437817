"""Files that are not logs: gain schedules written and read (:mod:`.schedule_write`,
:mod:`.schedule_read`), the planner's inputs (:mod:`.plan_inputs`), trials tables
(:mod:`.trials_table`), scenario configs (:mod:`.scenario_config`) and the strict YAML/JSON
loaders (:mod:`.textfile`). Outputs are written through :mod:`impplan_cli.outputs`.

May import: :mod:`impplan_cli.logs` (a schedule written as MCAP is a log),
:mod:`impplan_cli.core` and the shared modules; nothing of signals, report, api, cli.
"""
