"""The numpy residual MLP: normalisation, agreement with torch, and its files (refused when damaged or foreign)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from ttrobot.errors import ModelError
from ttrobot.estimation.model import CARD_FILE, WEIGHTS_FILE, Normaliser, ResidualMLP, load_mlp, read_card
from ttrobot.estimation.train import torch_to_numpy


def _data(n=300, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal([2.7, 0.77, 0.55, -5.75, 0.0, 0.1, 2.8, 0.4, 0.7, 0.2], [0.03, 0.1, 0.03, 0.15, 0.2, 0.13, 0.03, 0.0, 0.1, 0.05],
                   size=(n, 10))
    Y = np.stack([1e-12 * rng.normal(size=n), 0.06 + 0.04 * rng.normal(size=n), 0.13 + 0.03 * rng.normal(size=n)], axis=1)
    return X, Y


def _net(width=16, seed=0):
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(10, width), torch.nn.ReLU(), torch.nn.Linear(width, 3), torch.nn.Tanh())


def test_normalisation_round_trip_and_ranges():
    X, Y = _data()
    norm = Normaliser.fit(X, Y, 1.1, (0.001, 0.001, 0.001))
    Yn = norm.y_to_n(Y)
    np.testing.assert_allclose(norm.y_from_n(Yn), Y, rtol=0, atol=1e-15)  # affine both ways: rounding only
    assert np.abs(Yn).max() <= 1 / 1.1 + 1e-12  # the margin keeps every target off tanh's saturation
    Xn = norm.x_to_n(X)
    np.testing.assert_allclose(Xn.mean(axis=0)[:7], 0.0, atol=1e-9)  # standardised (mean 0 to rounding)
    assert norm.x_scale[7] == 1.0  # the constant feature (p_k's x = a) is left unscaled, not divided by 0
    assert norm.y_scale[0] == 0.001  # delta_y's 1e-12 spread is floored, not blown up to [-1, 1]


def test_numpy_inference_equals_torch():
    X, Y = _data()
    norm = Normaliser.fit(X, Y, 1.1, (0.001, 0.001, 0.001))
    net = _net().double()
    mlp = torch_to_numpy(net, norm)
    Xn = norm.x_to_n(X)
    with torch.no_grad():
        ref = net(torch.tensor(Xn)).numpy()
    # both float64, same operations up to summation order: 1e-12 of tanh's unit range
    np.testing.assert_allclose(mlp.predict_n(Xn), ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mlp.predict(X), norm.y_from_n(ref), rtol=0, atol=1e-12)
    for x in X[:20]:
        # the folded fast path (normalisation inside the first layer) is the same function
        np.testing.assert_allclose(mlp.predict_one(np.append(x, 1.0)), mlp.predict(x[None])[0], rtol=0, atol=1e-12)


def test_float32_training_weights_agree_with_float32_torch():
    X, Y = _data()
    norm = Normaliser.fit(X, Y, 1.1, (0.001, 0.001, 0.001))
    net = _net()  # float32, as trained
    mlp = torch_to_numpy(net, norm)
    Xn = norm.x_to_n(X)
    with torch.no_grad():
        ref = net(torch.tensor(Xn, dtype=torch.float32)).double().numpy()
    np.testing.assert_allclose(mlp.predict_n(Xn), ref, rtol=0, atol=1e-5)  # float32 torch: ~1e-7 per op, 1e-5 with margin


def _saved(tmp_path, world_hash="abc"):
    X, Y = _data()
    mlp = torch_to_numpy(_net().double(), Normaliser.fit(X, Y, 1.1, (0.001, 0.001, 0.001)))
    mlp.save(tmp_path, {"world_hash": world_hash, "hidden_width": 16}, {"world_hash": world_hash})
    return mlp, X


def test_save_load_round_trip(tmp_path):
    mlp, X = _saved(tmp_path)
    back, card = load_mlp(tmp_path, "abc")
    assert card["hidden_width"] == 16 and back.hidden_width == 16
    np.testing.assert_array_equal(back.predict(X), mlp.predict(X))  # float64 stored: bit-identical


def test_other_config_is_refused(tmp_path):
    _saved(tmp_path, world_hash="abc")
    with pytest.raises(ModelError, match="made for world config abc"):
        load_mlp(tmp_path, "def")


def test_damaged_weights_are_refused(tmp_path):
    _saved(tmp_path)
    w = tmp_path / WEIGHTS_FILE
    b = bytearray(w.read_bytes())
    b[-5] ^= 0xFF
    w.write_bytes(bytes(b))
    with pytest.raises(ModelError, match="damaged"):
        load_mlp(tmp_path, "abc")


def test_truncated_weights_with_a_matching_card_are_refused(tmp_path):
    """Even when the card's checksum is made to match, safetensors' own parsing refuses a broken file."""
    import hashlib

    _saved(tmp_path)
    w = tmp_path / WEIGHTS_FILE
    w.write_bytes(w.read_bytes()[:100])
    card = json.loads((tmp_path / CARD_FILE).read_text())
    card["files"][WEIGHTS_FILE] = hashlib.sha256(w.read_bytes()).hexdigest()
    (tmp_path / CARD_FILE).write_text(json.dumps(card))
    with pytest.raises(ModelError, match="damaged"):
        load_mlp(tmp_path, "abc")


def test_missing_or_broken_card_is_refused(tmp_path):
    with pytest.raises(ModelError, match="no residual model"):
        read_card(tmp_path)
    (tmp_path / CARD_FILE).write_text("{not json")
    with pytest.raises(ModelError, match="not valid JSON"):
        read_card(tmp_path)
    (tmp_path / CARD_FILE).write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(ModelError, match="not a residual-MLP card"):
        read_card(tmp_path)


def test_non_finite_or_misshapen_tensors_are_refused():
    X, Y = _data()
    norm = Normaliser.fit(X, Y, 1.1, (0.001, 0.001, 0.001))
    W1, b1, W2, b2 = np.ones((4, 10)), np.zeros(4), np.ones((3, 4)), np.zeros(3)
    ResidualMLP(W1, b1, W2, b2, norm)  # consistent: accepted
    with pytest.raises(ModelError, match="NaN"):
        ResidualMLP(np.full((4, 10), np.nan), b1, W2, b2, norm)
    with pytest.raises(ModelError, match="shapes"):
        ResidualMLP(W1, b1, np.ones((3, 5)), b2, norm)


def test_a_card_without_the_file_list_is_refused(tmp_path):
    _saved(tmp_path)
    card = json.loads((tmp_path / CARD_FILE).read_text())
    assert list(card["files"]) == [WEIGHTS_FILE]
    for files in (None, [], {}):
        if files is None:
            card.pop("files")
        else:
            card["files"] = files
        (tmp_path / CARD_FILE).write_text(json.dumps(card))
        with pytest.raises(ModelError, match="does not list the model's files"):
            load_mlp(tmp_path, "abc")
