"""Registry of the ``jaql bench`` commands: each reproduces a figure or table of Smart 2002."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Bench:
    """One ``jaql bench NAME`` command.

    add_arguments: adds the bench's own options to its sub-parser.
    run: takes the parsed arguments, prints a table, returns the figures written by ``--json``.
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], dict]


def all_benches() -> list[Bench]:
    """Every bench, in the order ``jaql bench --help`` lists them."""
    from learner.experiments import (
        ablation,
        compare,
        fixed_policies,
        homing_random,
        line_car,
        line_car_store,
        mountain_car,
        mountain_car_regret,
        mountain_car_store,
        mountain_car_tabular,
        obstacle_values,
        optimal,
        robot_tasks,
        robot_worlds,
        speed,
    )

    return [
        *fixed_policies.BENCHES,
        *optimal.BENCHES,
        *robot_worlds.BENCHES,
        *speed.BENCHES,
        *mountain_car.BENCHES,
        *mountain_car_regret.BENCHES,
        *mountain_car_store.BENCHES,
        *mountain_car_tabular.BENCHES,
        *line_car.BENCHES,
        *line_car_store.BENCHES,
        *robot_tasks.BENCHES,
        *obstacle_values.BENCHES,
        *homing_random.BENCHES,
        *ablation.BENCHES,
        *compare.BENCHES,
    ]
