"""Who has data at an OFDMA episode: the BSS simulation's stations with a frame queued."""

from __future__ import annotations

from typing import Any

import numpy as np

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.ofdma import OfdmaLatencyModel
from wifi6_link_emulator.ofdma_context import stations_with_data


def _config(contention: dict[str, Any], twt: dict[str, Any]) -> LinkConfig:
    return LinkConfig.from_dict(
        {"access": {"mode": "ofdma"}, "contention": {"n_stations": 8, **contention}, "twt": twt}
    )


def test_saturated_others_all_have_data() -> None:
    config = _config({"other_traffic": "saturated"}, {"enabled": False})
    contention = ContentionModel(config, np.random.default_rng(1), samples_per_table=256)
    since = np.full(500, np.inf)
    k = stations_with_data(contention, config, since, np.random.default_rng(2).random(500))
    assert np.all(k == 8)


def test_idle_others_leave_the_robot_alone() -> None:
    config = _config({"other_traffic": "periodic", "other_load_hz": 0.0}, {"enabled": False})
    contention = ContentionModel(config, np.random.default_rng(1), samples_per_table=256)
    since = np.full(500, np.inf)
    k = stations_with_data(contention, config, since, np.random.default_rng(2).random(500))
    assert np.all(k == 1)


def test_sp_start_brings_every_station_that_buffered_a_frame() -> None:
    # 10 Hz periodic, doze 95 ms: every station buffers floor/ceil(0.95) frames, so
    # about 95 % of the 7 others have one at the SP start (the robot's own included)
    twt = {"enabled": True, "wake_interval": 0.1, "wake_duration": 0.005, "phase": 0.0}
    config = _config({"other_traffic": "periodic", "other_load_hz": 10.0}, twt)
    contention = ContentionModel(config, np.random.default_rng(1), samples_per_table=2048)
    k = stations_with_data(
        contention, config, np.zeros(4000), np.random.default_rng(2).random(4000)
    )
    assert k.min() >= 1 and k.max() <= 8
    assert abs(float(k.mean()) - (1 + 7 * 0.95)) < 0.3
    model = OfdmaLatencyModel(config, np.random.default_rng(3), contention)
    samples = model.sample_at(np.arange(200) * 0.1)
    assert abs(float(samples.contenders.mean()) - (1 + 7 * 0.95)) < 0.5
