"""The transcription of a problem into one NLP for every robot.

:mod:`.base` (the NLP protocol solvers see; scenarios and chains),
:mod:`.scenarios` (problem -> scenarios), :mod:`.robot` (:class:`~.robot.CodesignNLP`),
its components :mod:`.contacts`, :mod:`.trunk`, :mod:`.tracking`, the CasADi
externals :mod:`.callbacks`, and :mod:`.options` (transcription options).
"""
