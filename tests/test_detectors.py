import math

import pytest
import torch
from torch import nn
from torchrl.envs.transforms.rnd import RunningMeanStd

from torchrl_novelty.detectors import AutoEncoder


def _linears(module: nn.Module) -> list[nn.Linear]:
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


def test_layer_sizes_follow_the_paper():
    ae = AutoEncoder(8)
    sizes = [(lin.in_features, lin.out_features) for lin in _linears(ae)]
    assert sizes == [
        (8, 128), (128, 64), (64, 32), (32, 16), (16, 4),
        (4, 16), (16, 32), (32, 64), (64, 128), (128, 8),
    ]


@pytest.mark.parametrize("n_features, latent", [(1, 1), (2, 1), (3, 1), (6, 3), (8, 4)])
def test_latent_size_defaults_to_half_the_features(n_features, latent):
    assert AutoEncoder(n_features).latent_size == latent


def test_elu_on_hidden_layers_only_latent_and_output_are_linear():
    ae = AutoEncoder(4, hidden=(8,))
    assert [type(m) for m in ae.encoder] == [nn.Linear, nn.ELU, nn.Linear]
    assert [type(m) for m in ae.decoder] == [nn.Linear, nn.ELU, nn.Linear]


def test_orthogonal_init_with_gain_sqrt2_and_zero_bias():
    torch.manual_seed(0)
    for lin in _linears(AutoEncoder(6)):
        w = lin.weight
        gram = w @ w.T if w.shape[0] <= w.shape[1] else w.T @ w
        torch.testing.assert_close(gram, 2.0 * torch.eye(gram.shape[0]), atol=1e-4, rtol=0)
        assert torch.count_nonzero(lin.bias) == 0


def test_novelty_is_the_sum_of_squared_errors_for_known_weights():
    ae = AutoEncoder(2, latent_size=1, hidden=())
    with torch.no_grad():
        ae.encoder[0].weight.copy_(torch.tensor([[1.0, 0.0]]))
        ae.decoder[0].weight.copy_(torch.tensor([[1.0], [0.0]]))
    obs = torch.tensor([[3.0, 4.0], [1.0, -2.0]])
    # reconstruction keeps x and zeroes y: err = y^2, loss = mean over all entries.
    torch.testing.assert_close(ae(obs), torch.tensor([[3.0, 0.0], [1.0, 0.0]]))
    torch.testing.assert_close(ae.novelty(obs), torch.tensor([[16.0], [4.0]]))
    torch.testing.assert_close(ae.loss(obs), torch.tensor(20.0 / 4))


def test_novelty_sums_over_features_rather_than_averaging():
    torch.manual_seed(0)
    ae = AutoEncoder(5)
    obs = torch.randn(7, 5)
    expected = (obs - ae(obs)).pow(2).sum(-1, keepdim=True)
    torch.testing.assert_close(ae.novelty(obs), expected)
    assert not torch.allclose(ae.novelty(obs), expected / 5)


def test_any_leading_batch_shape_works():
    torch.manual_seed(0)
    ae = AutoEncoder(3)
    obs = torch.randn(2, 3, 5, 3)
    assert ae.novelty(obs).shape == (2, 3, 5, 1)
    assert ae.encode(obs).shape == (2, 3, 5, 1)
    assert ae.novelty(obs[0, 0, 0]).shape == (1,)


def test_training_lowers_the_novelty_of_seen_states():
    torch.manual_seed(0)
    ae = AutoEncoder(4)
    # seen states lie on a line (a 2-unit latent code can hold them); unseen ones lie off it.
    t = torch.rand(64, 1) * 2 - 1
    seen = t * torch.tensor([1.0, 2.0, -1.0, 0.5])
    unseen = seen + torch.tensor([2.0, -1.0, 0.0, 2.0])
    before = ae.novelty(seen).mean().item()
    optim = torch.optim.Adam(ae.parameters(), lr=3e-3)
    for _ in range(300):
        optim.zero_grad()
        ae.loss(seen).backward()
        optim.step()
    assert ae.novelty(seen).mean().item() < 0.1 * before
    assert ae.novelty(unseen).mean().item() > 10 * ae.novelty(seen).mean().item()


@pytest.mark.parametrize("bad", [0, -3, 2.5, "4"])
def test_bad_n_features_names_the_parameter(bad):
    with pytest.raises(ValueError, match=f"n_features must be an integer >= 1; got {bad!r}"):
        AutoEncoder(bad)


def test_bad_latent_size_is_rejected():
    with pytest.raises(ValueError, match=r"latent_size must be an integer >= 1; got 0"):
        AutoEncoder(4, latent_size=0)


def test_wrong_feature_count_names_the_expected_size():
    with pytest.raises(ValueError, match=r"expects observations with 4 features.*\(3, 5\)"):
        AutoEncoder(4).novelty(torch.zeros(3, 5))


def test_state_dict_round_trips():
    torch.manual_seed(0)
    a, b = AutoEncoder(4), AutoEncoder(4)
    b.load_state_dict(a.state_dict())
    obs = torch.randn(3, 4)
    torch.testing.assert_close(a.novelty(obs), b.novelty(obs))
    assert math.isfinite(a.loss(obs).item())


# --- RandomNetworkDistillation ------------------------------------------------------------

from torchrl_novelty.detectors import NormalizedObservations, RandomNetworkDistillation, SimHashCounts  # noqa: E402


def test_rnd_novelty_is_the_summed_squared_error_to_the_frozen_target():
    torch.manual_seed(0)
    rnd = RandomNetworkDistillation(3, embedding_size=5, hidden=(8,))
    obs = torch.randn(4, 3)
    error = (rnd.predictor(obs) - rnd.target(obs)).pow(2)
    torch.testing.assert_close(rnd.novelty(obs), error.sum(-1, keepdim=True))
    torch.testing.assert_close(rnd.loss(obs), error.mean())
    rnd.loss(obs).backward()
    assert all(p.grad is None for p in rnd.target.parameters())
    assert all(p.grad is not None for p in rnd.predictor.parameters())


def test_rnd_training_lowers_the_novelty_of_seen_states_only():
    torch.manual_seed(0)
    rnd = RandomNetworkDistillation(2)
    seen, unseen = torch.randn(64, 2) * 0.3, torch.randn(64, 2) * 0.3 + 4.0
    optim = torch.optim.Adam(rnd.predictor.parameters(), lr=3e-3)
    for _ in range(300):
        optim.zero_grad()
        rnd.loss(seen).backward()
        optim.step()
    assert rnd.novelty(unseen).mean() > 10 * rnd.novelty(seen).mean()


@pytest.mark.parametrize("make", [lambda: AutoEncoder(4, hidden=64), lambda: RandomNetworkDistillation(4, hidden=64)])
def test_a_single_width_for_hidden_is_refused_with_an_example(make):
    with pytest.raises(ValueError, match=r"hidden must be a sequence of layer widths, e.g. \(64, 64\); got 64"):
        make()


@pytest.mark.parametrize("hidden", [(0,), (8, -1)])
def test_rnd_rejects_a_hidden_size_below_one(hidden):
    with pytest.raises(ValueError, match=f"every width in hidden must be an integer >= 1; got {min(hidden)}"):
        RandomNetworkDistillation(2, hidden=hidden)


# --- SimHashCounts ------------------------------------------------------------------------


def test_counts_novelty_is_one_over_sqrt_count_plus_one():
    counts = SimHashCounts(2, n_bits=12)
    a, b = torch.tensor([[1.0, 2.0]]), torch.tensor([[-3.0, 0.5]])
    assert counts.code(a).item() != counts.code(b).item()
    loss = counts.loss(torch.cat([a.expand(8, 2), b]))
    assert loss.item() == 0.0 and int(counts.counts.sum()) == 9
    torch.testing.assert_close(counts.novelty(torch.cat([a, b])), torch.tensor([[1 / 3], [1 / 2**0.5]]))


def test_counts_hash_is_fixed_by_the_seed_and_saved():
    a, b = SimHashCounts(3, seed=1), SimHashCounts(3, seed=1)
    obs = torch.randn(20, 3)
    assert (a.code(obs) == b.code(obs)).all()
    a.loss(obs)
    c = SimHashCounts(3, seed=7)
    c.load_state_dict(a.state_dict())
    torch.testing.assert_close(c.novelty(obs), a.novelty(obs))


@pytest.mark.parametrize("n_bits", [40, 0, True])
def test_counts_rejects_a_bad_table_size(n_bits):
    with pytest.raises(ValueError, match=rf"n_bits must be an integer in \[1, 24\]; got {n_bits!r}"):
        SimHashCounts(2, n_bits=n_bits)


# --- NormalizedObservations ---------------------------------------------------------------


def test_normalized_observations_standardise_with_the_training_batches():
    torch.manual_seed(0)
    inner = AutoEncoder(2)
    detector = NormalizedObservations(inner)
    obs = torch.tensor([[0.0, 10.0], [2.0, 30.0]])
    torch.testing.assert_close(detector.novelty(obs), inner.novelty(obs))  # no data yet: identity
    detector.loss(obs)
    torch.testing.assert_close(detector.normalize(obs), torch.tensor([[-1.0, -1.0], [1.0, 1.0]]))
    before = detector.stats.count.clone()
    detector.novelty(obs)
    assert detector.stats.count == before  # scoring does not move the statistics
    torch.testing.assert_close(detector.novelty(obs), inner.novelty(detector.normalize(obs)))


def test_a_rejected_batch_does_not_move_the_normalising_statistics():
    detector = NormalizedObservations(AutoEncoder(2))
    with pytest.raises(ValueError, match="expects observations with 2 features in the last dim; got shape \\(4, 4\\)"):
        detector.loss(torch.randn(4, 4))
    assert int(detector.stats.count) == 0


def test_normalized_integer_observations_are_standardised_not_wrapped_around():
    # e.g. Atari RAM bytes: standardised values were cast back to uint8 (-1.22 wrapped to 255, 1.22 to 1)
    detector = NormalizedObservations(AutoEncoder(2))
    obs = torch.tensor([[0, 10], [4, 30], [8, 50]], dtype=torch.uint8)
    assert detector.normalize(obs).dtype == torch.float32  # before any statistics too (was uint8)
    detector.loss(obs)
    torch.testing.assert_close(detector.normalize(obs).float(), detector.normalize(obs.float()))
    assert detector.normalize(obs).is_floating_point()


def test_the_normalising_statistics_stay_float32_through_a_cast():
    detector = NormalizedObservations(AutoEncoder(2)).to(torch.bfloat16)
    assert next(detector.detector.parameters()).dtype == torch.bfloat16
    for batch in torch.randn(300, 128, 2):
        detector.stats.update(batch)  # in bf16 the count stopped at 32768 and the mean drifted
    assert detector.stats.count.dtype == torch.float32 and detector.stats.count.item() == 300 * 128


def test_the_normalising_statistics_are_torchrls_float32_ones():
    # as the runs with novelty.normalize_obs=true (rnd's and counts' default) were trained
    torch.manual_seed(0)
    detector, reference = NormalizedObservations(AutoEncoder(2)), RunningMeanStd(shape=(2,), epsilon=0.0)
    obs = torch.randn(64, 2) * torch.tensor([0.5, 0.05])
    detector.loss(obs)
    reference.update(obs)
    assert torch.equal(detector.normalize(obs), reference.normalize(obs).clamp(-5.0, 5.0))


# --- Observations of another dtype ----------------------------------------------------------

DETECTORS = {
    "autoencoder": lambda: AutoEncoder(3),
    "rnd": lambda: RandomNetworkDistillation(3),
    "counts": lambda: SimHashCounts(3, n_bits=4),
    "normalized": lambda: NormalizedObservations(AutoEncoder(3)),
}


@pytest.mark.parametrize("dtype", [torch.float64, torch.int64, torch.uint8])
@pytest.mark.parametrize("name", sorted(DETECTORS))
def test_observations_of_another_dtype_score_and_train_as_float32_ones(name, dtype):
    # NoveltyLoss hands the detector the replay buffer's observations as the env wrote them
    obs = torch.tensor([[0, 1, 2], [3, 5, 8], [1, 0, 4]], dtype=dtype)
    torch.manual_seed(0)
    ours, reference = DETECTORS[name](), DETECTORS[name]()
    reference.load_state_dict(ours.state_dict())
    loss, expected_loss = ours.loss(obs), reference.loss(obs.float())  # float64 crashed in the first Linear
    torch.testing.assert_close(loss.float(), expected_loss)
    torch.testing.assert_close(ours.novelty(obs).float(), reference.novelty(obs.float()))
