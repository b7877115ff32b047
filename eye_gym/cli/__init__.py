"""The command lines of eye_gym. ``train.py`` and ``evaluate.py`` at the repository root are thin
entries (parse, call) over these modules:

=========================  ======================================================================
module                     what it holds
=========================  ======================================================================
:mod:`.train`              ``train.py``: argument checks, training through the zoo
                           (:mod:`eye_gym.agents.rl.zoo`), ``ship``, ``bc``, ``curves``,
                           ``narx``, ``zoo``
:mod:`.evaluate`           ``evaluate.py``: policies, sets, reuse, scoring, the report
:mod:`.seeds`              ``evaluate.py seeds``: several training runs (seeds) pooled
:mod:`.args`               what the argument checks share: the one ``--env-kwargs`` parser
                           (:func:`~eye_gym.cli.args.parse_kwargs`), the usage error
:mod:`.output`             ``evaluate.py``'s output folder: one whole run, swapped in atomically
:mod:`.workers`            ``evaluate.py --jobs``: the worker pool
:mod:`.stop`               stop signals (Ctrl-C, SIGTERM, SIGHUP): keep what finished, one line,
                           exit 128 + the signal number
=========================  ======================================================================

No library module imports these (they sit above the controllers and the analysis); the output
path checks they share with the library are :mod:`eye_gym.files`.
"""

from eye_gym.cli.stop import Stopped, StopSignals, signals_deferred
from eye_gym.cli.workers import worker_init
from eye_gym.files import check_dangling, dangling_link, writable_folder

__all__ = ["StopSignals", "Stopped", "check_dangling", "dangling_link", "signals_deferred",
           "worker_init", "writable_folder"]
