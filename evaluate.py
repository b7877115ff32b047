"""Evaluate controllers of the biomimetic eye on fixed saccade sets, score them with the analysis
suite and print the paper's tables beside the paper's own numbers.

    python evaluate.py --help       # the flags; the program is eye_gym.cli.evaluate
    python evaluate.py seeds --help # several training runs pooled (eye_gym.cli.seeds)

To score a policy of your own from Python: ``eye_gym.evaluation.score`` (README).
"""

import os
import signal
import sys

if __name__ == "__main__":  # a stop signal during the imports below (2-3 s), before main()
    def _stopped_early(signum: int, frame) -> None:  # takes over: nothing is written yet
        print(f"evaluate.py: stopped by {signal.Signals(signum).name}; nothing was written",
              file=sys.stderr)
        raise SystemExit(128 + signum)

    for _s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_s, _stopped_early)
elif __name__ == "__mp_main__":  # a --jobs worker importing this script: Ctrl-C is for the
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # main process (eye_gym.cli.workers)

# One BLAS / OpenMP thread per process unless the user sets them, before numpy is imported (the
# --jobs workers inherit it): per-process thread pools on these small problems only contend.
# Measured on 2 cores: the main job took 246 s with the default thread pools, 60 s with one.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from eye_gym.cli.evaluate import main  # noqa: E402

if __name__ == "__main__":
    from eye_gym.cli.stop import exit_with

    exit_with(main())
