"""The protocol's scenario sets: ``VALIDATION`` chooses a run's checkpoint, ``TEST`` reports it.

- Validation: 55 and 85 m/s, dry, wet and a sudden change, random track profiles (seeds 10 000+).
- Test: 50, 60, 70, 80 and 90 m/s, dry, wet and a sudden change, random track profiles (seeds 20 000+),
  on the MEM track of HSBrake-v0.

Training draws its scenarios from the envs' own random streams, which never take these seeds, so the
profiles and wet-rail starts of both sets are unseen.
"""

from __future__ import annotations

__all__ = ["ENV_ID", "VALIDATION", "TEST"]

ENV_ID = "HSBrake-v0"
VALIDATION = [{"initial_speed_mps": v, "rail": r, "seed": 10_000 + k}
              for k, (v, r) in enumerate((v, r) for v in (55.0, 85.0) for r in ("dry", "wet", "change"))]
TEST = [{"initial_speed_mps": v, "rail": r, "seed": 20_000 + k}
        for k, (v, r) in enumerate((v, r) for v in (50.0, 60.0, 70.0, 80.0, 90.0) for r in ("dry", "wet", "change"))]
