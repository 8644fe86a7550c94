"""The experiment manager behind train.py, and the hyperparameter search over it."""
