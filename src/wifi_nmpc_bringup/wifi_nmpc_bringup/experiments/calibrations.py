"""A store of the cells' calibrations on disk, shared by the workers of a sweep and by runs.

A cell's calibration (:func:`~wifi_nmpc_bringup.batch.residuals.batch_calibrated`:
the link calibration, and for the ``quantile`` tube its calibration rollouts
and their controller builds) depends on the cell's scenario mapping except its
``rollouts`` count, and on the code. The store names an entry by the SHA-256
of both (:func:`calibration_key`: the mapping's canonical JSON without
``rollouts``, and :func:`~wifi_nmpc_bringup.experiments.cells.code_version`)
and keeps what the cell uses of it: the calibrated controller section
(``ControllerConfig.to_dict``, JSON floats round-trip exactly) and the
calibration's mapping, or the calibration's error message. A loaded entry gives
the scenario a fresh calibration gives, field for field (tested).

Entries are ``<root>/calibrations/<64 hex>.json`` (root:
:func:`wifi_nmpc_common.cache.cache_root`), written to a temporary file and
renamed; an entry that cannot be read or is for another key counts as absent.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from wifi6_link_emulator.contention import ContentionModel
from wifi_mpc_controller.config import ControllerConfig
from wifi_nmpc_bringup.batch.residuals import batch_calibrated
from wifi_nmpc_bringup.config.scenario import Scenario
from wifi_nmpc_common.cache import cache_subdirectory, write_atomically
from wifi_nmpc_common.errors import ConfigError

SUBDIRECTORY = "calibrations"
NOT_IN_KEY = ("rollouts",)
"""Top-level keys of a cell's mapping the calibration does not depend on."""


def calibration_key(raw: Mapping[str, Any], code: str) -> tuple[str, str]:
    """``(hex digest, key text)`` of the calibration of cell ``raw`` under ``code``."""
    kept = {key: value for key, value in raw.items() if key not in NOT_IN_KEY}
    text = json.dumps([code, kept], sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest(), text


class CalibrationStore:
    """Calibrations under ``directory`` (see the module doc)."""

    def __init__(self, directory: Path, code: str) -> None:
        self.directory = Path(directory)
        self.code = code

    @classmethod
    def from_environment(cls, code: str) -> CalibrationStore | None:
        """The store in the cache root, None when caching is off."""
        directory = cache_subdirectory(SUBDIRECTORY)
        return None if directory is None else cls(directory, code)

    def _path(self, digest: str) -> Path:
        return self.directory / f"{digest}.json"

    def load(self, raw: Mapping[str, Any]) -> dict[str, Any] | None:
        """The stored entry of cell ``raw`` (None: absent, unreadable or another key)."""
        digest, text = calibration_key(raw, self.code)
        try:
            entry = json.loads(self._path(digest).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        if not isinstance(entry, dict) or entry.get("key") != text:
            return None
        return entry

    def save(self, raw: Mapping[str, Any], entry: Mapping[str, Any]) -> bool:
        """Keep ``entry`` for cell ``raw`` atomically; False when it cannot be written."""
        digest, text = calibration_key(raw, self.code)
        data = json.dumps({**entry, "key": text}).encode("utf-8")
        return write_atomically(self._path(digest), lambda stream: stream.write(data))


def stored_calibrated(
    raw: Mapping[str, Any],
    scenario: Scenario,
    contention: ContentionModel | None,
    store: CalibrationStore | None,
) -> tuple[Scenario, dict[str, Any] | None, bool]:
    """``batch_calibrated(scenario)``, from ``store`` when it holds cell ``raw``'s.

    Returns:
        (calibrated scenario, the calibration's mapping or None, whether it came
        from the store).

    Raises:
        ConfigError: as ``batch_calibrated`` (a stored error is raised again).
    """
    if not scenario.calibrate:
        return scenario, None, False
    entry = store.load(raw) if store is not None else None
    if entry is not None:
        if entry.get("error") is not None:
            raise ConfigError(str(entry["field"]), str(entry["error"]))
        controller = ControllerConfig.from_dict(entry["controller"])
        return scenario.replace(controller=controller, calibrate=False), entry["calibration"], True
    try:
        calibrated, calibration = batch_calibrated(scenario, contention)
    except ConfigError as error:
        if store is not None:
            message = str(error)[len(error.field) + 2 :]
            store.save(raw, {"error": message, "field": error.field})
        raise
    mapping = None if calibration is None else calibration.to_dict()
    if store is not None:
        store.save(raw, {"controller": calibrated.controller.to_dict(), "calibration": mapping})
    return calibrated, mapping, False


__all__ = ["CalibrationStore", "calibration_key", "stored_calibrated"]
