"""Running scenarios: preparing the master, executing (co-simulated or in-process), metrics, figures."""
