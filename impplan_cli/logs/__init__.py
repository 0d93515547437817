"""Log containers and formats: :func:`.reader.open_log` for MCAP files, ROS 1 bags and ROS 2
bags, format detection (:mod:`.formats`), type stores (:mod:`.typestores`,
:mod:`.standard_types`), the writers (:mod:`.writers`, :mod:`.fastwrite`), and the byte-level
fast path per container (:mod:`.fast`); the reading of logs that are not whole
(:mod:`.recover`).

The lowest folder of the reading and writing layer. May import: :mod:`impplan_cli.core` and
the shared modules (:mod:`impplan_cli.errors`, :mod:`impplan_cli.naming`,
:mod:`impplan_cli.outputs`); nothing of files, signals, report, api, cli.
"""
