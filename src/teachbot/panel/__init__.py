"""The control panel in the browser (``teachbot panel``): watch the robot, stop it, jog it, record
demonstrations, capture the goal image, teach or train, run the trained policy and label the
rover's situations, with no code. See docs/guides/panel.md.

Modules: :mod:`~teachbot.panel.security` (the per-launch key, Origin/Host checks, confined file
access), :mod:`~teachbot.panel.robot` (watch, hold-to-move jog, software stop),
:mod:`~teachbot.panel.camera`, :mod:`~teachbot.panel.recorder` (the files ``teachbot record``
writes), :mod:`~teachbot.panel.jobs` (teach/train/deploy as child processes),
:mod:`~teachbot.panel.annotate` (the annotation file of ``teachbot annotate``),
:mod:`~teachbot.panel.app` (the FastAPI app); the page itself is ``static/`` (plain HTML, CSS and
JavaScript shipped in the package: nothing is fetched from elsewhere).
"""
