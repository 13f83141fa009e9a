"""``python -m bench``: the Hydra app in bench/app.py (jobs pickle by reference to bench.job.job)."""
from bench.app import main
main()
