"""``cocarry soak``: the whole demo, unattended, with random and bad input, checked at the end.

A soak starts the demo (session, real-time runner, viser server and UI) on a free loopback
port, records it with rerun (one ``.rrd`` file per ``rotate_minutes``) and drives it like a
crowd at a booth: random gizmo drags with some bad values, random events (switches,
parameters, a quarter of them invalid, resets, tare, pause, speed), websocket clients that
come and go, sometimes mid-drag. After a warm-up (the memory baseline) it reads every control
step, the notices and the process figures each second; at the end it checks: no exception, no
non-finite state, bounded memory growth, every recording loads, the control loop alive, every
listening socket on loopback.

Modules: :mod:`.command` (the ``Soak`` command and the run's phases), :mod:`.gestures` (the
drags), :mod:`.events` (the random events), :mod:`.clients` (the websocket clients),
:mod:`.monitor` (the per-second checks), :mod:`.recordings` (rotation and loading the files),
:mod:`.process` (RSS, listening sockets), :mod:`.report` (figures and pass/fail checks).
"""
