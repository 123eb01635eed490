"""Property tests (hypothesis): latency never below airtime; more stations never contend less."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import EdcaParameters, simulate_contention
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.phy import airtime


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    mcs=st.integers(0, 9),
    n=st.integers(1, 40),
    interval_ms=st.integers(20, 300),
    payload=st.integers(20, 1500),
    snr=st.floats(5.0, 40.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_latency_never_below_airtime(
    mcs: int, n: int, interval_ms: int, payload: int, snr: float, seed: int
) -> None:
    config = LinkConfig.from_dict(
        {
            "phy": {"mcs": mcs, "payload_bytes": payload},
            "contention": {"n_stations": n},
            "channel": {"snr_db": snr, "channel_realisations": 64},
            "twt": {"wake_interval": interval_ms * 1e-3, "wake_duration": 0.002},
        }
    )
    samples = LatencyModel(config, np.random.default_rng(seed)).sample(300)
    ok = ~samples.dropped
    floor = airtime(config.phy).ppdu  # delivery: the end of the data PPDU
    assert np.all(samples.delay[ok] >= floor - 1e-12)
    assert np.all(np.isnan(samples.delay[samples.dropped]))


@settings(max_examples=12, deadline=None)
@given(n=st.integers(1, 24), extra=st.integers(1, 16), seed=st.integers(0, 2**31 - 1))
def test_more_stations_never_shorten_mean_contention_at_saturation(
    n: int, extra: int, seed: int
) -> None:
    edca = EdcaParameters(aifsn=3, cw_min=15, cw_max=1023, slot=9e-6, sifs=16e-6)
    air = airtime(LinkConfig.from_dict({}).phy)
    means = []
    for k in (n, n + extra):
        run = simulate_contention(
            k,
            edca,
            air.exchange,
            air.failed_exchange,
            0.0,
            1000,
            np.random.default_rng(seed),
            n_rows=16,
            saturated=True,
            n_rounds=1200,
            warm_up_rounds=200,
        )
        means.append(float(run.service.mean()))
    # saturated mean service time grows ~linearly in n; allow Monte-Carlo noise (3 %)
    assert means[1] >= means[0] * 0.97
