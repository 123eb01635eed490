"""``access.trigger: txop``: ns-3 3.37's OFDMA, the AP's TXOPs as MU exchanges in the BSS."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.stats import ks_2samp

from wifi6_link_emulator.bss_mu import BSR_LIFETIME, MuAccessPoint, mu_times
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi_nmpc_common.errors import ConfigError

US = 1e-6
TXOP = {"mode": "ofdma", "trigger": "txop", "he_ltf": 2, "guard_interval_us": 1.6}


def _link(contention: dict[str, Any], access: dict[str, Any] | None = None) -> dict[str, Any]:
    return {
        "phy": {"payload_bytes": 236},
        "contention": {
            "n_stations": 8,
            "access_category": "BE",
            "other_frame_bytes": [1036],
            **contention,
        },
        "channel": {"per_model": "none", "agc_settling_us": 0.0},
        "twt": {"enabled": False},
        "traffic": {"control_period": 0.02},
        "access": TXOP if access is None else access,
    }


def test_trigger_key_is_validated() -> None:
    assert LinkConfig.from_dict(_link({})).access.txop_triggers
    assert LinkConfig.from_dict({}).access.trigger == "scheduled"
    with pytest.raises(ConfigError, match=r"link\.access\.trigger: must be one of"):
        LinkConfig.from_dict(_link({}, {"mode": "ofdma", "trigger": "sometimes"}))
    with pytest.raises(ConfigError, match=r"link\.access\.trigger: 'txop'"):
        LinkConfig.from_dict(
            _link({}, {"mode": "ofdma", "trigger": "txop", "uplink_access": "uora"})
        )


def test_exchange_times_by_hand() -> None:
    config = LinkConfig.from_dict(_link({}))
    times = mu_times(config, (236, 1036))
    # Basic Trigger for 9 users at 24 Mb/s: 28 + 54 bytes -> 20 + 4 x ceil(678 / 96) = 52 us
    assert times.trigger[9] == pytest.approx(52 * US)
    # ns-3's 500-byte TB PPDU on a 26-tone RU (HE-MCS7: 120 bits per symbol):
    # ceil((4000 + 22) / 120) = 34 symbols of 14.4 us + 48 us preamble = 537.6 us
    users = np.array([9])
    assert times.tb_ppdu(users, np.array([500.0]))[0] == pytest.approx(537.6 * US)
    assert times.tb_capacity(users, times.tb_ppdu(users, np.array([500.0])))[0] >= 500
    # one user, 242 tones (1170 bits per symbol): the robot's 272-byte A-MPDU subframe
    # (delimiter 4 + header 28 + 236 + FCS 4, 4-byte aligned) in ceil(2198 / 1170) = 2 symbols
    assert times.frame_bytes[0] == 4 * math.ceil((4 + 28 + 236 + 4) / 4)
    assert times.tb_ppdu(np.array([1]), np.array([times.frame_bytes[0]]))[0] == pytest.approx(
        (48 + 2 * 14.4) * US
    )
    # a longer MU PPDU with more users sharing the band (26-tone RUs for 9)
    assert times.dl_exchange[1, 9] > times.dl_exchange[1, 1]


def test_basic_trigger_only_after_a_dl_mu_ppdu_and_for_stations_that_may_have_data() -> None:
    config = LinkConfig.from_dict(_link({}))
    times = mu_times(config, (236, 1036))
    ap = MuAccessPoint(times, rows=1, stations=4, ap=3)
    size = np.array([[0, 1, 1, 1]])
    won = np.array([True])
    rng = np.random.default_rng(1)
    clock = iter(1.0 + 0.001 * np.arange(20))

    def serve(queues: list[int]) -> Any:
        return ap.serve(won, np.array([next(clock)]), np.array([queues]), size, 0.0, rng)

    # no DL MU PPDU before: the AP's 3 downlink frames go in one MU PPDU
    first = serve([1, 0, 2, 3])
    assert first.sent[0, 3] == 3 and first.busy[0] == pytest.approx(times.dl_exchange[1, 3])
    # then every station is unknown (never reported): a Basic Trigger to all three, the
    # TB PPDU sized for ns-3's 500 bytes; the robot's frame fits; station 2's 1072-byte
    # subframes do not: it and the empty station 1 send QoS Nulls, the only reports
    second = serve([1, 0, 2, 3])
    assert second.robot[0] and list(second.sent[0]) == [1, 0, 0, 0]
    ppdu = times.tb_ppdu(np.array([3]), np.array([500.0]))[0]
    assert second.robot_end[0] == pytest.approx(times.trigger[3] + times.sifs + ppdu)
    assert list(ap.report[0, 1:3]) == [0.0, 9 * 256]  # 2 x 1072 bytes in 256-octet units
    assert ap.report_at[0, 0] == -math.inf  # QoS Data carry no Queue Size
    # after the next DL MU PPDU: the robot (unknown) and station 2 (2304 bytes) are
    # triggered, station 1 (reported empty) is not; the TB PPDU carries station 2's two
    assert serve([1, 0, 2, 3]).sent[0, 3] == 3
    third = serve([1, 0, 2, 3])
    assert list(third.sent[0]) == [1, 0, 2, 0]
    # station 2's report is stale but fresh: both are triggered again and send QoS Nulls
    assert serve([0, 0, 0, 3]).sent[0, 3] == 3
    fourth = serve([0, 0, 0, 3])
    assert not fourth.robot[0] and np.isfinite(fourth.busy[0]) and fourth.sent[0].sum() == 0
    assert list(ap.report[0, :3]) == [0.0, 0.0, 0.0]
    # every report fresh and empty: no Trigger, DL MU PPDUs only
    assert serve([1, 0, 0, 3]).sent[0, 3] == 3
    assert serve([1, 0, 0, 3]).sent[0, 3] == 3
    # after the BSR lifetime they are unknown again: the next TXOP after a DL MU triggers
    later = ap.serve(won, np.array([1.1 + BSR_LIFETIME]), np.array([[1, 0, 0, 3]]), size, 0.0, rng)
    assert later.robot[0]


def _pair(link: dict[str, Any], seed: int) -> tuple[LatencyModel, LatencyModel]:
    """The SU model and the txop model of ``link``, small tables, the same streams."""
    models = []
    for data in ({**link, "access": {}}, link):
        config = LinkConfig.from_dict(data)
        table = ContentionModel(config, np.random.default_rng(seed), samples_per_table=1024)
        models.append(LatencyModel(config, np.random.default_rng(seed + 1), table))
    return models[0], models[1]


def test_without_downlink_the_ap_never_triggers_and_it_is_su() -> None:
    # ns-3's AP contends only with downlink frames (AccessReqInterval 0)
    su, txop = _pair(_link({"other_traffic": "poisson", "other_load_mbps": 2.0}), 4)
    assert np.array_equal(su.sample(2000).delay, txop.sample(2000).delay, equal_nan=True)


def test_downlink_mu_exchanges_lengthen_the_robots_tail() -> None:
    load = {"other_traffic": "poisson", "other_load_mbps": 1.0, "downlink_load_mbps": 1.0}
    su, txop = _pair(_link(load), 5)
    a, b = su.sample(4000).delay, txop.sample(4000).delay
    assert np.nanpercentile(b, 99) > np.nanpercentile(a, 99)
    # the immediate-access atom (~ the 70 us PPDU) stays: the robot keeps its EDCA
    assert (b < 100 * US).mean() > 0.4


@pytest.mark.parametrize(("n_stations", "mbps"), [(8, 1.0), (32, 0.25)])
def test_fast_path_agrees_with_event_path(n_stations: int, mbps: float) -> None:
    # the validation's cases I and J (uplink and downlink per station)
    load = {"other_traffic": "poisson", "other_load_mbps": mbps, "downlink_load_mbps": mbps}
    config = LinkConfig.from_dict(_link({**load, "n_stations": n_stations}))
    contention = ContentionModel(config, np.random.default_rng(21), samples_per_table=2048)
    arrivals = 0.02 * np.arange(3000)
    a = LatencyModel(config, np.random.default_rng(22), contention).sample(0, arrivals)
    scheduler = LinkScheduler(config, np.random.default_rng(23), contention)
    b = np.array([scheduler.transmit(t).delay for t in arrivals])
    da, db = a.delay[~a.dropped], b[~np.isnan(b)]
    assert ks_2samp(da, db).pvalue > 1e-3
    se = math.hypot(da.std() / math.sqrt(da.size), db.std() / math.sqrt(db.size))
    assert abs(da.mean() - db.mean()) < 4 * se
