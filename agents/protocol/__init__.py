"""The reporting protocol: suites, one evaluation for every agent, validation and test of a run, the aggregate (rliable) and the acceptance checks."""
