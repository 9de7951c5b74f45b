"""The representation model on synthetic tensors."""

import numpy as np
import pytest
import torch

from vt_drake.learning.checkpoint import save_checkpoint
from vt_drake.learning.model import PRESETS, CausalConv1d, ForceEncoder, ModelConfig, MultimodalModel


def batch(n=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (
        torch.rand(n, 3, 128, 128, generator=g),
        torch.randn(n, 32, 6, generator=g),
        torch.randn(n, 13, generator=g),
        torch.randn(n, 3, generator=g),
    )


def labels(contact, aligned, seed=0):
    """A batch's targets: random flow, every pixel moving, the given contact and alignment labels."""
    g = torch.Generator().manual_seed(seed)
    n = len(contact)
    return {
        "flow": torch.randn(n, 2, 128, 128, generator=g),
        "flow_mask": torch.ones(n, 128, 128, dtype=torch.bool),
        "contact": torch.tensor(contact, dtype=torch.float32),
        "aligned": torch.tensor(aligned, dtype=torch.float32),
    }


def test_shapes_dtypes_and_parameter_counts():
    torch.manual_seed(0)
    model = MultimodalModel()
    out = model(*batch())
    assert {k: (tuple(v.shape), v.dtype) for k, v in out.items()} == {
        "z": ((4, 128), torch.float32),
        "flow": ((4, 2, 128, 128), torch.float32),
        "contact": ((4,), torch.float32),
        "aligned": ((4,), torch.float32),
    }
    image_code, skips = model.image_encoder(batch()[0])
    assert image_code.shape == (4, 128) and [s.shape[-1] for s in skips] == [32, 16, 8, 4]
    assert model.force_encoder(batch()[1]).shape == (4, 64)
    assert model.proprio_encoder(batch()[2]).shape == (4, 32)
    assert 400_000 < model.parameter_counts()["encoders"] < 650_000  # "nearly half a million"


def test_causal_convolution_sees_the_newest_sample_and_no_future():
    torch.manual_seed(0)
    conv = CausalConv1d(1, 1, kernel_size=3, stride=2)
    x = torch.randn(1, 1, 32)
    y = conv(x)
    assert y.shape[-1] == 16
    for j in range(16):  # output j must not change when inputs after its window change
        future = x.clone()
        future[..., 2 * j + 2 :] += 10.0
        assert torch.allclose(conv(future)[..., j], y[..., j]), j
    newest = x.clone()
    newest[..., -1] += 1.0
    assert not torch.allclose(conv(newest)[..., -1], y[..., -1])


def test_force_encoder_depends_on_the_newest_and_the_oldest_sample():
    torch.manual_seed(0)
    encoder = ForceEncoder()
    ft = torch.randn(2, 32, 6)
    base = encoder(ft)
    for index in (0, 31):
        moved = ft.clone()
        moved[:, index] += 1.0
        assert (encoder(moved) - base).abs().max() > 1e-4, index


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_masking_removes_the_modality(preset):
    torch.manual_seed(0)
    model = MultimodalModel(ModelConfig(modalities=preset))
    image, ft, proprio, action = batch()
    base = model(image, ft, proprio, action)
    vision, haptics = PRESETS[preset]
    other_image = model(torch.rand_like(image), ft, proprio, action)
    other_ft = model(image, torch.randn_like(ft), proprio, action)
    for name in ("z", "flow", "contact", "aligned"):
        assert torch.equal(base[name], other_image[name]) == (not vision), (name, "vision")
        assert torch.equal(base[name], other_ft[name]) == (not haptics), (name, "haptics")


def test_encode_is_deterministic_and_batch_size_independent():
    torch.manual_seed(0)
    model = MultimodalModel()
    image, ft, proprio, _ = batch(8)
    z = model.encode(image, ft, proprio)
    assert torch.equal(z, model.encode(image, ft, proprio))
    torch.testing.assert_close(model.encode(image[:1], ft[:1], proprio[:1]), z[:1], rtol=1e-5, atol=1e-6)
    assert model.training  # encode() leaves the mode as it was


def test_overfitting_one_batch_lowers_the_loss():
    from vt_drake.learning.train import LossWeights, losses

    torch.manual_seed(0)
    model = MultimodalModel()
    image, ft, proprio, action = batch(4)
    target = labels([0, 1, 1, 0], [1, 1, 0, 1])
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    first = None
    for _ in range(30):
        total, _ = losses(model(image, ft, proprio, action), target, LossWeights())
        first = first if first is not None else total.item()
        optimizer.zero_grad()
        total.backward()
        optimizer.step()
    assert total.item() < 0.7 * first


def test_checkpoint_round_trip_gives_identical_features(tmp_path):
    from vt_drake.learning.checkpoint import load_checkpoint, save_checkpoint

    torch.manual_seed(0)
    model = MultimodalModel(ModelConfig(modalities="no_haptics"))
    model.set_normalisation(STATISTICS)
    path = tmp_path / "model.pt"
    save_checkpoint(path, model, optimizer=None, epoch=3, extra={"dataset": "abc"})
    loaded, state = load_checkpoint(path)
    image, ft, proprio, _ = batch()
    assert torch.equal(loaded.encode(image, ft, proprio), model.encode(image, ft, proprio))
    assert torch.equal(loaded.proprio_std, model.proprio_std)  # the statistics travel with the weights
    assert loaded.config == model.config and state["epoch"] == 3 and state["extra"]["dataset"] == "abc"


STATISTICS = {
    "ft_mean": [1.0, -2.0, 3.0, 0.1, 0.2, -0.3],
    "ft_std": [2.0, 3.0, 4.0, 0.5, 0.5, 0.5],
    "proprio_mean": torch.linspace(-1, 1, 13).tolist(),
    "proprio_std": torch.linspace(0.01, 0.5, 13).tolist(),
}


def test_inputs_are_standardised_by_the_saved_statistics():
    """A model given statistics (m, s) on raw x is the same function as one given (0, 1) on (x - m) / s;
    actions are divided by action_scale."""
    torch.manual_seed(0)
    model = MultimodalModel(ModelConfig(action_scale=0.01))
    image, ft, proprio, action = batch()
    standard = model(image, ft, proprio, action * 0.01)
    unscaled = MultimodalModel(ModelConfig(action_scale=1.0))
    unscaled.load_state_dict(model.state_dict())
    torch.testing.assert_close(unscaled(image, ft, proprio, action)["flow"], standard["flow"])
    model.set_normalisation(STATISTICS)
    ft_mean, ft_std = torch.tensor(STATISTICS["ft_mean"]), torch.tensor(STATISTICS["ft_std"])
    p_mean, p_std = torch.tensor(STATISTICS["proprio_mean"]), torch.tensor(STATISTICS["proprio_std"])
    raw = model(image, ft * ft_std + ft_mean, proprio * p_std + p_mean, action * 0.01)
    for key in standard:
        torch.testing.assert_close(raw[key], standard[key], rtol=1e-4, atol=1e-5)
    assert not torch.allclose(model(image, ft, proprio, action * 0.01)["z"], standard["z"])
    with pytest.raises(ValueError, match="proprio_std"):
        model.set_normalisation({**STATISTICS, "proprio_std": [1.0] * 6})


def test_encode_observation_is_encode_of_the_port_values():
    """The policy's and the env's path (uint8 HWC image, flat F/T window, pose + velocity) is the dataset's."""
    torch.manual_seed(0)
    model = MultimodalModel()
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (128, 128, 3), dtype=np.uint8)
    ft, pose, velocity = rng.normal(size=32 * 6), rng.normal(size=7), rng.normal(size=6)
    expected = model.encode(
        torch.from_numpy(rgb.transpose(2, 0, 1).astype(np.float32) / 255)[None],
        torch.from_numpy(ft.reshape(32, 6).astype(np.float32))[None],
        torch.from_numpy(np.concatenate([pose, velocity]).astype(np.float32))[None],
    )[0].numpy()
    np.testing.assert_allclose(model.encode_observation(rgb, ft, pose, velocity), expected, rtol=1e-5, atol=1e-6)


def test_checkpoints_load_without_executing_code_and_refuse_a_foreign_file(tmp_path):
    """Every checkpoint reads with torch.load(weights_only=True) (the shipped policy trained without the
    stop was written before the format key: version 0, the same layout); a pickle of an object, a newer
    format or another file is a named error."""
    import pickle

    from vt_drake.learning.checkpoint import FORMAT_VERSION, read_checkpoint
    from vt_drake.policies import SHIPPED_POLICIES

    before_the_format = read_checkpoint(SHIPPED_POLICIES["learned-no-stop"])
    assert "format" not in before_the_format and {"model", "model_config", "policy"} <= set(before_the_format)
    for name in ("learned", "learned-locator"):
        assert read_checkpoint(SHIPPED_POLICIES[name])["format"] == FORMAT_VERSION
    save_checkpoint(tmp_path / "new.pt", MultimodalModel(), None, 0)
    assert read_checkpoint(tmp_path / "new.pt")["format"] == FORMAT_VERSION
    torch.save({"model": {}, "format": FORMAT_VERSION + 1}, tmp_path / "future.pt")
    with pytest.raises(ValueError, match="newer than this reader"):
        read_checkpoint(tmp_path / "future.pt")

    class Payload:
        def __reduce__(self):
            return (print, ("executed",))

    (tmp_path / "evil.pt").write_bytes(pickle.dumps({"model": Payload()}, protocol=2))
    with pytest.raises(ValueError, match="not a vt_drake checkpoint"):
        read_checkpoint(tmp_path / "evil.pt")
    torch.save({"weights": torch.zeros(2)}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="no 'model' or 'policy' entry"):
        read_checkpoint(tmp_path / "other.pt")
    with pytest.raises(FileNotFoundError, match="missing.pt: no such file"):
        read_checkpoint(tmp_path / "missing.pt")
    # Harmless but malformed: a key missing, tensors that do not fit the model they name.
    from vt_drake.learning.checkpoint import load_checkpoint
    from vt_drake.policies.torch_policy import load_policy

    torch.save({"model": {}, "format": FORMAT_VERSION}, tmp_path / "no-config.pt")
    with pytest.raises(ValueError, match=r"no-config.pt: malformed \(KeyError: 'model_config'\)"):
        load_checkpoint(tmp_path / "no-config.pt")
    state = read_checkpoint(tmp_path / "new.pt")
    state["model"] = {k: v[..., :1] if v.ndim else v for k, v in state["model"].items()}
    torch.save(state, tmp_path / "misfit.pt")
    with pytest.raises(ValueError, match=r"misfit.pt: malformed \(RuntimeError"):
        load_checkpoint(tmp_path / "misfit.pt")
    torch.save({"policy": {"obs_dim": 3}, "format": FORMAT_VERSION}, tmp_path / "policy.pt")
    with pytest.raises(ValueError, match=r"policy.pt: malformed \(KeyError: 'hidden'\)"):
        load_policy(tmp_path / "policy.pt")


def test_the_speed_options_change_rounding_not_the_loss_or_its_gradient():
    """channels_last and decoding the aligned rows alone (TrainConfig) give the same loss and gradients."""
    from vt_drake.learning.train import LossWeights, losses

    torch.manual_seed(0)
    model = MultimodalModel()
    image, ft, proprio, action = batch(6)
    target = labels([0, 1, 1, 0, 1, 0], [1, 0, 1, 1, 0, 0])
    fast = MultimodalModel()
    fast.load_state_dict(model.state_dict())
    fast = fast.to(memory_format=torch.channels_last)
    rows = target["aligned"] > 0.5
    out = fast(image.contiguous(memory_format=torch.channels_last), ft, proprio, action, rows)
    assert out["flow"].shape == (3, 2, 128, 128)
    results = []
    for m, o in ((model, model(image, ft, proprio, action)), (fast, out)):
        total, parts = losses(o, target, LossWeights())
        m.zero_grad()
        total.backward()
        results.append((parts, [p.grad for p in m.parameters()]))
    (parts, grads), (fast_parts, fast_grads) = results
    for name in parts:
        assert fast_parts[name] == pytest.approx(parts[name], rel=1e-5)
    for g, fast_g in zip(grads, fast_grads, strict=True):
        torch.testing.assert_close(fast_g, g, rtol=1e-3, atol=1e-6)


def test_a_contact_horizon_conditions_the_contact_head_on_every_one_of_the_next_actions():
    torch.manual_seed(0)
    model = MultimodalModel(ModelConfig(contact_horizon=3)).eval()
    image, ft, proprio = torch.rand(2, 3, 128, 128), torch.randn(2, 32, 6), torch.randn(2, 13)
    actions = torch.zeros(2, 3, 3)
    later = actions.clone()
    later[:, 2, 2] = -0.01  # only the third action differs
    with torch.no_grad():
        a, b = model(image, ft, proprio, actions), model(image, ft, proprio, later)
    assert not torch.allclose(a["contact"], b["contact"]) and torch.equal(a["z"], b["z"])
    assert a["flow"].shape == (2, 2, 128, 128)
    with pytest.raises(ValueError, match="contact_horizon 0"):
        MultimodalModel(ModelConfig(contact_horizon=0))


def test_the_hole_head_reads_z_alone_in_metres_and_is_absent_by_default():
    """Off by default (the paper's three heads; old checkpoints keep their layout); on, it maps z to the
    hole's xy in metres through the training labels' standardisation."""
    assert not any(k.startswith("hole") for k in MultimodalModel().state_dict())
    assert "hole" not in MultimodalModel()(*batch())
    torch.manual_seed(0)
    model = MultimodalModel(ModelConfig(hole_head=True)).eval()
    model.set_hole_labels(np.array([[0.55, -0.05], [0.65, 0.05]]))
    np.testing.assert_allclose(model.hole_mean.numpy(), [0.60, 0.0], atol=1e-7)
    np.testing.assert_allclose(model.hole_std.numpy(), np.full(2, np.std([-0.05, 0.05], ddof=1) + 1e-6), rtol=1e-5)
    image, ft, proprio, action = batch()
    out = model(image, ft, proprio, action)
    expected = model.hole_head(out["z"]) * model.hole_std + model.hole_mean
    torch.testing.assert_close(out["hole"], expected)
    other_action = model(image, ft, proprio, torch.randn(4, 3))["hole"]
    torch.testing.assert_close(other_action, out["hole"])  # z alone: the action does not reach it
    assert model.parameter_counts()["hole_head"] == 128 * 64 + 64 + 64 * 2 + 2
