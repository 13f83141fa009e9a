# @package _global_
# MLflow tracking (optional extra: pip install -e ".[mlflow]"; bench/mlflow.py):
#   python -m bench solver=ipopt,sqp hydra/callbacks=mlflow
#   python -m bench solver=ipopt,sqp hydra/callbacks=mlflow mlflow.tracking_uri=http://HOST:5000
#   mlflow ui --backend-store-uri sqlite:///results/mlflow.db
# Each job is an MLflow run (params: the resolved config; metrics: result.json's figures
# and per-step histories; artifacts: the job's files), the sweep its parent run.
# It runs where the jobs run, so it works under hydra/launcher=joblib as well.
mlflow:
  tracking_uri: null       # null: $MLFLOW_TRACKING_URI, else sqlite:///results/mlflow.db (artifacts in results/mlartifacts)
  experiment_name: null    # null: the bench experiment's name (+experiment=NAME), else "bench"

hydra:
  callbacks:
    mlflow:
      _target_: bench.mlflow.MLflowCallback
      tracking_uri: ${mlflow.tracking_uri}
      experiment_name: ${mlflow.experiment_name}
