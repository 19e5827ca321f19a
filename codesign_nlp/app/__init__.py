"""The applications: :mod:`.pipeline` (load -> transcribe -> solve -> write, with observers),
:mod:`.cli` (the ``codesign`` command), :mod:`.comparison`, :mod:`.reproduce`, :mod:`.figures`."""
