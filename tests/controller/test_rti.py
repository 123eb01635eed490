"""The RTI tick: compiled C equals the virtual machine, both transcriptions agree, extra
stage constraints flow through, a non-stage-wise OCP falls back to condensing."""

from __future__ import annotations

import os
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from wifi_mpc_controller import codegen
from wifi_mpc_controller.backends import Plan, RtiBackend
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import make_controller
from wifi_mpc_controller.ocp import TIGHTENING_SIZE, StageModel, make_obstacle_set
from wifi_mpc_controller.rollout import LoopRecord, run_closed_loop
from wifi_mpc_controller.rti import CONDENSED, SPARSE, StructureError, build_tick

OBSTACLES = [(1.0, 0.2, 0.15), (2.0, -0.3, 0.15)]
ROBOT_RADIUS = 0.1


def line_reference(times: np.ndarray) -> np.ndarray:
    return np.column_stack([0.4 + 0.6 * times, 0.1 * np.sin(times), np.zeros_like(times)])


def line_inputs(times: np.ndarray) -> np.ndarray:
    return np.tile([0.6, 0.0], (len(times), 1))


def closed_loop(**config: object) -> tuple[LoopRecord, RtiBackend]:
    controller = make_controller(
        ControllerConfig.from_dict({"backend": "rti", **config}),
        obstacles=OBSTACLES,
        robot_radius=ROBOT_RADIUS,
    )
    record = run_closed_loop(controller, line_reference, line_inputs, np.array([0.4, 0.0, 0.0]), 40)
    assert isinstance(controller.backend, RtiBackend)
    return record, controller.backend


@pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler")
def test_compiled_tick_equals_the_virtual_machine(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))
    compiled, backend = closed_loop()
    assert backend.compiled and backend.transcription == CONDENSED
    assert len(list(tmp_path.glob("rti_tick_*.so"))) == 1
    monkeypatch.setenv(codegen.CODEGEN_ENV, "0")
    interpreted, vm_backend = closed_loop()
    assert not vm_backend.compiled
    assert np.all(compiled.success) and np.all(interpreted.success)
    np.testing.assert_allclose(compiled.states, interpreted.states, atol=1e-9)


def test_codegen_cache_is_reused_and_keyed_by_the_source(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))
    x = ca.SX.sym("x", 3)
    first = codegen.compile_vector_function(ca.Function("square", [x], [x * x]))
    assert first.compiled
    np.testing.assert_allclose(first(np.array([1.0, -2.0, 3.0])), [1.0, 4.0, 9.0])
    (built,) = tmp_path.glob("square_*.so")
    stamp = os.stat(built).st_mtime_ns
    again = codegen.compile_vector_function(ca.Function("square", [x], [x * x]))
    assert again.compiled and os.stat(built).st_mtime_ns == stamp  # loaded, not rebuilt
    codegen.compile_vector_function(ca.Function("square", [x], [x * x + 1]))
    assert len(list(tmp_path.glob("square_*.so"))) == 2  # another source, another key


def test_compiled_tick_answers_a_failed_qp_like_the_virtual_machine(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An infeasible QP: the generated daqp code errors, the VM's answer is returned."""
    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))
    x = ca.MX.sym("x", 2)
    h, a = ca.DM.eye(2), ca.DM([[1.0, 1.0]])
    qp = ca.conic("q", "daqp", {"h": h.sparsity(), "a": a.sparsity()}, {"error_on_fail": False})
    answer = qp(h=h, a=a, g=x, lba=1.0, uba=1.0, lbx=0.0, ubx=0.4)["x"]  # 0.8 < 1: infeasible
    function = ca.Function("infeasible_qp", [x], [answer])
    compiled = codegen.compile_vector_function(function, codegen.SOLVER_LIBRARIES["daqp"])
    assert isinstance(compiled, codegen.CompiledFunction)
    expected = np.asarray(function(np.array([0.1, 0.2]))).ravel()
    np.testing.assert_array_equal(compiled(np.array([0.1, 0.2])), expected)
    assert compiled.fallback_calls == 1


def test_an_unwritable_cache_falls_back_to_the_virtual_machine(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    blocker = tmp_path / "not_a_directory"
    blocker.write_text("")
    monkeypatch.setenv(codegen.CACHE_ENV, str(blocker / "cache"))
    x = ca.SX.sym("x", 2)
    function = codegen.compile_vector_function(ca.Function("triple", [x], [3 * x]))
    assert not function.compiled
    np.testing.assert_allclose(function(np.array([1.0, 2.0])), [3.0, 6.0])


def test_without_compiler_the_virtual_machine_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(codegen.CODEGEN_ENV, "0")
    x = ca.SX.sym("x", 2)
    function = codegen.compile_vector_function(ca.Function("double", [x], [2 * x]))
    assert not function.compiled
    np.testing.assert_allclose(function(np.array([1.0, 2.0])), [2.0, 4.0])


def test_stage_structured_qp_tracks_like_the_condensed_one() -> None:
    condensed, condensed_backend = closed_loop()
    sparse, sparse_backend = closed_loop(rti_condensing_horizon=0)
    assert condensed_backend.transcription == CONDENSED
    assert sparse_backend.transcription == SPARSE
    assert np.all(condensed.success) and np.all(sparse.success)
    assert abs(sparse.rmse / condensed.rmse - 1.0) < 0.02
    # the first tick differs (multiple shooting linearises at the reference's states,
    # single shooting at their rollout); once warm, the commands agree closely
    np.testing.assert_allclose(sparse.inputs[20:], condensed.inputs[20:], atol=0.02)


def test_long_horizons_use_the_stage_structured_qp() -> None:
    model = make_model(ControllerConfig(horizon=13))
    assert RtiBackend(model).transcription == SPARSE
    model = make_model(ControllerConfig(horizon=13, rti_condensing_horizon=13))
    assert RtiBackend(model).transcription == CONDENSED


class SpeedCapped(StageModel):
    """A StageModel with one extra row per stage, 0.3 - v_k >= 0 (as new constraints come)."""

    def stage_constraint_size(self, stage: int) -> int:
        return super().stage_constraint_size(stage) + 1

    def constraint_at(
        self, stage: int, z: ca.SX, u: ca.SX, s: ca.SX, margin: ca.SX, p: ca.SX | None = None
    ) -> ca.SX:
        return ca.vertcat(super().constraint_at(stage, z, u, s, margin, p), 0.3 - u[0])


def make_model(config: ControllerConfig, cls: type[StageModel] = StageModel) -> StageModel:
    obstacles = make_obstacle_set(OBSTACLES, ROBOT_RADIUS, config.clearance_buffer)
    return cls(config, obstacles)


@pytest.mark.parametrize("condensing_horizon", [0, 12])
def test_extra_stage_constraints_flow_through(condensing_horizon: int) -> None:
    config = ControllerConfig(rti_iterations=30, rti_condensing_horizon=condensing_horizon)
    model = make_model(config, SpeedCapped)
    backend = RtiBackend(model)
    assert not backend.structure_note
    n = config.horizon
    x_ref = line_reference(np.arange(n + 1) * config.dt)
    u_ref = line_inputs(np.arange(n) * config.dt)
    margins = np.zeros(TIGHTENING_SIZE)
    parameters = np.concatenate([x_ref[0], x_ref.ravel(), u_ref.ravel(), margins])
    guess = Plan(states=x_ref.copy(), inputs=u_ref.copy(), slacks=np.zeros((n, model.ns)))
    outcome = backend.solve(parameters, guess)
    assert outcome.success, outcome.status
    assert np.max(outcome.plan.inputs[:, 0]) <= 0.3 + 1e-6
    assert np.max(outcome.plan.inputs[:, 0]) > 0.29  # the cap binds: not vacuous


def test_non_stage_wise_rows_fall_back_to_condensing() -> None:
    class CrossStage(StageModel):
        """Stage 1 gets a row on u_0 - u_1 (the shape of a slew-rate row)."""

        def stage_constraint_size(self, stage: int) -> int:
            return super().stage_constraint_size(stage) + (1 if stage == 1 else 0)

        def constraint_at(
            self, stage: int, z: ca.SX, u: ca.SX, s: ca.SX, margin: ca.SX, p: ca.SX | None = None
        ) -> ca.SX:
            rows = super().constraint_at(stage, z, u, s, margin, p)
            if stage == 0:
                self.previous_input = u
            if stage == 1:
                return ca.vertcat(rows, 0.5 - (u[0] - self.previous_input[0]))
            return rows

    model = make_model(ControllerConfig(rti_condensing_horizon=0), CrossStage)
    with pytest.raises(StructureError):
        build_tick(model, SPARSE, "hpipm")
    backend = RtiBackend(model)
    assert backend.transcription == CONDENSED and "hpipm cannot take" in backend.structure_note
