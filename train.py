"""Train the RL agents of eye_gym with rl-baselines3-zoo, and regenerate the NARX model.

    python train.py --help          # the flags (the zoo's, plus --n-envs, --vec-env batched)
    python train.py ship | bc | curves | narx | zoo ...

The program is :mod:`eye_gym.cli.train`; the trainer, rl-baselines3-zoo's ExperimentManager
subclassed through its public methods, is :mod:`eye_gym.agents.rl.zoo` (docs/rl.md).
"""

import os
import signal
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")  # shared CPUs; set before torch is imported

if __name__ == "__main__":  # a stop signal during the imports below (~1 s), before main()
    def _stopped_early(signum: int, frame) -> None:  # takes over: nothing is written yet
        print(f"train.py: stopped by {signal.Signals(signum).name}; nothing was written",
              file=sys.stderr)
        raise SystemExit(128 + signum)

    for _s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_s, _stopped_early)

from eye_gym.cli.train import main  # noqa: E402

if __name__ == "__main__":
    main()
