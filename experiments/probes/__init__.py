"""One-off measurements behind the recipes' design; each docstring says what it found and the command that reruns it."""
