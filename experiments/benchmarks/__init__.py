"""The benchmarks behind `python -m experiments.bench <subcommand>`; each writes JSON under results/bench/ naming the device."""
