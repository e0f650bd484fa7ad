"""The value-function approximators HEDGER is compared with (Smart 2002, section 7.1)."""

from learner.baselines.cmac import Cmac, CmacParams
from learner.baselines.lwa import LocallyWeightedAverage, LwaParams
from learner.baselines.tabular import TabularParams, TabularQ

__all__ = [
    "Cmac",
    "CmacParams",
    "LocallyWeightedAverage",
    "LwaParams",
    "TabularParams",
    "TabularQ",
]
