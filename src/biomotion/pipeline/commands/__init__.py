"""The sub-commands of ``biomotion``: one module each, with ``NAME``, ``add_parser(sub)`` and ``main(args)``."""

from . import batch, combine, corrupt, detect, eval, eval_detect, experiment, label, plot_views, project, run, synth, train

__all__ = ["COMMANDS"]

#: In the order ``biomotion --help`` lists them.
COMMANDS = (run, batch, synth, detect, label, eval, train, combine, project, corrupt, eval_detect, plot_views,
            experiment)
