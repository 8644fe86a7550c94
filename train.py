"""Train a PPO or SAC agent on an HSBrake environment (the command line of agents.training.experiment).

    python train.py --algo ppo --env HSBrake-v0 --timesteps 300000 --seed 0 --out runs/ppo-hsbrake
    python train.py --algo learned --env HSBrake-v0 --timesteps 100000 --seeds 0 1 2 --out runs/learned

``python train.py --help`` lists every option; the run folder is described there.
"""

import sys

from agents.training.experiment import main

if __name__ == "__main__":
    sys.exit(main())
