"""verify: replay solved plans in MuJoCo.

Layout: :mod:`.mujoco_model` (MuJoCo models of designs), :mod:`.plan`
(planned motions read from a result), :mod:`.controllers` (feed-forward +
feedback laws), :mod:`.simulate` (the step loop) and :mod:`.probes` (its
recorders and fall checks), :mod:`.arm_simulation` and
:mod:`.legged_simulation` (fixed-base and legged set-ups), :mod:`.metrics`,
:mod:`.thresholds`, :mod:`.render`, and :mod:`.report`
(:func:`~codesign_nlp.verify.report.verify_result`, ``verify.json``).
"""
