"""What the shipped recipes use on the stable-baselines3 side: features, action parametrisations, the VecEnv adapter over the native vector env, the recipe as SB3 objects, and loading a run."""
