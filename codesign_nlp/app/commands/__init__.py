"""The ``codesign`` subcommands, one module each (``add_arguments(parser)``, ``run(args) -> exit code``).

:mod:`codesign_nlp.app.cli` loads only the module of the command chosen on the
command line (its registry names them), so that ``codesign solve`` does not
import MuJoCo, Dask or the reproduction's machinery. :mod:`.arguments` holds
what the commands share: exit codes, argument types, the output flags.
"""
