"""The C kernel against PyTorch: the same gradients as autograd, the same Adam steps as torch.optim.AdamW, the same
logits as the modules, and a model file a user's PyTorch code can run."""

import numpy as np
import pytest
import torch
from torch import nn

from collision_learner.core import lstm_kernel
from collision_learner.core.classifier import CollisionClassifier, load_classifier
from collision_learner.core.events import all_events, true_labels
from collision_learner.core.model import CollisionLSTM, ModelConfig, scale_events
from collision_learner.core.training import Adam, Trainer, TrainingConfig

# float32 arithmetic in another order, and a rational tanh within a few ulp of PyTorch's
TOLERANCE = dict(rtol=1e-4, atol=1e-6)


def random_memory(config: ModelConfig, size: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    events = np.column_stack([rng.integers(1, config.max_range + 1, (size, config.window_length)),
                              rng.integers(1, 4, size)])
    return events, true_labels(events)


def torch_loss(network: CollisionLSTM, inputs: np.ndarray, targets: np.ndarray, pos_weight: float) -> torch.Tensor:
    loss = nn.BCEWithLogitsLoss(pos_weight=torch.tensor(pos_weight))
    return loss(network(torch.from_numpy(inputs)), torch.from_numpy(targets.astype(np.float32)))


@pytest.mark.parametrize("window, hidden, size, batch, pos_weight", [(3, 10, 300, 128, 6.5), (1, 3, 7, 5, 1.0),
                                                                     (5, 16, 90, 90, 0.25)])
def test_the_gradient_of_a_batch_is_autograds(window, hidden, size, batch, pos_weight):
    config = ModelConfig(window_length=window, hidden_size=hidden, max_range=8)
    torch.manual_seed(window)
    network = CollisionLSTM(config)
    events, labels = random_memory(config, size, seed=hidden)
    inputs = scale_events(events, config)
    rows = np.random.default_rng(0).permutation(size)[:batch]
    torch_loss(network, inputs[rows], labels[rows], pos_weight).backward()
    expected = torch.cat([parameter.grad.reshape(-1) for parameter in network.parameters()]).numpy()
    ours = lstm_kernel.gradients(network.flat_parameters(), hidden, inputs, labels, rows, pos_weight)
    assert np.allclose(ours, expected, rtol=1e-4, atol=1e-7 * np.abs(expected).max()), np.abs(ours - expected).max()


@pytest.mark.parametrize("weight_decay", [0.0, 0.3])
def test_an_epoch_takes_the_steps_of_torch_adamw_on_the_same_batches(weight_decay):
    config, training = ModelConfig(), TrainingConfig(weight_decay=weight_decay, learning_rate=0.01)
    torch.manual_seed(1)
    ours, reference = CollisionLSTM(config), CollisionLSTM(config)
    reference.load_state_dict(ours.state_dict())
    initial = [value.clone() for value in ours.state_dict().values()]
    events, labels = random_memory(config, 300, seed=2)
    inputs, pos_weight = scale_events(events, config), 7.0
    adam = Adam(p.shape for p in ours.parameters())
    optimizer = torch.optim.AdamW(reference.parameters(), lr=training.learning_rate, weight_decay=weight_decay)
    order = np.random.default_rng(3).permutation(len(events))
    for _ in range(4):
        adam.steps = lstm_kernel.train_epoch(ours.flat_parameters(), adam.first_moments, adam.second_moments,
                                             config.hidden_size, inputs, labels, order, training.batch_size,
                                             pos_weight, training.learning_rate, weight_decay, Adam.BETAS, Adam.EPS,
                                             adam.steps)
        for start in range(0, len(order), training.batch_size):
            batch = order[start:start + training.batch_size]
            optimizer.zero_grad()
            torch_loss(reference, inputs[batch], labels[batch], pos_weight).backward()
            optimizer.step()
    assert adam.steps == 12
    for (name, mine), theirs in zip(ours.state_dict().items(), reference.state_dict().values()):
        assert torch.allclose(mine, theirs, rtol=1e-4, atol=1e-5), (name, (mine - theirs).abs().max())
    moved = [(value - start).abs().max() for value, start in zip(ours.state_dict().values(), initial)]
    assert min(moved) > 1e-3                          # every parameter was trained, not left as it started


def test_a_phase_trains_the_weights_the_pytorch_loop_trains():
    """The Trainer's phase against the loop it replaces: nn.LSTM, BCEWithLogitsLoss, AdamW, the same randperm
    batches from the same seed, the same epochs."""
    config, training = ModelConfig(), TrainingConfig(min_epochs=30, max_epochs=30)
    events, labels = random_memory(config, 345, seed=4)
    classifier = CollisionClassifier(config, seed=5)
    reference = CollisionLSTM(config)
    reference.load_state_dict(classifier.network.state_dict())
    report = Trainer(classifier.network, training, seed=6).train(events, labels)
    inputs, targets = scale_events(events, config), labels
    pos_weight = (len(labels) - labels.sum()) / labels.sum()
    optimizer = torch.optim.AdamW(reference.parameters(), lr=training.learning_rate, weight_decay=training.weight_decay)
    generator = torch.Generator().manual_seed(6)
    for _ in range(30):
        for batch in torch.randperm(len(inputs), generator=generator).split(training.batch_size):
            optimizer.zero_grad()
            torch_loss(reference, inputs[batch.numpy()], targets[batch.numpy()], float(pos_weight)).backward()
            optimizer.step()
    assert report.epochs == 30
    for mine, theirs in zip(classifier.network.state_dict().values(), reference.state_dict().values()):
        assert torch.allclose(mine, theirs, rtol=1e-3, atol=1e-4), (mine - theirs).abs().max()
    with torch.no_grad():
        expected = torch_loss(reference, inputs, targets, float(pos_weight)).item()
    assert report.loss == pytest.approx(expected, rel=1e-3)


def test_logits_and_the_all_events_evaluation_are_the_modules(tmp_path):
    config = ModelConfig(window_length=2, max_range=7, hidden_size=6)
    classifier = CollisionClassifier(config, seed=7)
    events = all_events(config.window_length, config.max_range)
    with torch.no_grad():
        expected = torch.sigmoid(classifier.network(torch.from_numpy(scale_events(events, config)))).numpy()
    assert np.allclose(classifier.predict_proba(events), expected, **TOLERANCE)
    assert np.array_equal(classifier.predict_all_events(), classifier.predict(events))
    assert classifier.predict_proba(events[:0]).shape == (0,)


def test_a_trained_model_file_runs_in_plain_pytorch(tmp_path):
    """What a user's own tools do with model.pt: load it, and run its network as a PyTorch module."""
    config = ModelConfig()
    classifier = CollisionClassifier(config, seed=8)
    trainer = Trainer(classifier.network, TrainingConfig(min_epochs=5, max_epochs=5), seed=9)
    trainer.train(*random_memory(config, 200, seed=10))
    classifier.save(tmp_path / "model.pt")
    loaded = load_classifier(tmp_path / "model.pt")
    events = all_events(config.window_length, config.max_range)[::97]
    assert np.array_equal(loaded.predict_proba(events), classifier.predict_proba(events))
    saved = torch.load(tmp_path / "model.pt", weights_only=True)
    network = CollisionLSTM(ModelConfig(**saved["config"]))
    network.load_state_dict(saved["state_dict"])
    with torch.no_grad():
        in_pytorch = torch.sigmoid(network(torch.from_numpy(scale_events(events, config)))).numpy()
    assert np.allclose(in_pytorch, classifier.predict_proba(events), **TOLERANCE)


def test_a_copied_network_trains_apart_from_its_original():
    """The kernel writes the flat array in place: a deep copy must get its own, not train the original's."""
    import copy
    config = ModelConfig()
    original = CollisionClassifier(config, seed=11)
    before = {k: v.clone() for k, v in original.network.state_dict().items()}
    copied = copy.deepcopy(original)
    Trainer(copied.network, TrainingConfig(min_epochs=3, max_epochs=3), seed=12).train(*random_memory(config, 100, 13))
    assert all(torch.equal(before[k], v) for k, v in original.network.state_dict().items())
    assert not all(torch.equal(before[k], v) for k, v in copied.network.state_dict().items())


def test_parameters_of_the_wrong_size_or_rows_out_of_range_are_refused():
    config = ModelConfig()
    inputs = scale_events(np.array([[3, 2, 1, 1]]), config)
    with pytest.raises(ValueError, match="an LSTM of 10 units has 531 parameters, got 530"):
        lstm_kernel.logits(np.zeros(530, np.float32), 10, inputs)
    with pytest.raises(ValueError, match="row indices must lie in 0..0, got 0..1"):
        lstm_kernel.gradients(np.zeros(531, np.float32), 10, inputs, np.zeros(1), np.array([0, 1]), 1.0)
