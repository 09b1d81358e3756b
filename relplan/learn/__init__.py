"""Learning: training data, the thesis's relational features, ridge regression, ridge heuristics.

The pipeline, one module per stage::

    dataset   JSONL records of visited states (pydantic schema, validated reading, atomic writing)
    collect   run the mc planner and record every state it visits
    features  fact list / action list and the F, FF2, FA, FF2A sparse design matrices
    ridge     ridge regression (primal / dual / iterative), k-fold CV over λ, χ
    train     dataset -> features -> ridge -> model in one call
    model     MODEL.npz + MODEL.json files
    heuristic the ridge-* heuristics for the planners, and their registry factory
    cache     the out-of-the-box default model in the user cache
"""

from relplan.learn.dataset import (
    ActionRecord,
    Dataset,
    DatasetWriter,
    StateRecord,
    read_dataset,
    write_dataset,
)
from relplan.learn.errors import LearnError
from relplan.learn.features import FeatureKind, FeatureSpace
from relplan.learn.model import RidgeModel, load_model, save_model
from relplan.learn.ridge import DEFAULT_LAMBDAS, Ridge, chi, cross_validate, fit_ridge
from relplan.learn.train import fit_model

__all__ = [
    "DEFAULT_LAMBDAS",
    "ActionRecord",
    "Dataset",
    "DatasetWriter",
    "FeatureKind",
    "FeatureSpace",
    "LearnError",
    "Ridge",
    "RidgeModel",
    "StateRecord",
    "chi",
    "cross_validate",
    "fit_model",
    "fit_ridge",
    "load_model",
    "read_dataset",
    "save_model",
    "write_dataset",
]
