"""``cocarry bench``: what the physics, the QP, the control laws and the whole loop cost here.

One run, in one process (so ratios compare like with like on a shared machine), by module:
:mod:`.control` (per-step costs per object preset: ``mj_step``, bare QP, whole-body
controller, ACI update, the full ``Session.step`` and two mink peers), :mod:`.physics`
(``mj_step`` by rope segment count, headless real-time factors, switch latency),
:mod:`.render` (viser render cost with 0, 1 and 3 websocket clients from :mod:`.clients`),
:mod:`.telemetry` (rerun cost per simulated second), :mod:`.interactive` (the demo as a user
runs it, in one world and in twin mode), :mod:`.report` (ratios, targets, the table),
:mod:`.run` (every section, the JSON keys), :mod:`.command` (the ``Bench`` tyro command).
"""
