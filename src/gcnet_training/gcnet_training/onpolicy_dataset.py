"""An on-policy dataset: fly a network, then solve the OCP from the states its flights visit.

Resumable like every dataset: the initial states are computed once and stored in the dataset
folder; a rerun with the same request reuses them and continues the unfinished shards.
"""
from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Callable

import numpy as np

from gcnet_controller.policy import GcnetPolicy

from .dataset import INITIAL_STATES_NAME, MANIFEST_NAME, DatasetError, _sha256, generate
from .evaluate import dataset_initial_states
from .onpolicy import failing_starts, visited_states
from .scenarios import load_ocp_scenario

ONPOLICY_REGION = "on-policy"


START_KINDS = ("train", "box", "failures")


def generate_onpolicy(model: str | os.PathLike, source: str | os.PathLike, flights: int, per_flight: int,
                      out: str | os.PathLike, workers: int = 2, seed: int = 0, N: int = 100,
                      shard_size: int = 500, progress: bool = True, start: str = "train",
                      candidates: int | None = None, log: Callable[[str], None] = print) -> dict:
    """Fly ``model`` from ``flights`` initial states, draw ``per_flight`` visited states from
    each and solve the OCP from them into the dataset ``out`` (region 'on-policy'); return its
    manifest.

    start 'train': the flights start from a seeded subset of the train split of the shards of
    ``source`` the model was trained on, each flown for its optimal time. start 'box': from
    ``flights`` fresh states drawn independently and uniformly from the scenario's box (seeded),
    each flown for the longest optimal time of ``source``'s train split, and the start itself
    is solved too: independent draws reach the corners of the box that the random walks of the
    full-box datasets visit rarely (where a network trained on them fails most). start
    'failures': ``candidates`` (default 20 * flights) box draws are flown, and the first
    ``flights`` of those whose flight fails the task (onpolicy.failing_starts) are used as with
    'box': the solver's time goes where the network is wrong, the few percent of the box that
    uniform draws rarely hit once a network passes most of it.
    """
    if flights < 1:
        raise DatasetError(f"flights must be >= 1, got {flights}")
    if start not in START_KINDS:
        raise DatasetError(f"start must be one of {START_KINDS}, got {start!r}")
    policy = GcnetPolicy.load(model)
    name = policy.metadata.get("scenario")
    src_manifest = json.loads((Path(source) / MANIFEST_NAME).read_text())
    if src_manifest.get("scenario") != name:
        raise DatasetError(f"{source} holds scenario {src_manifest.get('scenario')!r}, the model {name!r}")
    request = {"model": str(model), "model_sha256": _sha256(Path(model)), "from": str(source),
               "from_manifest_sha256": _sha256(Path(source) / MANIFEST_NAME), "flights": int(flights),
               "per_flight": int(per_flight), "seed": int(seed)}
    if start != "train":   # (datasets made before box starts existed carry no key)
        request["start"] = start
    if start == "failures":
        candidates = int(candidates) if candidates is not None else 20 * int(flights)
        if candidates < flights:
            raise DatasetError(f"candidates ({candidates}) must be >= flights ({flights})")
        request["candidates"] = candidates
    elif candidates is not None:
        raise DatasetError("candidates applies to start='failures' only")
    out = Path(out)
    states_file = out / INITIAL_STATES_NAME
    if (out / MANIFEST_NAME).is_file() and states_file.is_file():
        old = json.loads((out / MANIFEST_NAME).read_text()).get("walk", {})
        if old.get("source") != request:
            raise DatasetError(f"{out} holds on-policy states of another request ({old.get('source')}); "
                               f"use another --out or the same arguments")
        states = np.load(states_file)
        log(f"{out}: continuing with its {len(states)} stored on-policy initial states")
    else:
        # only states the model trained on: flights from held-out states would leak the
        # neighbourhood of the evaluation into the training data
        trained = json.loads(policy.metadata.get("dataset_shards", "[]")) or None
        own = policy.metadata.get("dataset_dir", str(source))
        if trained is None or Path(own).resolve() != Path(source).resolve():
            log(f"{source}: using the train split of every shard (the model names no shards of it; "
                f"its own dataset is {own})")
            trained = None
        held = dataset_initial_states(source, "train", trained)
        rng = np.random.default_rng(seed)
        longest = float(np.max(held.T_opt))
        if start == "box":
            x0 = load_ocp_scenario(name, vehicle=policy.vehicle[0]).sample_uniform(rng, flights)
            window = np.full(flights, longest)
        elif start == "failures":
            x0 = load_ocp_scenario(name, vehicle=policy.vehicle[0]).sample_uniform(rng, candidates)
            fails = failing_starts(policy, x0, longest)
            log(f"flew {candidates} box draws: {int(fails.sum())} failed "
                f"({100.0 * fails.mean():.2f} %), using {min(flights, int(fails.sum()))}")
            x0 = x0[np.flatnonzero(fails)[:flights]]
            if len(x0) == 0:
                raise DatasetError(f"none of the {candidates} flights failed: nothing to add")
            window = np.full(len(x0), longest)
        else:
            pick = np.sort(rng.choice(len(held), size=min(flights, len(held)), replace=False))
            x0, window = held.x0[pick], held.T_opt[pick]
        states, stats = visited_states(policy, x0, window, per_flight, seed + 1,
                                       include_start=start != "train")
        log(f"flew {stats['flights']} flights ({stats['crashed']} crashed): {stats['states']} "
            f"on-policy initial states from {stats['flights_used']} of them")
        if len(states) == 0:
            raise DatasetError("the flights gave no usable states")
    scenario = dataclasses.replace(load_ocp_scenario(name, vehicle=policy.vehicle[0]), region=ONPOLICY_REGION)
    return generate(scenario, len(states), out, workers=workers, seed=seed, N=N, shard_size=shard_size,
                    progress=progress, initial_states=states, source=request)
