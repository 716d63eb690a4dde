"""Issue 9: first-order-hold track inputs, the lock inside a step, the slope contract, the lean loop's layout
and the convergence study's errors (fast tier: no FMI tools)."""
import numpy as np
import pytest

from bogie_core.contracts import TRACK, VEHICLE, default_connections
from bogie_core.names import VEHICLE_INPUT_SLOPES, VEHICLE_REAL_INPUTS
from vehicle_fmu.parameters import vehicle_parameters
from vehicle_fmu.time_domain import LOCKED, N_INPUTS, VehicleSimulator

SPEED = 80.0 / 3.6


def _simulator(joint_b=LOCKED):
    return VehicleSimulator(vehicle_parameters("model-2-set-2"), SPEED, 0.2, initial_joint_b=joint_b)


def _ramp_inputs(seed=3):
    """A track input u0 + t du (frame offsets, curvature, irregularities of a few mm / mrad)."""
    rng = np.random.default_rng(seed)
    u0 = rng.normal(0.0, 1e-3, N_INPUTS)
    du = rng.normal(0.0, 5e-2, N_INPUTS)
    u0[0:4] = 1.0 / 2000.0  # curvature [1/m]
    du[0:4] = 1e-4
    return u0, du


def _run(h, n, u0, du, hold=True):
    sim = _simulator()
    for k in range(n):
        u = u0 + (k * h) * du  # time t0 + k h, never summed
        sim.set_input_vector(u, [1] * 4, [0.0] * 4, du.copy() if hold else None)
        sim.step(h)
    return sim.x.copy()


def test_first_order_hold_is_exact_for_inputs_linear_in_time():
    # Issue 9 / state_space.discretise_foh: with inputs linear within the step the discretisation is exact, so
    # one 20 ms step equals 80 steps of 0.25 ms of the same ramp (to rounding); zero-order hold does not.
    u0, du = _ramp_inputs()
    one = _run(0.02, 1, u0, du)
    many = _run(0.25e-3, 80, u0, du)
    scale = np.abs(many).max()
    assert scale > 0
    assert np.abs(one - many).max() <= 1e-9 * scale, np.abs(one - many).max() / scale
    held = _run(0.02, 1, u0, du, hold=False)
    assert np.abs(held - many).max() > 1e-3 * scale  # the test sees a missing slope


def test_outputs_after_a_step_see_the_inputs_at_its_end():
    # Issue 9: after a first-order-hold step the lateral displacement is measured from the track centre at the
    # step's end (alignment u + h du), as the track will report it for the next step.
    u0, du = _ramp_inputs()
    sim = _simulator()
    h = 0.01
    sim.set_input_vector(u0, [1] * 4, [0.0] * 4, du)
    sim.step(h)
    y = np.array(sim.fast_output_values()[:4])
    alignment_end = (u0 + h * du)[29:33]
    assert np.allclose(y, sim.x[0:8:2] - alignment_end, rtol=0, atol=1e-15)


def _lock_run(h, T=1.0):
    """Joint B free with a yawed leading wheelset at t = 0, commanded to lock: the lever swings through neutral."""
    sim = _simulator(joint_b=0)
    sim.x[0], sim.x[1], sim.x[3] = 4e-3, 3e-3, -3e-3
    for _ in range(int(round(T / h))):
        sim.set_input_vector(np.zeros(N_INPUTS), [1] * 4, [0.0] * 4)
        sim.step(h)
    return sim


def test_a_lever_locks_where_it_enters_the_tolerance_inside_a_step():
    # Issue 9: "joint-B switching inside a step handled": the restoring lever locks at the instant its joint-B
    # displacement d*theta enters the lock tolerance (here inside a 10 ms step), so a 10 ms run locks the pin at
    # the angle of a 0.25 ms run (within 1 % of the tolerance) and continues as it does (1 % of the peak of
    # the wheelset displacement after 1 s). Locking only at the step's end locked it at -0.34 mm instead of
    # +0.50 mm and the motion after 1 s had the opposite sign.
    fine, coarse = _lock_run(0.25e-3), _lock_run(0.01)
    tol = fine.lock_tolerance
    d = fine.params.d
    assert fine.lever_state[0] == coarse.lever_state[0] == LOCKED
    assert abs(d * coarse.theta_lock[0] - d * fine.theta_lock[0]) <= 0.01 * tol, (coarse.theta_lock, fine.theta_lock)
    y_fine, y_coarse = fine.x[0:8:2], coarse.x[0:8:2]
    assert np.abs(y_coarse - y_fine).max() <= 0.01 * np.abs(y_fine).max(), (y_coarse, y_fine)


def test_the_track_sends_a_slope_for_every_vehicle_track_input():
    # Issue 9: for every real track input of the vehicle, a track output slope_<name> and a vehicle input of the
    # same name with the unit per second, wired by the default connections; the vehicle's start value is 0
    # (an importer that leaves them unconnected gets zero-order hold).
    track = {v.name: v for v in TRACK}
    vehicle = {v.name: v for v in VEHICLE}
    conns = {(c[1], c[3]) for c in default_connections() if c[0] == "track" and c[2] == "vehicle"}
    assert len(VEHICLE_INPUT_SLOPES) == len(VEHICLE_REAL_INPUTS) == 37
    for name, slope in zip(VEHICLE_REAL_INPUTS, VEHICLE_INPUT_SLOPES):
        assert track[slope].causality == "output" and vehicle[slope].causality == "input"
        assert vehicle[slope].start == 0.0
        assert track[slope].unit == vehicle[slope].unit and vehicle[slope].unit.startswith(
            {"1/m": "1/(m.s)", "rad": "rad/s", "m": "m/s", "rad/s": "rad/s^2", "m/s": "m/s^2"}[vehicle[name].unit])
        assert (slope, slope) in conns and (name, name) in conns


def test_track_slopes_reach_the_next_grid_value():
    # Issue 9: the slope at t_k is (u(t_{k+1}) - u(t_k)) / h on the grid t0 + k h, so a first-order hold
    # reaches the track's next communication-point value exactly.
    from track_fmu.track_model import TrackModel

    h = 0.01
    track = TrackModel({"route": "default", "speed": SPEED, "start_distance": 150.0}, 0.0, 2.0)
    grid = track.outputs_on_grid(0.0, h, 10, 50)
    for name in VEHICLE_REAL_INPUTS:
        u, s = grid[name], grid["slope_" + name]
        assert np.allclose(u[:-1] + h * s[:-1], u[1:], rtol=1e-12, atol=1e-15), name
    one = track.outputs(0.1 + 25 * h, h)
    assert one["slope_frame_lateral_w1"] == pytest.approx(grid["slope_frame_lateral_w1"][25], rel=1e-9, abs=1e-15)


def test_exchange_layout_makes_the_fewest_get_calls():
    # Issue 9: the shared buffer is laid out so that each producer's outputs come in as few contiguous runs as
    # possible: in the standard system 3 runs for the reals (controller, track, vehicle with its monitored
    # outputs beside its controller inputs), not one per consumer and monitor block (5).
    from bogie.cosim.stepping import _MONITOR, _layout, _runs

    def entries(src, dst, n):
        return [(src, f"{src}{i}", dst, f"{dst}{i}") for i in range(n)]

    blocks = [("vehicle", {"track": entries("track", "vehicle", 74),
                           "controller": entries("controller", "vehicle", 4)}),
              ("controller", {"track": entries("track", "controller", 1),
                              "vehicle": entries("vehicle", "controller", 6)}),
              (_MONITOR, {"vehicle": [("vehicle", f"m{i}", _MONITOR, None) for i in range(8)]})]
    layout = _layout(blocks)
    assert len(layout) == 74 + 4 + 1 + 6 + 8
    assert _runs(layout) == 3
    # each consumer's inputs stay contiguous (one set call each)
    consumers = [e[2] for e in layout]
    for c in ("vehicle", "controller"):
        idx = [i for i, x in enumerate(consumers) if x == c]
        assert idx == list(range(idx[0], idx[0] + len(idx)))


def test_step_errors_are_taken_against_the_finest_first_order_run():
    # Issue 9: the cosim-convergence plot's errors: each run against the finest first-order run of its algorithm.
    from bogie.studies.convergence import step_errors

    rows = []
    for alg in ("jacobi", "gauss-seidel"):
        for hold in ("first-order", "zero-order"):
            for h, lat in ((0.25e-3, 10.0), (0.01, 10.1 if hold == "first-order" else 10.5)):
                rows.append({"step_size": h, "algorithm": alg, "input_hold": hold, "real_time_factor": 1 / h,
                             "max_abs_lateral_displacement_mm": lat + (0.2 if alg == "gauss-seidel" else 0.0),
                             "max_abs_attack_angle_mrad": 5.0})
    errors = {(e["algorithm"], e["input_hold"], e["step_size"]): e for e in step_errors(rows, ["step_size",
                                                                                               "algorithm",
                                                                                               "input_hold"])}
    key = "max_abs_lateral_displacement_mm_error_percent"
    assert errors[("jacobi", "first-order", 0.25e-3)][key] is None  # the reference itself
    assert errors[("jacobi", "first-order", 0.01)][key] == pytest.approx(1.0)
    assert errors[("jacobi", "zero-order", 0.01)][key] == pytest.approx(5.0)
    assert errors[("gauss-seidel", "zero-order", 0.01)][key] == pytest.approx(100 * 0.5 / 10.2)
    assert errors[("jacobi", "zero-order", 0.25e-3)][key] == pytest.approx(0.0)


def test_grid_batches_carry_the_slopes_to_the_next_grid_value():
    # Issue 9 on issue 8's one grid mechanism: the rows GridOutputs hands the track slave at the ends of a
    # host's (jittered) steps carry the slopes over the grid step, so u + h slope is the next row's u
    # (relative 1e-9: the grid step of a jittered host is exact to an ulp of t_end / k).
    from track_fmu.track_model import OUTPUT_NAMES, GridOutputs, TrackModel

    h = 0.01
    grid = GridOutputs(TrackModel({"route": "default", "speed": SPEED, "start_distance": 150.0}, 0.0, 5.0))
    rows = []
    for n in range(60):
        t, t_next = 0.3 + n * h, 0.3 + (n + 1) * h
        _, values, _ = grid.at_step_end(t, t_next - t)
        rows.append(dict(zip(OUTPUT_NAMES, values)))
    for a, b in zip(rows[:-1], rows[1:]):
        for name in VEHICLE_REAL_INPUTS:
            assert a[name] + grid.cache["h"] * a["slope_" + name] == pytest.approx(b[name], rel=1e-9, abs=1e-15), name


def test_default_step_is_the_one_of_the_track_contract_and_the_experiments():
    # Issue 9: the default scenario runs at 10 ms; the track's communication_step start (the step its slopes
    # are taken over at the start time, for an importer that does not set it) and the DefaultExperiment of the
    # FMUs and the SSD follow scenarios.DEFAULT_STEP_SIZE.
    from bogie.cosim.build import default_experiment
    from bogie.cosim.scenarios import DEFAULT_STEP_SIZE, default_scenario

    assert DEFAULT_STEP_SIZE == 0.01
    assert {v.name: v for v in TRACK}["communication_step"].start == DEFAULT_STEP_SIZE
    system = default_scenario()
    assert default_experiment()[2] == system.step_size == DEFAULT_STEP_SIZE
    assert system.component("track").parameters["communication_step"] == DEFAULT_STEP_SIZE
