"""Perturbations against closed forms: occlusion blanks exactly the scheduled frames; a push's impulse
is F·duration on a free body; random directions repeat per seed; off costs nothing."""

import dataclasses

import numpy as np
import pytest
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import RandomSource
from pydrake.systems.sensors import ImageRgb8U

from vt_drake.scenario import OcclusionConfig, PushConfig, load_scenario, load_scenario_string
from vt_drake.systems.perturbations import CameraOcclusion, Push, in_schedule
from vt_drake.systems.task_reward import OUTCOMES


def test_schedule_closed_form():
    assert [in_schedule(t, 2.0, 0.5, 0.5, []) for t in (0.0, 0.49, 0.5, 0.99, 1.0, 2.5, 2.99, 3.0)] == [
        False, False, True, True, False, True, True, False,
    ]  # fmt: skip
    assert in_schedule(7.1, 0.0, 0.0, 0.2, [7.0]) and not in_schedule(7.2, 0.0, 0.0, 0.2, [7.0])
    assert not in_schedule(1.0, 0.0, 0.0, 0.5, [])  # nothing scheduled
    assert not in_schedule(0.3, 0.5, 0.2, 0.1, []) and in_schedule(0.7, 0.5, 0.2, 0.1, [])  # rounding at the ends


@pytest.mark.parametrize("kind", ["blank", "patch"])
def test_occlusion_blanks_exactly_the_scheduled_frames(kind):
    config = OcclusionConfig(period=2.0, duration=0.5, phase=0.25, kind=kind, patch_size=20, patch_center=[30, 40])
    system = CameraOcclusion(128, 128, config)
    context = system.CreateDefaultContext()
    image = ImageRgb8U(128, 128)
    image.mutable_data[:] = 200
    system.get_input_port().FixValue(context, image)
    for k in range(100):  # 20 Hz frames over 5 s
        t = 0.05 * k
        context.SetTime(t)
        out = system.GetOutputPort("rgb_image").Eval(context).data
        scheduled = 0.25 <= t % 2.0 < 0.75 and t >= 0.25
        assert system.GetOutputPort("occluded").Eval(context)[0] == float(scheduled)
        if not scheduled:
            assert (out == 200).all()
        elif kind == "blank":
            assert (out == 0).all()
        else:  # a 20 px square centred on column 30, row 40
            assert (out[30:50, 20:40] == 0).all() and (out == 0).sum() == 20 * 20 * 3


def free_body_with_push(config: PushConfig):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.001), builder)
    plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
    body = plant.AddRigidBody("ball", SpatialInertia(2.0, np.zeros(3), UnitInertia.SolidSphere(0.1)))
    plant.Finalize()
    push = builder.AddSystem(Push(body.index(), config))
    noise = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, 2, config.period or 1.0))
    builder.Connect(noise.get_output_port(), push.GetInputPort("noise"))
    builder.Connect(push.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    return diagram, plant, body, push


def momentum_after(config, t_end, seed=0):
    diagram, plant, body, push = free_body_with_push(config)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    simulator.Initialize()
    simulator.AdvanceTo(t_end)
    plant_context = plant.GetMyContextFromRoot(context)
    return 2.0 * body.EvalSpatialVelocityInWorld(plant_context).translational()


# The plant steps every 1 ms and samples the applied force at each step's start; schedules start half
# a step off the grid, so that a 0.2 s push covers exactly 200 steps: an impulse of F · 0.2 s.


def test_a_push_gives_the_impulse_of_its_force():
    config = PushConfig(body="ball", force=20.0, direction=[0, 3, 4], duration=0.2, period=1.0, phase=0.3005)
    p = momentum_after(config, 0.9)  # one push of 0.2 s
    np.testing.assert_allclose(p, 20.0 * 0.2 * np.array([0, 0.6, 0.8]), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(momentum_after(config, 1.9), 2 * p, rtol=1e-9)  # two pushes


def test_random_directions_are_horizontal_and_repeat_per_seed():
    config = PushConfig(body="ball", force=10.0, duration=0.1, period=0.5, phase=0.1005)
    first, again, other = (momentum_after(config, 0.3, seed) for seed in (1, 1, 2))
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other)
    assert first[2] == 0 and np.linalg.norm(first) == pytest.approx(10.0 * 0.1, rel=1e-9)


def test_bad_perturbations_are_named():
    with pytest.raises(ValueError, match="perturbations.occlusion.kind"):
        load_scenario_string("perturbations: {occlusion: {period: 2.0, kind: smoke}}")
    with pytest.raises(ValueError, match="perturbations.push"):
        load_scenario_string("perturbations: {push: {force: 20.0, period: 0.1, duration: 0.2}}")
    with pytest.raises(ValueError, match=r"\['strength'\]"):
        load_scenario_string("perturbations: {push: {strength: 20.0}}")


def test_off_adds_nothing_but_zero_outputs():
    from vt_drake.station import build_station

    station = build_station(load_scenario("square"))
    names = {station.diagram.GetSubsystemByName(n).get_name() for n in ("no_occlusion", "no_push")}
    assert names == {"no_occlusion", "no_push"}
    assert not station.diagram.HasSubsystemNamed("push") and not station.diagram.HasSubsystemNamed("occlusion")
    scenario = load_scenario("square")
    perturbed = dataclasses.replace(
        scenario,
        perturbations=dataclasses.replace(
            scenario.perturbations, push=PushConfig(force=20.0, period=3.0), occlusion=OcclusionConfig(period=2.0)
        ),
    )
    station = build_station(perturbed)
    assert station.diagram.HasSubsystemNamed("push") and station.diagram.HasSubsystemNamed("occlusion")


def test_a_perturbed_episode_records_its_perturbations(tmp_path):
    from vt_drake.closed_loop import build_closed_loop, run_episode
    from vt_drake.recording.reader import open_log
    from vt_drake.recording.recorder import McapSink

    scenario = load_scenario_string(
        "perturbations:\n"
        "  occlusion: {period: 0.4, duration: 0.1, phase: 0.1}\n"
        "  push: {force: 20.0, direction: [1, 0, 0], period: 0.5, duration: 0.1, phase: 0.2}\n"
    )
    loop = build_closed_loop(scenario, "heuristic", record=True)
    with McapSink(tmp_path / "perturbed.mcap", scenario) as sink:
        run_episode(loop, 3, 0.5, stop_on_completion=False, sink=sink)
    log = open_log(tmp_path / "perturbed.mcap")
    assert log.scenario.perturbations == scenario.perturbations  # saved with the log
    occluded = [(t / 1e9, m["occluded"]) for _, t, m in log.messages("/perturbation/occlusion")]
    assert [round(t, 3) for t, o in occluded if o] == [0.1, 0.15, 0.5]  # 20 Hz frames in [0.1, 0.2), [0.5, ...)
    pushes = [(t / 1e9, m["force"][0]) for _, t, m in log.messages("/perturbation/push")]
    assert {round(t, 3) for t, f in pushes if f == 20.0} == {round(0.2 + 0.005 * k, 3) for k in range(20)}
    assert all(f in (0.0, 20.0) for _, f in pushes)
    from sims.mcap_cli import main as mcap
    from sims.mcap_cli import perturbation_intervals

    spans = perturbation_intervals(log, log.episodes()[0])
    np.testing.assert_allclose(spans["/perturbation/occlusion"], [(0.1, 0.2), (0.5, 0.55)])  # the last: cut at 0.5 s
    np.testing.assert_allclose(spans["/perturbation/push"], [(0.2, 0.3)])
    assert mcap(["plot", str(tmp_path / "perturbed.mcap"), "--out", str(tmp_path / "plot.png")]) == 0
    plain = load_scenario("square")
    loop = build_closed_loop(plain, "heuristic", record=True)
    with McapSink(tmp_path / "plain.mcap", plain) as sink:
        run_episode(loop, 3, 0.1, sink=sink)
    assert not {"/perturbation/occlusion", "/perturbation/push"} & set(open_log(tmp_path / "plain.mcap").topics())


def test_vt_evaluate_runs_the_same_seeds_perturbed(tmp_path):
    import json

    from sims.evaluate import main as evaluate
    from vt_drake.rl.evaluation import perturbed

    both = perturbed(load_scenario("square"), "all").perturbations
    assert both.occlusion.enabled and both.push.enabled and both.push.body == "peg"
    assert both.noise.enabled and both.noise.proprio_enabled and both.noise.image_std > 0 and both.noise.ft_drift
    flags = ["--episodes", "1", "--max-steps", "60", "--perturb", "push", "--out", str(tmp_path)]
    evaluate(["--policy", "heuristic", *flags])
    result = json.loads((tmp_path / "heuristic.evaluation-mean-1-push.json").read_text())
    assert set(result["perturbed"]) == {"push"}
    for row in (result, result["perturbed"]["push"]):
        assert sum(row[s] for s in OUTCOMES) == pytest.approx(1) and len(row["per_episode"]) == 1
    pushed = result["perturbed"]["push"]  # the same seed, pushed 20 N at 1.5 s: a different episode
    assert pushed["normalized_reward_mean"] != result["normalized_reward_mean"]
    with pytest.raises(ValueError, match="perturbation 'smoke'"):
        perturbed(load_scenario("square"), "smoke")


def test_ft_noise_has_its_std_keeps_each_samples_draw_and_repeats_per_seed():
    from vt_drake.station import build_station

    std = [0.5, 0.5, 1.0, 0.02, 0.02, 0.01]
    scenario = load_scenario_string(f"perturbations: {{noise: {{ft_std: {std}}}}}")
    clean = build_station(load_scenario("square"))
    noisy = build_station(scenario)

    def windows(station, seed, times):
        simulator = Simulator(station.diagram)
        context = simulator.get_mutable_context()
        station.diagram.SetRandomContext(context, RandomGenerator(seed))
        station.sample_initial_state(context, RandomGenerator(seed))
        station.diagram.GetInputPort("policy.action").FixValue(context, np.zeros(3))  # holding still
        simulator.Initialize()
        out = []
        for t in times:
            simulator.AdvanceTo(t)
            out.append(station.diagram.GetOutputPort("ft.window").Eval(context).reshape(-1, 6).copy())
        return out

    # Every 16 samples, half a sample off their times: each window overlaps the last by exactly 16 rows.
    times = [0.1005 + 0.016 * k for k in range(40)]
    noise = [n - c for n, c in zip(windows(noisy, 3, times), windows(clean, 3, times), strict=True)]
    samples = np.concatenate([w[16:] for w in noise])  # each 1 kHz sample once
    # 640 samples: the std's estimate has a 3 % sampling error, the mean's is std / 25 (bounds are 5 and 4 sigma)
    np.testing.assert_allclose(samples.std(axis=0), std, rtol=0.15)
    assert np.all(np.abs(samples.mean(axis=0)) < 4 * np.array(std) / np.sqrt(len(samples)))
    for earlier, later in zip(noise, noise[1:], strict=False):
        np.testing.assert_allclose(later[:16], earlier[16:], atol=1e-12)  # a sample keeps its noise
    again = windows(noisy, 3, times[:3])
    np.testing.assert_array_equal(again[2], windows(noisy, 3, times[:3])[2])
    assert not np.allclose(windows(noisy, 4, times[:1])[0], windows(noisy, 3, times[:1])[0])
    with pytest.raises(ValueError, match="ft_std"):
        load_scenario_string("perturbations: {noise: {ft_std: [1.0, 2.0]}}")


def _ft_noise_offsets(config, noise_source, seconds: float, period: float = 0.001, window: int = 4):
    """The newest offset (wrench out - wrench in) of a ForceTorqueNoise after every sample, and the last window."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from vt_drake.systems.perturbations import ForceTorqueNoise

    builder = DiagramBuilder()
    system = builder.AddSystem(ForceTorqueNoise(period, window, config))
    builder.Connect(builder.AddSystem(noise_source).get_output_port(), system.GetInputPort("noise"))
    wrench = np.arange(6.0)
    builder.Connect(builder.AddSystem(ConstantVectorSource(wrench)).get_output_port(), system.GetInputPort("wrench"))
    frame = np.tile(wrench, window)
    builder.Connect(builder.AddSystem(ConstantVectorSource(frame)).get_output_port(), system.GetInputPort("window"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(5))
    offsets = []
    for k in range(1, round(seconds / period) + 1):
        simulator.AdvanceTo((k - 0.5) * period)  # after sample k-1 (the first at t = 0)
        offsets.append(system.GetOutputPort("wrench").Eval(system.GetMyContextFromRoot(context)) - wrench)
    window_offsets = system.GetOutputPort("window").Eval(system.GetMyContextFromRoot(context)) - frame
    return np.array(offsets), window_offsets.reshape(window, 6)


def test_ft_bias_drifts_as_a_random_walk():
    from pydrake.common import RandomDistribution
    from pydrake.systems.primitives import ConstantVectorSource, RandomSource

    from vt_drake.scenario import NoiseConfig

    drift = [0.2, 0.2, 0.4, 0.01, 0.01, 0.02]  # N/√s, N·m/√s
    # Closed form: bias steps of exactly +1 standard normal each sample add drift·√period per sample.
    ones = ConstantVectorSource(np.r_[np.zeros(6), np.ones(6)])
    offsets, window = _ft_noise_offsets(NoiseConfig(ft_drift=drift), ones, 0.01)
    step = np.array(drift) * np.sqrt(0.001)
    np.testing.assert_allclose(offsets, np.arange(1, 11)[:, None] * step, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(window, np.arange(7, 11)[:, None] * step, rtol=1e-9, atol=1e-14)  # each sample's bias
    # Random: the increments are independent with std drift·√period, so the bias' std grows as √t.
    source = RandomSource(RandomDistribution.kGaussian, 12, 0.001)
    offsets, _ = _ft_noise_offsets(NoiseConfig(ft_drift=drift), source, 2.0)
    increments = np.diff(offsets, axis=0)  # 1999 per channel: the std's estimate has a 1.6 % error
    np.testing.assert_allclose(increments.std(axis=0), step, rtol=0.08)
    assert np.all(np.abs(increments.mean(axis=0)) < 5 * step / np.sqrt(len(increments)))
    with pytest.raises(ValueError, match="ft_drift"):
        load_scenario_string("perturbations: {noise: {ft_drift: [1.0]}}")


def test_proprio_and_image_noise_reach_the_policy_but_not_the_controllers():
    from vt_drake.station import build_station

    scenario = load_scenario_string("perturbations: {noise: {position_std: 0.002, velocity_std: 0.01, image_std: 8}}")

    def run(station, seed):
        simulator = Simulator(station.diagram)
        context = simulator.get_mutable_context()
        station.diagram.SetRandomContext(context, RandomGenerator(seed))
        station.sample_initial_state(context, RandomGenerator(seed))
        station.diagram.GetInputPort("policy.action").FixValue(context, np.array([0.004, 0.0, -0.004]))
        simulator.Initialize()
        rows = []
        for k in range(60):
            simulator.AdvanceTo(0.0025 + 0.005 * k)  # one sample per control period
            port = station.diagram.GetOutputPort
            rows.append(np.concatenate([port("robot.ee_pose").Eval(context), port("robot.ee_velocity").Eval(context)]))
        image = station.diagram.GetOutputPort("camera.rgb").Eval(context).data.astype(float)
        return np.array(rows), station.diagram.GetOutputPort("task.peg_in_hole").Eval(context), image, context

    clean_rows, clean_tip, clean_image, _ = run(build_station(load_scenario("square")), 5)
    noisy_station = build_station(scenario)
    rows, tip, image, context = run(noisy_station, 5)
    np.testing.assert_array_equal(tip, clean_tip)  # the controllers read exact values: the same motion
    difference = rows - clean_rows
    np.testing.assert_allclose(difference[:, :3].std(), 0.002, rtol=0.2)  # 180 draws
    np.testing.assert_allclose(difference[:, 7:10].std(), 0.01, rtol=0.2)
    np.testing.assert_array_equal(difference[:, 3:7], 0)  # orientation and ω pass unchanged
    np.testing.assert_array_equal(difference[:, 10:], 0)
    inside = (clean_image > 40) & (clean_image < 215)  # away from the clip at 0 and 255
    np.testing.assert_allclose((image - clean_image)[inside].std(), 8, rtol=0.1)
    again_rows, _, again_image, _ = run(noisy_station, 5)  # the noise repeats with the seed
    np.testing.assert_array_equal(again_rows, rows)
    assert np.abs(again_image - image).max() <= 8  # two VTK render contexts: a level or two (test_recording)


def test_wilson_interval_closed_form():
    from vt_drake.rl.evaluation import wilson_interval

    assert wilson_interval(0, 50) == pytest.approx((0.0, 3.8416 / 53.8416))  # z² / (n + z²)
    assert wilson_interval(50, 50) == pytest.approx((50 / 53.8416, 1.0))
    low, high = wilson_interval(25, 50)
    assert low == pytest.approx(1 - high) and low == pytest.approx(0.3664, abs=1e-4)


def test_pool_counts_what_the_stopped_episodes_reached_and_which_joint_stopped_them():
    from vt_drake.rl.evaluation import episode_record, pool

    def result(*episodes):
        return {"per_episode": [episode_record(i, o, st, 10, 50.0, [0.0] * 7, stop, normalized_reward=0.5,
                                               saturation_share=0.0, completion_steps=8.0 if o == "completed" else None)
                                for i, (o, st, stop) in enumerate(episodes)]} | {o: 0.0 for o in OUTCOMES}  # fmt: skip

    joint2, joint6 = "joint 2: 61.3 N·m at 1.234 s", "joint 6: 7.1 N·m at 2.000 s"
    pooled = pool([
        result(("stopped", "completed", joint2), ("completed", "completed", None)),
        result(("stopped", "inserted", joint6), ("stopped", "completed", joint2), ("failed", "failed", None)),
    ])  # fmt: skip
    assert pooled["stopped_stages"] == {"completed": 2, "inserted": 1}
    assert pooled["stopped_joints"] == {"joint 2": 2, "joint 6": 1}
    assert pooled["stopped"] == pytest.approx(3 / 5) and pooled["episodes"] == 5


def test_vt_evaluate_pools_seed_sets_at_a_clearance(tmp_path):
    import json

    from sims.evaluate import main as evaluate

    evaluate(["--policy", "heuristic", "--episodes", "2", "--max-steps", "20", "--seed", "0", "5"]
             + ["--clearance", "0.001", "--out", str(tmp_path)])  # fmt: skip
    sets = [json.loads((tmp_path / f"heuristic.evaluation-mean-2-1mm-seed{s}.json").read_text()) for s in (0, 5)]
    pooled = json.loads((tmp_path / "heuristic.evaluation-mean-2-1mm-pooled.json").read_text())
    assert [e["seed"] for e in pooled["per_episode"]] == [0, 1, 5, 6] and pooled["episodes"] == 4
    assert [s["args"]["seed"] for s in sets] == [0, 5] and sets[0]["args"]["clearance"] == 0.001
    for outcome in OUTCOMES:
        share = np.mean([s[outcome] for s in sets])
        assert pooled[outcome] == pytest.approx(share)
        low, high = pooled[outcome + "_interval"]
        assert low <= share <= high
    assert [s["first_seed"] for s in pooled["sets"]] == [0, 5]
