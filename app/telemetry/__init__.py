"""Rerun telemetry of a session: live streaming, ``.rrd`` recordings, the served web viewer.

``stream`` (the :class:`Telemetry` class) on top of: ``params`` (parameters, errors, stats),
``blueprint`` (entity paths, default layout), ``columns`` (Arrow columns, scalar layout),
``kinematics`` (3D frames), ``scene`` (static content), ``events`` (the event log),
``outputs`` (one rerun stream per output), ``recordings`` (file names, free space, the file
sink), ``filewriter`` (the child process that writes a ``.rrd`` and reports a full disk),
``viewer`` (loopback web viewer subprocess), ``live`` (the live output), ``twin`` (a twin
world under ``/twin``), ``journal_file`` (the command journal in a file), ``labels`` (per-step
labels, e.g. a trial's intervals); beside it ``signals`` (flush on Ctrl-C/SIGTERM),
``cost`` (CPU next to the control loop) and ``__main__`` (``python -m cocarry.app.telemetry``).
"""
